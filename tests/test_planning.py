"""The planner through clutter (docs/planning.md): straight corridor, a window in a wall, a
few trees, the one-line errors, clearance and Table 1 on samples, the reference's flat output
and continuity. Every plan must take < 2 s."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slung_drake.control.planning.planner import (
    PlanningError,
    clearances,
    plan_course,
    trapezoid_time,
    vehicle_footprint,
    vertical_acceleration_bound,
)
from slung_drake.control.planning.reference import PlanReference
from slung_drake.control.reference import FLAT_ORDER
from slung_drake.params import ControlConstraints
from slung_drake.params.course import ObstacleParams, PlanParams
from slung_drake.params.physical import EnvironmentParams, LoadParams, VehicleParams
from slung_drake.physics.dynamics import PredictionModel

VEHICLE, LOAD, ENV = VehicleParams(), LoadParams(), EnvironmentParams()
MODEL = PredictionModel.from_params(VEHICLE, LOAD, ENV)
TABLE1 = ControlConstraints.for_vehicle(VEHICLE, ENV)
CAP = -58.4  # the X-4's reserved NMPC thrust [N] (docs/controllers.md)


def _plan(obstacles, start, goal, **bounds):
    params = PlanParams(goal=goal, **bounds)
    vertical = vertical_acceleration_bound(params, VEHICLE.mass + LOAD.mass, ENV.gravity, CAP,
                                           TABLE1.thrust_max)
    footprint = vehicle_footprint(0.1, LOAD.cable_length, 0.48, params, vertical, ENV.gravity)
    return plan_course(start, obstacles, params, footprint, ENV.gravity, vertical, MODEL,
                       TABLE1, CAP)


def _box(center, size):
    return ObstacleParams(kind="box", center=center, size=size)


def _wall_with_window():
    """A wall at x = 5 with a window 3 m wide and 3 m tall around (5, 0, -3.5)."""
    return (_box((5.0, 0.0, -8.5), (0.4, 20.0, 7.0)),   # above: z -12..-5
            _box((5.0, 0.0, -1.0), (0.4, 20.0, 2.0)),   # below: z -2..0
            _box((5.0, 6.5, -3.5), (0.4, 10.0, 3.0)),   # right of y = 1.5
            _box((5.0, -6.5, -3.5), (0.4, 10.0, 3.0)))  # left of y = -1.5


@pytest.fixture(scope="module")
def corridor():
    return _plan((), (0.0, 0.0, -3.0), (10.0, 0.0, -3.0))


@pytest.fixture(scope="module")
def window():
    return _plan(_wall_with_window(), (0.0, 0.0, -3.5), (10.0, 0.0, -3.5))


@pytest.fixture(scope="module")
def forest():
    rng = np.random.default_rng(3)
    trees = tuple(ObstacleParams(kind="cylinder", center=(float(x), float(y), -3.0),
                                 radius=0.25, height=6.0)
                  for x, y in zip(rng.uniform(2.0, 12.0, 8), rng.uniform(-3.0, 3.0, 8)))
    return _plan(trees, (0.0, 0.0, -2.5), (14.0, 0.0, -2.5))


def _samples(plan, step=0.05):
    times = np.arange(0.0, plan.duration, step)
    return times, np.array([plan.trajectory.derivatives(t, FLAT_ORDER + 1) for t in times])


def test_straight_corridor_goes_straight_near_minimum_time(corridor):
    _, flats = _samples(corridor)
    assert np.max(np.abs(flats[:, 0, 1])) < 1e-4  # no sideways step
    assert np.max(np.abs(flats[:, 0, 2] + 3.0)) < 0.3  # the snap cost may dip it a little
    bound = trapezoid_time(10.0, 2.0, 2.5)  # 5.8 s
    assert corridor.bounds_duration <= 1.3 * bound
    assert corridor.duration <= 1.5 * bound  # Table 1's rates cost the rest


def test_window_passes_load_cable_and_quad_through(window):
    times, flats = _samples(window, 0.02)
    crossing = np.argmin(np.abs(flats[:, 0, 0] - 5.0))
    state = PlanReference(window, 0.0, MODEL).at(times[crossing])
    for point in (flats[crossing, 0], state[:3]):
        assert abs(point[1]) < 1.5 and -5.0 < point[2] < -2.0


def test_clearance_and_table1_on_samples(corridor, window, forest):
    for plan in (corridor, window, forest):
        checks = plan.checks
        for part in ("load", "cable", "quad"):
            assert checks[f"min_clearance_{part}"] >= plan.params.clearance - 1e-6
        assert checks["max_speed"] <= plan.params.max_speed + 1e-6
        assert checks["max_roll"] <= TABLE1.roll_max and checks["max_pitch"] <= TABLE1.pitch_max
        assert CAP - 1e-6 <= checks["strongest_thrust"]
        assert checks["weakest_thrust"] <= TABLE1.thrust_max


def test_forest_clears_trees_independently(forest):
    times, flats = _samples(forest, 0.02)
    quads = np.array([PlanReference(forest, 0.0, MODEL).at(t)[:3] for t in times])[:, None]
    gaps = clearances(flats[:, 0], quads, forest.obstacles, forest.footprint)
    assert min(v.min() for v in gaps.values()) >= forest.params.clearance - 1e-6


def test_start_inside_obstacle_is_one_line():
    with pytest.raises(PlanningError, match=r"^initial\.position: .*obstacles\[0\]"):
        _plan((_box((0.0, 0.0, -3.0), (1.0, 1.0, 1.0)),), (0.0, 0.0, -3.0), (8.0, 0.0, -3.0))


def test_walled_in_goal_is_one_line():
    cage = (_box((10.0, 0.0, -6.0), (6.0, 6.0, 0.4)), _box((7.0, 0.0, -3.0), (0.4, 6.0, 6.0)),
            _box((13.0, 0.0, -3.0), (0.4, 6.0, 6.0)), _box((10.0, 3.0, -3.0), (6.0, 0.4, 6.0)),
            _box((10.0, -3.0, -3.0), (6.0, 0.4, 6.0)))
    with pytest.raises(PlanningError, match=r"^plan\.goal: ") as error:
        _plan(cage, (0.0, 0.0, -3.0), (10.0, 0.0, -3.0))
    assert "\n" not in str(error.value)


def test_flat_output_matches_finite_differences(forest):
    reference = PlanReference(forest, 1.0, MODEL)
    dt = 1e-4
    for t in np.linspace(1.2, 1.0 + forest.duration - 0.2, 7):
        flat = reference.flat_output(t, LOAD.cable_length)
        p = reference.positions(np.array([t - dt, t, t + dt]))
        assert np.allclose(flat[0], p[1])
        assert np.allclose(flat[1], (p[2] - p[0]) / (2 * dt), atol=1e-5)
        assert np.allclose(flat[2], (p[2] - 2 * p[1] + p[0]) / dt**2, atol=1e-3)


def test_continuous_to_the_fifth_derivative_at_joints(window):
    trajectory = window.trajectory
    for t in trajectory.breaks[1:-1]:
        before = trajectory.derivatives(t - 1e-9, FLAT_ORDER + 1)
        after = trajectory.derivatives(t + 1e-9, FLAT_ORDER + 1)
        scale = np.maximum(1.0, np.abs(before).max(axis=1, keepdims=True))
        assert np.all(np.abs(after - before) / scale < 1e-4)


def test_hover_outside_the_plan(corridor):
    reference = PlanReference(corridor, 2.0, MODEL)
    assert np.allclose(reference.at(0.0)[:3], [0.0, 0.0, -4.5])
    end = reference.at(reference.end_time + 1.0)
    assert np.allclose(end[:3], [10.0, 0.0, -4.5]) and math.isclose(end[3], 0.0, abs_tol=1e-12)


ROOM = """
name = "room"
duration = 80.0
controllers = ["geometric"]
[initial]
position = [0.0, 0.0, -2.0]
[[obstacles]]
kind = "box"
center = [4.0, -2.65, -1.75]
size = [0.3, 4.0, 3.5]
[[obstacles]]
kind = "box"
center = [4.0, 2.65, -1.75]
size = [0.3, 4.0, 3.5]
[[obstacles]]
kind = "box"
center = [4.0, 0.0, -3.05]
size = [0.3, 1.3, 0.9]
[[obstacles]]
kind = "box"
center = [9.0, 0.0, -1.75]
size = [0.3, 9.6, 3.5]
[[obstacles]]
kind = "box"
center = [6.5, -4.65, -1.75]
size = [5.3, 0.3, 3.5]
[[obstacles]]
kind = "box"
center = [6.5, 4.65, -1.75]
size = [5.3, 0.3, 3.5]
[[obstacles]]
kind = "box"
center = [6.5, 0.0, -3.65]
size = [5.3, 9.6, 0.3]
[plan]
goal = [6.5, 0.0, -0.4]
max_speed = 1.0
max_acceleration = 2.0
clearance = 0.1
[reference]
kind = "plan"
"""


def test_a_door_too_narrow_at_the_file_bound_is_flown_through_gently(tmp_path) -> None:
    """A closed room whose only way in is a 1.3 m door: at the file's 2 m/s^2 the vehicle's
    inflation (0.94 m each side for the 1.5 m cable tilted by that acceleration) closes the
    door, and planning at that bound alone is refused; the planner then tries gentler bounds
    (GENTLE_SHARES) and flies in at 0.2 m/s^2 (0.61 m each side), every sample clearing
    load, cable and quad by the clearance and keeping the gentler bound."""
    from slung_drake.scenario import load_scenario
    from slung_drake.simulation import flight

    path = tmp_path / "room.toml"
    path.write_text(ROOM)
    scenario = load_scenario(path)
    plan = flight.plan_scenario(scenario)
    trajectory = plan.trajectory
    assert np.linalg.norm(trajectory.derivatives(trajectory.duration, 1)[0]
                          - np.array(scenario.plan.goal)) < 1e-6
    assert plan.params.max_acceleration == pytest.approx(
        flight.GENTLE_SHARES[-1] * scenario.plan.max_acceleration)
    assert plan.checks["max_horizontal_acceleration"] <= plan.params.max_acceleration + 1e-6
    for key in ("min_clearance_load", "min_clearance_cable", "min_clearance_quad"):
        assert plan.checks[key] >= scenario.plan.clearance, key
    with pytest.raises(PlanningError, match="wall it in"):
        _plan(scenario.obstacles, np.array([0.0, 0.0, -0.5]), scenario.plan.goal,
              max_speed=1.0, max_acceleration=2.0)


def test_a_cached_plan_still_refuses_a_flight_that_ends_before_it() -> None:
    """Plans are cached per course, whatever the flight's duration: a second flight of the
    same course that ends before the plan does is refused as the first would be."""
    import dataclasses

    from slung_drake.scenario import bundled_scenarios, load_scenario
    from slung_drake.simulation import flight

    scenario = load_scenario(bundled_scenarios()["window"])
    plan = flight.plan_scenario(scenario)
    short = dataclasses.replace(scenario, duration=plan.duration)
    with pytest.raises(PlanningError, match=r"^duration: .* ends before the plan"):
        flight.plan_scenario(short)
