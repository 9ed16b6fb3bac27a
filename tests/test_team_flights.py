"""Teams end to end: the file format's checks, the bundled team flights, a team of one against
the single vehicle, the hover statics, the feasibility line, the outputs.

Frames: the paper's inertial frame (z down), SI. The bundled flights are flown once per module
(about 3 s each on the detailed plants).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from slung_drake.cli import main
from slung_drake.params import InitialCondition, LoadParams, TeamMember, TeamParams
from slung_drake.params.scenario import HoverSpec, TeamScenario
from slung_drake.scenario import (
    ScenarioError,
    load_scenario,
    read_toml,
    resolve_scenario,
    scenario_from_data,
    team_start,
    team_start_attitudes,
)
from slung_drake.simulation.feasibility import feasibility_warnings, team_hover_statics
from slung_drake.simulation.flight import fly, scenario_closed_loop
from slung_drake.simulation.team_flight import fly_team, team_closed_loop
from slung_drake.simulation.team_metrics import TEAM_METRIC_KEYS, VEHICLE_METRIC_KEYS

BUNDLED = ("team_lift", "team_plate", "team_box_gust")


def _team(name: str) -> TeamScenario:
    return load_scenario(resolve_scenario(name))


@pytest.fixture(scope="module")
def flights() -> dict[str, object]:
    return {name: fly_team(_team(name), "geometric", progress=False) for name in BUNDLED}


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_team_flights_fly_to_the_end_apart_and_taut(flights, name: str) -> None:
    """No early stop, no ground contact, no pair of vehicles closer than the file's
    ``min_vehicle_distance``, no cable slack, and every tension in the controller's bounds
    with a newton of margin once the start's transient is over (after 1 s)."""
    scenario, run = _team(name), flights[name]
    metrics = run.metrics
    assert run.stopped is None and run.result.time[-1] == pytest.approx(scenario.duration)
    assert metrics["ground_contact_s"] is None
    assert metrics["min_vehicle_distance_m"] >= scenario.team.min_vehicle_distance
    assert metrics["slack_events"] == 0 and metrics["slack_time_s"] == 0.0
    steady = run.record.t >= 1.0
    assert run.record.tension[steady].min() > scenario.team.min_tension - 1.0
    assert run.record.tension[steady].max() < scenario.max_tension
    assert metrics["solver_failures"] == 0


def test_team_plate_tracks_the_figure_eight_and_the_yaw(flights) -> None:
    """The issue's targets: payload RMSD < 0.15 m and attitude RMSD < 0.1 rad through the
    4 m figure-eight with the 90 deg yaw (measured 0.054 m, 0.082 rad)."""
    metrics = flights["team_plate"].metrics
    assert metrics["rmsd_payload_m"] < 0.15
    assert metrics["rmsd_payload_attitude_rad"] < 0.1
    record = flights["team_plate"].record
    end = record.t >= 14.0  # the yaw schedule ends at 13 s
    assert np.abs(record.payload_rpy[end, 2] - math.pi / 2).max() < 0.05


def test_team_metrics_have_every_key_and_one_entry_per_vehicle(flights) -> None:
    """The scalars are the worst vehicle's or cable's, each vehicle's own in ``vehicles``."""
    metrics = flights["team_box_gust"].metrics
    assert tuple(metrics) == (*TEAM_METRIC_KEYS, "vehicles")
    vehicles = metrics["vehicles"]
    assert len(vehicles) == 4 and all(tuple(v) == VEHICLE_METRIC_KEYS for v in vehicles)
    assert metrics["max_tilt_rad"] == max(v["max_tilt_rad"] for v in vehicles)
    assert metrics["min_cable_tension_n"] == min(v["min_cable_tension_n"] for v in vehicles)
    assert metrics["thrust_min_n"] == min(v["thrust_min_n"] for v in vehicles)
    assert flights["team_lift"].metrics["rmsd_payload_attitude_rad"] is None  # a point


def test_symmetric_hover_statics_hold_m_g_over_n_cos_a() -> None:
    """N vehicles evenly around a point payload at a spread a: each tension m g / (N cos a)
    to 1e-6 relative, and each vehicle's thrust |M g e3 + t (cos a e3 - sin a o)|."""
    base = _team("team_lift")
    for count, degrees in ((2, 30.0), (3, 20.0), (5, 40.0)):
        scenario = dataclasses.replace(
            base, members=tuple(TeamMember(cable_length=1.5) for _ in range(count)),
            team=TeamParams(cable_angle_deg=degrees, min_vehicle_distance=1.0))
        tensions, thrusts = team_hover_statics(scenario)
        a, g, m = math.radians(degrees), scenario.environment.gravity, scenario.payload.mass
        expected = m * g / (count * math.cos(a))
        np.testing.assert_allclose(tensions, expected, rtol=1e-6)
        weight = scenario.vehicle.mass * g
        np.testing.assert_allclose(thrusts, math.hypot(weight + expected * math.cos(a),
                                                       expected * math.sin(a)), rtol=1e-9)


def test_the_feasibility_line_warns_for_one_vehicle_and_not_for_two() -> None:
    """team_lift's 3 kg: alone, vehicle and payload weigh 68.7 N against the motors' 62.9 N;
    two at a 30 deg spread need 54.6 N each."""
    team = _team("team_lift")
    assert feasibility_warnings(team) == []
    single = load_scenario(resolve_scenario("load_displacement"))
    alone = dataclasses.replace(single, load=LoadParams(mass=team.payload.mass,
                                                        cable_length=1.2))
    (line,) = [w for w in feasibility_warnings(alone) if "no controller can fly it" in w]
    assert "68.7 N" in line


def test_a_team_of_one_flies_as_the_single_vehicle_does() -> None:
    """A team of one vehicle and a point payload against the single-vehicle file of the same
    vehicle, load, start and reference, flown by the same geometric law at accuracy 1e-9 for
    3 s: the payload and the load agree to 1e-6 m (the issue's target; drag off on both, as
    the payload's and the load's drag areas are not the same numbers)."""
    length, angle = 1.2, math.radians(20.0)
    team = dataclasses.replace(
        _team("team_lift"), members=(TeamMember(cable_length=length),),
        payload=dataclasses.replace(_team("team_lift").payload, mass=1.5, drag_coeff=0.0),
        team=TeamParams(cable_angle_deg=20.0, min_vehicle_distance=1.0),
        reference=HoverSpec(position=(0.0, 0.0, -2.0)))
    _, vehicles = team_start(team)
    (phi, theta), = team_start_attitudes(team)
    single = load_scenario(resolve_scenario("load_displacement"))
    single = dataclasses.replace(
        single, load=LoadParams(mass=1.5, cable_length=length, drag_coeff=0.0),
        initial=InitialCondition(position=tuple(vehicles[0]), attitude=(phi, theta),
                                 load_offset=(-length * math.sin(angle), 0.0)),
        reference=HoverSpec(position=(0.0, 0.0, -2.0 - length)), controllers=("geometric",))
    team_run = team_closed_loop(team, "geometric").simulate(3.0, accuracy=1e-9)
    single_run = scenario_closed_loop(single, "geometric").simulate(3.0, accuracy=1e-9)
    payload = team_run["payload_state"][:, :3]
    np.testing.assert_allclose(payload, single_run["load_position"], rtol=0.0, atol=1e-6)
    assert np.ptp(payload[:, 0]) > 0.1  # it swung: the comparison is not of two hovers


@pytest.mark.parametrize(("edit", "key"), [
    (lambda d: d.update(load={"mass": 1.0}), "load"),
    (lambda d: d["team"].update(min_vehicle_distance=0.9), "team.min_vehicle_distance"),
    (lambda d: d["team"].update(cable_angle_deg=5.0), "team.cable_angle_deg"),
    (lambda d: d["vehicles"][0].update(attachment=[0.1, 0.0, 0.0]), "vehicles[0].attachment"),
    (lambda d: d["payload"].update(shape="box"), "payload.shape"),
    (lambda d: d["reference"].update(yaw_schedule=[[0.0, 0.0]]), "reference.yaw_schedule"),
    (lambda d: d.update(controllers=["mpc"]), "controllers"),
    (lambda d: d.update(reference={"kind": "load_circle"}), "reference.kind"),
    (lambda d: d.update(vehicles=[{"cable_length": 1.2}] * 7), "vehicles"),
    (lambda d: d["initial"].update(payload_position=[0.0, 0.0, -0.05]),
     "initial.payload_position"),
    (lambda d: d["team"].update(min_tension=30.0), "team"),
    (lambda d: d["vehicles"][1].update(cable_length=-1.0), "vehicles[1].cable_length"),
    # both vehicles along x: they pitch (0.08 rad) to hold their cables at the spread
    (lambda d: d.update(constraints={"pitch_max": 0.01}), "constraints.pitch_max"),
])
def test_a_bad_team_file_is_one_line_naming_the_key(edit, key: str) -> None:
    data = read_toml(resolve_scenario("team_lift"))
    edit(data)
    with pytest.raises(ScenarioError) as caught:
        scenario_from_data(data, "team.toml")
    assert caught.value.key == key and "\n" not in str(caught.value)
    assert "allowed" in str(caught.value)


def test_a_bad_rigid_yaw_schedule_names_the_knot() -> None:
    data = read_toml(resolve_scenario("team_plate"))
    data["reference"]["yaw_schedule"] = [[0.0, 0.0], [3.0, 1.0], [2.0, 1.0]]
    with pytest.raises(ScenarioError) as caught:
        scenario_from_data(data, "plate.toml")
    assert caught.value.key == "reference.yaw_schedule[2]"


def test_a_team_file_runs_from_the_cli_with_its_outputs(tmp_path: Path, capsys) -> None:
    """``slung-drake run team_plate``: the team's table, metrics.json with ``vehicles``, the
    CSV's payload, vehicle and cable columns, the figures and the replay."""
    assert main(["run", "team_plate", "--duration", "0.5", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "rmsd_payload_m" in out and "geometric" in out
    metrics = json.loads((tmp_path / "metrics.json").read_text())["geometric"]
    assert len(metrics["vehicles"]) == 3
    header = (tmp_path / "signals_geometric.csv").read_text().splitlines()[0].split(",")
    for column in ("payload_state.x", "payload_state.yaw", "payload_state.wz",
                   "payload_reference.yaw", "vehicle1.quad_state.x", "vehicle3.u.T",
                   "cable1.tension", "cable3.tension", "slack.cable2"):
        assert column in header, column
    assert (tmp_path / "time_histories.png").stat().st_size > 10_000
    assert (tmp_path / "paths.png").stat().st_size > 10_000
    assert (tmp_path / "replay.html").stat().st_size > 100_000


def test_the_cli_refuses_feedback_for_a_team(capsys) -> None:
    assert main(["run", "team_lift", "--feedback", "estimated"]) == 2
    assert "team" in capsys.readouterr().err


def test_single_vehicle_flights_still_use_their_own_path() -> None:
    """A team file and a single-vehicle file are told apart by ``[[vehicles]]``: the single
    files load as Scenario and fly as before."""
    single = load_scenario(resolve_scenario("load_displacement"))
    assert not isinstance(single, TeamScenario)
    run = fly(single, "geometric", duration=0.2, progress=False)
    assert "rmsd_quad_m" in run.metrics


def test_the_default_tension_ceiling_is_where_a_vehicle_reaches_table_1s_thrust() -> None:
    """``[team] max_tension`` unset: the tension at which a vehicle holding its cable at the
    spread needs Table 1's strongest thrust (1.6 M g), 25.7 N for the X-4 at 30 deg."""
    scenario = _team("team_lift")
    t, a = scenario.max_tension, scenario.team.cable_angle
    weight = scenario.vehicle.mass * scenario.environment.gravity
    assert math.hypot(weight + t * math.cos(a), t * math.sin(a)) == pytest.approx(
        -scenario.constraints.thrust_min, rel=1e-12)
    assert t == pytest.approx(25.65, abs=0.01)


def test_a_team_flies_with_a_live_meshcat_view() -> None:
    """``--meshcat`` for a team: the publisher is wired to every vehicle and the payload; its
    30 Hz publish events end integration steps, which is all it changes in the flight (the
    same flight on other step boundaries: within the integrator's error, measured 4e-10 m
    after 0.3 s)."""
    from slung_drake.view.scene import start_meshcat

    scenario = _team("team_plate")
    loop = team_closed_loop(scenario, "geometric", start_meshcat(0, announce=False))
    assert loop.systems["meshcat"].num_input_ports() == 2 + scenario.num_vehicles
    viewed = loop.simulate(0.3)
    plain = team_closed_loop(scenario, "geometric").simulate(0.3)
    np.testing.assert_allclose(viewed["payload_state"], plain["payload_state"], atol=1e-6)


def test_a_team_controllers_solve_times_and_failures_reach_the_metrics() -> None:
    """The geometric team block's ``solve_time`` and ``failures`` outputs are its
    ``solve_ms_*`` and ``solver_failures`` (the LQR has none: null); a flight cut before the
    file's RMSD window ends has no windowed RMSD, the whole flight's beside it."""
    scenario = _team("team_figure_eight_fast")
    geometric = fly_team(scenario, "geometric", duration=0.5, progress=False)
    metrics = geometric.metrics
    assert geometric.solve_times.size == 50 and np.all(geometric.solve_times > 0.0)
    assert 0.0 < metrics["solve_ms_median"] <= metrics["solve_ms_p95"] <= metrics["solve_ms_max"]
    assert metrics["solver_failures"] == 0
    assert metrics["rmsd_payload_m"] is None and metrics["rmsd_payload_attitude_rad"] is None
    assert metrics["rmsd_payload_flight_m"] < 0.01
    lqr = fly_team(scenario, "lqr", duration=0.5, progress=False).metrics
    assert lqr["solve_ms_median"] is None and lqr["solver_failures"] == 0
