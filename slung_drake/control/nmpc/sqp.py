"""Gauss-Newton SQP on the multiple-shooting OCP: real-time iteration ("rti") and converged
SQP ("sqp"). The QP subproblem is either condensed onto the inputs and solved by a dense
warm-started active-set method (``qp_solver="dense"``, :mod:`.condensing`) or kept sparse in a
Drake ``MathematicalProgram`` updated in place and solved by OSQP or Clarabel.

Around a linearisation point (Xbar, Ubar) the QP is, in the deltas (dx_k, du_k),

    min  sum_k (xbar_k + dx_k - xref_k)' W_k (...) + (ubar_k + du_k - u_ref)' R (...)
         + sum_k (ubar_k + du_k - ubar_{k-1} - du_{k-1})' S (...)   (u_{-1} = u_prev, fixed)
    s.t. dx_0 = x0 - xbar_0
         dx_{k+1} = A_k dx_k + B_k du_k + (F(xbar_k, ubar_k) - xbar_{k+1})
         state / input bounds shifted by Xbar, Ubar
         g(rbar_k, sbar_k) + G_k (dr_k, ds_k) <= c^2 l^2          (sphere surface, linearised)
         c_k(xbar_k) + J_k dx_k <= 0         (with a plan: the corridor rows, k = 1..N)

with A_k, B_k the integrator's sensitivities. The OCP's cost is already quadratic, so the
Gauss-Newton Hessian is its exact Hessian; constraint curvature is dropped (so the full-step
iteration converges linearly, to a KKT point of the NLP). Units and frames are the OCP's
(SI, inertial z down, T < 0 lifts).

The sparse QP is built once: per iteration only coefficients (``UpdateCoefficients``) and
bounds (``set_bounds``) change. Its decision vector is z = (x_0, u_0, x_1, u_1, ..., x_N),
15 per node, so interval k's dynamics bind the contiguous slice [15 k, 15 k + 27).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram, OsqpSolver, SolverOptions

from slung_drake.control.nmpc.condensing import CondensedQp
from slung_drake.control.nmpc.integrators import IntegrationError
from slung_drake.control.nmpc.nlp import set_quadratic_error_cost
from slung_drake.control.nmpc.ocp import DIVERGENCE_LIMIT, SlungLoadOcp
from slung_drake.control.nmpc.result import (
    STATUS_DIVERGED,
    STATUS_ITERATION_LIMIT,
    STATUS_NUMERICAL_ERROR,
    STATUS_OK,
    STATUS_SOLVER_FAILURE,
    STATUS_TIME_LIMIT,
    SolveResult,
)
from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, PredictionState
from slung_drake.params import NmpcSettings

__all__ = ["GaussNewtonSqp", "Diverged", "gauss_newton", "QpStep"]


class Diverged(ArithmeticError):
    """The linearisation point or the QP built on it left the model's domain."""

_NX = NUM_PREDICTION_STATES  #: prediction-model states per node
_NZ = _NX + NUM_INPUTS       #: decision variables per node, (x_k, u_k)


class GaussNewtonSqp:
    """RTI (``settings.solver == "rti"``: one iteration) or SQP iterated to convergence.

    Convergence (sqp): the largest QP step component is below ``settings.tolerance``.
    """

    def __init__(self, ocp: SlungLoadOcp, settings: NmpcSettings) -> None:
        if settings.solver not in ("rti", "sqp"):
            raise ValueError(f"GaussNewtonSqp needs solver 'rti' or 'sqp', "
                             f"got {settings.solver!r}")
        self.ocp = ocp
        self.settings = settings
        if settings.qp_solver == "dense":
            self.condensed: CondensedQp | None = CondensedQp(ocp, settings.levenberg_marquardt)
        else:
            self.condensed = None
            self._build_sparse_qp()

    def _build_sparse_qp(self) -> None:
        """The QP over all deltas as a Drake MathematicalProgram (OSQP / Clarabel)."""
        ocp, settings, N = self.ocp, self.settings, self.ocp.N
        prog = MathematicalProgram()
        z = prog.NewContinuousVariables(N * _NZ + _NX, "dz")
        self.prog, self.z = prog, z
        self._x_index = np.array([k * _NZ + np.arange(_NX) for k in range(N + 1)])
        self._u_index = np.array([k * _NZ + _NX + np.arange(NUM_INPUTS)
                                  for k in range(N)])
        self._stage_costs = [prog.AddQuadraticCost(np.eye(_NZ), np.zeros(_NZ), 0.0,
                                                   z[k * _NZ:(k + 1) * _NZ], is_convex=True)
                             for k in range(N)]
        self._terminal_cost = prog.AddQuadraticCost(
            np.eye(_NX), np.zeros(_NX), 0.0, z[self._x_index[N]], is_convex=True)
        self._first_change = prog.AddQuadraticCost(
            np.eye(NUM_INPUTS), np.zeros(NUM_INPUTS), 0.0, z[self._u_index[0]], is_convex=True)
        S = np.diag(ocp.s)
        self._change_hessian = 2.0 * np.block([[S, -S], [-S, S]])
        self._change_costs = [prog.AddQuadraticCost(
            self._change_hessian, np.zeros(2 * NUM_INPUTS), 0.0,
            np.concatenate([z[self._u_index[k - 1]], z[self._u_index[k]]]), is_convex=True)
            for k in range(1, N)]
        self._stage_weights = np.concatenate(
            [ocp.q, (1.0 + settings.levenberg_marquardt) * ocp.r])
        block = np.zeros((_NX, _NZ + _NX))
        block[:, _NZ:] = -np.eye(_NX)
        self._block = block
        self._dynamics = [prog.AddLinearEqualityConstraint(
            block, np.zeros(_NX), z[k * _NZ:k * _NZ + _NZ + _NX])
            for k in range(N)]
        self._x0 = prog.AddBoundingBoxConstraint(np.zeros(_NX), np.zeros(_NX),
                                                 z[self._x_index[0]])
        self._bounded_states = np.flatnonzero(np.isfinite(ocp.x_lb) | np.isfinite(ocp.x_ub))
        self._xb_index = self._x_index[1:][:, self._bounded_states].flatten()
        self._x_bounds = prog.AddBoundingBoxConstraint(
            np.zeros(self._xb_index.size), np.zeros(self._xb_index.size), z[self._xb_index])
        self._u_bounds = prog.AddBoundingBoxConstraint(
            np.zeros(N * NUM_INPUTS), np.zeros(N * NUM_INPUTS), z[self._u_index.flatten()])
        self._swing_index = np.concatenate([self._x_index[1:, PredictionState.R],
                                            self._x_index[1:, PredictionState.S]])
        self._swing = prog.AddLinearConstraint(np.eye(2 * N), np.full(2 * N, -np.inf),
                                               np.zeros(2 * N), z[self._swing_index])
        m = ocp.corridor_rows  # the corridor's rows per node (docs/planning.md#the-corridor)
        self._corridor = [prog.AddLinearConstraint(
            np.zeros((m, _NX)), np.full(m, -np.inf), np.zeros(m), z[self._x_index[k]])
            for k in range(1, N + 1)] if m else []
        if settings.qp_solver == "osqp":
            self.qp_solver = OsqpSolver()
            self.options = SolverOptions()
            for name, value in (("eps_abs", 1e-9), ("eps_rel", 1e-9), ("polishing", 1),
                                ("max_iter", 20000), ("verbose", 0)):
                self.options.SetOption(OsqpSolver.id(), name, value)
        else:
            self.qp_solver = ClarabelSolver()
            self.options = SolverOptions()

    def _qp_step(self, x0: np.ndarray, Xref: np.ndarray, Xbar: np.ndarray,
                 Ubar: np.ndarray, u_prev: np.ndarray | None
                 ) -> tuple[np.ndarray, np.ndarray, bool, str]:
        """Linearise along (Xbar, Ubar) and solve the QP: (dX, dU, ok, message).

        The divergence guard: a linearisation point outside the model's domain, sensitivities
        beyond :data:`DIVERGENCE_LIMIT` or any floating-point overflow / invalid operation
        while building or solving the QP raise :class:`Diverged` (numpy never warns: the
        whole step runs under ``np.errstate(..., "raise")``).
        """
        reason = self.ocp.implausibility(Xbar, Ubar)
        if reason is not None:
            raise Diverged(f"linearisation point: {reason}")
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            try:
                return self._linearised_qp_step(x0, Xref, Xbar, Ubar, u_prev)
            except FloatingPointError as exc:
                raise Diverged(f"floating-point {exc}") from None

    def _linearised_qp_step(self, x0: np.ndarray, Xref: np.ndarray, Xbar: np.ndarray,
                            Ubar: np.ndarray, u_prev: np.ndarray | None
                            ) -> tuple[np.ndarray, np.ndarray, bool, str]:
        Fbar, A, B = self.ocp.integrator.integrate_with_sensitivities(Xbar[:-1], Ubar)
        largest = max(np.max(np.abs(Fbar)), np.max(np.abs(A)), np.max(np.abs(B)))
        if not largest <= DIVERGENCE_LIMIT**2:
            raise Diverged(f"prediction or sensitivity magnitude {largest:.3g}")
        if self.condensed is not None:
            return self.condensed.solve(x0, Xref, Xbar, Ubar, Fbar, A, B, u_prev)
        self._update_qp(x0, Xref, Xbar, Ubar, Fbar, A, B, u_prev)
        result = self.qp_solver.Solve(self.prog, None, self.options)
        if not result.is_success():
            return Xbar, Ubar, False, f"QP: {result.get_solution_result()}"
        dz = result.GetSolution(self.z)
        return dz[self._x_index], dz[self._u_index], True, "sparse QP"

    def _update_qp(self, x0: np.ndarray, Xref: np.ndarray, Xbar: np.ndarray,
                   Ubar: np.ndarray, Fbar: np.ndarray, A: np.ndarray, B: np.ndarray,
                   u_prev: np.ndarray | None) -> None:
        """Write the QP about (Xbar, Ubar) into the sparse Drake program, in place."""
        ocp, N = self.ocp, self.ocp.N
        # R (u - u_ref)^2 + mu R du^2 = (1 + mu) R (du - eu / (1 + mu))^2 + const (LM term).
        lm = 1.0 + self.settings.levenberg_marquardt
        for k in range(N):
            set_quadratic_error_cost(self._stage_costs[k], self._stage_weights,
                                     np.concatenate([Xref[k] - Xbar[k],
                                                     (ocp.u_ref - Ubar[k]) / lm]))
            block = self._block.copy()
            block[:, :_NX] = A[k]
            block[:, _NX:_NZ] = B[k]
            self._dynamics[k].evaluator().UpdateCoefficients(block, Xbar[k + 1] - Fbar[k])
        set_quadratic_error_cost(self._terminal_cost, ocp.P, Xref[N] - Xbar[N])
        if u_prev is None:
            set_quadratic_error_cost(self._first_change, np.zeros(NUM_INPUTS), np.zeros(NUM_INPUTS))
        else:
            set_quadratic_error_cost(self._first_change, ocp.s, u_prev - Ubar[0])
        for k, binding in enumerate(self._change_costs, start=1):
            change = ocp.s * (Ubar[k] - Ubar[k - 1])
            binding.evaluator().UpdateCoefficients(
                self._change_hessian, 2.0 * np.concatenate([-change, change]),
                float((Ubar[k] - Ubar[k - 1]) @ change), True)
        self._x0.evaluator().set_bounds(x0 - Xbar[0], x0 - Xbar[0])
        xb = Xbar[1:][:, self._bounded_states]
        self._x_bounds.evaluator().set_bounds(
            (ocp.x_lb[self._bounded_states] - xb).flatten(),
            (ocp.x_ub[self._bounded_states] - xb).flatten())
        self._u_bounds.evaluator().set_bounds((ocp.u_lb - Ubar).flatten(),
                                              (ocp.u_ub - Ubar).flatten())
        g, G = ocp.swing_of_states(Xbar[1:])
        self._swing.evaluator().UpdateCoefficients(
            ocp.swing_jacobian(G), np.full(2 * N, -np.inf), (ocp.swing_limit - g).flatten())
        if self._corridor and ocp.corridor is not None:
            values, J = ocp.corridor_of_states(Xbar[1:])
            lower = np.full(ocp.corridor_rows, -np.inf)
            for k, binding in enumerate(self._corridor):
                binding.evaluator().UpdateCoefficients(J[k], lower, -values[k])

    def solve(self, x0: np.ndarray, Xref: np.ndarray, X_guess: np.ndarray,
              U_guess: np.ndarray, u_prev: np.ndarray | None = None) -> SolveResult:
        """Iterate from the guess (once for "rti"); returns the last iterate.

        ``u_prev``: the input applied now, for the OCP's input-change penalty (None: none
        on the first input)."""
        return gauss_newton(lambda X, U: self._qp_step(x0, Xref, X, U, u_prev), X_guess,
                            U_guess, self.settings)


#: One Gauss-Newton step: the QP about (Xbar, Ubar) solved, ``(dX, dU, ok, message)``.
QpStep = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, bool, str]]


def gauss_newton(qp_step: QpStep, X_guess: np.ndarray, U_guess: np.ndarray,
                 settings: NmpcSettings) -> SolveResult:
    """Full Gauss-Newton steps from the guess: one for ``settings.solver == "rti"``, else until
    the largest step component is below ``settings.tolerance`` (or the iteration limit, or the
    time budget). ``qp_step`` raises :class:`IntegrationError` or :class:`Diverged` where the
    model cannot be evaluated; each ends the solve with its status, the last iterate kept."""
    start = time.perf_counter()
    max_iter = 1 if settings.solver == "rti" else settings.max_iterations
    Xbar, Ubar = X_guess.copy(), U_guess.copy()
    for iteration in range(1, max_iter + 1):
        try:
            dX, dU, ok, message = qp_step(Xbar, Ubar)
        except IntegrationError as exc:
            return SolveResult(Xbar, Ubar, STATUS_NUMERICAL_ERROR, iteration, str(exc))
        except Diverged as exc:
            return SolveResult(Xbar, Ubar, STATUS_DIVERGED, iteration, str(exc))
        if not ok:
            return SolveResult(Xbar, Ubar, STATUS_SOLVER_FAILURE, iteration, message)
        Xbar = Xbar + dX
        Ubar = Ubar + dU
        step = float(max(np.max(np.abs(dX)), np.max(np.abs(dU))))
        if settings.solver == "rti":
            return SolveResult(Xbar, Ubar, STATUS_OK, 1, f"RTI step {step:.3g}, {message}",
                               step)
        if step < settings.tolerance:
            return SolveResult(Xbar, Ubar, STATUS_OK, iteration, f"step {step:.3g}")
        if time.perf_counter() - start > settings.time_budget:
            return SolveResult(Xbar, Ubar, STATUS_TIME_LIMIT, iteration,
                               f"time budget {settings.time_budget:g} s, step {step:.3g}")
    return SolveResult(Xbar, Ubar, STATUS_ITERATION_LIMIT, max_iter, f"step {step:.3g}")
