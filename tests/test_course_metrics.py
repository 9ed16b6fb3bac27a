"""Course metrics (min_clearance_m, collision_s, goal_error_m, plan_s, plan_duration_s): on
synthetic logs with known answers, and on short flights of tmp scenario files past a box."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from slung_drake.params import ControlConstraints, PayloadParams
from slung_drake.params.course import ObstacleParams
from slung_drake.scenario import load_scenario
from slung_drake.simulation.flight import fly
from slung_drake.simulation.metrics import (
    COURSE_METRIC_KEYS,
    METRIC_KEYS,
    Course,
    compute_metrics,
    fine_samples,
    vehicle_clearance_history,
)
from slung_drake.simulation.team_metrics import TEAM_METRIC_KEYS, team_clearance_history
from slung_drake.simulation.team_record import TeamRecord
from tests.test_metrics import L, synthetic_log

WALL = ObstacleParams(kind="box", center=(0.0, 1.5, -2.0), size=(4.0, 1.0, 4.0))  # y >= 1


def test_course_keys_are_last_and_null_without_a_course() -> None:
    assert METRIC_KEYS[-len(COURSE_METRIC_KEYS):] == COURSE_METRIC_KEYS
    assert TEAM_METRIC_KEYS[-len(COURSE_METRIC_KEYS):] == COURSE_METRIC_KEYS
    m = compute_metrics(synthetic_log(), ControlConstraints(), L, wall_s=1.0)
    assert all(m[key] is None for key in COURSE_METRIC_KEYS)


def test_fine_samples_keep_the_log_and_space_by_one_centimetre() -> None:
    """Steps of 0.1 m, 0.0 m and 0.25 m: 10, 1 and 25 fine steps, the log samples kept."""
    t = np.array([0.0, 1.0, 2.0, 3.0])
    quad = np.array([[0.0, 0.0, -2.0], [0.1, 0.0, -2.0], [0.1, 0.0, -2.0], [0.1, 0.25, -2.0]])
    fine_t, fine = fine_samples(t, np.stack([quad, quad], axis=1))
    assert fine_t.size == 10 + 1 + 25 + 1 and set(t) <= set(fine_t.tolist())
    assert np.max(np.linalg.norm(np.diff(fine[:, 0], axis=0), axis=1)) <= 0.01 + 1e-12
    np.testing.assert_allclose(np.interp(fine_t, t, quad[:, 1]), fine[:, 0, 1], atol=1e-12)


def test_min_clearance_between_log_samples() -> None:
    """A quad flying at 1 m/s past a thin post, logged every 0.5 s at 0.25 m either side of
    it: the closest approach falls between log samples; the fine samples (within 5 mm of
    travel of it, so within 5 mm of distance) find it."""
    post = ObstacleParams(kind="cylinder", center=(0.0, 0.6, -2.0), radius=0.05, height=4.0)
    t = np.arange(0.0, 4.01, 0.5)
    quad = np.column_stack([t - 2.25, np.zeros_like(t), np.full_like(t, -2.0)])
    load = quad + [0.0, 0.0, 1.5]
    fine_t, clearance = vehicle_clearance_history(Course((post,), None, 0.48, 0.1), t, quad,
                                                  load)
    closest = 0.6 - 0.05 - 0.48  # the quad's sphere, abreast of the post
    assert np.min(clearance) == pytest.approx(closest, abs=0.005)
    at_log = clearance[np.isin(fine_t, t)]
    assert np.min(at_log) == pytest.approx(math.hypot(0.25, 0.6) - 0.53)  # 5 cm more


def _course_log(load_shift: float, goal: tuple[float, float, float] | None):
    """The synthetic log (quad 0.3 m east of (0, 0, -2), load swinging below) beside
    :data:`WALL`; the load shifted east by ``load_shift``."""
    log = synthetic_log()
    load = log.load_position + [0.0, load_shift, 0.0]
    return dataclasses.replace(log, load_position=load,
                               course=Course((WALL,), goal, 0.48, 0.1))


def test_clearance_collision_and_goal_of_a_known_log() -> None:
    """Quad at y = 0.3, wall at y = 1: the quad's sphere is 0.22 off it (the load's, at
    y = 0.3 too, 0.6); a load shifted to y = 0.95 overlaps it from t = 0 on."""
    m = compute_metrics(_course_log(0.0, (0.0, 0.3, -0.5)), ControlConstraints(), L, 1.0)
    assert m["min_clearance_m"] == pytest.approx(1.0 - 0.3 - 0.48, abs=1e-9)
    assert m["collision_s"] is None
    final = synthetic_log().load_position[-1]
    assert m["goal_error_m"] == pytest.approx(np.linalg.norm(final - [0.0, 0.3, -0.5]))
    assert m["plan_s"] is None and m["plan_duration_s"] is None
    hit = compute_metrics(_course_log(0.65, None), ControlConstraints(), L, 1.0)
    assert hit["min_clearance_m"] == pytest.approx(1.0 - 0.95 - 0.1, abs=1e-9)
    assert hit["collision_s"] == 0.0 and hit["goal_error_m"] is None


def test_plan_info_is_reported_and_checked() -> None:
    log = dataclasses.replace(_course_log(0.0, None),
                              plan_info={"plan_s": 0.25, "plan_duration_s": 6.5})
    m = compute_metrics(log, ControlConstraints(), L, 1.0)
    assert (m["plan_s"], m["plan_duration_s"]) == (0.25, 6.5)
    with pytest.raises(ValueError, match="plan_info has keys .*'plan_s', 'plan_duration_s'"):
        compute_metrics(dataclasses.replace(log, plan_info={"plan_s": 0.25}),
                        ControlConstraints(), L, 1.0)


def test_team_clearance_history_of_a_known_record() -> None:
    """Two quads 1.2 m apart in y carrying a payload between them; a wall 1 m beyond the
    second quad (y = 0.6 + 1): its sphere's gap, 1 - 0.48."""
    k = 3
    t = np.linspace(0.0, 1.0, k)
    quads = np.broadcast_to(np.array([[0.0, -0.6, -3.0], [0.0, 0.6, -3.0]]), (k, 2, 3))
    payload = np.broadcast_to(np.array([0.0, 0.0, -2.0]), (k, 3))
    record = TeamRecord(
        t=t, payload_position=payload, payload_rpy=np.zeros((k, 3)), vehicle_position=quads,
        vehicle_euler=np.zeros((k, 2, 3)),
        attachment_position=np.broadcast_to(payload[:, None], (k, 2, 3)),
        tension=np.ones((k, 2)), slack=np.zeros((k, 2)), inputs=np.zeros((k, 2, 3)),
        reference=np.zeros((k, 4)), wind_velocity=np.zeros((k, 3)), payload=PayloadParams())
    wall = ObstacleParams(kind="box", center=(0.0, 2.1, -2.0), size=(4.0, 1.0, 4.0))
    _, clearance = team_clearance_history(Course((wall,), None, 0.48, 0.1), record)
    np.testing.assert_allclose(clearance, 1.0 - 0.48, atol=1e-9)


HOVER = """
name = "beside_a_box"
duration = 0.6
controllers = ["lqr"]
[initial]
position = [0.0, 0.0, -3.0]
[reference]
kind = "hover"
position = [0.0, 0.0, -3.0]
"""


def _fly(tmp_path: Path, obstacle: str) -> dict:
    path = tmp_path / "course.toml"
    path.write_text(HOVER + obstacle)
    return fly(load_scenario(path), "lqr", progress=False).metrics


def test_a_hover_beside_a_box_keeps_its_analytic_clearance(tmp_path: Path) -> None:
    """Hovering at 3 m altitude, a box's face 1 m beside the quad: the quad's sphere
    (0.48 m) is nearest, 0.52 m off, within 1 cm over 0.6 s of hover."""
    metrics = _fly(tmp_path, '[[obstacles]]\nkind = "box"\ncenter = [1.5, 0.0, -2.0]\n'
                             'size = [1.0, 2.0, 4.0]\n')
    assert metrics["min_clearance_m"] == pytest.approx(0.52, abs=0.01)
    assert metrics["collision_s"] is None and metrics["goal_error_m"] is None


def test_a_box_around_the_load_is_a_collision(tmp_path: Path) -> None:
    """A box holding the hanging load (1.5 m below the quad): collided from the start."""
    metrics = _fly(tmp_path, '[[obstacles]]\nkind = "cylinder"\ncenter = [0.0, 0.0, -1.5]\n'
                             'radius = 0.3\nheight = 0.5\n')
    assert metrics["collision_s"] == 0.0
    assert metrics["min_clearance_m"] == pytest.approx(-(0.25 + math.sqrt(0.05 / math.pi)),
                                                       abs=0.01)


TEAM = """
name = "team_beside_a_box"
duration = 0.3
controllers = ["geometric"]
[payload]
kind = "point"
mass = 3.0
shape = "point"
size = [0.25, 0.25, 0.25]
[[vehicles]]
cable_length = 1.2
[[vehicles]]
cable_length = 1.2
[team]
cable_angle_deg = 30.0
min_vehicle_distance = 1.0
[initial]
payload_position = [0.0, 0.0, -2.0]
[reference]
kind = "hover"
position = [0.0, 0.0, -2.0]
[[obstacles]]
kind = "box"
center = [0.0, 0.0, -2.0]
size = [1.0, 1.0, 0.5]
"""


def test_a_team_flight_scores_its_course(tmp_path: Path) -> None:
    """A box around the payload (its centre 0.25 m inside, its sphere 0.125 m more): the
    team's course keys are its record's clearance history's."""
    from slung_drake.simulation.team_flight import fly_team, team_course

    path = tmp_path / "team.toml"
    path.write_text(TEAM)
    scenario = load_scenario(path)
    assert team_course(scenario).load_radius == pytest.approx(0.125)
    run = fly_team(scenario, "geometric", progress=False)
    _, clearance = team_clearance_history(team_course(scenario), run.record)
    metrics = run.metrics
    assert metrics["min_clearance_m"] == pytest.approx(float(np.min(clearance)))
    assert metrics["collision_s"] == 0.0 and metrics["goal_error_m"] is None
    assert metrics["min_clearance_m"] == pytest.approx(-0.25 - 0.125, abs=0.01)
