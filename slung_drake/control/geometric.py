"""Geometric load-position control with flatness feed-forward: the law, free of Drake systems.

K. Sreenath, T. Lee, V. Kumar, "Geometric control and differential flatness of a quadrotor
UAV with a cable-suspended load", IEEE CDC 2013, fitted to our rate-command interface; the
derivation, the gains' analysis and what is measured: docs/controllers.md#geometric.

Frames and units: the prediction model's (inertial z **down**, gravity ``+g e3``, thrust
``T < 0`` lifting, SI). The block that runs it is
:class:`slung_drake.systems.geometric.GeometricController`; a team's vehicles reuse its last
two steps (:func:`force_command`, :func:`rate_command`; :mod:`slung_drake.control.team`).

Every ``gains.control_period`` seconds (first at t = 0) the law runs as a cascade, each loop
the paper's with its feed-forward from the flat map
(:func:`slung_drake.control.flatness.flat_point`)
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
   with ``(phi_d, theta_d)`` the direction of ``F`` (yaw 0) and ``(phi_d', theta_d')`` its
   rate: the flat feed-forward plus the backward difference over one update of the feedback's
   part ``(phi_d, theta_d) - (phi_flat, theta_flat)`` (Lee's commanded angular velocity
   from the derivative of the commanded attitude); the thrust is ``T = F . R e3`` (the
   paper's ``f = F . R e3``).

With zero errors the law returns the flat map's input exactly. Table 1, as far as a law
without constraints can honour it: the thrust is clipped to ``[thrust_min, thrust_max]``, the
desired tilt to ``gains.tilt_max`` (and Table 1's angle bounds), the rates to Table 1's rate
bounds. The sphere bound on the load is not enforced (nothing here predicts it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slung_drake.control.flatness import flat_point
from slung_drake.control.reference import FLAT_ORDER
from slung_drake.layouts import Input, PredictionState
from slung_drake.params import ControlConstraints
from slung_drake.physics.dynamics import PredictionModel, load_offset, thrust_direction

__all__ = ["GeometricGains", "GeometricDemand", "geometric_demand", "force_command",
           "rate_command", "closed_loop_poles"]


@dataclass(frozen=True)
class GeometricGains:
    """The cascade's gains (docs/controllers.md#gains): each loop a factor of about 3 slower
    than the one inside it, from the attitude loop's 20 rad/s (docs/attitude_loop.md)."""

    attitude_rate: float = 2.0      #: k_R [1/s]: attitude error to rate command
    cable_frequency: float = 3.5    #: w_q [rad/s] of the cable-direction loop
    cable_damping: float = 0.7      #: its damping ratio
    load_frequency: float = 0.8     #: w_x [rad/s] of the load-position loop, horizontally
    load_damping: float = 0.7       #: its damping ratio
    #: w_z [rad/s] of the load-position loop vertically: through the thrust alone (no tilt
    #: in the path), so it needs no separation from the cable and attitude loops
    vertical_frequency: float = 2.0
    vertical_damping: float = 0.8   #: its damping ratio
    tilt_max: float = 0.6           #: largest commanded roll or pitch [rad]
    control_period: float = 0.01    #: update period [s] (100 Hz, a flight computer's outer loop)


@dataclass(frozen=True)
class GeometricDemand:
    """What the law asks for at one instant, before the rate command (module docstring)."""

    angles: np.ndarray       #: (phi_d, theta_d) [rad], the direction of F, tilt-limited
    flat_angles: np.ndarray  #: the flat map's (phi, theta) of the reference [rad]
    flat_rates: np.ndarray   #: the flat map's (phi', theta') [rad/s]
    thrust: float            #: T = F . R e3 [N], clipped to Table 1


def geometric_demand(model: PredictionModel, gains: GeometricGains,
                     constraints: ControlConstraints, x: np.ndarray,
                     flat: np.ndarray) -> GeometricDemand:
    """Steps 1-3 of the law (module docstring) at the measured state ``x`` (12,) for the flat
    reference ``flat`` (6, 3)."""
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
    target = flat_point(model, flat)
    q_d, q_d_dot, q_d_ddot = target.cable
    q, q_dot = rho / l, rho_dot / l
    q_ddot = (q_d_ddot - w_q**2 * (q - lift / math.sqrt(lift @ lift))
              - 2.0 * gains.cable_damping * w_q * (q_dot - q_d_dot))
    force = ((M * l * (q_dot @ q_dot) - (M + m) * (lift @ q)) * q
             - M * l * (q_ddot - (q @ q_ddot) * q))
    angles, thrust = force_command(force, x[P.PHI], x[P.THETA], gains.tilt_max, constraints)
    return GeometricDemand(angles=angles, flat_angles=target.state[[P.PHI, P.THETA]],
                           flat_rates=target.input[Input.RATES], thrust=thrust)


def force_command(force: np.ndarray, phi: float, theta: float, tilt_max: float,
                  constraints: ControlConstraints) -> tuple[np.ndarray, float]:
    """The desired attitude and the thrust for a desired thrust force ``force`` (3, in I [N])
    at the present roll ``phi`` and pitch ``theta`` [rad] (yaw 0): ``(phi_d, theta_d) =
    (asin(F_y / |F|), atan2(-F_x, -F_z))`` (the inverse of ``F = T R e3`` with
    ``cos phi > 0``), each clipped to ``tilt_max`` and Table 1's angle bounds, and
    ``T = F . R e3`` clipped to ``[thrust_min, thrust_max]``."""
    magnitude = math.sqrt(force @ force)
    tilt = np.array([min(tilt_max, constraints.roll_max),
                     min(tilt_max, constraints.pitch_max)])
    angles = np.clip([math.asin(force[1] / magnitude), math.atan2(-force[0], -force[2])],
                     -tilt, tilt)
    thrust = np.clip(force @ np.array(thrust_direction(phi, theta)),
                     constraints.thrust_min, constraints.thrust_max)
    return angles, float(thrust)


def rate_command(gains: GeometricGains, constraints: ControlConstraints, x: np.ndarray,
                 angles: np.ndarray, angle_rates: np.ndarray) -> np.ndarray:
    """``(phi', theta') = (phi_d', theta_d') + k_R ((phi_d, theta_d) - (phi, theta))`` [rad/s],
    clipped to Table 1's rate bounds."""
    rate_max = np.array([constraints.roll_rate_max, constraints.pitch_rate_max])
    rates = angle_rates + gains.attitude_rate * (angles - x[[PredictionState.PHI,
                                                             PredictionState.THETA]])
    return np.clip(rates, -rate_max, rate_max)


def closed_loop_poles(model: PredictionModel, gains: GeometricGains,
                      constraints: ControlConstraints, attitude_frequency: float = 20.0,
                      attitude_damping: float = 0.8) -> np.ndarray:
    """The poles [1/s] of the law on the prediction model linearised at hover, the attitude
    following its set point through the attitude loop's second-order response
    (``attitude_frequency`` [rad/s], ``attitude_damping``; docs/attitude_loop.md): the gains'
    analysis (docs/controllers.md#gains). The set point integrates the rate command
    ``(phi_d, theta_d)' + k_R ((phi_d, theta_d) - (phi, theta))``, so it is
    ``(phi_d, theta_d) + eta`` with ``eta' = k_R ((phi_d, theta_d) - (phi, theta))``.
    16 poles: the 12 states, eta and the attitude rates. Central differences of step 1e-6 on
    O(1) quantities (error ~1e-9)."""
    P = PredictionState
    flat = np.zeros((FLAT_ORDER + 1, 3))
    flat[0, 2] = model.cable_length
    angles = [P.PHI, P.THETA]
    wn, zeta = attitude_frequency, attitude_damping

    def rate(z: np.ndarray) -> np.ndarray:
        x, eta, omega = z[:P.SIZE], z[P.SIZE:P.SIZE + 2], z[P.SIZE + 2:]
        demand = geometric_demand(model, gains, constraints, x, flat)
        applied = np.array([omega[0], omega[1], demand.thrust])
        attitude = wn**2 * (demand.angles + eta - x[angles]) - 2.0 * zeta * wn * omega
        return np.concatenate([model.derivatives(x, applied),
                               gains.attitude_rate * (demand.angles - x[angles]), attitude])

    z0, h = np.concatenate([model.hover_state(), np.zeros(4)]), 1e-6
    jacobian = np.column_stack([(rate(z0 + h * e) - rate(z0 - h * e)) / (2.0 * h)
                                for e in np.eye(z0.size)])
    return np.linalg.eigvals(jacobian)
