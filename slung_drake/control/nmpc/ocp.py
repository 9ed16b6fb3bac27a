"""The paper's optimal control problem, discretised by direct multiple shooting
(docs/model.md#optimal-control-problem).

Decision variables: states ``X = (x_0 .. x_N)`` (N+1, 12) and inputs ``U = (u_0 .. u_{N-1})``
(N, 3), inputs held constant over each interval of ``step`` seconds. Frames, units, signs:
the prediction model's (inertial z down, SI units, T < 0 lifts).

    min  sum_{k<N} dx_k' Q dx_k + du_k' R du_k  +  dx_N' P dx_N    (P: see terminal_cost)
         + sum_{k<N} (u_k - u_{k-1})' S (u_k - u_{k-1})          (input-change penalty)
         dx_k = x_k - xref_k,  du_k = u_k - u_ref  (u_ref = hover input (0, 0, -(M+m) g)),
         u_{-1} = the input applied now (the term for k = 0 is dropped when it is not given)
    s.t. x_0 = measured state
         x_{k+1} = F(x_k, u_k)                     (integrator over one interval; "defects")
         |phi|, |theta| <= roll_max, pitch_max     on x_1..x_N
         |phi_dot|, |theta_dot| <= rate bounds;  thrust_min <= T <= thrust_max  on u_k
         sphere-surface (Table 1) on x_1..x_N:  |r| / sqrt(l^2 - s^2) <= c  and the same for s,
         written without square roots as  r^2 + c^2 s^2 <= c^2 l^2,  s^2 + c^2 r^2 <= c^2 l^2
         (equivalent whenever the load hangs below the quad, r^2 + s^2 < l^2).

The input-change penalty ``S = diag(s, s, 0)`` (``NmpcSettings.rate_change_weight``) is not
in the paper: its model takes the body rates as inputs that change instantly, but the vehicle
turns with a torque-limited angular acceleration (about 10 rad/s^2 near hover with the paper's
load), so a plan that switches the rates between +-pi from one interval to the next cannot be
flown; the penalty keeps the plan's rate changes within what the attitude loop can follow
(``docs/nmpc.md``). The thrust changes freely (the rotor model has no motor lag).

The initial state is not bounded (it is measured, not chosen), so a measured state outside the
angle bounds does not make the problem infeasible by itself.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.controllers import DiscreteTimeLinearQuadraticRegulator

from slung_drake.control.nmpc.integrators import Integrator, make_integrator
from slung_drake.control.offset_free import target_correction
from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, PredictionState
from slung_drake.params import ControlConstraints, CostWeights, NmpcSettings
from slung_drake.physics.dynamics import PredictionModel

__all__ = ["SlungLoadOcp", "DIVERGENCE_LIMIT", "shift_plan"]

#: Largest magnitude [SI] any plan state, input or sensitivity may have before the plan counts
#: as diverged: 1 km, 1 km/s or 1e6 in a Jacobian is far outside any flight this models.
DIVERGENCE_LIMIT = 1e3


def shift_plan(X: np.ndarray, U: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """A plan (K+1, n), (K, m) with its first ``count`` intervals dropped and its last node
    and input repeated at the end (the warm start of the next control step)."""
    if count <= 0:
        return X.copy(), U.copy()
    count = min(count, U.shape[0])
    Xs = np.concatenate([X[count:], np.repeat(X[-1:], count, axis=0)])
    Us = np.concatenate([U[count:], np.repeat(U[-1:], count, axis=0)])
    return Xs, Us

class SlungLoadOcp:
    """Problem data and evaluation of the multiple-shooting OCP (see module docstring)."""

    def __init__(self, model: PredictionModel, weights: CostWeights,
                 constraints: ControlConstraints, horizon: int, step: float,
                 integrator: Integrator, rate_change_weight: float = 0.0,
                 terminal_cost: str = "weights") -> None:
        if abs(integrator.step - step) > 1e-12:
            raise ValueError(f"integrator interval {integrator.step} s != OCP step {step} s")
        self.model = model
        self.weights = weights
        self.constraints = constraints
        self.N = int(horizon)
        self.step = float(step)
        self.integrator = integrator
        self.q = np.asarray(weights.state_diag, dtype=float)
        self.r = np.asarray(weights.input_diag, dtype=float)
        self.u_ref = model.hover_input()
        #: Terminal weight P (12, 12): ``weights.P`` or the Riccati cost-to-go
        #: (:meth:`riccati_terminal_weight`), chosen by ``terminal_cost``.
        self.P = self._terminal_weight(terminal_cost)
        self.s = np.array([rate_change_weight, rate_change_weight, 0.0])  #: S diagonal
        c = constraints
        self.x_lb = np.full(NUM_PREDICTION_STATES, -np.inf)
        self.x_ub = np.full(NUM_PREDICTION_STATES, np.inf)
        self.x_lb[PredictionState.ANGLES] = -c.roll_max, -c.pitch_max
        self.x_ub[PredictionState.ANGLES] = c.roll_max, c.pitch_max
        self.u_lb = np.array([-c.roll_rate_max, -c.pitch_rate_max, c.thrust_min])
        self.u_ub = np.array([c.roll_rate_max, c.pitch_rate_max, c.thrust_max])
        self.swing_c2 = c.swing_ratio_max**2
        self.swing_limit = self.swing_c2 * model.cable_length**2
        #: corridor rows per node (0: none; :meth:`enable_corridor`) and their data at nodes
        #: 1..N: ``A`` (N, m, 3), ``b`` (N, m), the load's rows then the quad's
        self.corridor_rows = 0
        self.corridor: tuple[np.ndarray, np.ndarray, int] | None = None

    def enable_corridor(self, load_rows: int = 6, quad_rows: int = 6) -> None:
        """Give the OCP corridor rows (docs/planning.md#the-corridor): at nodes 1..N,
        ``A_L p_L <= b_L`` on the load's position ``p_L = p_Q + (r, s, zeta(r, s))`` and
        ``A_Q p_Q <= b_Q`` on the quad's, the data set by :meth:`set_corridor` before each
        solve. Solvers built after this carry the rows; until data is set they are empty."""
        self.corridor_rows = load_rows + quad_rows
        self._load_rows = load_rows

    def set_corridor(self, A: np.ndarray, b: np.ndarray) -> None:
        """The corridor at nodes 1..N: ``A`` (N, m, 3) [-], ``b`` (N, m) [m], the first
        ``load_rows`` of each node on the load's position, the rest on the quad's."""
        if self.corridor_rows == 0:
            raise ValueError("set_corridor on an OCP without corridor rows "
                             "(allowed: after enable_corridor)")
        A, b = np.asarray(A, dtype=float), np.asarray(b, dtype=float)
        N, m = self.N, self.corridor_rows
        if A.shape != (N, m, 3) or b.shape != (N, m):
            raise ValueError(f"corridor A {A.shape}, b {b.shape}; allowed: ({N}, {m}, 3), "
                             f"({N}, {m})")
        self.corridor = (A, b, self._load_rows)

    def corridor_of_states(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Corridor values ``A p - b`` (N, m) [m] (<= 0 inside) at states X (N, 12) of nodes
        1..N and their Jacobians with respect to the state (N, m, 12): exact in the quad's
        position, the load's depth ``zeta = sqrt(l^2 - r^2 - s^2)`` linearised in (r, s)."""
        A, b, nl = self.corridor
        R, S = X[:, PredictionState.R], X[:, PredictionState.S]
        zeta = np.sqrt(self.model.cable_length**2 - R * R - S * S)
        quad = X[:, PredictionState.POSITION]
        load = quad + np.stack([R, S, zeta], axis=1)
        values = np.concatenate([np.einsum("kmi,ki->km", A[:, :nl], load),
                                 np.einsum("kmi,ki->km", A[:, nl:], quad)], axis=1) - b
        J = np.zeros((X.shape[0], self.corridor_rows, NUM_PREDICTION_STATES))
        J[:, :, PredictionState.POSITION] = A
        AL = A[:, :nl]
        J[:, :nl, PredictionState.R] = AL[:, :, 0] - AL[:, :, 2] * (R / zeta)[:, None]
        J[:, :nl, PredictionState.S] = AL[:, :, 1] - AL[:, :, 2] * (S / zeta)[:, None]
        return values, J

    def set_disturbance(self, disturbance: np.ndarray | None) -> None:
        """Predict with the constant disturbance forces ``(f_q, f_l)`` (6,) [N] in I, and
        weigh the inputs against the input that holds hover under it (``u_ref``); None
        restores the paper's model and the hover input (docs/estimation.md#offset-free-control).
        """
        self.integrator.disturbance = None if disturbance is None else np.array(
            disturbance, dtype=float)
        self.u_ref = (self.model.hover_input() if disturbance is None
                      else target_correction(self.model, disturbance)[1])

    def set_model(self, model: PredictionModel, thrust_min: float,
                  terminal_weight: np.ndarray | None = None) -> None:
        """Predict with ``model`` from now on (an adaptive controller's identified load mass
        and cable length, docs/estimation.md#adaptive-control): the integrator's model, the
        reference input (the hover input, or the disturbed equilibrium's), the sphere bound
        on its cable, the strongest planned thrust ``thrust_min`` [N] (negative) and, if
        given, the terminal weight (12, 12). Nothing is rebuilt or compiled: the kernels take
        the model's constants as arguments."""
        self.model = model
        self.integrator.model = model
        self.u_lb[2] = thrust_min
        self.swing_limit = self.swing_c2 * model.cable_length**2
        disturbance = self.integrator.disturbance
        self.u_ref = (model.hover_input() if disturbance is None
                      else target_correction(model, disturbance)[1])
        if terminal_weight is not None:
            self.P = terminal_weight

    @classmethod
    def from_settings(cls, model: PredictionModel, weights: CostWeights,
                      constraints: ControlConstraints, settings: NmpcSettings) -> SlungLoadOcp:
        integrator = make_integrator(model, settings.integrator, settings.step,
                                     settings.substeps, settings.gl_stages)
        return cls(model, weights, constraints, settings.horizon, settings.step, integrator,
                   settings.rate_change_weight, settings.terminal_cost)

    def _terminal_weight(self, terminal_cost: str) -> np.ndarray:
        if terminal_cost == "weights":
            return self.weights.P
        if terminal_cost == "riccati":
            return self.riccati_terminal_weight()
        raise ValueError(f"terminal_cost must be 'weights' or 'riccati'; got {terminal_cost!r}")

    def riccati_terminal_weight(self) -> np.ndarray:
        """The infinite-horizon cost-to-go of this OCP's own discretisation at hover (12, 12).

        ``A, B``: the integrator's one-interval sensitivities at the hover state and input
        (still air); ``P`` solves the discrete algebraic Riccati equation in Q and R (Drake's
        ``DiscreteTimeLinearQuadraticRegulator``). With it as terminal weight, the
        unconstrained linear OCP's first input is the discrete LQR's for any horizon, so the
        horizon no longer decides how hard the slow position modes are pulled in
        (docs/nmpc.md#terminal-cost). The input-change penalty is not in it (it would need
        the previous input as a state); P = Q, the paper's, is ``terminal_cost = "weights"``.
        """
        hover = self.model.hover_state()[None, :]
        disturbance, self.integrator.disturbance = self.integrator.disturbance, None
        try:
            _, A, B = self.integrator.integrate_with_sensitivities(
                hover, self.model.hover_input()[None, :])
        finally:
            self.integrator.disturbance = disturbance
        try:
            _, P = DiscreteTimeLinearQuadraticRegulator(A[0], B[0], self.weights.Q,
                                                        self.weights.R)
        except (RuntimeError, SystemExit) as exc:  # Drake reports an undetectable pair so
            raise ValueError(                      # (its check fails: SystemExit)
                "terminal_cost = 'riccati': the discrete Riccati equation at hover has no "
                "stabilising solution for these weights (Q leaves a mode that does not "
                "decay by itself unweighted); allowed: positive weights on the states "
                "(CostWeights.state_diag) or terminal_cost = 'weights'") from exc
        P = np.asarray(P)
        return 0.5 * (P + P.T)

    # Cost --------------------------------------------------------------------------------
    def cost(self, X: np.ndarray, U: np.ndarray, Xref: np.ndarray,
             u_prev: np.ndarray | None = None) -> float:
        """The OCP objective for states (N+1, 12), inputs (N, 3), reference (N+1, 12) and
        the input applied now ``u_prev`` (3,) (None: no change penalty on u_0)."""
        dx = X - Xref
        du = U - self.u_ref
        change = self.input_changes(U, u_prev)
        return float(np.sum(dx[:-1] ** 2 * self.q) + np.sum(du**2 * self.r)
                     + dx[-1] @ self.P @ dx[-1] + np.sum(change**2 * self.s))

    @staticmethod
    def input_changes(U: np.ndarray, u_prev: np.ndarray | None) -> np.ndarray:
        """``u_k - u_{k-1}`` (N, 3) with ``u_{-1} = u_prev``; row 0 is zero if u_prev is None."""
        first = np.zeros((1, U.shape[1])) if u_prev is None else U[:1] - u_prev
        return np.concatenate([first, np.diff(U, axis=0)])

    def change_operator(self, with_prev: bool) -> np.ndarray:
        """``E`` (3N, 3N) with ``E U.flatten() = input_changes(U, 0).flatten()``, its first
        block row zero when ``with_prev`` is False."""
        n = self.N * NUM_INPUTS
        E = np.eye(n) - np.eye(n, k=-NUM_INPUTS)
        if not with_prev:
            E[:NUM_INPUTS] = 0.0
        return E

    def stage_weights(self) -> np.ndarray:
        """Diagonal state weights Q of the nodes k < N, (N, 12); node N's is :attr:`P`."""
        return np.tile(self.q, (self.N, 1))

    # Constraints -------------------------------------------------------------------------
    def defects(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """``F(x_k, u_k) - x_{k+1}``, (N, 12)."""
        return self.integrator.integrate(X[:-1], U) - X[1:]

    def swing(self, R: np.ndarray, S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sphere-surface constraint values (M, 2) (must be <= swing_limit) and their
        gradients with respect to (r, s), (M, 2, 2), for load offsets R, S (M,) [m]."""
        c2 = self.swing_c2
        g = np.stack([R * R + c2 * S * S, S * S + c2 * R * R], axis=1)
        G = np.empty((R.shape[0], 2, 2))
        G[:, 0, 0], G[:, 0, 1] = 2.0 * R, 2.0 * c2 * S
        G[:, 1, 0], G[:, 1, 1] = 2.0 * c2 * R, 2.0 * S
        return g, G

    def swing_linearised(self, R: np.ndarray, S: np.ndarray, dR: np.ndarray, dS: np.ndarray
                         ) -> np.ndarray:
        """:meth:`swing` linearised at offsets R, S (M,) and evaluated at the steps dR, dS (M,)
        [m]: ``g + G (dR, dS)``, (M, 2); with ``a = R (R + 2 dR)``, ``b = S (S + 2 dS)`` it
        is ``(a + c^2 b, b + c^2 a)``."""
        a, b = R * (R + 2.0 * dR), S * (S + 2.0 * dS)
        return np.stack([a + self.swing_c2 * b, b + self.swing_c2 * a], axis=1)

    @staticmethod
    def swing_jacobian_pattern(M: int) -> tuple[np.ndarray, np.ndarray]:
        """Rows and columns of the nonzero entries of the stacked sphere-surface Jacobian.

        The M nodes' constraints are stacked node by node (row ``2 k + i``: constraint i at
        node k) and the variables as all r, then all s (column ``j M + k``: offset j at node
        k), as the solvers hold them. Each node's constraints depend on its own (r, s) only,
        so there are 4 M entries, ordered node by node, then by constraint, then by offset:
        the order of ``G.reshape(-1)`` for the gradients ``G`` (M, 2, 2) of :meth:`swing`.
        """
        k, i, j = np.meshgrid(np.arange(M), np.arange(2), np.arange(2), indexing="ij")
        return (2 * k + i).reshape(-1), (j * M + k).reshape(-1)

    @classmethod
    def swing_jacobian(cls, G: np.ndarray) -> np.ndarray:
        """The gradients ``G`` (M, 2, 2) of :meth:`swing` as one (2M, 2M) matrix in the
        stacked order of :meth:`swing_jacobian_pattern`."""
        M = G.shape[0]
        rows, cols = cls.swing_jacobian_pattern(M)
        jacobian = np.zeros((2 * M, 2 * M))
        jacobian[rows, cols] = G.reshape(-1)
        return jacobian

    def swing_of_states(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`swing` at the load offsets (r, s) of states X (M, 12)."""
        return self.swing(X[:, PredictionState.R], X[:, PredictionState.S])

    def violations(self, X: np.ndarray, U: np.ndarray, x0: np.ndarray) -> dict[str, float]:
        """Largest violation of each constraint group (0 when satisfied) in SI units."""
        g, _ = self.swing_of_states(X[1:])
        return {
            "initial": float(np.max(np.abs(X[0] - x0))),
            "defects": float(np.max(np.abs(self.defects(X, U)))),
            "state_bounds": float(max(np.max(X[1:] - self.x_ub), np.max(self.x_lb - X[1:]), 0.0)),
            "input_bounds": float(max(np.max(U - self.u_ub), np.max(self.u_lb - U), 0.0)),
            "swing": float(max(np.max(g - self.swing_limit), 0.0)),
            **({} if self.corridor is None else {"corridor": float(max(np.max(
                self.corridor_of_states(X[1:])[0]), 0.0))}),
        }

    def implausibility(self, X: np.ndarray, U: np.ndarray) -> str | None:
        """Why a plan (N+1, 12), (N, 3) is outside the model's domain, or None if it is not.

        Outside: a non-finite or huge value (beyond :data:`DIVERGENCE_LIMIT`; positions are
        taken relative to node 0, thrust in units of 100 N), or a node with
        the load at or above the quad's horizontal plane (``r^2 + s^2 >= l^2``), where the
        model is undefined. A QP linearised there would carry overflowing numbers.
        """
        relative = X.copy()  # positions from x_0
        relative[:, PredictionState.POSITION] -= X[0, PredictionState.POSITION]
        for name, values in (("state", relative), ("input", U / 100.0)):  # thrust ~ 1e2 N
            if not np.all(np.isfinite(values)):
                return f"non-finite {name} in the plan"
            if np.max(np.abs(values)) > DIVERGENCE_LIMIT:
                return f"{name} magnitude beyond the model's domain ({DIVERGENCE_LIMIT:g} SI)"
        reach = X[:, PredictionState.R] ** 2 + X[:, PredictionState.S] ** 2
        if np.max(reach) >= self.model.cable_length**2:
            k = int(np.argmax(reach))
            return (f"node {k}: load at the quad's horizontal plane (r^2 + s^2 = "
                    f"{reach[k]:.3g} >= l^2 = {self.model.cable_length**2:.3g} m^2)")
        return None

    # Guesses -----------------------------------------------------------------------------
    def rollout(self, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
        """States (N+1, 12) from x0 under inputs U (N, 3), interval by interval."""
        X = np.empty((U.shape[0] + 1, NUM_PREDICTION_STATES))
        X[0] = x0
        for k in range(U.shape[0]):
            X[k + 1] = self.integrator.integrate(X[k:k + 1], U[k:k + 1])[0]
        return X

    def initial_guess(self, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hover inputs and the states they produce from x0 (a feasible cold start)."""
        U = np.tile(np.clip(self.u_ref, self.u_lb, self.u_ub), (self.N, 1))
        return self.rollout(x0, U), U

    shift = staticmethod(shift_plan)

