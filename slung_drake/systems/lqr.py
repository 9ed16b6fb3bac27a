"""``LqrController``: the paper's LQR, designed on the prediction model linearised at hover.

The gain comes from Drake: :func:`design_lqr` builds a ``SlungLoadPredictionPlant``, fixes
its input at the hover thrust, linearises it with ``Linearize`` and solves the continuous
algebraic Riccati equation with ``LinearQuadraticRegulator(A, B, Q, R)``.

Ports: inputs ``"prediction_state"`` (12, the measured state) and ``"reference"`` (12), both
in the prediction-model layout :class:`slung_drake.layouts.PredictionState`; output ``"u"``
(3, :class:`slung_drake.layouts.Input`) ``= u_hover - K (prediction_state - reference)`` with
``u_hover = (0, 0, -(M + m) g)``. Built with ``offset_free=True`` it also reads the input
``"disturbance"`` (6, forces ``(f_q, f_l)`` [N] in I on quad and load) and regulates towards
the equilibrium that disturbance asks for instead,
``u = u_s - K (prediction_state - reference - dx)`` with ``(dx, u_s)`` from
:func:`slung_drake.control.offset_free.target_correction` (docs/estimation.md#offset-free-control):
the steady-state target correction that leaves no steady position offset. There is no
saturation here, on purpose: the paper's point is that the LQR ignores the limits and the
mixer has to clip what it asks for.

:class:`AdaptiveLqrController` is the same law on the identified load
(docs/estimation.md#adaptive-control): it also reads ``"load_parameters"`` (2: m [kg], l [m])
and, when they have moved from the adopted ones by more than its
:class:`~slung_drake.control.adaptation.AdaptationRule`'s tolerance (checked once per the rule's
period, a discrete update), redesigns with :func:`design_lqr` on them: a new gain from
``LinearQuadraticRegulator`` and the hover input of the identified mass. Gain, hover input and
adopted parameters are its discrete state.
"""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass

import numpy as np
from pydrake.systems.controllers import LinearQuadraticRegulator
from pydrake.systems.framework import (
    BasicVector,
    BasicVector_,
    Context,
    DiscreteValues,
    LeafSystem,
    LeafSystem_,
)
from pydrake.systems.primitives import Linearize
from pydrake.systems.scalar_conversion import TemplateSystem

from slung_drake.control.adaptation import AdaptationRule
from slung_drake.control.offset_free import target_correction
from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, PredictionState
from slung_drake.params import CostWeights, EnvironmentParams, LoadParams, VehicleParams
from slung_drake.physics.dynamics import NUM_DISTURBANCES, PredictionModel
from slung_drake.systems.prediction_plant import SlungLoadPredictionPlant
from slung_drake.systems.scalar_types import fp_warning_guard

__all__ = ["LqrDesign", "design_lqr", "lqr_command", "LqrController", "LqrController_",
           "AdaptiveLqrController"]


@dataclass(frozen=True)
class LqrDesign:
    """An LQR gain and the operating point it was designed about."""

    K: np.ndarray        #: (3, 12) state-feedback gain
    S: np.ndarray        #: (12, 12) Riccati solution (cost-to-go x' S x)
    u_hover: np.ndarray  #: (3,) input at the operating point
    model: PredictionModel  #: the prediction model it was designed on


def design_lqr(vehicle: VehicleParams, load: LoadParams, env: EnvironmentParams,
               weights: CostWeights) -> LqrDesign:
    """Linearise the prediction plant at hover and solve the infinite-horizon LQR."""
    plant = SlungLoadPredictionPlant(vehicle, load, env)
    context = plant.CreateDefaultContext()
    context.SetContinuousState(plant.model.hover_state())
    u_hover = plant.model.hover_input()
    plant.get_input_port(0).FixValue(context, u_hover)
    linear = Linearize(plant, context)
    try:
        K, S = LinearQuadraticRegulator(linear.A(), linear.B(), weights.Q, weights.R)
    except (RuntimeError, SystemExit) as exc:
        raise ValueError(
            "LQR: the continuous Riccati equation at hover has no stabilising solution for "
            "these weights (Q leaves a mode that does not decay by itself unweighted); "
            "allowed: positive weights on the states (CostWeights.state_diag)") from exc
    return LqrDesign(K=np.asarray(K), S=np.asarray(S), u_hover=u_hover, model=plant.model)


def lqr_command(K, u_hover, model: PredictionModel | None, x, x_ref, disturbance=None):
    """The LQR law (module docstring): ``u_hover - K (x - x_ref)``, or with a disturbance
    (6,) [N] ``u_s - K (x - x_ref - dx)`` with ``(dx, u_s)`` its target correction on
    ``model`` (needed only then). Any scalar type."""
    u_target = u_hover
    if disturbance is not None:
        dx, u_target = target_correction(model, disturbance)
        x_ref = x_ref + dx
    return u_target - K @ (x - x_ref)


# The scope given: without it pydrake finds the module with inspect.stack(), which reads the
# source of every frame on the stack (measured: about 0.4 s per template at import).
@TemplateSystem.define("LqrController_", scope=sys.modules[__name__])
def LqrController_(T):

    class Impl(LeafSystem_[T]):
        """``u = u_hover - K (prediction_state - reference)`` (see module docstring).

        .. pydrake_system::

            name: LqrController
            input_ports:
            - prediction_state
            - reference
            - disturbance
            output_ports:
            - u
        """

        def _construct(self, design: LqrDesign, offset_free: bool = False,
                       converter=None) -> None:
            LeafSystem_[T].__init__(self, converter=converter)
            if design.K.shape != (NUM_INPUTS, NUM_PREDICTION_STATES):
                raise ValueError(f"LQR gain must be {NUM_INPUTS}x{NUM_PREDICTION_STATES}, "
                                 f"got {design.K.shape}")
            self.design = design
            self._fp_guard = fp_warning_guard(T)
            self._state = self.DeclareVectorInputPort(PredictionState.PORT, NUM_PREDICTION_STATES)
            self._reference = self.DeclareVectorInputPort("reference", NUM_PREDICTION_STATES)
            self.offset_free = offset_free
            self._disturbance = (self.DeclareVectorInputPort("disturbance", NUM_DISTURBANCES)
                                 if offset_free else None)
            inputs = [self._state, self._reference] + (
                [self._disturbance] if offset_free else [])
            self.DeclareVectorOutputPort("u", NUM_INPUTS, self._calc_u,
                                         {port.ticket() for port in inputs})

        def _construct_copy(self, other, converter=None) -> None:
            Impl._construct(self, other.design, other.offset_free, converter=converter)

        def _calc_u(self, context, output: BasicVector_[T]) -> None:
            x = self._state.Eval(context)
            x_ref = self._reference.Eval(context)
            disturbance = (None if self._disturbance is None
                           else self._disturbance.Eval(context))
            with self._fp_guard():
                u = lqr_command(self.design.K, self.design.u_hover, self.design.model, x,
                                x_ref, disturbance)
            output.SetFromVector(u)

    return Impl


LqrController = LqrController_[None]

# AdaptiveLqrController's discrete state: adopted m, l, when adopted, redesigns, u_hover, K.
_M, _L, _SINCE, _REDESIGNS, _U_HOVER = 0, 1, 2, 3, 4
_K = _U_HOVER + NUM_INPUTS


class AdaptiveLqrController(LeafSystem):
    """:class:`LqrController` redesigned on the identified load (module docstring).

    .. pydrake_system::

        name: AdaptiveLqrController
        input_ports:
        - prediction_state
        - reference
        - disturbance
        - load_parameters
        output_ports:
        - u
        - redesigns

    ``disturbance`` only with ``offset_free``; ``redesigns`` (1): gains designed since the
    start (the belief's not counted).
    """

    def __init__(self, vehicle: VehicleParams, load: LoadParams, env: EnvironmentParams,
                 weights: CostWeights, adaptation: AdaptationRule,
                 offset_free: bool = False) -> None:
        super().__init__()
        self._vehicle, self._load, self._env, self.weights = vehicle, load, env, weights
        self.adaptation, self.offset_free = adaptation, offset_free
        #: the design on the believed load (the controller's start)
        self.design = design_lqr(vehicle, load, env, weights)
        initial = np.concatenate([[load.mass, load.cable_length, -np.inf, 0.0],
                                  self.design.u_hover, self.design.K.reshape(-1)])
        self._group = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(adaptation.period, 0.0, self._adapt)
        self._state = self.DeclareVectorInputPort(PredictionState.PORT, NUM_PREDICTION_STATES)
        self._reference = self.DeclareVectorInputPort("reference", NUM_PREDICTION_STATES)
        self._disturbance = (self.DeclareVectorInputPort("disturbance", NUM_DISTURBANCES)
                             if offset_free else None)
        self._parameters = self.DeclareVectorInputPort("load_parameters", 2)
        inputs = [self._state, self._reference] + (
            [self._disturbance] if offset_free else [])
        self.DeclareVectorOutputPort(
            "u", NUM_INPUTS, self._calc_u,
            {p.ticket() for p in inputs} | {self.discrete_state_ticket(self._group)})
        self.DeclareVectorOutputPort(
            "redesigns", 1, lambda context, output: output.SetFromVector(
                context.get_discrete_state(self._group).value()[_REDESIGNS:_REDESIGNS + 1]),
            {self.discrete_state_ticket(self._group)})

    def _adapt(self, context: Context, discrete_state: DiscreteValues) -> None:
        d = context.get_discrete_state(self._group).value().copy()
        estimate = self._parameters.Eval(context)
        t = context.get_time()
        if not self.adaptation.should_adopt(d[[_M, _L]], estimate, t - d[_SINCE]):
            return
        load = dataclasses.replace(self._load, mass=float(estimate[0]),
                                   cable_length=float(estimate[1]))
        try:
            design = design_lqr(self._vehicle, load, self._env, self.weights)
        except ValueError:  # no stabilising solution for this load: keep the gain flown
            return
        d[_M], d[_L], d[_SINCE], d[_REDESIGNS] = load.mass, load.cable_length, t, d[_REDESIGNS] + 1
        d[_U_HOVER:_K] = design.u_hover
        d[_K:] = design.K.reshape(-1)
        discrete_state.set_value(self._group, d)

    def _calc_u(self, context: Context, output: BasicVector) -> None:
        d = context.get_discrete_state(self._group).value()
        disturbance = model = None
        if self._disturbance is not None:  # the target correction needs the adopted model
            disturbance = self._disturbance.Eval(context)
            model = dataclasses.replace(self.design.model, load_mass=d[_M], cable_length=d[_L])
        output.SetFromVector(lqr_command(
            d[_K:].reshape(NUM_INPUTS, NUM_PREDICTION_STATES), d[_U_HOVER:_K], model,
            self._state.Eval(context), self._reference.Eval(context), disturbance))
