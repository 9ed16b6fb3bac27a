"""``TeamNmpcController``: the team NMPC as a discrete-time Drake block
(docs/nmpc.md#team-nmpc).

Every ``settings.control_period`` seconds (first at t = 0) the block solves the team OCP
(:class:`~slung_drake.control.nmpc.team_ocp.TeamOcp`) from the measured team state towards
the payload's reference over the horizon, warm-started from its previous plan shifted by the
time elapsed (a cold start from the reference itself when there is none), and holds each
vehicle's first planned input until the next update. Solvers (``settings.solver``): "rti"
(one Gauss-Newton step, the Riccati interior point QP), "sqp" (iterated), "ipopt" / "snopt"
(the same OCP as a Drake ``MathematicalProgram``).

A solve that fails (the QP infeasible or not converged, the plan outside the model's domain,
a solver exception) is counted on ``"failures"`` and that update flies the backup law, the
team LQR of the same model and weights (:class:`~slung_drake.systems.team_lqr.TeamLqrLaw`,
clipped to Table 1); the next update starts cold. The simulation never stops for it. A solve
slower than ``settings.time_budget`` is still flown (in simulation it would have arrived
late) and reported with status "time limit".

Frames, units and signs: the paper's inertial frame (z down), SI units, thrust ``T < 0``
lifting; the model's state from the plants' (:func:`~slung_drake.systems.team_lqr.
team_model_state`).

Ports (N vehicles, i = 1..N), those of the other team controllers plus the preview:

* input ``"payload_state"`` (12), inputs ``"vehicle{i}_plant_state"`` (12 each), input
  ``"flat_reference"`` (21; not read: the preview's first node is the same sample);
* input ``"reference_preview"`` ((K+1) * 21): the flat reference at the plan's nodes
  (:attr:`TeamNmpcController.preview`);
* outputs ``"vehicle{i}_u"`` (3 each): (phi_dot, theta_dot [rad/s], T [N]);
* diagnostics ``"solve_time"`` (1, wall-clock s of the last update), ``"status"`` (1; codes
  of :mod:`slung_drake.control.nmpc.result`), ``"iterations"`` (1), ``"failures"`` (1,
  cumulative).
"""

from __future__ import annotations

import math
import time

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from slung_drake.control.nmpc.result import STATUS_NUMERICAL_ERROR, STATUS_OK, STATUS_TIME_LIMIT
from slung_drake.control.nmpc.team_nlp import TeamDrakeNlp
from slung_drake.control.nmpc.team_ocp import TeamOcp, TeamOcpBounds
from slung_drake.control.nmpc.team_sqp import TeamGaussNewton
from slung_drake.control.reference import TEAM_FLAT_REFERENCE_SIZE, PreviewGrid
from slung_drake.layouts import NUM_INPUTS
from slung_drake.params import ControlConstraints, NmpcSettings
from slung_drake.params.team import TeamWeights
from slung_drake.physics.team_kernels import TeamKernels
from slung_drake.physics.team_model import TeamPredictionModel
from slung_drake.systems.nmpc import discrete_slice
from slung_drake.systems.team_geometric import declare_team_inputs, vehicle_port
from slung_drake.systems.team_lqr import TeamLqrLaw, team_model_state

__all__ = ["TeamNmpcController"]

# Discrete-state layout: the command (3N), then these scalars, then the plan.
_SOLVE_TIME, _STATUS, _ITERATIONS, _FAILURES, _PLAN_TIME, _HAS_PLAN = range(6)
_SCALARS = 6


class TeamNmpcController(LeafSystem):
    """The team NMPC (module docstring). The ports as declared for N = 3:

    .. pydrake_system::

        name: TeamNmpcController
        input_ports:
        - payload_state
        - vehicle1_plant_state
        - vehicle2_plant_state
        - vehicle3_plant_state
        - flat_reference
        - reference_preview
        output_ports:
        - vehicle1_u
        - vehicle2_u
        - vehicle3_u
        - solve_time
        - status
        - iterations
        - failures
    """

    def __init__(self, model: TeamPredictionModel, spread_angle: float,
                 settings: NmpcSettings, bounds: TeamOcpBounds,
                 weights: TeamWeights | None = None,
                 constraints: ControlConstraints | None = None) -> None:
        super().__init__()
        self.model, self.settings = model, settings
        weights = TeamWeights() if weights is None else weights
        self.constraints = constraints or ControlConstraints()
        #: where ``"reference_preview"`` samples the flat reference: the plan's K + 1 nodes
        self.preview = PreviewGrid(settings.step, settings.horizon + 1, TEAM_FLAT_REFERENCE_SIZE)
        self.ocp = TeamOcp(model, TeamKernels(model), weights, self.constraints, bounds,
                           settings.horizon, settings.step, settings.substeps, spread_angle,
                           settings.rate_change_weight)
        self.solver = (TeamGaussNewton(self.ocp, settings) if settings.solver in ("rti", "sqp")
                       else TeamDrakeNlp(self.ocp, settings))
        #: the backup law: the team LQR of the same model and weights
        self.backup = TeamLqrLaw(model, spread_angle, weights)
        n, K, nu = model.layout.size, settings.horizon, model.layout.num_inputs
        self._nu, self._nX, self._nU = nu, (K + 1) * n, K * nu
        self._plan = nu + _SCALARS
        initial = np.zeros(self._plan + self._nX + self._nU)
        initial[:nu] = self.ocp.hover_u
        initial[nu + _PLAN_TIME] = math.nan
        self._group = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(settings.control_period, 0.0, self._update)
        self._payload, self._vehicles, _ = declare_team_inputs(self, model.num_vehicles)
        self._preview = self.DeclareVectorInputPort("reference_preview", self.preview.size)
        ticket = {self.discrete_state_ticket(self._group)}
        for i in range(model.num_vehicles):
            self.DeclareVectorOutputPort(vehicle_port(i + 1, "u"), NUM_INPUTS,
                                         discrete_slice(self._group, i * NUM_INPUTS, NUM_INPUTS),
                                         ticket)
        for name, offset in (("solve_time", _SOLVE_TIME), ("status", _STATUS),
                             ("iterations", _ITERATIONS), ("failures", _FAILURES)):
            self.DeclareVectorOutputPort(name, 1, discrete_slice(self._group, nu + offset, 1),
                                         ticket)

    def model_state(self, context: Context) -> np.ndarray:
        """The model's state from the input ports."""
        return team_model_state(self.model, self._payload.Eval(context),
                                [port.Eval(context) for port in self._vehicles])

    def backup_input(self, x: np.ndarray, flat: np.ndarray) -> np.ndarray:
        """The backup law's command (3N,) inside Table 1."""
        return np.clip(self.backup(x, flat), self.ocp.u_lb, self.ocp.u_ub)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        t = context.get_time()
        nu, s, K = self._nu, self._nu, self.settings.horizon
        x = self.model_state(context)
        flats = self._preview.Eval(context).reshape(self.preview.count, -1)
        Xref, Uref = self.ocp.reference(flats)
        d = context.get_discrete_state(self._group).value().copy()
        u_prev = d[:nu].copy()
        shift = (int(math.floor((t - d[s + _PLAN_TIME]) / self.settings.step + 1e-9))
                 if d[s + _HAS_PLAN] > 0.5 else K)
        if shift < K:
            plan = d[self._plan:]
            X0, U0 = self.ocp.shift(plan[:self._nX].reshape(K + 1, -1),
                                    plan[self._nX:].reshape(K, -1), shift)
        else:
            X0, U0 = self.ocp.cold_guess(x, Xref, Uref)
        start = time.perf_counter()
        try:
            result = self.solver.solve(x, Xref, Uref, X0, U0, u_prev)
            status, iterations = result.status, result.iterations
        except (RuntimeError, ValueError, ArithmeticError, np.linalg.LinAlgError):
            result, status, iterations = None, STATUS_NUMERICAL_ERROR, 0
        elapsed = time.perf_counter() - start
        if status == STATUS_OK:
            d[:nu] = np.clip(result.U[0], self.ocp.u_lb, self.ocp.u_ub)
            d[self._plan:] = np.concatenate([result.X.reshape(-1), result.U.reshape(-1)])
            d[s + _PLAN_TIME], d[s + _HAS_PLAN] = t, 1.0
            if elapsed > self.settings.time_budget:
                status = STATUS_TIME_LIMIT
        else:
            d[:nu] = self.backup_input(x, flats[0])
            d[s + _FAILURES] += 1
            d[s + _HAS_PLAN] = 0.0
        d[s + _SOLVE_TIME], d[s + _STATUS], d[s + _ITERATIONS] = elapsed, status, iterations
        discrete_state.set_value(self._group, d)
