"""The NmpcController block in closed loop on the SlungLoadPredictionPlant (Drake Diagram)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from slung_drake.control.nmpc.result import (
    STATUS_BACKUP,
    STATUS_ITERATION_LIMIT,
    STATUS_SOLVER_FAILURE,
    STATUS_TIME_LIMIT,
)
from slung_drake.control.reference import ConstantReference, WaypointReference
from slung_drake.layouts import NUM_PREDICTION_STATES as NX
from slung_drake.layouts import Input, PredictionState
from slung_drake.params import (
    ControlConstraints,
    CostWeights,
    EnvironmentParams,
    LoadParams,
    NmpcSettings,
    VehicleParams,
)
from slung_drake.physics.dynamics import load_depth
from slung_drake.scenario import load_scenario, resolve_scenario
from slung_drake.simulation.closed_loop import SimulationResult
from slung_drake.simulation.flight import build_reference
from slung_drake.simulation.prediction_loop import build_prediction_loop
from slung_drake.simulation.wiring import build_closed_loop
from slung_drake.systems.lqr import LqrController, design_lqr
from slung_drake.systems.nmpc import _SOLVE_TIME, NmpcController

VEHICLE, LOAD, ENV = VehicleParams(), LoadParams(), EnvironmentParams()
#: Scenario 1: hover at altitude 2 m (z = -2, z down), the load displaced r = 1 m.
SCENARIO_1 = load_scenario(resolve_scenario("load_displacement"))
HOVER = build_reference(SCENARIO_1).at(0.0)
REPO = Path(__file__).resolve().parents[1]
NMPC_LOGS = ("status", "failures", "suboptimal", "iterations")


def _closed_loop(controller, duration: float, log_period: float = 0.01,
                 initial_state: np.ndarray | None = None) -> SimulationResult:
    """Scenario 1 on the prediction plant with ``controller`` in the LQR's place."""
    loop = build_prediction_loop(
        VEHICLE, LOAD, ENV, controller, ConstantReference(HOVER),
        SCENARIO_1.initial_state() if initial_state is None else initial_state,
        log_period=log_period,
        controller_logs=NMPC_LOGS if isinstance(controller, NmpcController) else ())
    return loop.simulate(duration)


def _nmpc(constraints=None, **settings) -> NmpcController:
    return NmpcController(VEHICLE, LOAD, ENV, NmpcSettings(**settings), constraints=constraints)


def test_nmpc_damps_the_swing_within_bounds_at_paper_horizon():
    constraints = ControlConstraints.for_vehicle(VEHICLE, ENV)
    result = _closed_loop(_nmpc(solver="rti", horizon=30, control_period=0.05), duration=4.0)
    X, U, t = result["state"].T, result["u"].T, result.time
    r, s, z = X[PredictionState.R], X[PredictionState.S], X[PredictionState.Z]
    thrust = U[Input.THRUST]
    assert np.all(result["status"] == 0) and result["failures"][-1, 0] == 0
    # The paper: load damped within about 4 s. From 1 m, below 0.2 m in the last second.
    assert np.max(np.abs(r[t > 3.0])) < 0.2
    # No ground contact: the load (z + zeta) stays above ground z = 0; altitude held +-0.2 m.
    zeta = load_depth(r, s, LOAD.cable_length)
    assert np.max(z + zeta) < 0.0 and np.max(np.abs(z + 2.0)) < 0.2
    # Table 1 on every applied command and every state (small tolerance for solver accuracy).
    assert np.all(thrust >= constraints.thrust_min - 1e-6)
    assert np.all(thrust <= constraints.thrust_max + 1e-6)
    assert np.max(np.abs(U[Input.RATES])) <= np.pi + 1e-6
    assert np.max(np.abs(X[PredictionState.ANGLES])) <= np.pi / 2
    assert np.max(np.abs(r) / np.sqrt(LOAD.cable_length**2 - s**2)) < 1.0


def test_nmpc_respects_a_thrust_range_the_lqr_exceeds():
    hover = -(VEHICLE.mass + LOAD.mass) * ENV.gravity
    tight = ControlConstraints(thrust_min=hover - 1.0, thrust_max=hover + 1.0)
    lqr = LqrController(design_lqr(VEHICLE, LOAD, ENV, CostWeights()))
    # Unsaturated, the LQR's rate demand (~26 rad/s) wrecks the attitude within ~0.5 s;
    # its first 0.2 s are enough to show the thrust demand.
    T_lqr = _closed_loop(lqr, duration=0.2)["u"][:, Input.THRUST]
    assert np.all(np.isfinite(T_lqr))
    # The premise: the LQR asks for thrust outside [hover - 1 N, hover + 1 N].
    assert T_lqr.min() < tight.thrust_min or T_lqr.max() > tight.thrust_max
    result = _closed_loop(_nmpc(tight, solver="rti", horizon=15, control_period=0.05),
                          duration=1.0)
    T = result["u"][:, Input.THRUST]
    assert np.all(result["status"] == 0)
    assert T.min() >= tight.thrust_min - 1e-6 and T.max() <= tight.thrust_max + 1e-6
    # The limit is used, not avoided: the command reaches it.
    assert min(T.min() - tight.thrust_min, tight.thrust_max - T.max()) < 1e-3


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
def test_iteration_limited_solves_are_handled_and_counted(solver):
    result = _closed_loop(_nmpc(solver=solver, horizon=8, control_period=0.1, max_iterations=1),
                          duration=0.35, log_period=0.1)
    status, failures = result["status"][:, 0], result["failures"][:, 0]
    # Samples at 0, 0.1, 0.2, 0.3 s; Drake publishes each before that instant's update, so
    # they show the initial state, then the results of the updates at 0, 0.1 and 0.2 s,
    # each one iteration from a non-optimal guess.
    assert np.all(status[1:] == STATUS_ITERATION_LIMIT)
    # Each limited solve is either flown (its plan feasible: counted as suboptimal) or
    # rejected (counted as a failure); never both, never neither.
    suboptimal = result["suboptimal"][:, 0]
    np.testing.assert_array_equal(failures + suboptimal, [0, 1, 2, 3])
    if failures[-1] == 3:
        # Without a previous plan the block holds the hover thrust (and zero rates).
        np.testing.assert_allclose(result["u"][-1],
                                   [0.0, 0.0, -(VEHICLE.mass + LOAD.mass) * ENV.gravity])


def test_infeasible_problem_is_handled_and_counted():
    # A thrust range too weak to hold the quad is still feasible; an infeasible one: the
    # roll bound excludes the measured state's propagation (phi starts at 1 rad, bound 0.1,
    # roll rate bounded by 0.5 rad/s, so phi_1 >= 0.95 > 0.1 whatever the input).
    constraints = ControlConstraints(roll_max=0.1, roll_rate_max=0.5)
    x0 = HOVER.copy()
    x0[PredictionState.PHI] = 1.0
    # The sample at 0.3 s shows the updates at 0, 0.1 and 0.2 s.
    result = _closed_loop(_nmpc(constraints, solver="rti", horizon=5, control_period=0.1),
                          duration=0.35, log_period=0.1, initial_state=x0)
    assert result["status"][-1, 0] == STATUS_SOLVER_FAILURE
    assert result["failures"][-1, 0] == 3
    np.testing.assert_allclose(result["u"][-1],
                               [0.0, 0.0, -(VEHICLE.mass + LOAD.mass) * ENV.gravity])


def _benchmark():
    """benchmarks/nmpc_speed.py as a module."""
    sys.path.insert(0, str(REPO / "benchmarks"))
    import nmpc_speed
    return nmpc_speed


def test_benchmark_lists_every_mode_it_ran_and_each_reached_status_ok(tmp_path):
    out = tmp_path / "bench.json"
    modes = ["rti", "sqp", "ipopt", "snopt"]
    proc = subprocess.run([sys.executable, str(REPO / "benchmarks" / "nmpc_speed.py"),
                           "--quick", "--steps", "3", "--modes", *modes, "--json", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert list(data["modes"]) == modes and data["rounds"] == 1 and data["horizon"] == 10
    for mode, row in data["modes"].items():
        # Every control step was timed and solved (status 0 = STATUS_OK, nothing else counted).
        assert row["steps"] == 3 and row["failures"] == 0, mode
        assert 0 < row["median_ms"] <= row["p95_ms"] <= row["max_ms"], mode
        # No CasADi here, so no baseline and no ratios (never ratios against stale numbers).
        assert data["baseline"] is None and "ratio_median" not in row
    # RTI is one Gauss-Newton iteration per step; the converged SQP needs more from a 1 m swing.
    assert data["modes"]["rti"]["median_iterations"] == 1
    assert data["modes"]["sqp"]["median_iterations"] > 1
    for mode in modes:
        assert f"\n{mode} " in proc.stdout  # the printed table has a row per mode


def test_benchmark_reports_the_solve_times_the_controller_logged(monkeypatch):
    """The per-step times the benchmark summarises are the controller's own solve_time of
    each of its first ``steps`` updates, in order: none dropped, repeated or shifted."""
    nmpc_speed = _benchmark()
    logged = []
    update = NmpcController._update

    def spy(self, context, discrete_state):
        update(self, context, discrete_state)
        logged.append(discrete_state.get_value(self._group)[_SOLVE_TIME])

    monkeypatch.setattr(NmpcController, "_update", spy)
    data = nmpc_speed.run_mode("sqp", steps=4, horizon=8)
    assert len(logged) >= 4
    np.testing.assert_array_equal(data["ms"], 1e3 * np.array(logged[:4]))
    assert np.all(data["status"] == 0) and np.all(data["iterations"] >= 1)
    summary = nmpc_speed.summarise([data, data])
    assert summary["steps"] == 8 and summary["failures"] == 0
    assert summary["median_ms"] == pytest.approx(1e3 * np.median(logged[:4]))
    assert summary["max_ms"] == pytest.approx(1e3 * max(logged[:4]))


def test_benchmark_ratios_use_this_runs_baseline(monkeypatch, tmp_path):
    """Ratios divide each mode's statistics by the CasADi baseline, and rti's by its peer
    casadi-rti, measured in the same process and rounds (here with stand-in measurements)."""
    nmpc_speed = _benchmark()
    monkeypatch.setitem(sys.modules, "casadi", type(sys)("casadi"))  # importable stand-in
    medians = {"rti": 2.0, "casadi-rti": 4.0, "casadi-ipopt": 8.0}

    def fake_run(mode, steps, horizon):
        ms = medians[mode] * np.linspace(0.5, 1.5, steps)
        return {"ms": ms, "status": np.zeros(steps), "iterations": np.ones(steps)}

    monkeypatch.setattr(nmpc_speed, "run_mode", fake_run)
    out = tmp_path / "bench.json"
    assert nmpc_speed.main(["--steps", "5", "--rounds", "2", "--modes", "rti", "casadi-rti",
                            "casadi-ipopt", "--no-check", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    rti, base = data["modes"]["rti"], data["modes"]["casadi-ipopt"]
    assert data["baseline"] == "casadi-ipopt" and rti["steps"] == base["steps"] == 10
    assert rti["ratio_median"] == pytest.approx(rti["median_ms"] / base["median_ms"]) == 0.25
    assert rti["ratio_p95"] == pytest.approx(rti["p95_ms"] / base["p95_ms"])
    assert base["ratio_median"] == base["ratio_p95"] == 1.0
    assert rti["peer"] == "casadi-rti" and rti["ratio_to_peer_median"] == pytest.approx(0.5)
    assert rti["ratio_to_peer_p95"] == pytest.approx(0.5)
    assert data["check"] is None  # --no-check


def test_time_limited_solves_are_handled_and_counted():
    # A 1 ns budget is below any solve's duration, so every update is time-limited.
    result = _closed_loop(_nmpc(solver="sqp", horizon=8, control_period=0.1, time_budget=1e-9),
                          duration=0.25, log_period=0.1)
    np.testing.assert_array_equal(result["status"][1:, 0], [STATUS_TIME_LIMIT] * 2)
    np.testing.assert_array_equal(result["failures"][:, 0], [0, 1, 2])


def test_benchmark_without_casadi_says_so_and_runs_drake_modes(monkeypatch, capsys):
    nmpc_speed = _benchmark()
    monkeypatch.setitem(sys.modules, "casadi", None)  # makes `import casadi` raise ImportError
    assert nmpc_speed.main(["--quick", "--steps", "2", "--modes", "rti", "casadi-ipopt"]) == 0
    out = capsys.readouterr().out
    assert "casadi is not installed" in out and "\nrti " in out


def test_nmpc_previews_the_reference_over_its_horizon():
    """At t = 0 the reference still says "hover here", but a move +x starts at t = 1 s.
    The NMPC reads the reference over its 3 s horizon (its "reference_preview" input) and
    starts early; a controller that only sees the reference now could not."""
    start = HOVER[PredictionState.POSITION]
    reference = WaypointReference([start, start + [2.0, 0.0, 0.0]], segment_time=1.0,
                                  start_time=1.0)
    np.testing.assert_array_equal(reference.at(0.0), HOVER)
    ctrl = NmpcController(VEHICLE, LOAD, ENV, NmpcSettings(solver="sqp", horizon=30))
    simulator = Simulator(ctrl)
    context = simulator.get_mutable_context()
    ctrl.GetInputPort("prediction_state").FixValue(context, HOVER)
    preview = reference.sample(0.0, ctrl.preview.step, ctrl.preview.count)
    ctrl.GetInputPort("reference_preview").FixValue(context, preview.reshape(-1))
    simulator.AdvanceTo(0.01)  # runs the update at t = 0 only (period 0.02 s)
    u = ctrl.GetOutputPort("u").Eval(context)
    plan = ctrl.GetOutputPort("predicted_states").Eval(context).reshape(31, NX)
    assert ctrl.GetOutputPort("status").Eval(context)[0] == 0
    # Pitching nose down (theta_dot < 0) tilts the thrust towards +x (z down, T < 0);
    # 0.1 rad/s is far above the solver tolerance. With Q(x) = 1 against Q(r) = 1e3 the
    # planned approach is slow (measured 0.56 m of 2 m by the horizon end) but it is there
    # already before the reference itself moves (node 10 = 1 s).
    assert u[Input.THETA_DOT] < -0.1
    assert plan[10, PredictionState.X] > 0.05 and plan[-1, PredictionState.X] > 0.3


def test_solver_exceptions_fall_back_to_the_plan_then_to_hover():
    """After one good solve every solve raises: the block plays the remaining N - 1 planned
    inputs, then, with the plan used up, holds hover; every failure is counted."""
    ctrl = _nmpc(solver="rti", horizon=3, control_period=0.1)
    real = ctrl.solver

    class FailsAfterFirst:
        calls, first = 0, None

        def solve(self, *args):
            FailsAfterFirst.calls += 1
            if FailsAfterFirst.calls == 1:
                FailsAfterFirst.first = real.solve(*args)
                return FailsAfterFirst.first
            raise RuntimeError("injected solver failure")

    ctrl.solver = FailsAfterFirst()
    result = _closed_loop(ctrl, duration=0.55, log_period=0.1)
    u, status, failures = result["u"], result["status"][:, 0], result["failures"][:, 0]
    hover = [0.0, 0.0, -(VEHICLE.mass + LOAD.mass) * ENV.gravity]
    # Samples at 0.1 .. 0.5 s show the updates at 0 .. 0.4 s.
    np.testing.assert_array_equal(status[1:], [0, 4, 4, 4, 4])
    np.testing.assert_array_equal(failures[1:], [0, 1, 2, 3, 4])
    # Updates at 0.1 and 0.2 s replay inputs 1 and 2 of the plan made at 0 s exactly;
    # from 0.3 s (shift = N = 3) the block holds hover.
    plan_u = FailsAfterFirst.first.U
    np.testing.assert_allclose(u[1:4], plan_u[0:3], rtol=0, atol=1e-9)
    assert np.max(np.abs(plan_u[1:3] - hover)) > 1e-3  # the replay differs from hover
    np.testing.assert_allclose(u[4:6], [hover, hover])


def test_a_limited_solve_is_flown_if_its_plan_is_feasible_else_counted_as_failure():
    """An iteration-limited solve returning a consistent plan (the hover rollout: zero
    defects, inside every bound) is flown and counted as suboptimal; the same status with a
    plan whose shooting defects exceed usable_defect is rejected and counted as a failure."""
    # Samples at 0, 0.1, 0.2 s show the updates at 0 and 0.1 s.
    for broken, expected in ((False, (0, 2)), (True, (2, 0))):
        ctrl = _nmpc(solver="rti", horizon=3, control_period=0.1)
        ctrl.solver = _LimitedSolver(ctrl.ocp, broken)
        result = _closed_loop(ctrl, duration=0.25, log_period=0.1)
        failures, suboptimal = result["failures"][-1, 0], result["suboptimal"][-1, 0]
        assert (failures, suboptimal) == expected


class _LimitedSolver:
    """Returns the hover rollout from the measured state as an iteration-limited result;
    ``broken`` opens a 10 cm shooting gap so that the plan is no model trajectory."""

    def __init__(self, ocp, broken: bool) -> None:
        self.ocp, self.broken = ocp, broken

    def solve(self, x0, Xref, X, U, u_prev=None):
        from slung_drake.control.nmpc.result import STATUS_ITERATION_LIMIT, SolveResult

        X, U = self.ocp.initial_guess(x0)
        if self.broken:
            X = X.copy()
            X[2:, PredictionState.X] += 0.1
        return SolveResult(X, U, STATUS_ITERATION_LIMIT, 7, "limit")


def _plan_after_first_updates(reference) -> np.ndarray:
    """The NMPC's plan (N + 1, 12) on the detailed closed loop after its updates at 0 and
    0.02 s, starting at hover; only ``reference`` varies between calls."""
    ctrl = _nmpc(solver="rti", horizon=10)
    loop = build_closed_loop(VEHICLE, LOAD, ENV, ctrl, reference, initial_state=HOVER,
                             controller_logs=True)
    result = loop.simulate(0.03)
    return result["predicted_states"][-1].reshape(ctrl.preview.count, NX)


def test_the_nmpc_plans_from_the_reference_the_diagram_feeds_it():
    z = PredictionState.Z
    higher = HOVER.copy()
    higher[z] -= 0.5  # 0.5 m above the start (z down)
    at_hover = _plan_after_first_updates(ConstantReference(HOVER))
    # Deterministic: a second identical flight plans bit for bit the same, so any difference
    # below comes from the reference alone.
    np.testing.assert_array_equal(at_hover, _plan_after_first_updates(ConstantReference(HOVER)))
    climbing = _plan_after_first_updates(ConstantReference(higher))
    # Reference = the hover it starts in: the plan stays put (the detailed plant drifts by
    # round-off only, far below 1 um in 0.02 s).
    assert np.abs(at_hover[:, z] - HOVER[z]).max() < 1e-6
    # Reference 0.5 m up: the plan climbs within its 1 s horizon (at most ~0.7 m/s^2 of spare
    # thrust after the torque reserve, so ~0.35 m; 0.1 m is a clear margin).
    assert climbing[-1, z] < HOVER[z] - 0.1


def test_the_backup_law_flies_while_the_load_is_outside_the_model_then_the_rti_takes_over():
    """``load_modelled`` 0 (slack, over the top): no solve, the backup law (the hover LQR of
    the same weights, in Table 1) from the measured state, status 6. Back at 1: the RTI
    restarts from the backup's own flight and flies its plan again once its step is small."""
    ctrl = _nmpc(solver="rti", horizon=10, control_period=0.1)
    simulator = Simulator(ctrl)
    context = simulator.get_mutable_context()
    x = HOVER.copy()
    x[PredictionState.R], x[PredictionState.R_DOT] = 0.4, 0.5
    ctrl.GetInputPort("prediction_state").FixValue(context, x)
    ctrl.GetInputPort("reference_preview").FixValue(context, np.tile(HOVER, ctrl.preview.count))
    modelled = ctrl.GetInputPort("load_modelled").FixValue(context, [0.0])
    simulator.AdvanceTo(0.25)  # updates at 0, 0.1, 0.2 s
    u = ctrl.GetOutputPort("u").Eval(context)
    assert ctrl.GetOutputPort("status").Eval(context)[0] == STATUS_BACKUP
    assert ctrl.GetOutputPort("failures").Eval(context)[0] == 0  # not a solver failure
    np.testing.assert_allclose(u, ctrl.backup_input(x, HOVER, None), rtol=1e-12, atol=1e-12)
    expected = np.clip(ctrl.backup.u_hover - ctrl.backup.K @ (x - HOVER), ctrl.ocp.u_lb,
                       ctrl.ocp.u_ub)
    np.testing.assert_allclose(u, expected, rtol=1e-12, atol=1e-12)  # the LQR law itself
    modelled.GetMutableData().set_value([1.0])
    # Back in the model, at the same fixed state: the RTI solves (status 0) but its iterate
    # keeps moving by more than RECOVERY_STEP (the state does not follow its plan), so the
    # backup flies on.
    simulator.AdvanceTo(0.55)
    assert ctrl.GetOutputPort("status").Eval(context)[0] == 0
    np.testing.assert_allclose(ctrl.GetOutputPort("u").Eval(context),
                               ctrl.backup_input(x, HOVER, None), rtol=1e-12, atol=1e-12)
    # Nearly at hover the RTI settles within a step or two, and its plan is flown again.
    near = HOVER.copy()
    near[PredictionState.R] = 0.05
    ctrl.GetInputPort("prediction_state").FixValue(context, near)
    simulator.AdvanceTo(0.95)
    u = ctrl.GetOutputPort("u").Eval(context)
    assert np.max(np.abs(u - ctrl.backup_input(near, HOVER, None))) > 0.1
    assert ctrl.GetOutputPort("failures").Eval(context)[0] == 0
