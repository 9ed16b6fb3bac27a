"""Gauss-Newton SQP on the team OCP: real-time iteration ("rti", one step per control
update) and converged SQP ("sqp"), each QP solved by the Riccati interior point
(docs/nmpc.md#team-nmpc).

The QP of a step is :meth:`~slung_drake.control.nmpc.team_ocp.TeamOcp.linearise`'s
stage-wise problem in the deltas about the guess; it is never condensed, so its cost per
interior-point iteration grows as ``K n^3`` (n = 12 + 8N states for a rigid payload) rather
than as ``(K 3N)^3`` for the inputs stacked over the horizon
(:func:`~slung_drake.control.nmpc.riccati_qp.solve_stage_qp`). The iteration itself is the
single vehicle's (:func:`~slung_drake.control.nmpc.sqp.gauss_newton`). Units and frames: the
OCP's.
"""

from __future__ import annotations

import numpy as np

from slung_drake.control.nmpc.ocp import DIVERGENCE_LIMIT
from slung_drake.control.nmpc.result import SolveResult
from slung_drake.control.nmpc.riccati_qp import solve_stage_qp
from slung_drake.control.nmpc.sqp import Diverged, gauss_newton
from slung_drake.control.nmpc.team_ocp import TeamOcp
from slung_drake.params import NmpcSettings

__all__ = ["TeamGaussNewton"]


class TeamGaussNewton:
    """RTI or SQP on a :class:`TeamOcp` (module docstring)."""

    def __init__(self, ocp: TeamOcp, settings: NmpcSettings, qp_tolerance: float = 1e-8,
                 qp_iterations: int = 50) -> None:
        if settings.solver not in ("rti", "sqp"):
            raise ValueError(f"TeamGaussNewton needs solver 'rti' or 'sqp', got "
                             f"{settings.solver!r}")
        self.ocp, self.settings = ocp, settings
        self.qp_tolerance, self.qp_iterations = qp_tolerance, qp_iterations

    def solve(self, x0: np.ndarray, Xref: np.ndarray, Uref: np.ndarray, X_guess: np.ndarray,
              U_guess: np.ndarray, u_prev: np.ndarray | None = None) -> SolveResult:
        """Iterate from the guess towards the reference ``(Xref (K+1, n), Uref (K, 3N))``
        from the measured state ``x0``; ``u_prev`` is the command applied now."""
        return gauss_newton(lambda X, U: self._qp_step(x0, Xref, Uref, X, U, u_prev),
                            X_guess, U_guess, self.settings)

    def _qp_step(self, x0: np.ndarray, Xref: np.ndarray, Uref: np.ndarray, Xbar: np.ndarray,
                 Ubar: np.ndarray, u_prev: np.ndarray | None
                 ) -> tuple[np.ndarray, np.ndarray, bool, str]:
        """The QP about (Xbar, Ubar), solved: ``(dX, dU, ok, message)``; a point outside the
        model's domain, or data beyond it, raise :class:`Diverged`."""
        reason = self.ocp.implausibility(Xbar, Ubar)
        if reason is not None:
            raise Diverged(f"linearisation point: {reason}")
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            try:
                qp = self.ocp.linearise(x0, Xbar, Ubar, Xref, Uref, u_prev)
            except FloatingPointError as exc:
                raise Diverged(f"floating-point {exc}") from None
        largest = max(np.max(np.abs(qp.A)), np.max(np.abs(qp.B)), np.max(np.abs(qp.c)))
        if not largest <= DIVERGENCE_LIMIT ** 2:
            raise Diverged(f"prediction or sensitivity magnitude {largest:.3g}")
        result = solve_stage_qp(qp, tol=self.qp_tolerance, max_iterations=self.qp_iterations)
        if not result.converged:
            return Xbar, Ubar, False, f"Riccati QP: {result.status}"
        return result.X, result.U, True, f"Riccati QP, {result.iterations} it"
