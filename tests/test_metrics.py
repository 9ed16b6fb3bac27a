"""Metrics on synthetic trajectories whose values are known in closed form."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from slung_drake.layouts import NUM_PREDICTION_STATES, Input, PredictionState
from slung_drake.params import STATE_NAMES, ControlConstraints
from slung_drake.simulation.metrics import (
    METRIC_KEYS,
    FlightLog,
    compute_metrics,
    format_table,
    settling_time,
)

IDX = {name: i for i, name in enumerate(STATE_NAMES)}
L = 1.5


def synthetic_log(K: int = 1001) -> FlightLog:
    """Quad 0.3 m east of its reference throughout; load swinging r = 0.4 cos(t) e^{-t}."""
    t = np.linspace(0.0, 10.0, K)
    reference = np.zeros((K, NUM_PREDICTION_STATES))
    reference[:, IDX["z"]] = -2.0
    state = reference.copy()
    state[:, IDX["y"]] += 0.3
    state[:, IDX["r"]] = 0.4 * np.cos(t) * np.exp(-t)
    zeta = np.sqrt(L**2 - state[:, IDX["r"]] ** 2)
    load = state[:, PredictionState.POSITION] + np.column_stack(
        [state[:, IDX["r"]], np.zeros(K), zeta])
    u = np.zeros((K, Input.SIZE))
    u[:, Input.THRUST] = -50.0
    u[100:110, Input.PHI_DOT] = 4.0  # ten samples above the pi rad/s roll-rate bound
    u[500, Input.THRUST] = -70.0     # one sample beyond the thrust bound
    euler = np.zeros((K, 3))
    euler[:, 1] = 0.2 * np.sin(t)
    clipped = np.zeros(K)
    clipped[200:250] = 2         # 50 samples of clipping
    tension = np.full(K, 14.7)
    tension[300] = 3.0
    return FlightLog(time=t, state=state, reference=reference, u=u, euler=euler,
                     load_position=load, clipped_count=clipped, cable_tension=tension,
                     slack_events=np.zeros(K), solve_times=np.array([1e-3, 2e-3, 3e-3, 10e-3]),
                     solver_failures=1)


def test_metrics_of_a_known_trajectory() -> None:
    log = synthetic_log()
    m = compute_metrics(log, ControlConstraints(), L, wall_s=2.0)
    assert tuple(m) == METRIC_KEYS
    assert m["rmsd_quad_m"] == pytest.approx(0.3, rel=1e-12)
    # The load error is the quad's 0.3 m offset plus the swing; bounded by the sum.
    load_error = np.linalg.norm(log.load_position - (log.reference[:, :3] + [0, 0, L]), axis=1)
    assert m["rmsd_load_m"] == pytest.approx(np.sqrt(np.mean(load_error**2)), rel=1e-12)
    assert m["max_tilt_rad"] == pytest.approx(0.2, rel=1e-4)
    assert (m["thrust_min_n"], m["thrust_max_n"]) == (-70.0, -50.0)
    assert m["motor_clipping_s"] == pytest.approx(50 * 0.01)
    assert m["constraint_violations"] == 11
    assert m["ground_contact_s"] is None
    assert m["min_cable_tension_n"] == 3.0
    # |r| = 0.4 |cos t| e^{-t} < 5 cm for good once e^{-t} 0.4 |cos t| stays below 0.05.
    t = log.time
    expected = t[np.nonzero(0.4 * np.abs(np.cos(t)) * np.exp(-t) >= 0.05)[0][-1] + 1]
    assert m["load_settling_s"] == pytest.approx(expected)
    # The largest swing error is the initial 0.4 m (|cos t| e^{-t} peaks at t = 0).
    assert m["max_swing_m"] == pytest.approx(0.4, rel=1e-12)
    assert m["solve_ms_median"] == pytest.approx(2.5)
    assert m["solve_ms_max"] == pytest.approx(10.0)
    assert m["solver_failures"] == 1
    assert m["realtime_factor"] == pytest.approx(5.0)


def test_ground_contact_and_no_solver() -> None:
    log = synthetic_log()
    log.load_position[600:, 2] = 0.1  # the load reaches the ground (z >= 0) at sample 600
    log = FlightLog(**{**log.__dict__, "solve_times": np.array([])})
    m = compute_metrics(log, ControlConstraints(), L, wall_s=1.0)
    assert m["ground_contact_s"] == pytest.approx(6.0)
    assert m["solve_ms_median"] is None and m["solve_ms_p95"] is None


def test_settling_time_edge_cases() -> None:
    t = np.arange(5.0)
    assert settling_time(t, np.zeros(5), 0.1) == 0.0
    assert settling_time(t, np.ones(5), 0.1) is None
    assert settling_time(t, np.array([1, 1, 0, 0, 0.0]), 0.1) == 2.0


def test_table_lists_every_metric() -> None:
    m = compute_metrics(synthetic_log(), ControlConstraints(), L, wall_s=2.0)
    table = format_table({"nmpc": m, "lqr": m})
    assert all(key in table for key in METRIC_KEYS) and "nmpc" in table


def test_estimation_errors_and_steady_offset() -> None:
    log = synthetic_log()
    plain = compute_metrics(log, ControlConstraints(), L, wall_s=1.0)
    assert plain["estimation_rmse_swing_m"] is None and plain["steady_offset_m"] is None
    # An estimate off by a constant 3 cm in x and y (|e| = 4.24 cm), 0.01 rad in roll and a
    # (3, 4) cm swing error (|e| = 5 cm): the RMS of a constant norm is that norm.
    estimate = log.state.copy()
    estimate[:, :2] += 0.03
    estimate[:, 6] += 0.01
    estimate[:, 8:10] += (0.03, 0.04)
    offset_time = float(log.time[len(log.time) // 2])
    m = compute_metrics(dataclasses.replace(log, estimate=estimate, steady_time=offset_time),
                        ControlConstraints(), L, wall_s=1.0)
    assert m["estimation_rmse_position_m"] == pytest.approx(0.03 * np.sqrt(2), rel=1e-12)
    assert m["estimation_rmse_attitude_rad"] == pytest.approx(0.01, rel=1e-12)
    assert m["estimation_rmse_swing_m"] == pytest.approx(0.05, rel=1e-12)
    # The synthetic quad sits 0.3 m from its reference throughout: that is the steady offset.
    assert m["steady_offset_m"] == pytest.approx(0.3, rel=1e-12)
    late = compute_metrics(dataclasses.replace(log, steady_time=float(log.time[-1]) + 1.0),
                           ControlConstraints(), L, wall_s=1.0)
    assert late["steady_offset_m"] is None  # the flight ended before it could be measured
