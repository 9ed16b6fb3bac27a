"""``GeometricController``: geometric load-position control with flatness feed-forward.

K. Sreenath, T. Lee, V. Kumar, "Geometric control and differential flatness of a quadrotor
UAV with a cable-suspended load", IEEE CDC 2013, fitted to our rate-command interface: the
law is :mod:`slung_drake.control.geometric`; the derivation, the gains' analysis and what is
measured: docs/controllers.md#geometric.

Frames and units: the prediction model's (inertial z **down**, gravity ``+g e3``, thrust
``T < 0`` lifting, SI). Ports:

* input ``"prediction_state"`` (12, :class:`~slung_drake.layouts.PredictionState`);
* input ``"flat_reference"`` (18): the load position the reference asks for and its
  derivatives 1..5 (:meth:`slung_drake.control.reference.Reference.flat_output`);
* output ``"u"`` (3): (phi_dot, theta_dot [rad/s], T [N]), held between updates, the law
  run every ``gains.control_period`` seconds (first at t = 0).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from slung_drake.control.geometric import GeometricGains, geometric_demand, rate_command
from slung_drake.control.reference import FLAT_ORDER, FLAT_REFERENCE_SIZE
from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, Input, PredictionState
from slung_drake.params import ControlConstraints
from slung_drake.physics.dynamics import PredictionModel

__all__ = ["GeometricController"]


class GeometricController(LeafSystem):
    """The geometric load-position controller (module docstring).

    .. pydrake_system::

        name: GeometricController
        input_ports:
        - prediction_state
        - flat_reference
        output_ports:
        - u
    """

    def __init__(self, model: PredictionModel, constraints: ControlConstraints,
                 gains: GeometricGains = GeometricGains()) -> None:
        super().__init__()
        self.model, self.constraints, self.gains = model, constraints, gains
        self._state = self.DeclareVectorInputPort(PredictionState.PORT, NUM_PREDICTION_STATES)
        self._flat = self.DeclareVectorInputPort("flat_reference", FLAT_REFERENCE_SIZE)
        self._u = self.DeclareDiscreteState(model.hover_input())
        # the feedback's part of the desired angles at the last update, NaN before the first
        self._correction = self.DeclareDiscreteState(np.full(2, np.nan))
        self.DeclarePeriodicDiscreteUpdateEvent(gains.control_period, 0.0, self._update)
        self.DeclareStateOutputPort("u", self._u)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        x = self._state.Eval(context)
        flat = self._flat.Eval(context).reshape(FLAT_ORDER + 1, 3)
        demand = geometric_demand(self.model, self.gains, self.constraints, x, flat)
        # (phi_d, theta_d)' = the flat feed-forward + the feedback part's backward difference
        correction = demand.angles - demand.flat_angles
        last = context.get_discrete_state(self._correction).value()
        change = np.zeros(2) if np.isnan(last[0]) else correction - last
        u = np.empty(NUM_INPUTS)
        u[Input.RATES] = rate_command(self.gains, self.constraints, x, demand.angles,
                                      demand.flat_rates + change / self.gains.control_period)
        u[Input.THRUST] = demand.thrust
        discrete_state.set_value(self._u, u)
        discrete_state.set_value(self._correction, correction)
