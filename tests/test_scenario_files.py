"""Scenario files: the bundled ones load; each kind of mistake gives one clear line."""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path

import pytest

from slung_drake.layouts import PredictionState
from slung_drake.params.course import PlanSpec
from slung_drake.scenario import (
    FigureEightSpec,
    HoverSpec,
    LoadCircleSpec,
    ScenarioError,
    WaypointSpec,
    bundled_scenarios,
    load_scenario,
)

VALID = """
duration = 5.0
controllers = ["nmpc", "lqr"]
[load]
mass = 1.5
[initial]
position = [0.0, 0.0, -2.0]
load_offset = [1.0, 0.0]
[reference]
kind = "hover"
position = [0.0, 0.0, -2.0]
[nmpc]
solver = "rti"
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


def test_bundled_scenarios_load() -> None:
    names = bundled_scenarios()
    assert set(names) == {"load_displacement", "wind_gust", "waypoint_square", "load_circle",
                          "wind_gust_estimated", "model_mismatch", "load_toss", "team_lift",
                          "team_plate", "team_box_gust", "team_figure_eight",
                          "team_figure_eight_fast", "team_rated_cables", "forest", "window",
                          "warehouse"}
    kinds = {name: type(load_scenario(path).reference) for name, path in names.items()}
    assert kinds == {"load_displacement": HoverSpec, "wind_gust": HoverSpec,
                     "waypoint_square": WaypointSpec, "load_circle": LoadCircleSpec,
                     "wind_gust_estimated": HoverSpec, "model_mismatch": HoverSpec,
                     "load_toss": HoverSpec, "team_lift": WaypointSpec,
                     "team_plate": FigureEightSpec, "team_box_gust": HoverSpec,
                     "team_figure_eight": FigureEightSpec,
                     "team_figure_eight_fast": FigureEightSpec,
                     "team_rated_cables": FigureEightSpec, "forest": PlanSpec,
                     "window": PlanSpec, "warehouse": PlanSpec}
    gust = load_scenario(names["wind_gust"]).gust
    assert gust.amplitude == (3.5, 0.0, 0.0)
    one = load_scenario(names["load_displacement"])
    assert one.initial_state()[PredictionState.R] == 1.0
    assert one.constraints.thrust_min == pytest.approx(
        -1.6 * one.vehicle.mass * one.environment.gravity)
    assert one.load.restitution == 0.0  # the default: an inextensible rope


def test_restitution_is_validated_at_load_time(tmp_path: Path) -> None:
    for bad in ("-0.1", "1.5", '"x"'):
        path = tmp_path / "bad.toml"
        path.write_text(f'duration = 1.0\n[reference]\nkind = "hover"\n'
                        f'[load]\nrestitution = {bad}\n')
        with pytest.raises(ScenarioError, match=r"restitution"):
            load_scenario(path)


def test_estimator_section_chooses_feedback_and_offset_free(tmp_path: Path) -> None:
    # Absent: the paper's perfect feedback, no offset-free control, default sensors.
    plain = load_scenario(write(tmp_path, VALID))
    assert (plain.feedback, plain.offset_free, plain.estimator) == ("perfect", False, None)
    chosen = load_scenario(write(tmp_path, VALID + "[estimator]\noffset_free = true\n"
                                 "[sensors]\ncable_encoder = true\nposition_rate = 5.0\n"))
    assert (chosen.feedback, chosen.offset_free) == ("estimated", True)
    assert chosen.sensors.cable_encoder and chosen.sensors.position_rate == 5.0
    bundled = load_scenario(bundled_scenarios()["wind_gust_estimated"])
    assert (bundled.feedback, bundled.offset_free) == ("estimated", True)


@pytest.mark.parametrize(("extra", "key", "allowed"), [
    ("[estimator]\nfeedback = \"ideal\"\n", "estimator.feedback", "one of 'perfect', 'estimated'"),
    ("[estimator]\nrate = -1.0\n", "estimator.rate", "a finite number in (0, 10000]"),
    ("[sensors]\nposition_latency = 0.5\n", "sensors.position_latency", "[0, 0.1)"),
    ("[sensors]\ngnss = 1\n", "sensors.gnss", "unknown key"),
])
def test_bad_sensor_or_estimator_keys_fail_in_one_line(tmp_path: Path, extra: str, key: str,
                                                       allowed: str) -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario(write(tmp_path, VALID + extra))
    message = str(info.value)
    assert "\n" not in message and f": {key}:" in message and allowed in message


def test_the_valid_template_loads(tmp_path: Path) -> None:
    scenario = load_scenario(write(tmp_path, VALID))
    assert scenario.name == "bad" and scenario.controllers == ("nmpc", "lqr")


# One case per kind of mistake: (what to change in VALID, the key the error must name, a word
# of the allowed value or range that the message must contain).
MISTAKES = {
    "toml syntax": (VALID.replace("duration = 5.0", "duration = = 5.0"), "syntax", "TOML"),
    "unknown top-level key": ("colour = 'red'\n" + VALID, "colour", "allowed keys"),
    "unknown key in a section": (VALID.replace("mass = 1.5", "mas = 1.5"), "load.mas",
                                 "allowed keys"),
    "wrong type": (VALID.replace("mass = 1.5", "mass = 'heavy'"), "load.mass", "(0, inf)"),
    "missing key": (VALID.replace("duration = 5.0", ""), "duration", "required"),
    "out of range": (VALID.replace("mass = 1.5", "mass = -1.5"), "load.mass", "(0, inf)"),
    "non-finite": (VALID.replace("duration = 5.0", "duration = nan"), "duration", "(0, 3600]"),
    "infinite vector entry": (VALID.replace("position = [0.0, 0.0, -2.0]\nload",
                                            "position = [inf, 0.0, -2.0]\nload"),
                              "initial.position", "[-10000, 10000]"),
    "wrong vector length": (VALID.replace("load_offset = [1.0, 0.0]", "load_offset = [1.0]"),
                            "initial.load_offset", "2 numbers"),
    "empty waypoint list": (VALID.replace('kind = "hover"\nposition = [0.0, 0.0, -2.0]',
                                          'kind = "waypoints"\nwaypoints = []\nsegment_time = 2.0'),
                            "reference.waypoints", "non-empty"),
    "bad waypoint": (VALID.replace('kind = "hover"\nposition = [0.0, 0.0, -2.0]',
                                   'kind = "waypoints"\nwaypoints = [[0, 0]]\nsegment_time = 2.0'),
                     "reference.waypoints[0]", "[x, y, z]"),
    "unknown controller": (VALID.replace('["nmpc", "lqr"]', '["pid"]'), "controllers", "'lqr'"),
    "unknown solver": (VALID.replace('solver = "rti"', 'solver = "gurobi"'), "nmpc.solver",
                       "'ipopt'"),
    "unknown reference kind": (VALID.replace('kind = "hover"', 'kind = "figure8"'),
                               "reference.kind", "'load_circle'"),
    "missing reference": (VALID.split("[reference]")[0], "reference", "kind"),
    "load beyond the sphere": (VALID.replace("load_offset = [1.0, 0.0]",
                                             "load_offset = [1.6, 0.0]"),
                               "initial.load_offset", "sqrt(l^2"),
    "disordered thrust bounds": (VALID + "[constraints]\nthrust_min = -10.0\nthrust_max = -20.0\n",
                                 "constraints.thrust_min", "thrust_max"),
    "non-positive duration": (VALID.replace("duration = 5.0", "duration = 0.0"), "duration",
                              "(0, 3600]"),
    "section is not a table": (VALID.replace("[load]\nmass = 1.5", "load = 3"), "load", "table"),
    "gust with both rise forms": (VALID + "[gust]\nrise_time = 2.0\nrise_length = 120.0\n"
                                  "nominal_airspeed = 10.0\n", "gust", "rise"),
    "name is a path": ('name = "../../x"\n' + VALID, "name", "a label"),
    "name is absolute": ('name = "/tmp/x"\n' + VALID, "name", "a label"),
    "name starts with a dot": ('name = ".."\n' + VALID, "name", "not starting with '.'"),
    "name is empty": ('name = ""\n' + VALID, "name", "a label"),
    "name is not a string": ("name = 3\n" + VALID, "name", "a string"),
}


@pytest.mark.parametrize("kind", MISTAKES)
def test_each_mistake_gives_one_line_naming_the_key(tmp_path: Path, kind: str) -> None:
    text, key, allowed = MISTAKES[kind]
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: ")
    assert info.value.key.startswith(key), message
    assert allowed in message, message


def test_a_load_circle_gets_the_long_horizon_unless_its_file_sets_one(tmp_path: Path) -> None:
    circle = 'duration = 1.0\n[reference]\nkind = "load_circle"\nradius = 0.5\n'
    nmpc = load_scenario(write(tmp_path, circle)).nmpc
    assert (nmpc.step, nmpc.substeps, nmpc.time_budget) == (0.4, 2, 10.0)
    assert nmpc.step * nmpc.horizon == pytest.approx(12.0)
    own = load_scenario(write(tmp_path, circle + "[nmpc]\nstep = 0.2\n")).nmpc
    assert (own.step, own.substeps) == (0.2, 2)
    # Other references keep the general defaults (0.1 s, one substep).
    hover = load_scenario(write(tmp_path, 'duration = 1.0\n[reference]\nkind = "hover"\n')).nmpc
    assert (hover.step, hover.substeps, hover.time_budget) == (0.1, 1, 1.0)


def test_a_label_is_a_valid_name(tmp_path: Path) -> None:
    assert load_scenario(write(tmp_path, 'name = "Gust_2.v3-a"\n' + VALID)).name == "Gust_2.v3-a"


def _bytes(content: bytes) -> Callable[[Path], Path]:
    def make(tmp_path: Path) -> Path:
        path = tmp_path / "bad.toml"
        path.write_bytes(content)
        return path
    return make


def _folder(tmp_path: Path) -> Path:
    path = tmp_path / "folder.toml"
    path.mkdir()
    return path


# Files that are not readable UTF-8 text: (make the path, what the message must say).
UNREADABLE = {
    "missing": (lambda tmp_path: tmp_path / "nope.toml", "not found"),
    "a folder": (_folder, "is a folder"),
    "a device": (lambda tmp_path: Path(os.devnull), "is not a regular file"),
    "Latin-1 text": (_bytes(VALID.replace("solver", "# caf\xe9\nsolver").encode("latin-1")),
                     "not UTF-8 text (byte 0xe9"),
    "binary garbage": (_bytes(bytes(range(256))), "not UTF-8 text (byte 0x80 at offset 128)"),
}


@pytest.mark.parametrize("kind", UNREADABLE)
def test_a_file_that_is_not_readable_text_is_one_line_naming_the_file(tmp_path: Path,
                                                                     kind: str) -> None:
    make, problem = UNREADABLE[kind]
    path = make(tmp_path)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{path}: file: {problem}"), message
    assert message.endswith("allowed: a readable UTF-8 TOML file")


@pytest.mark.parametrize(("name", "speed", "window"), [
    ("team_figure_eight", 1.0, (22.77, 40.54)), ("team_figure_eight_fast", 2.0, (13.89, 22.77)),
    ("team_rated_cables", 2.0, (13.89, 22.77))])
def test_team_figure_eights_score_the_second_lap_after_the_ramp(name, speed, window) -> None:
    """4 m wide at 1 and 2 m/s peak speed, a 4 s ramp from 1 s, then two laps: the window is
    the second (to 0.01 s), the flight ends with it, every team controller flies it."""
    from slung_drake.controllers import team_names

    scenario = load_scenario(bundled_scenarios()[name])
    spec, lap = scenario.reference, scenario.reference.lap_time
    assert (spec.size, spec.peak_speed, spec.period) == (4.0, speed, None)
    laps_from = spec.start_time + spec.ramp_time
    assert scenario.metrics.rmsd_window == pytest.approx((laps_from + lap, laps_from + 2 * lap),
                                                         abs=0.01)
    assert 0.0 <= scenario.duration - window[1] < 0.1 and scenario.controllers == team_names()
    assert scenario.payload.mass == 1.4 and set(scenario.cable_lengths) == {1.0}


def test_rated_cables_is_the_fast_figure_eight_with_a_6_n_ceiling() -> None:
    """team_rated_cables flies team_figure_eight_fast's flight with only the tension ceiling
    changed (6 N, 13 % above the plate's 5.3 N hover share, which the file's comment says)."""
    import dataclasses

    rated = load_scenario(bundled_scenarios()["team_rated_cables"])
    fast = load_scenario(bundled_scenarios()["team_figure_eight_fast"])
    assert rated.max_tension == 6.0 and fast.max_tension > 25.0
    same = {"name", "description", "path", "team"}
    for field in dataclasses.fields(rated):
        if field.name not in same:
            assert getattr(rated, field.name) == getattr(fast, field.name), field.name
    assert dataclasses.replace(rated.team, max_tension=0.0) == fast.team
    hover_share = rated.payload.mass * rated.environment.gravity / (
        3 * math.cos(rated.team.cable_angle))
    assert 5.2 < hover_share < 5.4


@pytest.mark.parametrize(("table", "message"), [
    ("rmsd_window = [5.0, 50.0]", r"metrics\.rmsd_window: \[5\.0, 50\.0\] ends after the "
                                  r"flight; allowed: \[t0, t1\] \[s\] with 0 <= t0 < t1 <= "
                                  r"duration = 40\.6"),
    ("rmsd_window = [5.0, 2.0]", r"metrics\.rmsd_window: MetricsSettings\.rmsd_window = "
                                 r"\[5\.0, 2\.0\] is invalid; allowed: \[t0, t1\]"),
    ("rmsd_window = [-1.0, 2.0]", r"metrics\.rmsd_window: .* allowed: a finite number in "
                                  r"\[0, 3600\]"),
    ("window = [1.0, 2.0]", r"metrics\.window: .*unknown key"),
])
def test_a_bad_metrics_window_is_one_line_naming_the_key(tmp_path, table, message) -> None:
    text = bundled_scenarios()["team_figure_eight"].read_text()
    text = text[:text.index("[metrics]")] + f"[metrics]\n{table}\n"
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=message):
        load_scenario(path)


def test_a_figure_eight_with_period_and_peak_speed_is_refused(tmp_path) -> None:
    text = bundled_scenarios()["team_figure_eight"].read_text().replace(
        "peak_speed = 1.0", "period = 12.0\npeak_speed = 1.0")
    path = tmp_path / "both.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=r"reference\.peak_speed: .*no peak_speed with a "
                                            r"period"):
        load_scenario(path)


@pytest.mark.parametrize("name", ["forest", "window", "warehouse"])
def test_bundled_courses_plan_cold_inside_their_duration(name: str) -> None:
    """Each bundled course plans (cold, in well under 2 s on this machine; measured 0.2-1.2 s)
    a trajectory that ends at least 2 s before the flight does, its samples clearing every
    obstacle (load, cable and quad) by the plan's clearance."""
    from slung_drake.simulation.flight import plan_scenario

    scenario = load_scenario(bundled_scenarios()[name])
    plan = plan_scenario(scenario)
    assert scenario.plan.start_time + plan.duration <= scenario.duration - 2.0
    clearance = scenario.plan.clearance
    for key in ("min_clearance_load", "min_clearance_cable", "min_clearance_quad"):
        assert plan.checks[key] >= clearance, key
