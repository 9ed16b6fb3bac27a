"""Nonlinear MPC of the quad + slung load (paper section 3, docs/model.md#controllers).

* :class:`~slung_drake.params.NmpcSettings` (in :mod:`slung_drake.params`) -- solver, horizon,
  step, integrator, budget.
* :mod:`.ocp` -- the multiple-shooting OCP: cost, bounds, sphere-surface constraints.
* :mod:`.integrators` -- RK4 and Gauss-Legendre integrators with sensitivities, on the
  model's analytic batched Jacobians (:mod:`slung_drake.physics.jacobians`).
* :mod:`.nlp` -- Drake ``MathematicalProgram`` solved by Ipopt or SNOPT (a base class over any
  OCP's dimensions, and the single vehicle's program).
* :mod:`.sqp` -- Gauss-Newton SQP: real-time iteration ("rti") and converged ("sqp").
* :mod:`.riccati_qp` -- stage-wise QP by a Riccati-recursion interior point (HPIPM-style),
  for QPs too large to condense (team sizes).
* Teams (docs/nmpc.md#team-nmpc): :mod:`.team_ocp` -- the team's multiple-shooting OCP
  (tensions, spacing, payload tilt); :mod:`.team_sqp` -- its RTI / SQP on the Riccati QP;
  :mod:`.team_nlp` -- its ``MathematicalProgram`` for Ipopt or SNOPT.

The Drake blocks are :class:`slung_drake.systems.nmpc.NmpcController` and, for a team,
:class:`slung_drake.systems.team_nmpc.TeamNmpcController`.
"""

from __future__ import annotations

from slung_drake.control.nmpc.nlp import DrakeNlpSolver
from slung_drake.control.nmpc.ocp import SlungLoadOcp
from slung_drake.control.nmpc.result import SolveResult
from slung_drake.control.nmpc.sqp import GaussNewtonSqp
from slung_drake.params import NmpcSettings

__all__ = ["SlungLoadOcp", "SolveResult", "DrakeNlpSolver", "GaussNewtonSqp", "make_solver"]


def make_solver(ocp: SlungLoadOcp, settings: NmpcSettings) -> DrakeNlpSolver | GaussNewtonSqp:
    """The solver object for ``settings.solver``; each has ``solve(x0, Xref, X, U)``."""
    if settings.solver in ("ipopt", "snopt"):
        return DrakeNlpSolver(ocp, settings)
    return GaussNewtonSqp(ocp, settings)
