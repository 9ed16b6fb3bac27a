"""The Riccati interior-point QP solver (slung_drake/control/nmpc/riccati_qp.py) against
independent answers: Clarabel on the full-space QP, the KKT conditions, the DARE's LQR gain,
and the project's dense interior point on the condensed QP.

Tolerances: the solver runs at tol 1e-10 and Clarabel at 1e-12; an interior point stops with
the complementarity s' lam / n ~ tol (1 + max |data|), which moves a variable near an active
bound by about mu / lam, so at these problems' scales (data and multipliers O(1)-O(10)) the
variables agree to ~1e-8 and the cost (second order in the variable error) to ~1e-10.
The asserted 1e-6 (variables, relative to 1 + max |X|, |U|) and 1e-7 (cost, relative) leave
two orders of margin for the worse-conditioned draws.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.solvers import ClarabelSolver, MathematicalProgram, SolverOptions
from pydrake.systems.controllers import DiscreteTimeLinearQuadraticRegulator

from slung_drake.control.nmpc.dense_qp import solve_dense_qp
from slung_drake.control.nmpc.riccati_qp import StageQp, condense_stage_qp, solve_stage_qp


def random_qp(seed: int, K: int, nx: int, nu: int, m: int = 0, cross: bool = False,
              boxes: bool = False, terminal_rows: bool = False,
              singular_q: bool = False) -> StageQp:
    """A well-posed random problem: stable-ish dynamics, convex cost, a feasible start
    neighbourhood (bounds and rows loose enough for x0 small), some bounds infinite."""
    rng = np.random.default_rng(seed)
    A = np.eye(nx) + 0.3 * rng.standard_normal((K, nx, nx)) / np.sqrt(nx)
    B = rng.standard_normal((K, nx, nu)) / np.sqrt(nx)
    M = rng.standard_normal((K + 1, nx, nx))
    Q = M @ M.transpose(0, 2, 1) / nx
    if singular_q:
        Q[:, :, : nx // 2] = 0.0
        Q[:, : nx // 2, :] = 0.0
    Mr = rng.standard_normal((K, nu, nu))
    R = Mr @ Mr.transpose(0, 2, 1) / nu + 0.1 * np.eye(nu)
    kw: dict[str, np.ndarray] = {}
    if cross:  # S small enough that [[Q, S'], [S, R]] stays PSD: S = 0.3 R^1/2 N Q^1/2 style
        Lq = np.linalg.cholesky(Q + 1e-9 * np.eye(nx))
        Lr = np.linalg.cholesky(R)
        N = rng.standard_normal((K, nu, nx))
        N /= np.linalg.norm(N, 2, axis=(1, 2), keepdims=True)
        kw["S"] = 0.5 * Lr @ N @ Lq[:K].transpose(0, 2, 1)
    if boxes:
        u_lb = np.full((K, nu), -0.4)
        u_lb[:, 0] = -np.inf                       # one-sided and open boxes
        u_ub = np.full((K, nu), 0.4)
        u_ub[:, 1] = np.inf
        x_lb = np.full((K + 1, nx), -np.inf)
        x_ub = np.full((K + 1, nx), np.inf)
        x_lb[:, :2] = -0.3
        x_ub[:, 1:3] = 0.25
        kw.update(u_lb=u_lb, u_ub=u_ub, x_lb=x_lb, x_ub=x_ub)
    if m:
        Cx = rng.standard_normal((K + 1, m, nx))
        Cu = rng.standard_normal((K, m, nu))
        d = np.abs(rng.standard_normal((K + 1, m))) + 0.5
        d[:, -1] = np.inf                          # a padded, inactive row
        if not terminal_rows:
            d[K] = np.inf
        kw.update(Cx=Cx, Cu=Cu, d=d)
    scale = 0.05 if (m or boxes) else 1.0
    return StageQp(Q=Q, R=R, q=rng.standard_normal((K + 1, nx)), r=rng.standard_normal((K, nu)),
                   A=A, B=B, c=0.05 * rng.standard_normal((K, nx)),
                   x0=scale * rng.standard_normal(nx), **kw)


def clarabel(qp: StageQp) -> tuple[np.ndarray, np.ndarray, float]:
    """The full-space QP (states and inputs as variables) solved by Clarabel."""
    K, nx, nu, _ = qp.sizes
    prog = MathematicalProgram()
    X = prog.NewContinuousVariables(K + 1, nx, "x")
    U = prog.NewContinuousVariables(K, nu, "u")
    prog.AddLinearEqualityConstraint(np.eye(nx), qp.x0, X[0])
    for k in range(K + 1):
        if k < K:
            z = np.concatenate([X[k], U[k]])
            H = np.block([[qp.Q[k], qp.S[k].T], [qp.S[k], qp.R[k]]])
            prog.AddQuadraticCost(0.5 * (H + H.T), np.concatenate([qp.q[k], qp.r[k]]), z,
                                  is_convex=True)
            prog.AddLinearEqualityConstraint(np.hstack([qp.A[k], qp.B[k], -np.eye(nx)]),
                                             -qp.c[k], np.concatenate([X[k], U[k], X[k + 1]]))
            prog.AddBoundingBoxConstraint(qp.u_lb[k], qp.u_ub[k], U[k])
            C = np.hstack([qp.Cx[k], qp.Cu[k]])
        else:
            z = X[K]
            prog.AddQuadraticCost(qp.Q[K], qp.q[K], z, is_convex=True)
            C = qp.Cx[K]
        if k >= 1:
            prog.AddBoundingBoxConstraint(qp.x_lb[k], qp.x_ub[k], X[k])
        on = np.isfinite(qp.d[k])
        if on.any():
            prog.AddLinearConstraint(C[on], np.full(on.sum(), -np.inf), qp.d[k][on], z)
    solver = ClarabelSolver()
    options = SolverOptions()
    for key in ("tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio"):
        options.SetOption(solver.id(), key, 1e-12)
    result = solver.Solve(prog, None, options)
    assert result.is_success()
    return result.GetSolution(X), result.GetSolution(U), result.get_optimal_cost()


CASES = [  # (seed, K, nx, nu, m, cross, boxes, terminal_rows, singular_q)
    (0, 1, 4, 2, 0, False, False, False, False),
    (1, 2, 5, 2, 3, True, True, True, False),
    (2, 5, 8, 3, 0, True, True, False, False),
    (3, 5, 12, 4, 6, False, True, True, True),
    (4, 20, 6, 2, 4, True, False, True, False),
    (5, 20, 12, 4, 8, True, True, True, False),
    (6, 20, 36, 9, 10, False, True, True, False),
    (7, 5, 16, 6, 0, False, False, False, True),
    (8, 2, 24, 8, 12, True, True, False, True),
]


@pytest.mark.parametrize("case", CASES, ids=lambda c: "K{1}-nx{2}-nu{3}-m{4}".format(*c))
def test_equals_clarabel_on_the_full_space_qp(case: tuple) -> None:
    seed, K, nx, nu, m, cross, boxes, terminal, singular = case
    qp = random_qp(seed, K, nx, nu, m, cross, boxes, terminal, singular)
    result = solve_stage_qp(qp, tol=1e-10)
    assert result.converged, result.status
    X, U, cost = clarabel(qp)
    scale = 1.0 + max(np.abs(X).max(), np.abs(U).max())
    np.testing.assert_allclose(result.X, X, rtol=0, atol=1e-6 * scale)
    np.testing.assert_allclose(result.U, U, rtol=0, atol=1e-6 * scale)
    assert abs(qp.cost(result.X, result.U) - cost) <= 1e-7 * (1.0 + abs(cost))


@pytest.mark.parametrize("case", CASES[1:7:2], ids=lambda c: f"seed{c[0]}")
def test_kkt_conditions_hold(case: tuple) -> None:
    qp = random_qp(*case)
    r = solve_stage_qp(qp, tol=1e-10)
    assert r.converged
    K, nx, nu, m = qp.sizes
    X, U = r.X, r.U
    tol = 1e-7
    # Dynamics, bounds, rows.
    np.testing.assert_allclose(X[0], qp.x0, atol=1e-12)
    dyn = np.einsum("kij,kj->ki", qp.A, X[:-1]) + np.einsum("kij,kj->ki", qp.B, U) + qp.c - X[1:]
    assert np.abs(dyn).max() < tol
    assert np.all(U >= qp.u_lb - tol) and np.all(U <= qp.u_ub + tol)
    assert np.all(X[1:] >= qp.x_lb[1:] - tol) and np.all(X[1:] <= qp.x_ub[1:] + tol)
    rows = np.einsum("kij,kj->ki", qp.Cx, X)
    rows[:K] += np.einsum("kij,kj->ki", qp.Cu, U)
    assert np.all(rows <= qp.d + tol)
    # Multipliers: nonnegative, zero on infinite bounds, complementary.
    for lam in (r.lam_u_lb, r.lam_u_ub, r.lam_x_lb, r.lam_x_ub, r.lam_d):
        assert np.all(lam >= 0.0)
    assert np.all(r.lam_u_lb[~np.isfinite(qp.u_lb)] == 0.0)
    assert np.all(r.lam_d[~np.isfinite(qp.d)] == 0.0)
    on = np.isfinite(qp.d)
    assert np.abs(r.lam_d[on] * (qp.d[on] - rows[on])).max() < tol
    fin = np.isfinite(qp.u_ub)
    assert np.abs(r.lam_u_ub[fin] * (qp.u_ub[fin] - U[fin])).max() < tol
    # Stationarity in u_k and x_k (k >= 1): the module docstring's Lagrangian.
    pi = r.pi
    gu = (np.einsum("kij,kj->ki", qp.R, U) + np.einsum("kij,kj->ki", qp.S, X[:-1]) + qp.r
          + np.einsum("kji,kj->ki", qp.B, pi[1:]) - r.lam_u_lb + r.lam_u_ub
          + np.einsum("kji,kj->ki", qp.Cu, r.lam_d[:K]))
    gx = (np.einsum("kij,kj->ki", qp.Q, X) + qp.q - pi - r.lam_x_lb + r.lam_x_ub
          + np.einsum("kji,kj->ki", qp.Cx, r.lam_d))
    gx[:K] += np.einsum("kji,kj->ki", qp.S, U) + np.einsum("kji,kj->ki", qp.A, pi[1:])
    assert np.abs(gu).max() < tol
    assert np.abs(gx).max() < tol   # row 0 too: pi_0 is the multiplier of x_0 = x0


def test_unconstrained_equals_the_dare_lqr() -> None:
    """With the DARE's S as terminal weight, the finite-horizon Riccati recursion stays at S:
    u_0 = -K x0 for any horizon, and pi_0 = S x0 (the cost-to-go's gradient); one iteration."""
    rng = np.random.default_rng(11)
    nx, nu, K = 8, 3, 40
    A = np.eye(nx) + 0.2 * rng.standard_normal((nx, nx))
    B = rng.standard_normal((nx, nu))
    Q = np.diag(rng.uniform(0.5, 2.0, nx))
    R = np.diag(rng.uniform(0.1, 1.0, nu))
    gain, S = DiscreteTimeLinearQuadraticRegulator(A, B, Q, R)
    Qs = np.tile(Q, (K + 1, 1, 1))
    Qs[K] = S
    qp = StageQp(Q=Qs, R=np.tile(R, (K, 1, 1)), q=np.zeros((K + 1, nx)), r=np.zeros((K, nu)),
                 A=np.tile(A, (K, 1, 1)), B=np.tile(B, (K, 1, 1)), c=np.zeros((K, nx)),
                 x0=rng.standard_normal(nx))
    r = solve_stage_qp(qp)
    assert r.converged and r.iterations == 1
    np.testing.assert_allclose(r.U, -(gain @ r.X[:-1].T).T, atol=1e-9)
    np.testing.assert_allclose(r.pi[0], S @ qp.x0, rtol=1e-9, atol=1e-9)


def test_infeasible_problem_ends_unconverged_without_raising() -> None:
    """x0 = 5, |u| <= 1 and x_1 = x0 + u: the bound x_1 <= 0 can be met only through the
    dynamics, and is not."""
    K, nx, nu = 3, 2, 1
    x_ub = np.full((K + 1, nx), np.inf)
    x_ub[1, 0] = 0.0
    qp = StageQp(Q=np.tile(np.eye(nx), (K + 1, 1, 1)), R=np.ones((K, 1, 1)),
                 q=np.zeros((K + 1, nx)), r=np.zeros((K, nu)), A=np.tile(np.eye(nx), (K, 1, 1)),
                 B=np.tile([[1.0], [0.0]], (K, 1, 1)), c=np.zeros((K, nx)),
                 x0=np.array([5.0, 0.0]), u_lb=-np.ones((K, nu)), u_ub=np.ones((K, nu)),
                 x_ub=x_ub)
    r = solve_stage_qp(qp, max_iterations=30)
    assert not r.converged
    assert r.iterations == 30 or "non-finite" in r.status
    assert r.status != "converged"


def test_non_finite_data_is_reported() -> None:
    qp = random_qp(3, 4, 5, 2)
    qp.q[2, 1] = np.nan
    r = solve_stage_qp(qp)
    assert not r.converged and "non-finite" in r.status


def test_contradicting_bounds_are_reported() -> None:
    qp = random_qp(3, 4, 5, 2, boxes=True)
    qp.u_lb[1, 1] = 1.0
    qp.u_ub[1, 1] = 0.0
    r = solve_stage_qp(qp)
    assert not r.converged and "infeasible" in r.status


@pytest.mark.parametrize("seed", [20, 21])
def test_equals_the_dense_qp_on_the_condensed_form(seed: int) -> None:
    qp = random_qp(seed, 6, 7, 3, 5, cross=True, boxes=True, terminal_rows=True)
    r = solve_stage_qp(qp, tol=1e-10)
    H, g, lb, ub, C, b, w, G = condense_stage_qp(qp)
    dense = solve_dense_qp(H, g, lb, ub, C, b, tol=1e-10)
    assert r.converged and dense.converged
    np.testing.assert_allclose(r.U.reshape(-1), dense.z, atol=1e-6)
    np.testing.assert_allclose(r.X, w + G @ dense.z, atol=1e-6)
