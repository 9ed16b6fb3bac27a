"""``GeometricController``: geometric load-position control with flatness feed-forward.

K. Sreenath, T. Lee, V. Kumar, "Geometric control and differential flatness of a quadrotor
UAV with a cable-suspended load", IEEE CDC 2013, fitted to our rate-command interface; the
derivation, the gains' analysis and what is measured: docs/controllers.md#geometric.

Frames and units: the prediction model's (inertial z **down**, gravity ``+g e3``, thrust
``T < 0`` lifting, SI). Ports:

* input ``"prediction_state"`` (12, :class:`~slung_drake.layouts.PredictionState`);
* input ``"flat_reference"`` (18): the load position the reference asks for and its
  derivatives 1..5 (:meth:`slung_drake.reference.Reference.flat_output`);
* output ``"u"`` (3): (phi_dot, theta_dot [rad/s], T [N]), held between updates.

Every ``gains.control_period`` seconds (first at t = 0) the law runs as a cascade, each loop
the paper's with its feed-forward from the flat map (:func:`slung_drake.flatness.flat_point`)
of the reference:

1. load position: ``a_c = p_L'' - k_x e_x - k_v e_v`` (errors of the load's position and
   velocity against the flat output; diagonal gains, horizontal and vertical apart); the
   cable direction it needs,
   ``q_c = (g e3 - a_c) / |g e3 - a_c|``; the tension that gives it along the present cable
   ``q`` is ``m (g e3 - a_c) . q`` (the paper's ``(A . q) q``);
2. cable direction on the sphere: ``q'' = q_d'' - k_q (q - q_c) - k_w (q' - q_d')``; the
   prediction model's ``l q'' = -(I - q q^T) F / M - l |q'|^2 q`` gives the thrust force's part
   across the cable, its tension equation the part along it:
   ``F = (M l |q'|^2 - (M + m) (g e3 - a_c) . q) q - M l (I - q q^T) q''``;
3. attitude: the paper commands moments from the attitude error on SO(3); our attitude loop
   (docs/attitude_loop.md) takes rates, so the rate command is the attitude error's kinematic
   part, ``(phi_dot, theta_dot) = (phi_d', theta_d') + k_R ((phi_d, theta_d) - (phi, theta))``
   with ``(phi_d, theta_d)`` the direction of ``F`` (yaw 0) and ``(phi_d', theta_d')`` the
   flat feed-forward; the thrust is ``T = F . R e3`` (the paper's ``f = F . R e3``).

With zero errors the law returns the flat map's input exactly. Table 1, as far as a law
without constraints can honour it: the thrust is clipped to ``[thrust_min, thrust_max]``, the
desired tilt to ``gains.tilt_max`` (and Table 1's angle bounds), the rates to Table 1's rate
bounds. The sphere bound on the load is not enforced (nothing here predicts it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from slung_drake.dynamics import PredictionModel, load_offset, thrust_direction
from slung_drake.flatness import flat_point
from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, Input, PredictionState
from slung_drake.params import ControlConstraints
from slung_drake.reference import FLAT_ORDER, FLAT_REFERENCE_SIZE

__all__ = ["GeometricGains", "GeometricController", "geometric_command", "geometric_controller"]


@dataclass(frozen=True)
class GeometricGains:
    """The cascade's gains (docs/controllers.md#gains): each loop a factor of about 3 slower
    than the one inside it, from the attitude loop's 20 rad/s (docs/attitude_loop.md)."""

    attitude_rate: float = 6.0      #: k_R [1/s]: attitude error to rate command
    cable_frequency: float = 2.5    #: w_q [rad/s] of the cable-direction loop
    cable_damping: float = 0.7      #: its damping ratio
    load_frequency: float = 0.5     #: w_x [rad/s] of the load-position loop, horizontally
    load_damping: float = 0.7       #: its damping ratio
    #: w_z [rad/s] of the load-position loop vertically: through the thrust alone (no tilt
    #: in the path), so it needs no separation from the cable and attitude loops
    vertical_frequency: float = 2.0
    vertical_damping: float = 0.8   #: its damping ratio
    tilt_max: float = 0.6           #: largest commanded roll or pitch [rad]
    control_period: float = 0.01    #: update period [s] (100 Hz, a flight computer's outer loop)


def geometric_command(model: PredictionModel, gains: GeometricGains,
                      constraints: ControlConstraints, x: np.ndarray,
                      flat: np.ndarray) -> np.ndarray:
    """The command (3,) of the law (module docstring) at the measured state ``x`` (12,) for
    the flat reference ``flat`` (6, 3)."""
    P = PredictionState
    M, m, l, g = model.quad_mass, model.load_mass, model.cable_length, model.gravity
    rho, rho_dot = (np.array(v) for v in load_offset(x[P.R], x[P.S], x[P.R_DOT], x[P.S_DOT], l))
    e_x = x[P.POSITION] + rho - flat[0]
    e_v = x[P.VELOCITY] + rho_dot - flat[1]
    w_q = gains.cable_frequency
    w = np.array([gains.load_frequency, gains.load_frequency, gains.vertical_frequency])
    zeta = np.array([gains.load_damping, gains.load_damping, gains.vertical_damping])
    a_c = flat[2] - w**2 * e_x - 2.0 * zeta * w * e_v
    lift = np.array([0.0, 0.0, g]) - a_c
    pull = math.sqrt(lift @ lift)  # tension per load mass [m/s^2]
    target = flat_point(model, flat)
    q_d, q_d_dot, q_d_ddot = target.cable
    q, q_dot = rho / l, rho_dot / l
    q_ddot = (q_d_ddot - w_q**2 * (q - lift / pull)
              - 2.0 * gains.cable_damping * w_q * (q_dot - q_d_dot))
    force = ((M * l * (q_dot @ q_dot) - (M + m) * (lift @ q)) * q
             - M * l * (q_ddot - (q @ q_ddot) * q))
    magnitude = math.sqrt(force @ force)
    tilt = (min(gains.tilt_max, constraints.roll_max), min(gains.tilt_max, constraints.pitch_max))
    desired = (np.clip(math.asin(force[1] / magnitude), -tilt[0], tilt[0]),
               np.clip(math.atan2(-force[0], -force[2]), -tilt[1], tilt[1]))
    rate_max = (constraints.roll_rate_max, constraints.pitch_rate_max)
    u = np.empty(NUM_INPUTS)
    for k, (index, angle) in enumerate(((Input.PHI_DOT, P.PHI), (Input.THETA_DOT, P.THETA))):
        rate = target.input[index] + gains.attitude_rate * (desired[k] - x[angle])
        u[index] = np.clip(rate, -rate_max[k], rate_max[k])
    u[Input.THRUST] = np.clip(force @ np.array(thrust_direction(x[P.PHI], x[P.THETA])),
                              constraints.thrust_min, constraints.thrust_max)
    return u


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
        self.DeclarePeriodicDiscreteUpdateEvent(gains.control_period, 0.0, self._update)
        self.DeclareStateOutputPort("u", self._u)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        flat = self._flat.Eval(context).reshape(FLAT_ORDER + 1, 3)
        discrete_state.set_value(self._u, geometric_command(
            self.model, self.gains, self.constraints, self._state.Eval(context), flat))


def geometric_controller(scenario) -> GeometricController:
    """The controller for a :class:`~slung_drake.scenario.Scenario`: designed on the load
    it believes in, bounded by its Table 1."""
    model = PredictionModel.from_params(scenario.vehicle, scenario.believed_load,
                                        scenario.environment)
    return GeometricController(model, scenario.constraints)
