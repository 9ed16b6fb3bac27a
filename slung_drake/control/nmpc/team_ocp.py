"""The team NMPC's optimal control problem, discretised by direct multiple shooting
(docs/nmpc.md#team-nmpc).

Decision variables: the team prediction model's states ``X = (x_0 .. x_K)`` (K+1, n) and
inputs ``U = (u_0 .. u_{K-1})`` (K, 3N), each held over an interval of ``step`` seconds
(:class:`~slung_drake.physics.team_model.TeamPredictionModel`: inertial frame z down, SI
units, thrust ``T < 0`` lifting; the state is the payload's block then each vehicle's
``(x, y, z, vx, vy, vz, phi, theta)``, the input each vehicle's ``(phi_dot, theta_dot, T)``)::

    min  sum_{k<K} |x_k - xr_k|^2_Q + |u_k - ur_k|^2_R + w_t |t(x_k, u_k) - t_h|^2
         + |x_K - xr_K|^2_P + |u_0 - u_prev|^2_S    (the command applied now; S on the rates)
    s.t. x_0 = measured state
         x_{k+1} = F(x_k, u_k)                      (RK4 over one interval: the defects)
         |phi_i|, |theta_i| <= roll_max, pitch_max  every vehicle, nodes 1..K   (Table 1)
         |phi|, |theta| <= payload_tilt_max         a rigid payload, nodes 1..K
         rate and thrust bounds on every u_k                                   (Table 1)
         t_min <= t_i(x_k, u_k) <= t_max            every cable, k = 0..K-1
         |p_i - p_j|^2 >= d_min^2                   every pair of vehicles, nodes 1..K

``(xr_k, ur_k)`` is the hover at the spread carried along the payload's reference at node k
(:func:`~slung_drake.control.team_reference.team_reference_trajectory`); Q and R are the
team LQR's Bryson weights (:class:`~slung_drake.params.team.TeamWeights`), ``w_t`` its
``tension_share`` weight on each cable's tension against its hover share ``t_h`` (a team
with more cables than the payload needs is otherwise free to shift its weight between
them: its plans then ran cables at their floor), and P the
cost-to-go of this discretisation at hover (the discrete Riccati equation, Drake's
``DiscreteTimeLinearQuadraticRegulator``), so the horizon does not decide how hard the slow
payload modes are pulled in. Only the first input's change is weighed (S = ``rate_change_
weight`` on each vehicle's rates): a change penalty between later inputs couples stages and
would cost the Riccati recursion 3N more states.

The tension rows are the model's tensions (``A t = b``; the cables assumed taut, which the
lower bound keeps true) linearised in (x_k, u_k); the distance rows linearise the squared
distance; the tension-sharing term enters the QP as Gauss-Newton least squares (its
Jacobian's Gram matrix, the tensions' curvature dropped). The QP of one Gauss-Newton step
about a guess ``(Xbar, Ubar)`` is stage-wise (:meth:`TeamOcp.linearise`) and solved by the
Riccati interior point (:mod:`slung_drake.control.nmpc.riccati_qp`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from slung_drake.control.controllable import stabilising_lqr
from slung_drake.control.nmpc.ocp import DIVERGENCE_LIMIT, shift_plan
from slung_drake.control.nmpc.riccati_qp import StageQp
from slung_drake.control.team_reference import team_reference_trajectory
from slung_drake.layouts import Input, PayloadState
from slung_drake.params import ControlConstraints
from slung_drake.params.team import TeamWeights
from slung_drake.physics.team_model import TeamPredictionModel

__all__ = ["TeamDynamics", "TeamOcpBounds", "TeamOcp", "BOUND_MARGIN"]


class TeamDynamics(Protocol):
    """What the OCP needs of the model: batched intervals and tensions with their Jacobians
    (:class:`slung_drake.physics.team_kernels.TeamKernels`)."""

    def integrate(self, X: np.ndarray, U: np.ndarray, step: float, substeps: int
                  ) -> np.ndarray: ...

    def integrate_with_sensitivities(self, X: np.ndarray, U: np.ndarray, step: float,
                                     substeps: int
                                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    def tensions(self, X: np.ndarray, U: np.ndarray) -> np.ndarray: ...

    def tensions_with_jacobians(self, X: np.ndarray, U: np.ndarray
                                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


#: The fraction by which the OCP tightens the team's tension and spacing bounds: the plant is
#: not the model (blade flapping, drag, the attitude loop's lag), and on team_rated_cables a
#: plan at exactly the 6 N rating pulled 6.006 N on the detailed plant; 2 % plans at 5.88 N.
BOUND_MARGIN = 0.02


@dataclass(frozen=True)
class TeamOcpBounds:
    """The team's own constraints (module docstring), as the team file states them; the OCP
    plans within them tightened by ``margin`` (:meth:`tightened`)."""

    tension_min: float       #: t_min [N]
    tension_max: float       #: t_max [N]
    min_distance: float      #: d_min between vehicle centres [m]
    payload_tilt_max: float  #: |phi|, |theta| of a rigid payload [rad]
    margin: float = BOUND_MARGIN  #: fraction each tension and spacing bound is tightened by

    def tightened(self) -> TeamOcpBounds:
        """The bounds the OCP plans within: ``[t_min (1 + margin), t_max (1 - margin)]`` and
        ``d_min (1 + margin)``, margin 0."""
        m = self.margin
        return TeamOcpBounds(self.tension_min * (1.0 + m), self.tension_max * (1.0 - m),
                             self.min_distance * (1.0 + m), self.payload_tilt_max, 0.0)

    def __post_init__(self) -> None:
        if not 0.0 <= self.tension_min < self.tension_max:
            raise ValueError(f"tension bounds {self.tension_min} .. {self.tension_max} N; "
                             "allowed: 0 <= min < max")
        if not self.min_distance >= 0.0:
            raise ValueError(f"min_distance = {self.min_distance} m; allowed: >= 0")
        if not 0.0 < self.payload_tilt_max < np.pi / 2:
            raise ValueError(f"payload_tilt_max = {self.payload_tilt_max} rad; allowed: "
                             "(0, pi/2)")
        if not 0.0 <= self.margin < 0.5:
            raise ValueError(f"margin = {self.margin}; allowed: [0, 0.5)")


class TeamOcp:
    """Problem data, evaluation and the Gauss-Newton QP of the team OCP (module docstring).

    Args:
        model: the team prediction model.
        dynamics: its batched intervals and tensions (:class:`TeamDynamics`).
        weights, constraints, bounds: Q and R; Table 1's vehicle bounds; the team's (planned
            within, tightened by their margin: :meth:`TeamOcpBounds.tightened`).
        horizon, step, substeps: K intervals of ``step`` [s], RK4 steps per interval.
        spread_angle: the cables' angle from the vertical in the hover [rad].
        rate_change_weight: S on each vehicle's rates [s^2/rad^2].
    """

    def __init__(self, model: TeamPredictionModel, dynamics: TeamDynamics,
                 weights: TeamWeights, constraints: ControlConstraints, bounds: TeamOcpBounds,
                 horizon: int, step: float, substeps: int, spread_angle: float,
                 rate_change_weight: float = 0.0) -> None:
        self.model, self.dynamics = model, dynamics
        #: the bounds planned within: the team's, tightened (TeamOcpBounds.tightened)
        self.bounds = bounds.tightened()
        self.K, self.step, self.substeps = int(horizon), float(step), int(substeps)
        layout = model.layout
        self.nx, self.nu, self.count = layout.size, layout.num_inputs, model.num_vehicles
        self.q = np.diag(weights.Q(self.count, model.rigid)).copy()
        self.r = np.diag(weights.R(self.count)).copy()
        self.s = np.tile([rate_change_weight, rate_change_weight, 0.0], self.count)
        self.w_t = weights.tension_share  #: the tension-sharing weight [1/N^2]
        #: the hover at the spread with the payload at the origin, yaw 0, and its tensions
        self.hover_x, self.hover_u, self.hover_t = model.hover((0.0, 0.0, 0.0), spread_angle)
        self.x_lb, self.x_ub = np.full(self.nx, -np.inf), np.full(self.nx, np.inf)
        for i in range(self.count):
            start = layout.vehicle(i).start
            self.x_ub[start + 6], self.x_ub[start + 7] = constraints.roll_max, constraints.pitch_max
        if model.rigid:
            self.x_ub[PayloadState.PHI] = self.x_ub[PayloadState.THETA] = bounds.payload_tilt_max
        self.x_lb = -self.x_ub
        self.u_lb = np.tile([-constraints.roll_rate_max, -constraints.pitch_rate_max,
                             constraints.thrust_min], self.count)
        self.u_ub = np.tile([constraints.roll_rate_max, constraints.pitch_rate_max,
                             constraints.thrust_max], self.count)
        #: the vehicle pairs (i, j), i < j, of the distance rows
        self.pairs = np.array(list(itertools.combinations(range(self.count), 2)),
                              dtype=int).reshape(-1, 2)
        #: each vehicle's position columns in the state (N, 3)
        self.position_columns = np.array([[layout.vehicle(i).start + c for c in range(3)]
                                          for i in range(self.count)])
        #: general rows per stage: 2N tension rows, then one per pair
        self.num_rows = 2 * self.count + len(self.pairs)
        self.P = self.riccati_terminal_weight()

    # Reference and cost ------------------------------------------------------------------
    def reference(self, flats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(Xref (K+1, n), Uref (K, 3N))`` from the flat references at the K+1 nodes."""
        X, U = team_reference_trajectory(self.model, self.hover_x, self.hover_u, flats)
        return X, U[:-1]

    def riccati_terminal_weight(self) -> np.ndarray:
        """The infinite-horizon cost-to-go (n, n) of this discretisation at the hover."""
        _, A, B = self.dynamics.integrate_with_sensitivities(
            self.hover_x[None], self.hover_u[None], self.step, self.substeps)
        try:  # a bar's roll about its attachments' line: the controllable part's cost-to-go
            _, P = stabilising_lqr(A[0], B[0], np.diag(self.q), np.diag(self.r), discrete=True)
        except ValueError as exc:
            raise ValueError("team NMPC: the discrete Riccati equation at hover has no "
                             "stabilising solution for these weights; allowed: positive "
                             "weights and a model with a Baumgarte rate > 0") from exc
        P = np.asarray(P)
        return 0.5 * (P + P.T)

    def cost(self, X: np.ndarray, U: np.ndarray, Xref: np.ndarray, Uref: np.ndarray,
             u_prev: np.ndarray | None = None) -> float:
        """The objective (module docstring); no change term when ``u_prev`` is None."""
        dx, du = X - Xref, U - Uref
        change = 0.0 if u_prev is None else float(np.sum((U[0] - u_prev) ** 2 * self.s))
        sharing = self.w_t * float(np.sum((self.dynamics.tensions(X[:-1], U) - self.hover_t)
                                          ** 2)) if self.w_t else 0.0
        return float(np.sum(dx[:-1] ** 2 * self.q) + np.sum(du ** 2 * self.r)
                     + dx[-1] @ self.P @ dx[-1]) + change + sharing

    # Constraints -------------------------------------------------------------------------
    def defects(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """``F(x_k, u_k) - x_{k+1}`` (K, n)."""
        return self.dynamics.integrate(X[:-1], U, self.step, self.substeps) - X[1:]

    def distances_squared(self, X: np.ndarray) -> np.ndarray:
        """``|p_i - p_j|^2`` [m^2] of every pair (M, P) at states X (M, n)."""
        p = X[:, self.position_columns]                         # (M, N, 3)
        gap = p[:, self.pairs[:, 0]] - p[:, self.pairs[:, 1]]
        return np.sum(gap * gap, axis=2)

    def violations(self, X: np.ndarray, U: np.ndarray, x0: np.ndarray) -> dict[str, float]:
        """The largest violation of each constraint group (0 when met), SI units."""
        b = self.bounds
        t = self.dynamics.tensions(X[:-1], U)
        d2 = self.distances_squared(X[1:])
        return {
            "initial": float(np.max(np.abs(X[0] - x0))),
            "defects": float(np.max(np.abs(self.defects(X, U)))),
            "state_bounds": float(max(np.max(X[1:] - self.x_ub), np.max(self.x_lb - X[1:]),
                                      0.0)),
            "input_bounds": float(max(np.max(U - self.u_ub), np.max(self.u_lb - U), 0.0)),
            "tension": float(max(np.max(t - b.tension_max), np.max(b.tension_min - t), 0.0)),
            "distance": float(max(b.min_distance - np.sqrt(np.min(d2)), 0.0)
                              if d2.size else 0.0),
        }

    def implausibility(self, X: np.ndarray, U: np.ndarray) -> str | None:
        """Why a plan is outside the model's domain (non-finite, or beyond
        :data:`~slung_drake.control.nmpc.ocp.DIVERGENCE_LIMIT` with positions from node 0 and
        thrust in units of 100 N), or None."""
        relative = X - X[0]
        for name, values in (("state", relative), ("input", U / 100.0)):
            if not np.all(np.isfinite(values)):
                return f"non-finite {name} in the plan"
            if np.max(np.abs(values)) > DIVERGENCE_LIMIT:
                return f"{name} magnitude beyond the model's domain ({DIVERGENCE_LIMIT:g} SI)"
        return None

    # The Gauss-Newton QP -----------------------------------------------------------------
    def linearise(self, x0: np.ndarray, Xbar: np.ndarray, Ubar: np.ndarray,
                  Xref: np.ndarray, Uref: np.ndarray, u_prev: np.ndarray | None = None
                  ) -> StageQp:
        """The QP in the steps ``(dX, dU)`` about ``(Xbar, Ubar)`` (module docstring): the
        cost's exact quadratic, the dynamics and constraint rows linearised."""
        K, nx, nu, b = self.K, self.nx, self.nu, self.bounds
        Fbar, A, B = self.dynamics.integrate_with_sensitivities(Xbar[:-1], Ubar, self.step,
                                                                self.substeps)
        t, Tx, Tu = self.dynamics.tensions_with_jacobians(Xbar[:-1], Ubar)
        Q = np.zeros((K + 1, nx, nx))
        Q[:K] = 2.0 * np.diag(self.q)
        Q[K] = 2.0 * self.P
        dx = Xbar - Xref
        q = 2.0 * self.q * dx
        q[K] = 2.0 * self.P @ dx[K]
        R = np.tile(2.0 * np.diag(self.r), (K, 1, 1))
        r = 2.0 * self.r * (Ubar - Uref)
        if u_prev is not None:
            R[0] += 2.0 * np.diag(self.s)
            r[0] += 2.0 * self.s * (Ubar[0] - u_prev)
        S = np.zeros((K, nu, nx))
        if self.w_t:  # w |t - t_h|^2 by Gauss-Newton: 2 w J'J and 2 w J' (t - t_h), J = (Tx, Tu)
            w, share = 2.0 * self.w_t, t - self.hover_t
            Q[:K] += w * np.einsum("kix,kiy->kxy", Tx, Tx)
            S += w * np.einsum("kiu,kix->kux", Tu, Tx)
            R += w * np.einsum("kiu,kiv->kuv", Tu, Tu)
            q[:K] += w * np.einsum("kix,ki->kx", Tx, share)
            r += w * np.einsum("kiu,ki->ku", Tu, share)
        x_lb = np.vstack([np.full(nx, -np.inf), self.x_lb - Xbar[1:]])
        x_ub = np.vstack([np.full(nx, np.inf), self.x_ub - Xbar[1:]])
        # General rows: tensions (k < K), then distances (k >= 1), C_x dx + C_u du <= d.
        m, count = self.num_rows, self.count
        Cx = np.zeros((K + 1, m, nx))
        Cu = np.zeros((K, m, nu))
        d = np.full((K + 1, m), np.inf)
        Cx[:K, :count], Cu[:, :count] = Tx, Tu
        Cx[:K, count:2 * count], Cu[:, count:2 * count] = -Tx, -Tu
        d[:K, :count] = b.tension_max - t
        d[:K, count:2 * count] = t - b.tension_min
        if len(self.pairs):
            p = Xbar[1:, self.position_columns]                                  # (K, N, 3)
            gap = p[:, self.pairs[:, 0]] - p[:, self.pairs[:, 1]]         # (K, P, 3)
            rows = np.arange(len(self.pairs))
            g = np.zeros((K, len(self.pairs), nx))
            for c in range(3):  # -(d |gap|^2) = -2 gap . (dp_i - dp_j)
                g[:, rows, self.position_columns[self.pairs[:, 0], c]] = -2.0 * gap[:, :, c]
                g[:, rows, self.position_columns[self.pairs[:, 1], c]] = 2.0 * gap[:, :, c]
            Cx[1:, 2 * count:] = g
            d[1:, 2 * count:] = np.sum(gap * gap, axis=2) - b.min_distance ** 2
        return StageQp(Q=Q, S=S, R=R, q=q, r=r, A=A, B=B,
                       c=Fbar - Xbar[1:], x0=x0 - Xbar[0], u_lb=self.u_lb - Ubar,
                       u_ub=self.u_ub - Ubar, x_lb=x_lb, x_ub=x_ub, Cx=Cx, Cu=Cu, d=d)

    # Guesses -----------------------------------------------------------------------------
    def cold_guess(self, x0: np.ndarray, Xref: np.ndarray, Uref: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
        """The reference itself from the measured state (multiple shooting starts from an
        infeasible guess: the first QP closes the defects)."""
        X = np.array(Xref, float)
        X[0] = x0
        return X, np.clip(Uref, self.u_lb, self.u_ub)

    shift = staticmethod(shift_plan)

    @property
    def thrust_columns(self) -> np.ndarray:
        """The columns of the thrusts in an input vector (N,)."""
        return np.arange(self.count) * 3 + Input.THRUST
