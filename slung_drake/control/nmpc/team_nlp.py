"""The team OCP as one Drake ``MathematicalProgram``, solved by Ipopt or SNOPT
(docs/nmpc.md#team-nmpc).

The program is the single vehicle's multiple-shooting NLP
(:class:`~slung_drake.control.nmpc.nlp.MultipleShootingNlp`: quadratic costs, bounds, batched
shooting defects with their sparsity) over the team's states and inputs, with the team's
rows (:class:`~slung_drake.control.nmpc.team_ocp.TeamOcp`'s module docstring): every cable's
tension ``t_i(x_k, u_k)`` in ``[t_min, t_max]`` for k < K, and every pair of vehicles'
squared distance at least ``d_min^2`` on nodes 1..K, each group one batched callback with
its exact Jacobian (the tensions' from :class:`~slung_drake.physics.team_kernels.
TeamKernels`) and its block-sparse pattern declared; the tension-sharing term is one more
cost over the same variables, with its gradient. Units: the OCP's.
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import ExtractValue

from slung_drake.control.nmpc.nlp import MultipleShootingNlp, autodiff_output
from slung_drake.control.nmpc.result import SolveResult
from slung_drake.control.nmpc.team_ocp import TeamOcp
from slung_drake.params import NmpcSettings

__all__ = ["TeamDrakeNlp"]


def _set_pattern(binding, jacobian_mask: np.ndarray) -> None:
    rows, cols = np.nonzero(jacobian_mask)
    binding.evaluator().SetGradientSparsityPattern(list(zip(rows.tolist(), cols.tolist())))


class TeamDrakeNlp(MultipleShootingNlp):
    """Ipopt or SNOPT on the team's multiple-shooting NLP (module docstring)."""

    def __init__(self, ocp: TeamOcp, settings: NmpcSettings) -> None:
        super().__init__(ocp, settings, ocp.nx, ocp.nu, ocp.K)

    def intervals(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        return self.ocp.dynamics.integrate(X, U, self.ocp.step, self.ocp.substeps)

    def intervals_with_sensitivities(self, X: np.ndarray, U: np.ndarray
                                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.ocp.dynamics.integrate_with_sensitivities(X, U, self.ocp.step,
                                                              self.ocp.substeps)

    def _add_problem_terms(self) -> None:
        ocp, prog, K = self.ocp, self.prog, self.horizon
        nx, nu, count, b = self.nx, self.nu, ocp.count, ocp.bounds
        # Tensions of nodes 0..K-1 over (x_0..x_{K-1}, u_0..u_{K-1}), node-major rows.
        variables = np.concatenate([self.X[:-1].flatten(), self.U.flatten()])
        binding = prog.AddConstraint(self._tensions, np.full(K * count, b.tension_min),
                                     np.full(K * count, b.tension_max), variables,
                                     "cable tensions")
        mask = np.zeros((K * count, K * (nx + nu)), bool)
        for k in range(K):
            rows = slice(k * count, (k + 1) * count)
            mask[rows, k * nx:(k + 1) * nx] = True
            mask[rows, K * nx + k * nu:K * nx + (k + 1) * nu] = True
        _set_pattern(binding, mask)
        if ocp.w_t:
            prog.AddCost(self._sharing, variables, description="tension sharing")
        if not len(ocp.pairs):
            return
        # Squared distances of every pair on nodes 1..K, over the vehicles' positions.
        positions = self.X[1:][:, ocp.position_columns.reshape(-1)].flatten()   # (K * 3N,)
        P = len(ocp.pairs)
        binding = prog.AddConstraint(self._distances, np.full(K * P, b.min_distance ** 2),
                                     np.full(K * P, np.inf), positions, "vehicle distances")
        mask = np.zeros((K * P, K * 3 * count), bool)
        for k in range(K):
            for j, (a, c) in enumerate(ocp.pairs):
                for vehicle in (a, c):
                    start = k * 3 * count + 3 * vehicle
                    mask[k * P + j, start:start + 3] = True
        _set_pattern(binding, mask)

    def _tensions(self, z: np.ndarray) -> np.ndarray:
        K, nx, nu = self.horizon, self.nx, self.nu
        v = ExtractValue(z)[:, 0] if z.dtype == object else np.asarray(z, dtype=float)
        X, U = v[:K * nx].reshape(K, nx), v[K * nx:].reshape(K, nu)
        if z.dtype != object:
            return self.ocp.dynamics.tensions(X, U).reshape(-1)
        t, Tx, Tu = self.ocp.dynamics.tensions_with_jacobians(X, U)
        count = t.shape[1]
        jac = np.zeros((K * count, K * (nx + nu)))
        for k in range(K):
            rows = slice(k * count, (k + 1) * count)
            jac[rows, k * nx:(k + 1) * nx] = Tx[k]
            jac[rows, K * nx + k * nu:K * nx + (k + 1) * nu] = Tu[k]
        return autodiff_output(t.reshape(-1), jac, z)

    def _sharing(self, z: np.ndarray):
        """``scale w_t sum |t(x_k, u_k) - t_h|^2`` over (x_0..x_{K-1}, u_0..u_{K-1})."""
        K, nx, nu, ocp = self.horizon, self.nx, self.nu, self.ocp
        weight = self.settings.nlp_cost_scale * ocp.w_t
        v = ExtractValue(z)[:, 0] if z.dtype == object else np.asarray(z, dtype=float)
        X, U = v[:K * nx].reshape(K, nx), v[K * nx:].reshape(K, nu)
        if z.dtype != object:
            return weight * float(np.sum((ocp.dynamics.tensions(X, U) - ocp.hover_t) ** 2))
        t, Tx, Tu = ocp.dynamics.tensions_with_jacobians(X, U)
        share = t - ocp.hover_t                                           # (K, N)
        gradient = 2.0 * weight * np.concatenate([
            np.einsum("ki,kix->kx", share, Tx).reshape(-1),
            np.einsum("ki,kiu->ku", share, Tu).reshape(-1)])
        return autodiff_output(np.array([weight * np.sum(share ** 2)]), gradient[None, :], z)[0]

    def _distances(self, z: np.ndarray) -> np.ndarray:
        ocp, K, count = self.ocp, self.horizon, self.ocp.count
        v = ExtractValue(z)[:, 0] if z.dtype == object else np.asarray(z, dtype=float)
        p = v.reshape(K, count, 3)
        gap = p[:, ocp.pairs[:, 0]] - p[:, ocp.pairs[:, 1]]             # (K, P, 3)
        values = np.sum(gap * gap, axis=2).reshape(-1)
        if z.dtype != object:
            return values
        P = len(ocp.pairs)
        jac = np.zeros((K * P, K * 3 * count))
        for k in range(K):
            for j, (a, c) in enumerate(ocp.pairs):
                row = k * P + j
                jac[row, k * 3 * count + 3 * a:k * 3 * count + 3 * a + 3] = 2.0 * gap[k, j]
                jac[row, k * 3 * count + 3 * c:k * 3 * count + 3 * c + 3] = -2.0 * gap[k, j]
        return autodiff_output(values, jac, z)

    def solve(self, x0: np.ndarray, Xref: np.ndarray, Uref: np.ndarray, X_guess: np.ndarray,
              U_guess: np.ndarray, u_prev: np.ndarray | None = None) -> SolveResult:
        """Solve from the guess towards the reference states (K+1, n) and inputs (K, 3N)."""
        return self.solve_towards(x0, Xref, Uref, X_guess, U_guess, u_prev)
