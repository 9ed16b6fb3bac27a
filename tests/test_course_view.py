"""Obstacles and planned paths in the Meshcat scenes, the live view and the replay, and the
clearance figure; a short course flight writes them all."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from meshcat_probe import sent_pose

from slung_drake.params import ParameterError, PayloadParams, VehicleParams
from slung_drake.params.course import ObstacleParams
from slung_drake.report import replay
from slung_drake.report.outputs import run_scenario
from slung_drake.report.plots import clearance_figure
from slung_drake.report.replay import record_replay
from slung_drake.scenario import load_scenario
from slung_drake.simulation.flight import scenario_closed_loop
from slung_drake.simulation.record import FlightRecord
from slung_drake.view.scene import SlungLoadVisualizer, start_meshcat
from slung_drake.view.team_scene import TeamVisualizer

OBSTACLES = (ObstacleParams(kind="box", center=(2.0, 0.0, -1.5), size=(0.5, 1.0, 3.0)),
             ObstacleParams(kind="cylinder", center=(-1.0, 1.0, -2.0), radius=0.3,
                            height=4.0))


@pytest.fixture(scope="module")
def meshcat():
    return start_meshcat(0, announce=False)


@pytest.mark.parametrize("make", [
    lambda mc: SlungLoadVisualizer(mc, prefix="course_single"),
    lambda mc: TeamVisualizer(mc, VehicleParams(), PayloadParams(), 2, prefix="course_team")],
    ids=["vehicle", "team"])
def test_obstacles_and_plan_are_drawn_at_their_centres(meshcat, make) -> None:
    """Each obstacle at its centre in I (under the scene root's X_WI); drawn again, the old
    set is replaced; the plan is a line; a one-point plan is refused naming the field."""
    visualizer = make(meshcat)
    root = visualizer.root
    visualizer.set_obstacles(OBSTACLES)
    for i, obstacle in enumerate(OBSTACLES):
        path = f"{root}/obstacles/obstacle_{i}"
        assert meshcat.HasPath(path)
        np.testing.assert_allclose(sent_pose(meshcat, path).translation(), obstacle.center)
    visualizer.set_obstacles(OBSTACLES[:1])
    assert not meshcat.HasPath(f"{root}/obstacles/obstacle_1")
    visualizer.set_planned_path(np.array([[0.0, 0.0, -2.0], [1.0, 1.0, -2.5]]))
    assert meshcat.HasPath(f"{root}/plan")
    with pytest.raises(ParameterError, match=r"set_planned_path.points has 1 point\(s\)"):
        visualizer.set_planned_path(np.zeros((1, 3)))


def test_the_replay_draws_the_course_once(meshcat) -> None:
    """Obstacles and plan under the first flight only (translucent once, not stacked)."""
    t = np.linspace(0.0, 0.5, 6)
    quad = np.tile([0.0, 0.0, -2.5], (6, 1))
    record = FlightRecord(t, quad, quad + [0.0, 0.0, 1.5], quad_euler=np.zeros((6, 3)))
    record_replay(meshcat, {"lqr": record, "nmpc": record}, obstacles=OBSTACLES,
                  planned_path=np.array([[0.0, 0.0, -1.0], [2.0, 0.0, -1.0]]))
    assert meshcat.HasPath("/lqr/obstacles/obstacle_1") and meshcat.HasPath("/lqr/plan")
    assert not meshcat.HasPath("/nmpc/obstacles")


def test_clearance_figure_marks_contact_and_the_kept_clearance() -> None:
    """A line per run labelled with its least value, contact at 0, the plan's clearance."""
    t = np.linspace(0.0, 1.0, 11)
    fig = clearance_figure({"lqr": (t, 0.5 - t)}, kept=0.1)
    ax = fig.axes[0]
    labels = [line.get_label() for line in ax.get_lines()]
    assert "lqr (least -0.500 m)" in labels and "contact" in labels
    assert "plan's clearance" in labels
    with pytest.raises(ParameterError, match="runs is empty"):
        clearance_figure({})


COURSE = """
name = "course_view"
duration = 0.2
controllers = ["lqr"]
[initial]
position = [0.0, 0.0, -3.0]
[reference]
kind = "hover"
position = [0.0, 0.0, -3.0]
[[obstacles]]
kind = "box"
center = [1.5, 0.0, -2.0]
size = [1.0, 2.0, 4.0]
"""


def test_the_live_view_gets_the_obstacles(tmp_path: Path, meshcat) -> None:
    """build_closed_loop's live view draws the scenario's obstacles (wired by the flight)."""
    path = tmp_path / "course.toml"
    path.write_text(COURSE)
    scenario_closed_loop(load_scenario(path), "lqr", live_meshcat=meshcat)
    assert meshcat.HasPath("/slung_load/obstacles/obstacle_0")


def test_a_course_flight_writes_its_clearance_figure_and_replay(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The runner passes the scenario's obstacles to the replay and draws clearance.png."""
    path = tmp_path / "course.toml"
    path.write_text(COURSE)
    out = tmp_path / "out"
    passed, original = [], replay.record_replay

    def spy(*args, **kwargs):
        passed.append(kwargs["obstacles"])
        return original(*args, **kwargs)

    monkeypatch.setattr(replay, "record_replay", spy)
    scenario = load_scenario(path)
    run_scenario(scenario, out_dir=out, progress=False, stream=io.StringIO())
    assert (out / "clearance.png").stat().st_size > 0 and (out / "replay.html").exists()
    assert passed == [scenario.obstacles]
    metrics = json.loads((out / "metrics.json").read_text())["lqr"]
    assert metrics["min_clearance_m"] == pytest.approx(0.52, abs=0.01)
