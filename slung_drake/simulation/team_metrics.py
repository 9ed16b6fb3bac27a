"""Flight metrics of a team carrying one payload (``metrics.json`` for a team file).

The payload's metrics are new; the single vehicle's scalars are kept, each the worst vehicle
or cable (the most tilted vehicle, the lowest and highest thrust command, the longest motor
clipping, the least and greatest tension of any cable); every vehicle's own values are in a
``vehicles`` list. Frames: the paper's inertial frame (z down: the ground z = 0 is reached
from below). The attitude error of a rigid payload is the angle of ``R_ref' R`` (the rotation
taking the reference attitude, level at the reference yaw, to the flown one) [rad]; its tilt
the angle between its body z axis and the vertical. A point payload has neither (null).

The team's own bounds, which the NMPC plans within and the other controllers are not built
to keep: ``tension_excess_n`` [N] is how far any cable's tension went outside the ``[team]``
band ``[min_tension, max_tension]`` (0: kept; a slack cable is ``min_tension`` below it), and
``spacing_shortfall_m`` [m] how far two vehicle centres came inside ``min_vehicle_distance``
(0: kept).

The RMSDs ``rmsd_payload_m`` and ``rmsd_payload_attitude_rad`` are taken over the file's
``[metrics] rmsd_window`` when it sets one (null when the flight did not reach the window's
end: it stopped early, or ``--duration`` cut it), over the whole flight otherwise; the
whole flight's are ``rmsd_payload_flight_m`` and ``rmsd_payload_attitude_flight_rad``
either way. ``solve_ms_*`` are the controller's ``solve_time`` outputs at its updates
(null for a controller without one), ``solver_failures`` its cumulative ``failures``.

Through clutter (a :class:`~slung_drake.simulation.metrics.Course`), the single vehicle's
course keys (:data:`~slung_drake.simulation.metrics.COURSE_METRIC_KEYS`, null without a
course): ``min_clearance_m`` and ``collision_s`` over every quad's sphere, every cable (the
segment from its quad's CoG to its end on the payload) and the payload's sphere of its reach
(:func:`slung_drake.physics.clearance.team_clearance`), on samples at most 1 cm of travel
apart; ``goal_error_m`` the payload centre's distance to the goal at the end; ``plan_s``,
``plan_duration_s`` from ``TeamLog.plan_info``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from slung_drake.params import ControlConstraints
from slung_drake.physics.clearance import team_clearance
from slung_drake.physics.frames import rotation_matrix
from slung_drake.simulation.metrics import (
    COURSE_METRIC_KEYS,
    Course,
    course_metrics,
    fine_samples,
    solve_ms,
)
from slung_drake.simulation.team_record import TeamRecord

__all__ = ["TEAM_METRIC_KEYS", "VEHICLE_METRIC_KEYS", "TeamLog", "compute_team_metrics",
           "team_clearance_history"]

#: The keys of a team's metrics object, in report order (then ``vehicles``, a list).
TEAM_METRIC_KEYS: tuple[str, ...] = (
    "rmsd_payload_m", "rmsd_payload_attitude_rad", "rmsd_payload_flight_m",
    "rmsd_payload_attitude_flight_rad", "max_payload_tilt_rad",
    "min_vehicle_distance_m", "max_tilt_rad", "thrust_min_n", "thrust_max_n",
    "motor_clipping_s", "constraint_violations", "ground_contact_s", "min_cable_tension_n",
    "max_cable_tension_n", "tension_excess_n", "spacing_shortfall_m", "slack_events",
    "slack_time_s", "solve_ms_median", "solve_ms_p95",
    "solve_ms_max", "solver_failures", "wall_s", "realtime_factor", *COURSE_METRIC_KEYS,
)
#: The keys of each entry of ``vehicles``.
VEHICLE_METRIC_KEYS: tuple[str, ...] = (
    "max_tilt_rad", "thrust_min_n", "thrust_max_n", "motor_clipping_s",
    "constraint_violations", "min_cable_tension_n", "max_cable_tension_n",
)


@dataclass(frozen=True)
class TeamLog:
    """What a team's metrics need beyond its :class:`TeamRecord` (the payload, its reference,
    every vehicle's position, attitude and command, every cable's tension), on the record's
    time grid of K samples, N vehicles.

    Attributes:
        record: the flight's record.
        clipped_count: (K, N) rotors clipped per vehicle.
        slack_events: (K,) cumulative taut-to-slack transitions of all cables.
        slack_time: (K,) cumulative time with a cable slack [s].
        solve_times: the controller's solve times [s] (empty if it reports none).
        solver_failures: the controller's counted failures.
        rmsd_window: ``(t0, t1)`` [s] of the RMSDs (module docstring), or None.
        tension_bounds: the ``[team]`` tension band ``(t_min, t_max)`` [N] the controllers
            plan within, or None.
        min_distance: the ``[team]`` least distance between vehicle centres [m], or None.
        course: the obstacles and the payload's goal to score against, or None.
        plan_info: the planner's ``plan_s`` and ``plan_duration_s`` [s], or None.
    """

    record: TeamRecord
    clipped_count: np.ndarray
    slack_events: np.ndarray
    slack_time: np.ndarray
    solve_times: np.ndarray
    solver_failures: int = 0
    rmsd_window: tuple[float, float] | None = None
    tension_bounds: tuple[float, float] | None = None
    min_distance: float | None = None
    course: Course | None = None
    plan_info: Mapping[str, float] | None = None


def team_clearance_history(course: Course, record: TeamRecord) -> tuple[np.ndarray, np.ndarray]:
    """A team's clearance [m] to ``course``'s obstacles and the ground on the fine samples
    (:func:`~slung_drake.simulation.metrics.fine_samples`) of every quad, cable end and the
    payload in ``record``: the fine times [s] and clearances."""
    count = record.num_vehicles
    bodies = np.concatenate([record.vehicle_position, record.attachment_position,
                             record.payload_position[:, None, :]], axis=1)
    fine_t, fine = fine_samples(record.t, bodies)
    return fine_t, team_clearance(course.obstacles, fine[:, :count], fine[:, count:2 * count],
                                  fine[:, 2 * count], course.quad_radius, course.load_radius)


def _attitude_errors(record: TeamRecord) -> tuple[np.ndarray, np.ndarray]:
    """Each sample's attitude error angle and tilt [rad] (module docstring)."""
    errors, tilts = np.empty(record.t.size), np.empty(record.t.size)
    for k, (rpy, yaw) in enumerate(zip(record.payload_rpy, record.reference[:, 3])):
        rotation = rotation_matrix(*rpy)
        relative = rotation_matrix(0.0, 0.0, yaw).T @ rotation
        errors[k] = math.acos(min(1.0, max(-1.0, 0.5 * (np.trace(relative) - 1.0))))
        tilts[k] = math.acos(min(1.0, max(-1.0, rotation[2, 2])))
    return errors, tilts


def _window(time: np.ndarray, window: tuple[float, float] | None) -> np.ndarray | None:
    """The samples (a boolean mask) inside ``window`` [s], all without one; None when the
    flight ends before the window does (by more than half a sample)."""
    if window is None:
        return np.ones(time.size, dtype=bool)
    step = float(np.median(np.diff(time))) if time.size > 1 else 0.0
    if time.size == 0 or time[-1] < window[1] - 0.5 * step:
        return None
    return (time >= window[0]) & (time <= window[1])


def _root_mean(squares: np.ndarray | None, mask: np.ndarray | None) -> float | None:
    """The root of the mean of ``squares`` (K,) over ``mask``; None without either."""
    if squares is None or mask is None:
        return None
    return float(np.sqrt(np.mean(squares[mask])))


def _vehicle(log: TeamLog, i: int, limits: ControlConstraints, dt: float) -> dict[str, Any]:
    record = log.record
    euler, u = record.vehicle_euler[:, i], record.inputs[:, i]
    phi, theta = euler[:, 0], euler[:, 1]
    tilt = np.arccos(np.clip(np.cos(phi) * np.cos(theta), -1.0, 1.0))
    tol = 1e-9
    bad = ((np.abs(u[:, 0]) > limits.roll_rate_max + tol)
           | (np.abs(u[:, 1]) > limits.pitch_rate_max + tol)
           | (u[:, 2] < limits.thrust_min - tol) | (u[:, 2] > limits.thrust_max + tol)
           | (np.abs(phi) > limits.roll_max) | (np.abs(theta) > limits.pitch_max))
    return {"max_tilt_rad": float(np.max(tilt)), "thrust_min_n": float(np.min(u[:, 2])),
            "thrust_max_n": float(np.max(u[:, 2])),
            "motor_clipping_s": float(np.count_nonzero(log.clipped_count[:, i] > 0) * dt),
            "constraint_violations": int(np.count_nonzero(bad)),
            "min_cable_tension_n": float(np.min(record.tension[:, i])),
            "max_cable_tension_n": float(np.max(record.tension[:, i]))}


def compute_team_metrics(log: TeamLog, limits: ControlConstraints,
                         wall_s: float) -> dict[str, Any]:
    """Every metric of :data:`TEAM_METRIC_KEYS` and the ``vehicles`` list for one run."""
    record = log.record
    time, payload = record.t, record.payload_position
    dt = float(np.median(np.diff(time))) if time.size > 1 else 0.0
    count = record.num_vehicles
    per_vehicle = [_vehicle(log, i, limits, dt) for i in range(count)]
    positions = record.vehicle_position
    distances = [np.linalg.norm(positions[:, i] - positions[:, j], axis=1)
                 for i in range(count) for j in range(i + 1, count)]
    ground = np.nonzero((payload[:, 2] + record.payload.reach >= 0.0)
                        | np.any(positions[:, :, 2] >= 0.0, axis=1))[0]
    errors, tilts = _attitude_errors(record) if record.payload.rigid else (None, None)
    simulated = float(time[-1] - time[0]) if time.size else 0.0
    worst = {key: pick(v[key] for v in per_vehicle) for key, pick in (
        ("max_tilt_rad", max), ("thrust_min_n", min), ("thrust_max_n", max),
        ("motor_clipping_s", max), ("min_cable_tension_n", min),
        ("max_cable_tension_n", max))}
    distance = np.sum((payload - record.reference[:, 0:3]) ** 2, axis=1)  # squared [m^2]
    attitude = None if errors is None else errors ** 2
    whole, window = np.ones(time.size, dtype=bool), _window(time, log.rmsd_window)
    metrics = {
        "rmsd_payload_m": _root_mean(distance, window),
        "rmsd_payload_attitude_rad": _root_mean(attitude, window),
        "rmsd_payload_flight_m": _root_mean(distance, whole),
        "rmsd_payload_attitude_flight_rad": _root_mean(attitude, whole),
        "max_payload_tilt_rad": None if tilts is None else float(np.max(tilts)),
        "min_vehicle_distance_m": (float(min(np.min(d) for d in distances)) if distances
                                   else None),
        **worst,
        "constraint_violations": sum(v["constraint_violations"] for v in per_vehicle),
        "tension_excess_n": (None if log.tension_bounds is None else float(max(
            worst["max_cable_tension_n"] - log.tension_bounds[1],
            log.tension_bounds[0] - worst["min_cable_tension_n"], 0.0))),
        "spacing_shortfall_m": (None if log.min_distance is None or not distances else
                                max(log.min_distance - float(min(np.min(d) for d in distances)),
                                    0.0)),
        "ground_contact_s": float(time[ground[0]]) if ground.size else None,
        "slack_events": int(log.slack_events[-1]) if log.slack_events.size else 0,
        "slack_time_s": float(log.slack_time[-1]) if log.slack_time.size else 0.0,
        "solve_ms_median": solve_ms(log.solve_times, 50),
        "solve_ms_p95": solve_ms(log.solve_times, 95),
        "solve_ms_max": solve_ms(log.solve_times, None),
        "solver_failures": int(log.solver_failures),
        "wall_s": float(wall_s),
        "realtime_factor": simulated / wall_s if wall_s > 0 else math.inf,
    }
    clearance = None if log.course is None else team_clearance_history(log.course, record)
    metrics.update(course_metrics(log.course, clearance, payload[-1], log.plan_info))
    metrics = {key: metrics[key] for key in TEAM_METRIC_KEYS}
    metrics["vehicles"] = per_vehicle
    return metrics
