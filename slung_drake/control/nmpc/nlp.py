"""The OCP as one Drake ``MathematicalProgram``, solved by Ipopt or SNOPT.

The program is built once. Per control step only (a) the bounds fixing ``x_0`` to the
measured state and (b) the linear terms of the per-node quadratic costs (which hold the
reference) are updated in place, and the solver is warm-started from the caller's guess
(normally the shifted previous plan). Units and frames: the OCP's (SI, inertial z down).

Dynamics are Python constraints over chunks of ``settings.nlp_chunk`` consecutive intervals,
each evaluating its shooting defects and their Jacobian in one batched integrator call (measured
on this problem: symbolic Expression constraints took minutes to set up and seconds per solve
for N = 30, plain AutoDiffXd callbacks were 1.5-4x slower than these batched numpy ones; chunks
of 10 measured ~15 % faster than one constraint over the whole horizon for SNOPT, because
Drake's AutoDiffXd conversion grows with variables x (variables + rows)). Their sparsity pattern
(blocks A_k, B_k, -I) is declared so Ipopt/SNOPT do not treat the Jacobian as dense. The cost is
multiplied by ``settings.nlp_cost_scale``. The sphere-surface constraints are a second batched
callback. Ipopt runs with spral_scaling=none, spral_order=metis and spral_nemin=4: measured on
this problem, a 30-step solve took ~0.1 s with them against ~1.6 s with SPRAL's defaults.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import IpoptSolver, MathematicalProgram, SnoptSolver, SolverOptions

from slung_drake.control.nmpc.integrators import IntegrationError
from slung_drake.control.nmpc.ocp import SlungLoadOcp
from slung_drake.control.nmpc.result import (
    STATUS_ITERATION_LIMIT,
    STATUS_NUMERICAL_ERROR,
    STATUS_OK,
    STATUS_SOLVER_FAILURE,
    STATUS_TIME_LIMIT,
    SolveResult,
)
from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, PredictionState
from slung_drake.params import NmpcSettings

__all__ = ["MultipleShootingNlp", "DrakeNlpSolver", "set_quadratic_error_cost", "autodiff_output"]

_NX = NUM_PREDICTION_STATES  #: the single prediction model's states per node

# SNOPT "INFO" codes (SNOPT 7 user guide, table of exit conditions).
_SNOPT_OK = {1}
_SNOPT_ITERATION = {31, 32}
_SNOPT_TIME = {34}


def set_quadratic_error_cost(binding, weights: np.ndarray, target: np.ndarray) -> None:
    """Make a Drake QuadraticCost equal to ``(z - target)' W (z - target)``, with
    ``W = diag(weights)`` for a vector of weights or ``W = weights`` for a (symmetric) matrix.

    Drake's form is ``0.5 z' Q z + b' z + c``, so Q = 2 W, b = -2 W target, c = target' W target.
    """
    w = np.asarray(weights, dtype=float)
    W = np.diag(w) if w.ndim == 1 else w
    Wt = W @ target
    binding.evaluator().UpdateCoefficients(2.0 * W, -2.0 * Wt, float(target @ Wt), True)


def autodiff_output(value: np.ndarray, jac: np.ndarray, z: np.ndarray) -> np.ndarray:
    """AutoDiff result ``value`` with gradient ``jac @ dz/dw``.

    Drake's Ipopt and SNOPT wrappers seed each binding's variables with the identity
    (dz/dw = I, one derivative per bound variable); that case is recognised from the first and
    last seeds and skips the costly full gradient extraction and product.
    """
    n = z.shape[0]
    first, last = z[0].derivatives(), z[-1].derivatives()
    if (first.size == n and first[0] == 1.0 and np.count_nonzero(first) == 1
            and last[-1] == 1.0 and np.count_nonzero(last) == 1):
        return InitializeAutoDiff(value, jac)[:, 0]
    return InitializeAutoDiff(value, jac @ ExtractGradient(z))[:, 0]


class _DefectChunk:
    """Shooting defects ``F(x_k, u_k) - x_{k+1}`` for intervals k0..k1-1 as one Drake
    constraint over (x_k0..x_k1, u_k0..u_k1-1), with its sparsity pattern.

    Chunks trade numpy batching (longer is better) against the cost of Drake's AutoDiffXd
    conversion, which grows with (variables) x (variables + rows) of the binding.
    """

    def __init__(self, nlp: MultipleShootingNlp, k0: int, k1: int) -> None:
        self.nlp = nlp
        n, nx, nu = k1 - k0, nlp.nx, nlp.nu
        self.n, self._nx_all = n, (n + 1) * nx
        k, i, j = np.meshgrid(np.arange(n), np.arange(nx), np.arange(nx), indexing="ij")
        self._a_rows, self._a_cols = (k * nx + i).ravel(), (k * nx + j).ravel()
        k, i, j = np.meshgrid(np.arange(n), np.arange(nx), np.arange(nu), indexing="ij")
        self._b_rows, self._b_cols = (k * nx + i).ravel(), (self._nx_all + k * nu + j).ravel()
        rows = np.arange(n * nx)
        self._template = np.zeros((n * nx, self._nx_all + n * nu))
        self._template[rows, rows + nx] = -1.0  # d(defect_k) / d(x_{k+1}) = -I
        variables = np.concatenate([nlp.X[k0:k1 + 1].flatten(), nlp.U[k0:k1].flatten()])
        binding = nlp.prog.AddConstraint(self, np.zeros(n * nx), np.zeros(n * nx), variables,
                                         f"shooting defects {k0}..{k1 - 1}")
        pattern_rows = np.concatenate([self._a_rows, self._b_rows, rows])
        pattern_cols = np.concatenate([self._a_cols, self._b_cols, rows + nx])
        binding.evaluator().SetGradientSparsityPattern(
            list(zip(pattern_rows.tolist(), pattern_cols.tolist())))

    def _split(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (v[:self._nx_all].reshape(self.n + 1, self.nlp.nx),
                v[self._nx_all:].reshape(self.n, self.nlp.nu))

    def __call__(self, z: np.ndarray) -> np.ndarray:
        if z.dtype != object:
            X, U = self._split(z)
            return (self.nlp.intervals(X[:-1], U) - X[1:]).flatten()
        self.nlp.jacobian_evaluations += 1
        X, U = self._split(ExtractValue(z)[:, 0])
        xn, A, B = self.nlp.intervals_with_sensitivities(X[:-1], U)
        jac = self._template.copy()
        jac[self._a_rows, self._a_cols] = A.ravel()
        jac[self._b_rows, self._b_cols] = B.ravel()
        return autodiff_output((xn - X[1:]).flatten(), jac, z)


class MultipleShootingNlp(ABC):
    """Ipopt or SNOPT on a multiple-shooting NLP (module docstring): the variables, the
    quadratic costs, the bounds and the shooting defects of any OCP with

    * ``q`` (nx,), ``r`` (nu,): diagonal stage weights; ``P`` (nx, nx): terminal weight;
      ``s`` (nu,): the weight of the first input's change from the applied one;
    * ``x_lb``, ``x_ub`` (nx,) on nodes 1..K and ``u_lb``, ``u_ub`` (nu,) on every input;

    and of the intervals :meth:`intervals` / :meth:`intervals_with_sensitivities` integrate.
    A subclass adds its OCP's own costs and constraints (:meth:`_add_problem_terms`) and
    rewrites their bounds per solve (:meth:`_update_problem_terms`).
    """

    def __init__(self, ocp, settings: NmpcSettings, nx: int, nu: int, horizon: int) -> None:
        if settings.solver not in ("ipopt", "snopt"):
            raise ValueError(f"{type(self).__name__} needs solver 'ipopt' or 'snopt', "
                             f"got {settings.solver!r}")
        self.ocp, self.settings = ocp, settings
        self.nx, self.nu, self.horizon = nx, nu, horizon
        N, nz = horizon, nx + nu
        prog = MathematicalProgram()
        self.X = prog.NewContinuousVariables(N + 1, nx, "x")
        self.U = prog.NewContinuousVariables(N, nu, "u")
        self.prog = prog
        self.jacobian_evaluations = 0  #: defect-Jacobian evaluations (all chunks) this solve

        # Costs: one quadratic per node, reference written into the linear terms per solve.
        self._stage_costs = [
            prog.AddQuadraticCost(np.eye(nz), np.zeros(nz), 0.0,
                                  np.concatenate([self.X[k], self.U[k]]), is_convex=True)
            for k in range(N)]
        self._terminal_cost = prog.AddQuadraticCost(
            np.eye(nx), np.zeros(nx), 0.0, self.X[N], is_convex=True)
        # The first input's change from the one applied now, written per solve.
        self._first_change = prog.AddQuadraticCost(
            np.eye(nu), np.zeros(nu), 0.0, self.U[0], is_convex=True)

        # Initial state, state and input bounds.
        self._x0_bounds = prog.AddBoundingBoxConstraint(np.zeros(nx), np.zeros(nx), self.X[0])
        prog.AddBoundingBoxConstraint(np.tile(ocp.x_lb, N), np.tile(ocp.x_ub, N),
                                      self.X[1:].flatten())
        self._u_bounds = prog.AddBoundingBoxConstraint(np.tile(ocp.u_lb, N),
                                                       np.tile(ocp.u_ub, N), self.U.flatten())

        # Position of each (X.flatten(), U.flatten()) entry in Drake's decision-variable
        # vector (Drake orders matrix variables column by column).
        all_vars = np.concatenate([self.X.flatten(), self.U.flatten()])
        self._guess_index = np.array([prog.FindDecisionVariableIndex(v) for v in all_vars])

        # Dynamics defects, one batched callback per chunk of consecutive intervals.
        size = settings.nlp_chunk
        self._chunks = [_DefectChunk(self, k0, min(k0 + size, N)) for k0 in range(0, N, size)]
        self._add_problem_terms()

        self.solver = IpoptSolver() if settings.solver == "ipopt" else SnoptSolver()
        self.options = self._solver_options(settings)

    # Hooks -------------------------------------------------------------------------------
    @abstractmethod
    def intervals(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """End states (M, nx) of the intervals from X (M, nx) under U (M, nu)."""

    @abstractmethod
    def intervals_with_sensitivities(self, X: np.ndarray, U: np.ndarray
                                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """End states (M, nx) and their sensitivities A (M, nx, nx), B (M, nx, nu)."""

    @abstractmethod
    def _add_problem_terms(self) -> None:
        """Add the OCP's own costs and constraints to :attr:`prog`."""

    def _update_problem_terms(self) -> None:  # noqa: B027 (optional: most rows keep bounds)
        """Rewrite the bounds of :meth:`_add_problem_terms`' constraints (they may move with
        the OCP's model between solves)."""

    # Solve -------------------------------------------------------------------------------
    @staticmethod
    def _solver_options(settings: NmpcSettings) -> SolverOptions:
        opts = SolverOptions()
        if settings.solver == "ipopt":
            sid = IpoptSolver.id()
            for name, value in (("tol", settings.tolerance),
                                ("constr_viol_tol", settings.constraint_tolerance),
                                ("max_iter", settings.max_iterations),
                                ("max_wall_time", settings.time_budget),
                                ("print_level", 0),
                                ("spral_scaling", "none"), ("spral_order", "metis"),
                                ("spral_nemin", 4), ("mu_strategy", "adaptive")):
                opts.SetOption(sid, name, value)
        else:
            sid = SnoptSolver.id()
            for name, value in (("Major optimality tolerance", settings.tolerance),
                                ("Major feasibility tolerance", settings.constraint_tolerance),
                                ("Major iterations limit", settings.max_iterations),
                                ("Iterations limit", 1000 * settings.max_iterations),
                                ("Time limit", settings.time_budget)):
                opts.SetOption(sid, name, value)
        return opts

    def update(self, x0: np.ndarray, Xref: np.ndarray, Uref: np.ndarray,
               u_prev: np.ndarray | None = None) -> None:
        """Write the measured state, the reference states (N+1, nx) and inputs (N, nu) and
        the applied input into the program.

        The program's objective is the OCP cost times ``settings.nlp_cost_scale`` (same
        minimiser; it sets what the solvers' optimality tolerance means).
        """
        ocp, scale = self.ocp, self.settings.nlp_cost_scale
        self._x0_bounds.evaluator().set_bounds(x0, x0)
        # the bounds an adaptive controller moves with its model (SlungLoadOcp.set_model)
        N, nu = self.horizon, self.nu
        self._u_bounds.evaluator().set_bounds(np.tile(ocp.u_lb, N), np.tile(ocp.u_ub, N))
        self._update_problem_terms()
        stage_weights = scale * np.concatenate([ocp.q, ocp.r])
        for k, binding in enumerate(self._stage_costs):
            set_quadratic_error_cost(binding, stage_weights, np.concatenate([Xref[k], Uref[k]]))
        set_quadratic_error_cost(self._terminal_cost, scale * ocp.P, Xref[-1])
        first = np.zeros(nu) if u_prev is None else scale * ocp.s
        set_quadratic_error_cost(self._first_change, first,
                                 np.zeros(nu) if u_prev is None else u_prev)

    def solve_towards(self, x0: np.ndarray, Xref: np.ndarray, Uref: np.ndarray,
                      X_guess: np.ndarray, U_guess: np.ndarray,
                      u_prev: np.ndarray | None = None) -> SolveResult:
        """Solve from the guess towards the reference states and inputs; the result's X, U
        are the solver's last iterate."""
        self.update(x0, Xref, Uref, u_prev)
        guess = np.empty(self.prog.num_vars())
        guess[self._guess_index] = np.concatenate([X_guess.flatten(), U_guess.flatten()])
        self.jacobian_evaluations = 0
        try:
            result = self.solver.Solve(self.prog, guess, self.options)
        except (IntegrationError, RuntimeError, ValueError, FloatingPointError) as exc:
            return SolveResult(X_guess, U_guess, STATUS_NUMERICAL_ERROR, 0, str(exc))
        X = result.GetSolution(self.X)
        U = result.GetSolution(self.U)
        status, message = self._status(result)
        if status == STATUS_OK and not (np.all(np.isfinite(X)) and np.all(np.isfinite(U))):
            status, message = STATUS_NUMERICAL_ERROR, "non-finite solution"
        evaluations = self.jacobian_evaluations // len(self._chunks)
        return SolveResult(X, U, status, evaluations, message)

    def _status(self, result) -> tuple[int, str]:
        details = result.get_solver_details()
        if self.settings.solver == "ipopt":
            text = details.ConvertStatusToString()
            if result.is_success():
                return STATUS_OK, text
            lowered = text.lower()
            if "iteration" in lowered:
                return STATUS_ITERATION_LIMIT, text
            if "time" in lowered:
                return STATUS_TIME_LIMIT, text
            return STATUS_SOLVER_FAILURE, text
        info = int(details.info)
        message = f"SNOPT info {info}"
        if info in _SNOPT_OK:
            return STATUS_OK, message
        if info in _SNOPT_ITERATION:
            return STATUS_ITERATION_LIMIT, message
        if info in _SNOPT_TIME:
            return STATUS_TIME_LIMIT, message
        return STATUS_SOLVER_FAILURE, message


class DrakeNlpSolver(MultipleShootingNlp):
    """Ipopt or SNOPT on the single vehicle's multiple-shooting NLP (module docstring): the
    generic problem plus the input-change penalty between consecutive inputs and the
    sphere-surface constraints."""

    def __init__(self, ocp: SlungLoadOcp, settings: NmpcSettings) -> None:
        super().__init__(ocp, settings, _NX, NUM_INPUTS, ocp.N)

    def intervals(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        return self.ocp.integrator.integrate(X, U)

    def intervals_with_sensitivities(self, X: np.ndarray, U: np.ndarray
                                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.ocp.integrator.integrate_with_sensitivities(X, U)

    def _add_problem_terms(self) -> None:
        ocp, prog, N = self.ocp, self.prog, self.horizon
        # Input-change penalty between consecutive inputs (fixed).
        S = self.settings.nlp_cost_scale * np.diag(ocp.s)
        for k in range(1, N):
            prog.AddQuadraticCost(2.0 * np.block([[S, -S], [-S, S]]), np.zeros(2 * NUM_INPUTS),
                                  0.0, np.concatenate([self.U[k - 1], self.U[k]]),
                                  is_convex=True)
        # Sphere-surface constraints on (r_k, s_k), k = 1..N.
        swing_vars = np.concatenate([self.X[1:, PredictionState.R], self.X[1:, PredictionState.S]])
        sw = prog.AddConstraint(self._swing, np.full(2 * N, -np.inf),
                                np.full(2 * N, ocp.swing_limit), swing_vars, "sphere surface")
        self._swing_binding = sw
        rows, cols = ocp.swing_jacobian_pattern(N)
        sw.evaluator().SetGradientSparsityPattern(list(zip(rows.tolist(), cols.tolist())))

    def _update_problem_terms(self) -> None:
        # the bound an adaptive controller moves with its model (SlungLoadOcp.set_model)
        N = self.horizon
        self._swing_binding.evaluator().set_bounds(np.full(2 * N, -np.inf),
                                                   np.full(2 * N, self.ocp.swing_limit))

    def _swing(self, z: np.ndarray) -> np.ndarray:
        N = self.horizon
        v = ExtractValue(z)[:, 0] if z.dtype == object else np.asarray(z, dtype=float)
        g, G = self.ocp.swing(v[:N], v[N:])
        if z.dtype != object:
            return g.flatten()
        return autodiff_output(g.flatten(), self.ocp.swing_jacobian(G), z)

    def solve(self, x0: np.ndarray, Xref: np.ndarray, X_guess: np.ndarray,
              U_guess: np.ndarray, u_prev: np.ndarray | None = None) -> SolveResult:
        """Solve from the guess towards the reference (N+1, 12) and the hover input."""
        return self.solve_towards(x0, Xref, np.tile(self.ocp.u_ref, (self.horizon, 1)),
                                  X_guess, U_guess, u_prev)
