"""``SlungLoadPredictionPlant``: the controllers' 12-state model as a Drake system.

Continuous state, in the prediction-model layout :class:`slung_drake.layouts.PredictionState`
``(x, y, z, vx, vy, vz, phi, theta, r, s, r_dot, s_dot)`` (inertial frame, z down, SI units);
input port ``"u"`` = (phi_dot [rad/s], theta_dot [rad/s], T [N], negative = up); output ports
``"prediction_state"`` (12, the state) and ``"cable_tension"`` (1, N). The equations are
:class:`slung_drake.physics.dynamics.PredictionModel`'s.

The system is scalar-convertible (float, AutoDiffXd, Expression), so Drake's ``Linearize``,
``LinearQuadraticRegulator`` and ``System.ToAutoDiffXd()`` work on it. Use
``SlungLoadPredictionPlant`` (the float instantiation) or ``SlungLoadPredictionPlant_[T]``.
Non-float evaluations run under :func:`~slung_drake.systems.scalar_types.fp_warning_guard`.
"""

from __future__ import annotations

import sys

import numpy as np
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, PredictionState
from slung_drake.params import EnvironmentParams, LoadParams, VehicleParams
from slung_drake.physics.dynamics import PredictionModel
from slung_drake.systems.scalar_types import fp_warning_guard

__all__ = ["SlungLoadPredictionPlant", "SlungLoadPredictionPlant_"]


# The scope given: without it pydrake finds the module with inspect.stack(), which reads the
# source of every frame on the stack (measured: about 0.4 s per template at import).
@TemplateSystem.define("SlungLoadPredictionPlant_", scope=sys.modules[__name__])
def SlungLoadPredictionPlant_(T):

    class Impl(LeafSystem_[T]):
        """The coupled quad + slung-load prediction model (see module docstring).

        .. pydrake_system::

            name: SlungLoadPredictionPlant
            input_ports:
            - u
            output_ports:
            - prediction_state
            - cable_tension

        ``u`` (3): phi_dot, theta_dot [rad/s], T [N] (negative = up); ``prediction_state``
        (12, prediction-model layout); ``cable_tension`` (1) [N].
        """

        def _construct(self, vehicle: VehicleParams | None = None, load: LoadParams | None = None,
                       env: EnvironmentParams | None = None, converter=None) -> None:
            LeafSystem_[T].__init__(self, converter=converter)
            self.vehicle = vehicle or VehicleParams()
            self.load = load or LoadParams()
            self.env = env or EnvironmentParams()
            self.model = PredictionModel.from_params(self.vehicle, self.load, self.env)
            self._fp_guard = fp_warning_guard(T)
            self.DeclareContinuousState(NUM_PREDICTION_STATES)
            self.DeclareVectorInputPort("u", NUM_INPUTS)
            self.DeclareVectorOutputPort(PredictionState.PORT, NUM_PREDICTION_STATES,
                                         self._calc_state, {self.all_state_ticket()})
            self.DeclareVectorOutputPort("cable_tension", 1, self._calc_tension)

        def _construct_copy(self, other, converter=None) -> None:
            Impl._construct(self, other.vehicle, other.load, other.env, converter=converter)

        def _state(self, context) -> np.ndarray:
            return context.get_continuous_state_vector().CopyToVector()

        def DoCalcTimeDerivatives(self, context, derivatives) -> None:
            u = self.get_input_port(0).Eval(context)
            with self._fp_guard():
                xdot = self.model.derivatives(self._state(context), u)
            derivatives.get_mutable_vector().SetFromVector(xdot)

        def _calc_state(self, context, output: BasicVector_[T]) -> None:
            output.SetFromVector(self._state(context))

        def _calc_tension(self, context, output: BasicVector_[T]) -> None:
            u = self.get_input_port(0).Eval(context)
            with self._fp_guard():
                output.SetAtIndex(0, self.model.tension(self._state(context), u))

    return Impl


SlungLoadPredictionPlant = SlungLoadPredictionPlant_[None]
