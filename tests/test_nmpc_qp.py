"""The dense QP solvers and the condensed RTI QP against Drake's Clarabel."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.solvers import ClarabelSolver, MathematicalProgram

from slung_drake.control.nmpc import SlungLoadOcp, make_solver
from slung_drake.control.nmpc.dense_qp import solve_box_qp, solve_dense_qp
from slung_drake.layouts import PredictionState
from slung_drake.params import (
    ControlConstraints,
    CostWeights,
    EnvironmentParams,
    LoadParams,
    NmpcSettings,
    VehicleParams,
)
from slung_drake.physics.dynamics import PredictionModel


def _random_qp(seed: int, rows: int):
    rng = np.random.default_rng(seed)
    n = 40
    M = rng.normal(size=(n, n))
    H = M @ M.T + np.eye(n)
    g = 10.0 * rng.normal(size=n)
    lb, ub = -np.ones(n), np.ones(n)
    lb[::5] = -np.inf
    A = rng.normal(size=(rows, n))
    b = rng.uniform(0.1, 1.0, rows)
    return H, g, lb, ub, A, b


def _kkt_residual(H, g, lb, ub, A, b, z):
    """Largest violation of primal feasibility and of the projected-gradient optimality of a
    box-only problem (used where A is empty)."""
    grad = H @ z + g
    at_lb, at_ub = np.isclose(z, lb, atol=1e-9), np.isclose(z, ub, atol=1e-9)
    stat = np.where(at_lb, np.minimum(grad, 0.0), np.where(at_ub, np.maximum(grad, 0.0), grad))
    return max(np.max(np.abs(stat)), np.max(np.maximum(lb - z, 0)), np.max(np.maximum(z - ub, 0)))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_box_active_set_and_interior_point_agree_and_satisfy_kkt(seed):
    H, g, lb, ub, A, b = _random_qp(seed, rows=0)
    cold = solve_box_qp(H, g, lb, ub)
    ip = solve_dense_qp(H, g, lb, ub, A, b, tol=1e-12)
    assert cold.converged and ip.converged
    # Active set is exact up to the linear solves (cond(H) ~ 1e3): KKT residual ~1e-12.
    assert _kkt_residual(H, g, lb, ub, A, b, cold.z) < 1e-9
    np.testing.assert_allclose(cold.z, ip.z, atol=1e-8)
    # Warm start from the working set of a nearby problem: same answer, few iterations.
    g2 = g + 0.1 * np.random.default_rng(seed + 10).normal(size=g.size)
    warm = solve_box_qp(H, g2, lb, ub, cold.at_lower, cold.at_upper)
    assert warm.converged and warm.iterations < cold.iterations
    np.testing.assert_allclose(warm.z, solve_box_qp(H, g2, lb, ub).z, atol=1e-9)


def test_box_qp_with_an_interior_minimiser_is_the_unconstrained_solution():
    """Empty working set and the unconstrained minimiser inside the box: one solve, no
    bookkeeping, the same point the iteration reaches (and the interior point method)."""
    H, g, lb, ub, A, b = _random_qp(4, rows=0)
    g = 1e-3 * g  # minimiser ~1e-3 from the origin, well inside the +-1 box
    box = solve_box_qp(H, g, lb, ub)
    assert box.converged and box.iterations == 1
    assert not np.any(box.at_lower) and not np.any(box.at_upper)
    np.testing.assert_allclose(box.z, np.linalg.solve(H, -g), rtol=0, atol=1e-14)
    ip = solve_dense_qp(H, g, lb, ub, A, b, tol=1e-12)
    np.testing.assert_allclose(box.z, ip.z, atol=1e-8)  # the interior point's tolerance


def test_interior_point_matches_clarabel_with_general_rows():
    H, g, lb, ub, A, b = _random_qp(3, rows=15)
    ip = solve_dense_qp(H, g, lb, ub, A, b, tol=1e-12)
    prog = MathematicalProgram()
    z = prog.NewContinuousVariables(g.size)
    prog.AddQuadraticCost(H, g, z, is_convex=True)
    prog.AddBoundingBoxConstraint(lb, ub, z)
    prog.AddLinearConstraint(A, np.full(b.size, -np.inf), b, z)
    result = ClarabelSolver().Solve(prog)
    assert ip.converged and result.is_success()
    assert np.max(A @ ip.z - b) < 1e-9
    # Clarabel's default tolerances are ~1e-8 relative: agreement to 1e-5 in z (|z| <= ~1).
    np.testing.assert_allclose(ip.z, result.GetSolution(z), atol=1e-5)
    assert np.any(np.abs(A @ ip.z - b) < 1e-8), "the test wants an active general row"


def test_condensed_rti_step_equals_sparse_steps_with_active_state_bounds():
    """One RTI step, scenario 1 with pitch bounded to 0.15 rad so angle rows are active."""
    vehicle, load, env = VehicleParams(), LoadParams(), EnvironmentParams()
    model = PredictionModel.from_params(vehicle, load, env)
    constraints = ControlConstraints.for_vehicle(vehicle, env, pitch_max=0.15)
    x0 = model.hover_state((0.0, 0.0, -2.0))
    x0[PredictionState.R] = 1.0
    u_prev = np.array([0.3, -0.5, model.hover_thrust])  # exercises the input-change penalty
    steps, costs = {}, {}
    for qp in ("dense", "clarabel", "osqp"):
        settings = NmpcSettings(solver="rti", qp_solver=qp, horizon=30)
        ocp = SlungLoadOcp.from_settings(model, CostWeights(), constraints, settings)
        Xref = np.tile(model.hover_state((0.0, 0.0, -2.0)), (ocp.N + 1, 1))
        X, U = ocp.initial_guess(x0)
        solver = make_solver(ocp, settings)
        for _ in range(3):
            result = solver.solve(x0, Xref, X, U, u_prev)
            X, U = result.X, result.U
        steps[qp] = (X, U, result.message)
        costs[qp] = ocp.cost(X, U, Xref, u_prev)
        assert ocp.violations(X, U, x0)["state_bounds"] < 1e-8
    assert "interior point" in steps["dense"][2]  # the general rows were needed
    assert np.max(np.abs(steps["dense"][0][1:, 7])) > 0.15 - 1e-6  # and are active
    # Same QPs, three solvers: Clarabel's default tolerances are ~1e-8 relative, OSQP runs at
    # eps 1e-9 with polishing, and the condensed Hessian has cond ~1e4, so inputs agree to
    # ~1e-6 (measured 9e-7), costs to ~1e-9.
    for other in ("clarabel", "osqp"):
        assert abs(costs["dense"] - costs[other]) / costs[other] < 1e-8, costs
        np.testing.assert_allclose(steps["dense"][1], steps[other][1], atol=1e-5)


@pytest.mark.parametrize("with_prev", [False, True])
def test_recursive_condensing_equals_the_dense_products(with_prev):
    """``CondensedQp.condense`` (one forward and one backward pass) against the condensed QP
    written out densely: ``G`` row by row as products of the A_k, ``H = 2 (G' W G + (1 + mu) R
    + E' S E)``, ``g = 2 (G' W (w - ex) - R eu + E' S (E ubar - c))``, at a random plan near
    scenario 1. Same arithmetic in another order: agreement to 1e-10 relative (measured 2e-15)."""
    vehicle, load, env = VehicleParams(), LoadParams(), EnvironmentParams()
    model = PredictionModel.from_params(vehicle, load, env)
    settings = NmpcSettings(solver="rti", horizon=30)
    ocp = SlungLoadOcp.from_settings(model, CostWeights(),
                                     ControlConstraints.for_vehicle(vehicle, env), settings)
    rng = np.random.default_rng(3)
    x0 = model.hover_state((0.0, 0.0, -2.0))
    x0[PredictionState.R] = 1.0
    Xbar, Ubar = ocp.initial_guess(x0)
    Xbar = Xbar + 0.05 * rng.normal(size=Xbar.shape)
    Ubar = Ubar + 0.1 * rng.normal(size=Ubar.shape)
    Xref = np.tile(model.hover_state((0.0, 0.0, -2.0)), (ocp.N + 1, 1))
    u_prev = np.array([0.3, -0.5, model.hover_thrust]) if with_prev else None
    Fbar, A, B = ocp.integrator.integrate_with_sensitivities(Xbar[:-1], Ubar)
    qp = make_solver(ocp, settings).condensed
    H, g, w, G = qp.condense(x0, Xref, Xbar, Ubar, Fbar, A, B, u_prev)

    N, nx, nu = ocp.N, Xbar.shape[1], Ubar.shape[1]
    G_ref = np.zeros((N + 1, nx, N * nu))
    w_ref = np.zeros((N + 1, nx))
    w_ref[0] = x0 - Xbar[0]
    for k in range(1, N + 1):
        w_ref[k] = A[k - 1] @ w_ref[k - 1] + Fbar[k - 1] - Xbar[k]
        for j in range(k):
            block = B[j]
            for m in range(j + 1, k):
                block = A[m] @ block
            G_ref[k, :, j * nu:(j + 1) * nu] = block
    Gf = G_ref.reshape(-1, N * nu)
    W = np.zeros(((N + 1) * nx, (N + 1) * nx))       # block diagonal: Q per node, then P
    W[:N * nx, :N * nx] = np.diag(ocp.stage_weights().reshape(-1))
    W[N * nx:, N * nx:] = ocp.P
    R, S = np.diag(np.tile(ocp.r, N)), np.diag(np.tile(ocp.s, N))
    E = ocp.change_operator(with_prev)
    H_ref = 2.0 * (Gf.T @ W @ Gf + (1.0 + settings.levenberg_marquardt) * R
                   + E.T @ S @ E)
    change = E @ Ubar.reshape(-1)
    if with_prev:
        change[:nu] -= u_prev
    g_ref = 2.0 * (Gf.T @ (W @ (w_ref - (Xref - Xbar)).reshape(-1))
                   - R @ (ocp.u_ref - Ubar).reshape(-1) + E.T @ S @ change)
    np.testing.assert_allclose(G, G_ref, rtol=0, atol=1e-10 * np.max(np.abs(G_ref)))
    np.testing.assert_allclose(w, w_ref, rtol=0, atol=1e-10 * np.max(np.abs(w_ref)))
    np.testing.assert_allclose(H, H_ref, rtol=0, atol=1e-10 * np.max(np.abs(H_ref)))
    np.testing.assert_allclose(g, g_ref, rtol=0, atol=1e-10 * np.max(np.abs(g_ref)))


@pytest.mark.parametrize("horizon", [3, 30])
def test_riccati_terminal_cost_makes_any_horizon_the_discrete_lqr(horizon):
    """With ``terminal_cost = "riccati"`` the terminal weight is the discrete algebraic Riccati
    solution of the OCP's own one-interval map at hover, so the Gauss-Newton QP about hover
    (exactly the linear-quadratic problem: the dynamics linearised there, no change penalty,
    no LM damping, no active bound) returns the infinite-horizon discrete LQR's first input,
    ``du_0 = -K (x0 - x_hover)``, whatever the horizon. Both are the same Riccati arithmetic
    in another order: 1e-8 relative (a DARE solved to ~1e-12). With the paper's P = Q the
    3-interval horizon's first input is a different law: checked to differ by > 10 %."""
    from pydrake.systems.controllers import DiscreteTimeLinearQuadraticRegulator

    vehicle, load, env = VehicleParams(), LoadParams(), EnvironmentParams()
    model = PredictionModel.from_params(vehicle, load, env)
    constraints = ControlConstraints.for_vehicle(vehicle, env)
    hover = model.hover_state((0.0, 0.0, -2.0))
    delta = 1e-3 * np.random.default_rng(5).normal(size=hover.size)
    steps = {}
    for terminal in ("riccati", "weights"):
        settings = NmpcSettings(solver="rti", horizon=horizon, rate_change_weight=0.0,
                                levenberg_marquardt=0.0, terminal_cost=terminal)
        ocp = SlungLoadOcp.from_settings(model, CostWeights(), constraints, settings)
        Xbar = np.tile(hover, (horizon + 1, 1))
        Ubar = np.tile(model.hover_input(), (horizon, 1))
        Fbar, A, B = ocp.integrator.integrate_with_sensitivities(Xbar[:-1], Ubar)
        qp = make_solver(ocp, settings).condensed
        H, g, _, _ = qp.condense(hover + delta, Xbar, Xbar, Ubar, Fbar, A, B)
        steps[terminal] = np.linalg.solve(H, -g)[:3]
        if terminal == "riccati":
            K, P = DiscreteTimeLinearQuadraticRegulator(A[0], B[0], CostWeights().Q,
                                                        CostWeights().R)
            np.testing.assert_allclose(ocp.P, P, rtol=1e-12, atol=0)
            lqr = -K @ delta
    np.testing.assert_allclose(steps["riccati"], lqr, rtol=1e-8, atol=1e-8 * np.abs(lqr).max())
    if horizon == 3:
        assert np.linalg.norm(steps["weights"] - lqr) > 0.1 * np.linalg.norm(lqr)
