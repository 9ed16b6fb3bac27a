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
:func:`slung_drake.offset_free.target_correction` (docs/estimation.md#offset-free-control):
the steady-state target correction that leaves no steady position offset. There is no
saturation here, on purpose: the paper's point is that the LQR ignores the limits and the
mixer has to clip what it asks for.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.controllers import LinearQuadraticRegulator
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.primitives import Linearize
from pydrake.systems.scalar_conversion import TemplateSystem

from slung_drake.dynamics import NUM_DISTURBANCES, PredictionModel
from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, PredictionState
from slung_drake.offset_free import target_correction
from slung_drake.params import CostWeights, EnvironmentParams, LoadParams, VehicleParams
from slung_drake.systems.prediction_plant import SlungLoadPredictionPlant
from slung_drake.systems.scalar_types import fp_warning_guard

__all__ = ["LqrDesign", "design_lqr", "LqrController", "LqrController_"]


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


@TemplateSystem.define("LqrController_")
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
            u_target = self.design.u_hover
            with self._fp_guard():
                if self._disturbance is not None:
                    dx, u_target = target_correction(self.design.model,
                                                     self._disturbance.Eval(context))
                    x_ref = x_ref + dx
                u = u_target - self.design.K @ (x - x_ref)
            output.SetFromVector(u)

    return Impl


LqrController = LqrController_[None]
