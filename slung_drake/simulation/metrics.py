"""Flight metrics of one closed-loop run (the figures ``metrics.json`` reports per controller).

All positions are in the paper's inertial frame (z down, so the ground z = 0 is reached from
below: contact is z >= 0). The paper's accuracy measure is the RMSD: the root-mean-square of
the Euclidean distance between the flown and the reference position, over the logged samples
(uniform log period, so the sample mean is the time mean).

A flight through clutter (a scenario with ``[[obstacles]]`` or a ``[plan]``: a
:class:`Course`) is scored too; without one these keys are null, so that the ground alone
(always an obstacle, and already ``ground_contact_s``) does not turn every flight's results:

* ``min_clearance_m`` [m]: the least signed clearance of the quad's and the load's spheres and
  the cable to every obstacle and the ground over the flight
  (:func:`slung_drake.physics.clearance.vehicle_clearance`; negative: overlapping), taken on
  samples at most :data:`CLEARANCE_SPACING_M` of travel apart (the log linearly interpolated
  where a body moved more between two samples, :func:`fine_samples`);
* ``collision_s`` [s]: the first of those times with a clearance <= 0, null if none (as
  ``ground_contact_s``);
* ``goal_error_m`` [m]: the load's distance to ``[plan] goal`` at the last sample (null
  without a plan);
* ``plan_s`` and ``plan_duration_s`` [s]: the planner's wall time and the planned
  trajectory's duration, as the flight passes them in ``FlightLog.plan_info``
  (:data:`PLAN_INFO_KEYS`; null without).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from slung_drake.layouts import PredictionState
from slung_drake.params import INPUT_NAMES, STATE_NAMES, ControlConstraints
from slung_drake.params.course import ObstacleParams
from slung_drake.physics.clearance import vehicle_clearance
from slung_drake.physics.dynamics import load_positions

__all__ = ["CLEARANCE_SPACING_M", "COURSE_METRIC_KEYS", "METRIC_KEYS", "PLAN_INFO_KEYS",
           "STEADY_DELAY_S", "STEADY_WINDOW_S", "Course", "FlightLog", "chi2_quantile",
           "compute_metrics", "course_metrics", "fine_samples", "format_table", "rmsd",
           "settling_time", "solve_ms", "vehicle_clearance_history"]

#: A course's keys (module docstring), last in :data:`METRIC_KEYS` and a team's keys.
COURSE_METRIC_KEYS: tuple[str, ...] = (
    "min_clearance_m", "collision_s", "goal_error_m", "plan_s", "plan_duration_s")
#: What a planner reports for ``plan_info``: its wall time and the plan's duration [s].
PLAN_INFO_KEYS: tuple[str, ...] = ("plan_s", "plan_duration_s")
#: The clearance is taken on samples at most this far apart along every body's path [m].
CLEARANCE_SPACING_M = 0.01

#: The keys of every metrics object, in report order.
METRIC_KEYS: tuple[str, ...] = (
    "rmsd_quad_m", "rmsd_load_m", "max_tilt_rad", "thrust_min_n", "thrust_max_n",
    "motor_clipping_s", "constraint_violations", "ground_contact_s", "min_cable_tension_n",
    "max_cable_tension_n", "slack_events", "slack_time_s", "load_settling_s", "max_swing_m",
    "solve_ms_median", "solve_ms_p95",
    "solve_ms_max", "solver_failures", "solver_suboptimal", "wall_s", "realtime_factor",
    "estimation_rmse_position_m", "estimation_rmse_attitude_rad", "estimation_rmse_swing_m",
    "steady_offset_m", "estimated_load_mass_kg", "estimated_cable_length_m",
    *COURSE_METRIC_KEYS,
)

#: steady_offset_m is measured this long after a gust has fully risen [s] (issue 12's target)...
STEADY_DELAY_S = 4.0
#: ... as the mean position error over the window of this length ending then [s]: the steady
#: offset, not the sensor noise an estimated-feedback flight jitters with.
STEADY_WINDOW_S = 1.0

SWING_SETTLED_M = 0.05  #: load_settling_s threshold: swing error under 5 cm
_S = {name: i for i, name in enumerate(STATE_NAMES)}
_U = {name: i for i, name in enumerate(INPUT_NAMES)}


@dataclass(frozen=True)
class Course:
    """What a flight through clutter is scored against (module docstring).

    Attributes:
        obstacles: the scenario's obstacles (the ground is always one besides).
        goal: the load's (a team: the payload's) ``[plan] goal`` in I [m], or None.
        quad_radius: each quad's clearance sphere [m]
            (:func:`~slung_drake.physics.clearance.quad_radius`).
        load_radius: the load's clearance sphere [m]
            (:func:`~slung_drake.physics.clearance.load_radius`; a team: the payload's reach).
    """

    obstacles: tuple[ObstacleParams, ...]
    goal: tuple[float, float, float] | None
    quad_radius: float
    load_radius: float


@dataclass(frozen=True)
class FlightLog:
    """The arrays the metrics need, on one time grid of K samples.

    Attributes:
        time: (K,) [s], uniformly spaced.
        state: (K, 12) measured state, STATE_NAMES order.
        reference: (K, 12) reference state.
        u: (K, 3) applied top-level command (phi_dot, theta_dot, T).
        euler: (K, 3) the detailed plant's (phi, theta, psi) [rad].
        load_position: (K, 3) load position in I [m].
        clipped_count: (K,) number of rotors clipped by the mixer.
        cable_tension: (K,) [N].
        slack_events: (K,) cumulative taut-to-slack transitions.
        slack_time: (K,) cumulative time the cable has been slack [s], or None (no slack).
        solve_times: per-control-step solve times [s] (empty for the LQR).
        solver_failures: NMPC solves whose plan was not flown (failed, or limited and
            infeasible).
        solver_suboptimal: NMPC solves stopped at a limit whose feasible plan was flown.
        estimate: (K, 12) the estimator's state estimate, or None with perfect feedback.
        steady_time: when to measure the steady position offset [s] (a gust's full rise
            plus :data:`STEADY_DELAY_S`; the mean error over the :data:`STEADY_WINDOW_S`
            before it), or None without a gust.
        load_parameters: (K, 2) the estimator's load mass [kg] and cable length [m], or None
            when it identifies neither.
        identified: which of ``"load_mass"``, ``"cable_length"`` it identifies.
        course: the obstacles and goal to score against, or None (no course: null keys).
        plan_info: the planner's :data:`PLAN_INFO_KEYS` [s], or None without a plan.
    """

    time: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    u: np.ndarray
    euler: np.ndarray
    load_position: np.ndarray
    clipped_count: np.ndarray
    cable_tension: np.ndarray
    slack_events: np.ndarray
    solve_times: np.ndarray
    solver_failures: int
    solver_suboptimal: int = 0
    estimate: np.ndarray | None = None
    steady_time: float | None = None
    load_parameters: np.ndarray | None = None
    identified: tuple[str, ...] = ()
    slack_time: np.ndarray | None = None
    course: Course | None = None
    plan_info: Mapping[str, float] | None = None


def fine_samples(time: np.ndarray, bodies: np.ndarray,
                 spacing: float = CLEARANCE_SPACING_M) -> tuple[np.ndarray, np.ndarray]:
    """The log ``time`` (K,) [s] and body positions ``bodies`` (K, M, 3) [m], linearly
    interpolated so that no body moves more than ``spacing`` [m] between two samples: the
    interval between log samples k and k + 1 is cut into ``ceil(max_m |p_m(k+1) - p_m(k)|
    / spacing)`` equal steps (one where none moved more). Every log sample is kept."""
    time, bodies = np.asarray(time, dtype=float), np.asarray(bodies, dtype=float)
    if time.size < 2:
        return time, bodies
    travel = np.max(np.linalg.norm(np.diff(bodies, axis=0), axis=-1), axis=1)
    steps = np.maximum(np.ceil(travel / spacing), 1).astype(int)
    start = np.repeat(np.arange(time.size - 1), steps)
    offsets = np.arange(start.size) - np.repeat(np.cumsum(steps) - steps, steps)
    fraction = np.append(offsets / np.repeat(steps, steps), 0.0)
    start = np.append(start, time.size - 2)
    fraction[-1] = 1.0
    fine_t = time[start] + fraction * (time[start + 1] - time[start])
    fine = bodies[start] + fraction[:, None, None] * (bodies[start + 1] - bodies[start])
    return fine_t, fine


def vehicle_clearance_history(course: Course, time: np.ndarray, quad_position: np.ndarray,
                              load_position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One vehicle's clearance [m] to ``course``'s obstacles and the ground on the fine
    samples (:func:`fine_samples`) of its quad and load positions (K, 3) [m] logged at
    ``time`` (K,) [s]: the fine times and clearances."""
    fine_t, fine = fine_samples(time, np.stack([quad_position, load_position], axis=1))
    return fine_t, vehicle_clearance(course.obstacles, fine[:, 0], fine[:, 1],
                                     course.quad_radius, course.load_radius)


def course_metrics(course: Course | None, clearance: tuple[np.ndarray, np.ndarray] | None,
                   final_load: np.ndarray, plan_info: Mapping[str, float] | None
                   ) -> dict[str, float | None]:
    """:data:`COURSE_METRIC_KEYS` (module docstring) from the fine ``clearance`` history
    ``(time, clearance)`` (None without a course) and the load's last position [m]."""
    info: dict[str, float | None] = dict.fromkeys(PLAN_INFO_KEYS)
    if plan_info is not None:
        if set(plan_info) != set(PLAN_INFO_KEYS):
            raise ValueError(f"plan_info has keys {sorted(plan_info)}; allowed: exactly "
                             f"{list(PLAN_INFO_KEYS)}")
        info = {key: float(plan_info[key]) for key in PLAN_INFO_KEYS}
    if course is None or clearance is None:
        return {"min_clearance_m": None, "collision_s": None, "goal_error_m": None, **info}
    time, values = clearance
    hit = np.nonzero(values <= 0.0)[0]
    return {"min_clearance_m": float(np.min(values)),
            "collision_s": float(time[hit[0]]) if hit.size else None,
            "goal_error_m": (None if course.goal is None else
                             float(np.linalg.norm(final_load - np.asarray(course.goal)))),
            **info}


def rmsd(actual: np.ndarray, reference: np.ndarray) -> float:
    """Root-mean-square Euclidean distance between two (K, 3) position histories [m]."""
    return float(np.sqrt(np.mean(np.sum((actual - reference) ** 2, axis=1))))


def settling_time(time: np.ndarray, error: np.ndarray, threshold: float) -> float | None:
    """First time after which ``error`` stays below ``threshold``; None if it never settles."""
    above = np.nonzero(error >= threshold)[0]
    if above.size == 0:
        return float(time[0])
    if above[-1] == error.size - 1:
        return None
    return float(time[above[-1] + 1])


def _violations(log: FlightLog, limits: ControlConstraints, cable_length: float) -> int:
    """Samples where an applied command or the measured state is outside a Table 1 bound."""
    tol = 1e-9
    u, x = log.u, log.state
    r, s = x[:, _S["r"]], x[:, _S["s"]]
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio_r = np.abs(r) / np.sqrt(np.maximum(cable_length**2 - s**2, 0.0))
        ratio_s = np.abs(s) / np.sqrt(np.maximum(cable_length**2 - r**2, 0.0))
    bad = (
        (np.abs(u[:, _U["phi_dot"]]) > limits.roll_rate_max + tol)
        | (np.abs(u[:, _U["theta_dot"]]) > limits.pitch_rate_max + tol)
        | (u[:, _U["T"]] < limits.thrust_min - tol) | (u[:, _U["T"]] > limits.thrust_max + tol)
        | (np.abs(x[:, _S["phi"]]) > limits.roll_max)
        | (np.abs(x[:, _S["theta"]]) > limits.pitch_max)
        | ~(ratio_r < limits.swing_ratio_max) | ~(ratio_s < limits.swing_ratio_max)
    )
    return int(np.count_nonzero(bad))


def solve_ms(values: np.ndarray, q: float | None) -> float | None:
    """The ``q``-th percentile (the maximum for None) of solve times [s], in ms; None if
    there are none."""
    if values.size == 0:
        return None
    seconds = np.max(values) if q is None else np.percentile(values, q)
    return float(seconds * 1e3)


def compute_metrics(log: FlightLog, limits: ControlConstraints, cable_length: float,
                    wall_s: float) -> dict[str, Any]:
    """Every metric of :data:`METRIC_KEYS` for one run; None where a metric does not apply."""
    dt = float(np.median(np.diff(log.time))) if log.time.size > 1 else 0.0
    quad = log.state[:, PredictionState.POSITION]
    load_ref = load_positions(log.reference, cable_length)
    phi, theta = log.euler[:, 0], log.euler[:, 1]
    tilt = np.arccos(np.clip(np.cos(phi) * np.cos(theta), -1.0, 1.0))
    ground = np.nonzero((quad[:, 2] >= 0.0) | (log.load_position[:, 2] >= 0.0))[0]
    swing_error = np.hypot(log.state[:, _S["r"]] - log.reference[:, _S["r"]],
                           log.state[:, _S["s"]] - log.reference[:, _S["s"]])
    simulated = float(log.time[-1] - log.time[0]) if log.time.size else 0.0
    metrics = {
        "rmsd_quad_m": rmsd(quad, log.reference[:, PredictionState.POSITION]),
        "rmsd_load_m": rmsd(log.load_position, load_ref),
        "max_tilt_rad": float(np.max(tilt)),
        "thrust_min_n": float(np.min(log.u[:, _U["T"]])),
        "thrust_max_n": float(np.max(log.u[:, _U["T"]])),
        "motor_clipping_s": float(np.count_nonzero(log.clipped_count > 0) * dt),
        "constraint_violations": _violations(log, limits, cable_length),
        "ground_contact_s": float(log.time[ground[0]]) if ground.size else None,
        "min_cable_tension_n": float(np.min(log.cable_tension)),
        "max_cable_tension_n": float(np.max(log.cable_tension)),
        "slack_events": int(log.slack_events[-1]) if log.slack_events.size else 0,
        "slack_time_s": (float(log.slack_time[-1]) if log.slack_time is not None
                         and log.slack_time.size else 0.0),
        "load_settling_s": settling_time(log.time, swing_error, SWING_SETTLED_M),
        "max_swing_m": float(np.max(swing_error)),
        "solve_ms_median": solve_ms(log.solve_times, 50),
        "solve_ms_p95": solve_ms(log.solve_times, 95),
        "solve_ms_max": solve_ms(log.solve_times, None),
        "solver_failures": int(log.solver_failures),
        "solver_suboptimal": int(log.solver_suboptimal),
        "wall_s": float(wall_s),
        "realtime_factor": simulated / wall_s if wall_s > 0 else math.inf,
    }
    metrics.update(_estimation_errors(log))
    metrics["steady_offset_m"] = None
    if log.steady_time is not None and log.time.size and log.steady_time <= log.time[-1]:
        window = (log.time > log.steady_time - STEADY_WINDOW_S - 1e-9) & (
            log.time <= log.steady_time + 1e-9)
        error = quad[window] - log.reference[window][:, PredictionState.POSITION]
        metrics["steady_offset_m"] = float(np.linalg.norm(np.mean(error, axis=0)))
    for column, (name, key) in enumerate((("load_mass", "estimated_load_mass_kg"),
                                          ("cable_length", "estimated_cable_length_m"))):
        identified = name in log.identified and log.load_parameters is not None
        metrics[key] = float(log.load_parameters[-1, column]) if identified else None
    clearance = (None if log.course is None else
                 vehicle_clearance_history(log.course, log.time, quad, log.load_position))
    metrics.update(course_metrics(log.course, clearance, log.load_position[-1], log.plan_info))
    return metrics


def _estimation_errors(log: FlightLog) -> dict[str, float | None]:
    """RMS estimation errors: position [m], attitude (roll, pitch) [rad], swing (r, s) [m],
    each the root mean square of the Euclidean norm of the error over the flight."""
    keys = ("estimation_rmse_position_m", "estimation_rmse_attitude_rad",
            "estimation_rmse_swing_m")
    if log.estimate is None:
        return dict.fromkeys(keys)
    error = log.estimate - log.state
    parts = (PredictionState.POSITION, PredictionState.ANGLES, PredictionState.LOAD_OFFSET)
    return {key: float(np.sqrt(np.mean(np.sum(error[:, part] ** 2, axis=1))))
            for key, part in zip(keys, parts)}


def format_table(rows: dict[str, dict[str, Any]], keys: Sequence[str] = METRIC_KEYS) -> str:
    """A plain-text table: one column per controller, one row per metric."""
    names = list(rows)
    width = max(len(k) for k in keys)
    col = max(12, *(len(n) for n in names))

    def cell(value: Any) -> str:
        if value is None:
            return "-"
        if isinstance(value, float):
            return f"{value:.4g}"
        return str(value)

    lines = [f"{'metric':<{width}}  " + "  ".join(f"{n:>{col}}" for n in names)]
    lines.append("-" * len(lines[0]))
    for key in keys:
        lines.append(f"{key:<{width}}  " + "  ".join(f"{cell(rows[n][key]):>{col}}" for n in names))
    return "\n".join(lines)


def chi2_quantile(probability: float, dof: int) -> float:
    """The chi-square quantile of ``probability`` for an even number of degrees of freedom.

    For even ``dof = 2 n`` the CDF has the closed form
    ``1 - exp(-x / 2) sum_{i < n} (x / 2)^i / i!``; the quantile is found by bisection to
    1e-10 relative.
    """
    if dof <= 0 or dof % 2 or not 0.0 < probability < 1.0:
        raise ValueError(f"need an even dof > 0 and 0 < probability < 1; got {dof}, "
                         f"{probability}")

    def cdf(x: float) -> float:
        half, term, total = x / 2.0, 1.0, 1.0
        for i in range(1, dof // 2):
            term *= half / i
            total += term
        return 1.0 - math.exp(-half) * total

    lo, hi = 0.0, 10.0 * dof + 100.0
    while hi - lo > 1e-10 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if cdf(mid) < probability else (lo, mid)
    return 0.5 * (lo + hi)
