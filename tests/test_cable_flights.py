"""Flights with the cable as it is: a load tossed over the top, slack, snapped taut, brought
back under the quad; how it is reported and drawn.

Flown on the detailed closed loop at the default integrator accuracy (1e-3; the cable's
witnesses then isolate each transition within 1e-5 s).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from slung_drake.cli import main
from slung_drake.scenario import bundled_scenarios, load_scenario, read_toml, scenario_from_data
from slung_drake.simulation.flight import fly
from slung_drake.simulation.record import FlightRecord

#: "Back under the quad": below it, within this horizontal distance over the last 2 s [m].
UNDER = 0.15


def _under_the_quad(run) -> tuple[float, bool]:
    """The largest horizontal offset of the load over the last 2 s [m], and whether it was
    below the quad throughout them."""
    result = run.result
    rho = result["load_position"] - result["quad_state"][:, :3]
    last = result.time >= result.time[-1] - 2.0
    return float(np.max(np.hypot(rho[last, 0], rho[last, 1]))), bool(np.all(rho[last, 2] > 0))


@pytest.fixture(scope="module")
def toss():
    scenario = load_scenario(bundled_scenarios()["load_toss"])
    return scenario, {name: fly(scenario, name, progress=False) for name in ("nmpc", "lqr")}


def test_load_toss_goes_over_the_top_slack_and_back_under(toss):
    scenario, runs = toss
    for name, run in runs.items():
        assert run.result.stopped is None and run.result.time[-1] == pytest.approx(8.0)
        rho = run.result["load_position"] - run.result["quad_state"][:, :3]
        assert np.min(rho[:, 2]) < 0.0, name  # over the quad's plane (z down)
        m = run.metrics
        assert m["slack_events"] >= 1 and m["slack_time_s"] > 0.1, name
        assert m["min_cable_tension_n"] == 0.0
        # the swing's tension exceeds the hanging load's weight
        assert m["max_cable_tension_n"] > 1.5 * scenario.load.mass * 9.81
        assert run.result["snaps"][-1, 0] >= 1.0  # each slack phase ended with a snap
        horizontal, below = _under_the_quad(run)
        assert below and horizontal < UNDER, name
    assert runs["nmpc"].metrics["ground_contact_s"] is None


def test_slack_time_is_the_logged_slack_intervals(toss):
    # Two measures of the same thing: the block's own clock, and the logged slack flags on the
    # 10 ms grid (which place each edge to within a sample).
    _, runs = toss
    for run in runs.values():
        record = run.record
        total = sum(end - start for start, end in record.slack_intervals())
        assert run.metrics["slack_time_s"] == pytest.approx(total, abs=0.011 * len(
            record.slack_intervals()))


def test_nmpc_flies_its_backup_while_the_load_is_out_of_its_model(toss):
    _, runs = toss
    result = runs["nmpc"].result
    status = result["status"][:, 0]
    slack = result["slack"][:, 0] > 0.5
    # Every control update while the cable is slack (a sample shows the previous update)
    # is the backup law (status 6), and the NMPC solves again once the load hangs.
    assert np.mean(status[1:][slack[:-1]] == 6) > 0.9
    assert np.all(status[-50:] != 6)


# Hard swings the bundled scenario does not contain; the start is the toss's, hovering at 5 m.
HARD = [  # load mass [kg], cable [m], initial offset (r, s) [m], rate (r_dot, s_dot) [m/s]
    (1.5, 1.5, (1.2, 0.0), (4.0, 0.0)),
    (1.2, 1.8, (0.72, 0.54), (3.0, -4.0)),
    (0.5, 2.0, (1.52, 1.14), (1.8, -2.4)),
    (1.0, 1.0, (0.3, 0.0), (-3.0, 0.0)),
]


@pytest.mark.parametrize("mass, cable, offset, rate", HARD)
def test_hard_swings_are_flown_to_the_end_and_the_load_brought_back(mass, cable, offset, rate):
    data = read_toml(bundled_scenarios()["load_toss"])
    data["load"].update(mass=mass, cable_length=cable)
    data["initial"].update(load_offset=list(offset), load_rate=list(rate))
    scenario = scenario_from_data(data, "hard_swing.toml")
    run = fly(scenario, "nmpc", progress=False)
    assert run.result.stopped is None
    horizontal, below = _under_the_quad(run)
    assert below and horizontal < UNDER


def test_outputs_report_and_draw_slack(tmp_path: Path, toss):
    scenario, runs = toss
    assert main(["run", "load_toss", "--controller", "lqr", "--duration", "2", "--no-replay",
                 "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())["lqr"]
    assert metrics["slack_events"] >= 1 and metrics["slack_time_s"] > 0.0
    header = (tmp_path / "signals_lqr.csv").read_text().splitlines()[0].split(",")
    assert {"slack.slack", "slack_time.seconds", "snaps.snaps"} <= set(header)
    # the figure shades each slack interval: one patch per interval per panel
    from slung_drake.report.plots import time_histories_figure
    record = runs["lqr"].record
    figure = time_histories_figure({"lqr": record})
    spans = [p for ax in figure.axes for p in ax.patches if p.get_label() != "ground (z = 0)"]
    assert len(spans) >= len(record.slack_intervals()) * 8 > 0


def test_replay_draws_a_slack_cable_as_the_amber_line(toss):
    _, runs = toss
    record = runs["lqr"].record
    calls = []

    class Recorder:  # the Meshcat calls draw_frame makes
        def __getattr__(self, name):
            return lambda *args, **kwargs: calls.append((name, args))

    from slung_drake.view.scene import SlungLoadVisualizer
    visualizer = SlungLoadVisualizer(Recorder())
    k = int(np.argmax(record.slack > 0.5))
    for slack in (False, True):
        calls.clear()
        visualizer.draw_frame(record.quad_position[k], record.quad_euler[k],
                              record.load_position[k], slack=slack)
        visible = {args[0].rsplit("/", 1)[-1]: args[2] for name, args in calls
                   if name == "SetProperty" and args[1] == "visible"}
        assert visible == {"cable": not slack, "slack_cable": slack}


def test_flight_record_refuses_slack_flags_that_are_not_flags():
    t = np.array([0.0, 0.1])
    with pytest.raises(Exception, match="slack"):
        FlightRecord(t, np.zeros((2, 3)), np.ones((2, 3)), slack=np.array([0.0, 0.5]))
    record = FlightRecord(t, np.zeros((2, 3)), np.ones((2, 3)), slack=np.array([0.0, 1.0]))
    assert record.slack_intervals() == [(0.1, 0.1)]
    assert dataclasses.replace(record, slack=None).slack_intervals() == []


def test_estimated_feedback_keeps_the_load_estimate_in_view_and_flies_the_toss():
    # Without a cable encoder the filter sees the slack phase only through the accelerometer,
    # which its taut-cable model cannot explain: gated (kalman.GATE_SIGMA), and the load
    # estimate kept within the view's 0.98 l (it used to be driven past the sphere, the LQR
    # fed it lost the vehicle and the integrator gave up at 3.6 s).
    from slung_drake.params import EstimatorParams
    from slung_drake.physics.cable import VIEW_RADIUS
    scenario = dataclasses.replace(load_scenario(bundled_scenarios()["load_toss"]),
                                   estimator=EstimatorParams(feedback="estimated"))
    run = fly(scenario, "lqr", progress=False)
    assert run.result.stopped is None
    estimate = run.result["estimate"]
    radius = np.hypot(estimate[:, 8], estimate[:, 9])  # r, s
    assert np.max(radius) <= VIEW_RADIUS * scenario.load.cable_length * (1.0 + 1e-12)
    horizontal, below = _under_the_quad(run)
    assert below and horizontal < UNDER
