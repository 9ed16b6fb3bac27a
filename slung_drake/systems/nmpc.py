"""``NmpcController``: the paper's NMPC as a discrete-time Drake block.

Ports (it sits where :class:`slung_drake.systems.lqr.LqrController` does, but reads the
reference over its horizon instead of the reference now):

* input ``"prediction_state"`` (12): measured state, prediction-model layout
  :class:`slung_drake.layouts.PredictionState` (inertial frame z down, SI units);
* input ``"reference_preview"`` ((N+1) * 12, node-major): the reference at the plan's nodes,
  ``t + k step`` for k = 0..N (:attr:`NmpcController.preview`), e.g. from a
  :class:`slung_drake.control.reference.ReferenceSource` built with that grid; read at each update;
* output ``"u"`` (3): (phi_dot [rad/s], theta_dot [rad/s], T [N], negative = up), held
  constant between updates (zero-order hold);
* input ``"disturbance"`` (6, only when built with ``offset_free=True``): the estimated
  constant forces ``(f_q, f_l)`` [N] in I on quad and load
  (:data:`slung_drake.physics.dynamics.DISTURBANCE_NAMES`), read at each update: the plan predicts
  with them held constant over the horizon and regulates towards the disturbed equilibrium
  (:func:`slung_drake.control.offset_free.target_correction`;
  docs/estimation.md#offset-free-control);
* input ``"load_modelled"`` (1, optional: ``SlungLoad``'s output of that name): 0 while the
  load is where the prediction model cannot hold it (slack, above the quad's plane, beyond
  the controllers' view); then the block flies its backup law without solving (status
  "backup"), and restarts from the backup law's flight when the load is back. Unconnected,
  the load always counts as modelled;
* input ``"load_parameters"`` (2: m [kg], l [m], only when built with an ``adaptation``
  rule): the identified load; when it has moved from the adopted one by more than the rule's
  tolerance (at most once per its period) the OCP is re-pointed at a prediction model with it
  (:meth:`~slung_drake.control.nmpc.SlungLoadOcp.set_model`: hover input, sphere bound,
  planned-thrust bound, Riccati terminal weight, memoised by value), nothing rebuilt or compiled;
  the adopted values are discrete state (docs/estimation.md#adaptive-control);
* input ``"corridor"`` ((N+1) * 48, only when built with ``corridor=True``: a plan's
  :class:`~slung_drake.control.planning.reference.CorridorSource` on the preview grid): per
  node 12 rows ``(a_x, a_y, a_z, b)``, 6 on the load's position then 6 on the quad's; the OCP
  keeps nodes 1..N inside them (:meth:`~slung_drake.control.nmpc.SlungLoadOcp.set_corridor`,
  docs/planning.md#the-corridor). Solvers "rti" and "sqp" only (others refused when built);
* diagnostics: ``"solve_time"`` (1, wall-clock s of the last update), ``"status"`` (1; 0 ok,
  codes in :mod:`slung_drake.control.nmpc.result`), ``"iterations"`` (1), ``"failures"`` (1,
  cumulative count), ``"suboptimal"`` (1, cumulative count of limited solves flown),
  ``"predicted_states"`` ((N+1) * 12, node-major: the last successful
  plan, which starts at the time of that solve).

Every ``settings.control_period`` seconds (first at t = 0) a discrete update solves the OCP
from the measured state, warm-started from the previous plan shifted by the time elapsed.
A solve that stopped at its iteration or time limit (wall-clock above
``settings.time_budget``) is still flown if its plan is feasible (starts at the measured state,
bounds and sphere constraints met, shooting defects below ``settings.usable_defect``) and
no costlier than the guess it started from, as a real-time NMPC flies its latest iterate; it
is counted as ``"suboptimal"``. If the solve fails,
is limited with an infeasible plan, or raises, the block applies the shifted previous plan
(hover thrust if there is none, or once it is used up after N failed steps), counts a failure
and reports the status; the simulation never stops for it.

While the load is outside the prediction model (``"load_modelled"`` 0: slack, over the top),
and afterwards until the RTI has converged again, the block flies its backup law: the LQR of
the same model and weights at hover (:func:`~slung_drake.systems.lqr.design_lqr`, clipped to
Table 1), the feedback controller MPC theory pairs with a Riccati terminal cost (docs/nmpc.md,
"The backup law"). A solve that fails meanwhile is counted and the backup flies on. The plan,
applied input and counters live in the discrete state, so contexts are independent; the
solver's ``MathematicalProgram`` is a reusable workspace.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from slung_drake.control.adaptation import AdaptationRule
from slung_drake.control.allocation import MotorEnvelope
from slung_drake.control.nmpc import SlungLoadOcp, make_solver
from slung_drake.control.nmpc.integrators import IntegrationError
from slung_drake.control.nmpc.result import (
    STATUS_BACKUP,
    STATUS_ITERATION_LIMIT,
    STATUS_NUMERICAL_ERROR,
    STATUS_OK,
    STATUS_TIME_LIMIT,
    SolveResult,
)
from slung_drake.control.offset_free import target_correction
from slung_drake.control.planning.reference import CORRIDOR_NODE_SIZE, CORRIDOR_ROWS
from slung_drake.control.reference import PreviewGrid
from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, PredictionState
from slung_drake.params import (
    ControlConstraints,
    CostWeights,
    EnvironmentParams,
    LoadParams,
    NmpcSettings,
    VehicleParams,
)
from slung_drake.physics.dynamics import NUM_DISTURBANCES, PredictionModel
from slung_drake.physics.rotor import RotorModel
from slung_drake.systems.lqr import design_lqr, lqr_command

__all__ = ["NmpcController", "reserved_thrust_bound", "discrete_slice"]

# Discrete-state layout (offsets of the scalar entries; the plan follows them).
_U, _SOLVE_TIME, _STATUS, _ITERATIONS, _FAILURES, _PLAN_TIME, _HAS_PLAN = 0, 3, 4, 5, 6, 7, 8
_SUBOPTIMAL, _ACCEPTED, _RECOVERING, _SHADOW = 9, 10, 11, 12
_PLAN = 13
#: A recovering RTI's iterate is flown again once its last Gauss-Newton step's largest component
#: is below this (SI units: the thrust's newtons dominate; 0.5 N is 1 % of the hover thrust).
RECOVERY_STEP = 0.5
_LIMITED = (STATUS_ITERATION_LIMIT, STATUS_TIME_LIMIT)
#: the solvers that carry the corridor rows (the Gauss-Newton QPs, dense and sparse)
CORRIDOR_SOLVERS = ("rti", "sqp")


def discrete_slice(group: int, start: int, size: int):
    """An output calc copying entries ``start .. start + size`` of discrete-state group
    ``group``: a block whose commands and diagnostics live in one group (the NMPCs') declares
    each output port as a slice of it."""
    def calc(context: Context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(group).value()[start:start + size])
    return calc


def reserved_thrust_bound(vehicle: VehicleParams, env: EnvironmentParams,
                          settings: NmpcSettings, hover_thrust: float) -> float:
    """The NMPC's strongest planned thrust [N] (negative): room left for attitude control.

    Table 1's -1.6 M g is all four rotors at full speed, which leaves no torque at all. The
    plan stops where each of roll and pitch still has ``settings.torque_reserve`` [N m] with
    the thrust kept (:meth:`MotorEnvelope.thrust_with_reserve`), except that the reserve may
    take at most ``settings.reserve_share`` of the thrust margin between the vehicle's hover
    thrust ``hover_thrust`` [N] (negative: ``-(M + m) g`` with a load, a team vehicle's share
    of the payload in a team) and the motors' full thrust, so a heavily loaded vehicle can
    still plan above hover.
    """
    envelope = MotorEnvelope(RotorModel.from_params(vehicle, env), vehicle.min_rotor_speed,
                             vehicle.max_rotor_speed)
    strongest = envelope.thrust_range[0]
    floor = hover_thrust + (1.0 - settings.reserve_share) * (strongest - hover_thrust)
    return min(envelope.thrust_with_reserve(settings.torque_reserve), floor)


class NmpcController(LeafSystem):
    """Periodic NMPC with zero-order-hold output (see module docstring).

    .. pydrake_system::

        name: NmpcController
        input_ports:
        - prediction_state
        - reference_preview
        - disturbance
        - load_modelled
        - corridor
        - load_parameters
        output_ports:
        - u
        - solve_time
        - status
        - iterations
        - failures
        - suboptimal
        - predicted_states

    ``prediction_state`` (12, prediction-model layout); ``reference_preview`` ((N + 1) * 12,
    the reference at the plan's nodes); ``disturbance`` (6) [N], only with ``offset_free``;
    ``load_parameters`` (2) [kg, m], only with ``adaptation``.
    ``u`` (3) [rad/s, rad/s, N]; ``solve_time`` [s],
    ``status``, ``iterations``, ``failures``, ``suboptimal`` (1 each);
    ``predicted_states`` ((N + 1) * 12).
    """

    def __init__(self, vehicle: VehicleParams, load: LoadParams, env: EnvironmentParams,
                 settings: NmpcSettings, weights: CostWeights | None = None,
                 constraints: ControlConstraints | None = None,
                 offset_free: bool = False, adaptation: AdaptationRule | None = None,
                 corridor: bool = False) -> None:
        super().__init__()
        if not isinstance(settings, NmpcSettings):
            raise TypeError(f"settings must be NmpcSettings, got {type(settings).__name__}")
        if corridor and settings.solver not in CORRIDOR_SOLVERS:
            raise ValueError(f"NMPC corridor (a plan reference): solver {settings.solver!r} "
                             f"does not carry its rows; allowed: "
                             f"{', '.join(CORRIDOR_SOLVERS)} (or [nmpc] corridor = false)")
        self.settings = settings
        #: where the ``"reference_preview"`` input samples the reference: the plan's N + 1 nodes
        self.preview = PreviewGrid(settings.step, settings.horizon + 1)
        self.model = PredictionModel.from_params(vehicle, load, env)
        self.weights = weights or CostWeights()
        self.constraints = constraints or ControlConstraints.for_vehicle(vehicle, env)
        self._vehicle, self._load, self._env = vehicle, load, env
        self.planning_constraints = dataclasses.replace(
            self.constraints, thrust_min=self._planned_thrust_min(load))
        self.ocp = SlungLoadOcp.from_settings(self.model, self.weights, self.planning_constraints,
                                              settings)
        if corridor:
            self.ocp.enable_corridor(*CORRIDOR_ROWS)
        self.solver = make_solver(self.ocp, settings)
        #: the backup law, flown while the load is outside the prediction model and until the
        #: RTI has converged again (module docstring)
        self.backup = design_lqr(vehicle, load, env, self.weights)
        N = settings.horizon
        self._nX = (N + 1) * NUM_PREDICTION_STATES
        self._nU = N * NUM_INPUTS

        initial = np.zeros(_PLAN + self._nX + self._nU)
        initial[_U:_U + NUM_INPUTS] = self._fallback_input()
        initial[_PLAN_TIME] = math.nan
        self._group = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(settings.control_period, 0.0, self._update)

        self._state = self.DeclareVectorInputPort(PredictionState.PORT, NUM_PREDICTION_STATES)
        self._preview = self.DeclareVectorInputPort("reference_preview", self.preview.size)
        self._disturbance = (self.DeclareVectorInputPort("disturbance", NUM_DISTURBANCES)
                             if offset_free else None)
        self._modelled = self.DeclareVectorInputPort("load_modelled", 1)
        self._corridor = (self.DeclareVectorInputPort(
            "corridor", self.preview.count * CORRIDOR_NODE_SIZE) if corridor else None)
        #: how the identified load is taken up (None: the belief, fixed)
        self.adaptation = adaptation
        if adaptation is not None:
            self._parameters = self.DeclareVectorInputPort("load_parameters", 2)
            # adopted m [kg], l [m], when they were adopted [s], redesign count
            self._adopted = self.DeclareDiscreteState(
                [self.model.load_mass, self.model.cable_length, -math.inf, 0.0])
            self._designs = {self._key(self.model): (self.planning_constraints.thrust_min,
                                                     self.ocp.P)}
        ticket = {self.discrete_state_ticket(self._group)}
        for name, start, size in (("u", _U, NUM_INPUTS), ("solve_time", _SOLVE_TIME, 1),
                                  ("status", _STATUS, 1), ("iterations", _ITERATIONS, 1),
                                  ("failures", _FAILURES, 1), ("suboptimal", _SUBOPTIMAL, 1),
                                  ("predicted_states", _PLAN, self._nX)):
            self.DeclareVectorOutputPort(name, size,
                                         discrete_slice(self._group, start, size), ticket)

    def _planned_thrust_min(self, load: LoadParams) -> float:
        """The strongest thrust [N] the plan may use with ``load``: Table 1's bound or the
        torque reserve's (:func:`reserved_thrust_bound`), whichever is weaker."""
        return max(self.constraints.thrust_min,
                   reserved_thrust_bound(self._vehicle, self._env, self.settings,
                                         -(self._vehicle.mass + load.mass) * self._env.gravity))

    @staticmethod
    def _key(model: PredictionModel) -> tuple[float, float]:
        return (model.load_mass, model.cable_length)

    def _use_load(self, load_mass: float, cable_length: float) -> None:
        """Point the OCP workspace at the prediction model of this load (a no-op when it
        already is); the planned-thrust bound and terminal weight are memoised by value."""
        if (load_mass, cable_length) == self._key(self.model):
            return
        load = dataclasses.replace(self._load, mass=load_mass, cable_length=cable_length)
        model = PredictionModel.from_params(self._vehicle, load, self._env)
        design = self._designs.get(self._key(model))
        if design is None:
            thrust_min = self._planned_thrust_min(load)
            self.ocp.set_model(model, thrust_min)
            try:
                P = (self.ocp.riccati_terminal_weight()
                     if self.settings.terminal_cost == "riccati" else self.ocp.P)
            except ValueError:  # back to the model in use, then tell the caller
                self.ocp.set_model(self.model, *self._designs[self._key(self.model)])
                raise
            design = self._designs[self._key(model)] = (thrust_min, P)
        self.ocp.set_model(model, *design)
        self.model = model

    def _adapt(self, context: Context, discrete_state: DiscreteValues) -> bool:
        """Adopt the identified load if :attr:`adaptation` says so, then predict with the
        adopted one (the workspace may have been left at another context's); whether it
        was adopted now."""
        adopted = context.get_discrete_state(self._adopted).value().copy()
        estimate = self._parameters.Eval(context)
        t = context.get_time()
        adopting = self.adaptation.should_adopt(adopted[:2], estimate, t - adopted[2])
        if adopting:
            try:
                self._use_load(float(estimate[0]), float(estimate[1]))
                adopted[:] = estimate[0], estimate[1], t, adopted[3] + 1.0
            except ValueError:  # no Riccati solution for this load: keep the adopted one
                adopting = False
            discrete_state.set_value(self._adopted, adopted)
        self._use_load(float(adopted[0]), float(adopted[1]))
        return adopting

    def backup_input(self, x: np.ndarray, reference: np.ndarray,
                      disturbance: np.ndarray | None) -> np.ndarray:
        """The backup law's command (3,) at state x and reference (12,), inside Table 1."""
        return np.clip(lqr_command(self.backup.K, self.backup.u_hover, self.backup.model, x,
                                   reference, disturbance), self.ocp.u_lb, self.ocp.u_ub)

    def _backup_guess(self, x: np.ndarray, reference: np.ndarray,
                      disturbance: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """States (N+1, 12) and inputs (N, 3) of the backup law flown on the prediction model
        from x along the reference (N+1, 12): a cold start the first QP can improve on, where
        hover inputs from a swinging state leave the sphere (measured: an RTI restarted from
        them after a load's toss commanded the rate bounds, alternately, until the vehicle
        fell). Hover inputs if the prediction model cannot fly even that."""
        X = np.empty((self.settings.horizon + 1, NUM_PREDICTION_STATES))
        U = np.empty((self.settings.horizon, NUM_INPUTS))
        X[0] = x
        try:
            with np.errstate(all="raise"):  # a prediction that leaves the sphere overflows
                for k in range(self.settings.horizon):
                    U[k] = self.backup_input(X[k], reference[k], disturbance)
                    X[k + 1] = self.ocp.integrator.integrate(X[k:k + 1], U[k:k + 1])[0]
        except (IntegrationError, ArithmeticError, ValueError):  # FloatingPointError too
            return self.ocp.initial_guess(x)
        if not np.all(np.isfinite(X)):
            return self.ocp.initial_guess(x)
        return X, U

    def _fallback_input(self) -> np.ndarray:
        """Hover thrust of the model in use, inside Table 1."""
        return np.clip(self.model.hover_input(), self.ocp.u_lb, self.ocp.u_ub)

    def _feasible(self, result: SolveResult, x: np.ndarray) -> bool:
        """Whether an unconverged (iteration- or time-limited) plan is still safe to fly:
        it starts at the measured state, meets the bounds and the sphere constraints to the
        constraint tolerance, and its shooting defects are below ``usable_defect``. (The
        caller also requires it to cost no more than the guess the solver started from.)"""
        if not (np.all(np.isfinite(result.X)) and np.all(np.isfinite(result.U))):
            return False
        v = self.ocp.violations(result.X, result.U, x)
        tol = self.settings.constraint_tolerance
        return (v["defects"] <= self.settings.usable_defect and v["initial"] <= tol
                and v["state_bounds"] <= tol and v["input_bounds"] <= tol and v["swing"] <= tol
                and v.get("corridor", 0.0) <= tol)

    # Plan bookkeeping --------------------------------------------------------------------
    def _plan(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        X = d[_PLAN:_PLAN + self._nX].reshape(-1, NUM_PREDICTION_STATES)
        U = d[_PLAN + self._nX:].reshape(-1, NUM_INPUTS)
        return X, U

    def _solve(self, x: np.ndarray, Xref: np.ndarray, X0: np.ndarray, U0: np.ndarray,
               u_prev: np.ndarray) -> SolveResult:
        try:
            return self.solver.solve(x, Xref, X0, U0, u_prev)
        except (RuntimeError, ValueError, ArithmeticError, np.linalg.LinAlgError,
                IntegrationError) as exc:
            return SolveResult(X0, U0, STATUS_NUMERICAL_ERROR, 0, f"{type(exc).__name__}: {exc}")

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        t = context.get_time()
        adopted = self.adaptation is not None and self._adapt(context, discrete_state)
        x = self._state.Eval(context)
        Xref = self._preview.Eval(context).reshape(self.preview.count, NUM_PREDICTION_STATES)
        raw_reference = Xref.copy()  # the backup law corrects it for the disturbance itself
        disturbance = None
        if self._disturbance is not None:
            disturbance = self._disturbance.Eval(context)
            self.ocp.set_disturbance(disturbance)
            Xref = Xref + target_correction(self.model, disturbance)[0]
        if self._corridor is not None:  # nodes 1..N of the preview grid
            rows = self._corridor.Eval(context).reshape(self.preview.count, -1, 4)[1:]
            self.ocp.set_corridor(rows[:, :, :3], rows[:, :, 3])
        d = context.get_discrete_state(self._group).value().copy()
        has_plan = d[_HAS_PLAN] > 0.5
        if has_plan:
            shift = int(math.floor((t - d[_PLAN_TIME]) / self.settings.step + 1e-9))
            has_plan = shift < self.settings.horizon  # an exhausted plan is no plan
        if has_plan:
            X_shift, U_shift = self.ocp.shift(*self._plan(d), shift)
        if self._modelled.HasValue(context) and self._modelled.Eval(context)[0] < 0.5:
            # The load is where the prediction model cannot hold it (slack, over the top):
            # no plan means anything there; the backup law flies (module docstring).
            d[_U:_U + NUM_INPUTS] = self.backup_input(x, raw_reference[0], disturbance)
            d[_SOLVE_TIME], d[_STATUS], d[_ITERATIONS] = 0.0, STATUS_BACKUP, 0
            d[_HAS_PLAN] = 1.0 if has_plan else 0.0
            d[_ACCEPTED], d[_RECOVERING], d[_SHADOW] = 0.0, 1.0, 0.0
            discrete_state.set_value(self._group, d)
            return
        recovering = d[_RECOVERING] > 0.5
        # Warm start from the shifted plan after a good step; after a failed one, restart cold
        # from the measured state (re-linearising along the plan that just failed tends to fail
        # again). Recovering from the backup law: from the last unflown iterate, or the backup
        # law's own flight (one RTI step from hover inputs overshoots there: measured, rate
        # commands at their bounds in turn).
        if recovering:
            X0, U0 = (X_shift, U_shift) if has_plan and d[_SHADOW] > 0.5 else (
                self._backup_guess(x, raw_reference, disturbance))
        elif has_plan and d[_ACCEPTED] > 0.5:
            X0, U0 = X_shift, U_shift
            if adopted:  # the plan's states were the old model's: roll its inputs out anew
                X0 = self.ocp.rollout(x, U0)
        else:
            X0, U0 = self.ocp.initial_guess(x)
        start = time.perf_counter()
        u_prev = d[_U:_U + NUM_INPUTS].copy()
        result = self._solve(x, Xref, X0, U0, u_prev)
        elapsed = time.perf_counter() - start
        status = result.status
        if status == STATUS_OK and elapsed > self.settings.time_budget:
            status = STATUS_TIME_LIMIT
        accepted = status == STATUS_OK or (
            status in _LIMITED and self._feasible(result, x)
            and self.ocp.cost(result.X, result.U, Xref, u_prev)
            <= self.ocp.cost(X0, U0, Xref, u_prev))
        # Recovering, a plan is flown again only once the RTI has converged on it (NaN: an
        # NLP solver's solution); until then it is kept as the next step's guess.
        flown = accepted and not (recovering and result.step > RECOVERY_STEP)
        if accepted:
            d[_SUBOPTIMAL] += status != STATUS_OK and flown
            d[_PLAN_TIME], has_plan = t, True
            d[_PLAN:_PLAN + self._nX] = result.X.flatten()
            d[_PLAN + self._nX:] = result.U.flatten()
        if flown:
            # Solvers meet bounds to their tolerance (Ipopt ~1e-8 outside); the command
            # itself is kept exactly inside Table 1.
            u = np.clip(result.U[0], self.ocp.u_lb, self.ocp.u_ub)
            recovering = False
        elif recovering:
            # The backup law flies on; the plan, if any, is the next step's guess.
            d[_FAILURES] += not accepted
            u = self.backup_input(x, raw_reference[0], disturbance)
            d[_SHADOW] = 1.0 if accepted else 0.0
        else:
            # Keep the last good plan and its start time, so that its age keeps counting.
            d[_FAILURES] += 1
            u = U_shift[0] if has_plan else self._fallback_input()
        d[_U:_U + NUM_INPUTS] = u
        d[_SOLVE_TIME] = elapsed
        d[_STATUS] = status
        d[_ITERATIONS] = result.iterations
        d[_HAS_PLAN] = 1.0 if has_plan else 0.0
        d[_ACCEPTED] = 1.0 if accepted and not recovering else 0.0
        d[_RECOVERING] = 1.0 if recovering else 0.0
        discrete_state.set_value(self._group, d)
