"""Rotor aerodynamics and blade flapping of the X-4 Flyer Mk II, compiled (numba).

The model and its sources: docs/model.md#rotor-layout-and-spin-directions and
docs/model.md#rotor-thrust-and-blade-flapping.

Frames, units and signs
-----------------------
* Body frame A: x forward, y right, **z down**, origin at the centre of gravity. Everything in
  this module is expressed in A; SI units (m, s, N, N m, rad, rad/s).
* Rotor i sits at ``D_i`` ("+" layout): 1 = (d, 0, h) front, 2 = (0, d, h) right,
  3 = (-d, 0, h) rear, 4 = (0, -d, h) left; ``h < 0`` puts the rotor plane above the CoG.
* A signed rotor speed ``w_i`` [rad/s] is the rotor's angular velocity about body **+z** (down).
  :data:`SPIN_DIRECTIONS` gives the sign the mixer commands: rotors 1 and 3 run negative
  (anticlockwise seen from above), 2 and 4 positive (clockwise seen from above). Thrust does
  not depend on the sign; the reaction torque on the body does:
  ``Q_i = -k w_i |w_i| e3``, so a rotor spinning anticlockwise seen from above
  (``w_i < 0``) yaws the body clockwise seen from above (``+z``, nose right).
* Thrust of rotor i: ``T_i = b w_i^2 (-cos b1s sin a1s, sin b1s, -cos a1s cos b1s)``; it
  points up (``-z``) and a positive longitudinal flapping angle ``a1s`` tilts it backwards
  (``-x``), a positive lateral angle ``b1s`` tilts it to the right (``+y``).
* Moment about the CoG: ``sum_i (D_i x T_i) + sum_i Q_i`` -- the physical lever-arm order
  (the published MATLAB code computes ``T_i x D_i`` and compensates with negated gains).

Flapping (after Pounds et al. / Corke's Robotics Toolbox)
---------------------------------------------------------
``V_r = omega x D_i + v_air`` is rotor i's velocity relative to the air, in A, where
``v_air = R^T (v - wind)`` is the vehicle's. With tip speed ``|w_i| r``:
``mu = |V_r,xy| / (|w_i| r)`` (advance ratio), ``lambda_c = V_r,z / (|w_i| r)``,
``j = atan2(V_r,y, V_r,x)``, ``beta = ((8/3 theta0 + 2 theta1) mu - 2 lambda_c mu) / (1 - mu^2/2)``,
``(beta1, beta2) = (beta cos j, -beta sin j)``, ``a1s = beta1 - 16 q / (gamma |w_i|)``,
``b1s = beta2 - 16 p / (gamma |w_i|)``; theta0 = blade root angle, theta1 = twist =
tip - root, gamma = Lock number.

Where the theory stops (choices not in the paper, see :class:`~slung_drake.params.FlappingLimits`)
---------------------------------------------------------------------------------------------------
The formulas are small-advance-ratio, small-angle theory. ``beta`` is singular at
``mu = sqrt(2)`` and ``a1s``, ``b1s`` grow like ``1 / |w_i|``, so a slowly turning rotor (which
the mixer commands when a controller asks for less thrust than the motors give) would produce
meaningless, rapidly oscillating angles. Here ``mu`` is capped at ``max_advance_ratio`` and
``a1s``, ``b1s`` at ``+-max_flapping_angle`` (a hinge stop). Both caps are continuous and are
inactive in normal flight: at the hover speed with the paper's load (about 1010 rad/s) the
tip speed is about 167 m/s, so ``mu < 0.1`` below 16 m/s airspeed, and the rate terms give
about 0.006 rad of flapping per rad/s of body rate. A stopped rotor (``w_i = 0``)
gives no thrust, no torque and zero flapping angles.

The four rotors are evaluated by one compiled kernel, :func:`rotor_wrench` (a loop over the
rotors in machine code: on arrays of four, numpy's per-call cost was the floor);
:meth:`RotorModel.evaluate` wraps it, and the Drake block
:class:`slung_drake.systems.quadrotor.QuadrotorPlant` calls the kernel from its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from slung_drake.params import EnvironmentParams, FlappingLimits, VehicleParams

__all__ = [
    "NUM_ROTORS",
    "SPIN_DIRECTIONS",
    "RotorModel",
    "RotorWrench",
    "rotor_positions",
    "rotor_wrench",
]

NUM_ROTORS = 4

#: Sign of each rotor's commanded speed (angular velocity about body +z): 1 and 3 negative,
#: 2 and 4 positive, so that the yaw torque is ``k (w1^2 - w2^2 + w3^2 - w4^2)``
#: (docs/model.md#mixer).
SPIN_DIRECTIONS: np.ndarray = np.array([-1.0, 1.0, -1.0, 1.0])
SPIN_DIRECTIONS.setflags(write=False)


def rotor_positions(vehicle: VehicleParams) -> np.ndarray:
    """Rotor hub positions ``D_i`` in the body frame, rows 1..4, "+" layout (4, 3) [m]."""
    d, h = vehicle.arm_length, vehicle.rotor_height
    return np.array([[d, 0.0, h], [0.0, d, h], [-d, 0.0, h], [0.0, -d, h]])


@dataclass(frozen=True, eq=False)
class RotorWrench:
    """The four rotors' forces and moments on the body at one instant (body frame A)."""

    thrust: np.ndarray   #: (4, 3) thrust vector of each rotor [N]
    a1s: np.ndarray      #: (4,) longitudinal flapping angle, positive = thrust tilted to -x [rad]
    b1s: np.ndarray      #: (4,) lateral flapping angle, positive = thrust tilted to +y [rad]
    force: np.ndarray    #: (3,) total rotor force [N]
    moment: np.ndarray   #: (3,) total moment about the CoG, sum D_i x T_i + sum Q_i [N m]


@dataclass(frozen=True, eq=False)
class RotorModel:
    """The X-4 Flyer's four rotors. Build with :meth:`from_params`."""

    positions: np.ndarray    #: (4, 3) hub positions D_i [m]
    thrust_constant: float   #: b, thrust = b w^2 [N s^2]
    torque_constant: float   #: k, reaction torque = k w^2 [N m s^2]
    radius: float            #: rotor radius r [m]
    lock_number: float       #: gamma [-]
    root_angle: float        #: theta0 [rad]
    twist: float             #: theta1 = tip - root [rad]
    limits: FlappingLimits

    def __post_init__(self) -> None:
        object.__setattr__(self, "_positions", np.ascontiguousarray(self.positions, dtype=float))
        # Constant factors of the flapping law: beta = (_beta_gain mu - 2 lambda_c mu) / ...,
        # the rate terms' 16 / (gamma |w|) = _rate_gain / |w|.
        object.__setattr__(self, "_beta_gain", (8.0 / 3.0) * self.root_angle + 2.0 * self.twist)
        object.__setattr__(self, "_rate_gain", 16.0 / self.lock_number)

    @classmethod
    def from_params(cls, vehicle: VehicleParams, env: EnvironmentParams,
                    limits: FlappingLimits | None = None) -> RotorModel:
        return cls(
            positions=rotor_positions(vehicle),
            thrust_constant=vehicle.thrust_constant(env),
            torque_constant=vehicle.torque_constant(env),
            radius=vehicle.rotor_radius,
            lock_number=vehicle.lock_number(env),
            root_angle=vehicle.root_angle,
            twist=vehicle.tip_angle - vehicle.root_angle,
            limits=limits if limits is not None else FlappingLimits(),
        )

    def evaluate(self, rotor_speeds: np.ndarray, air_velocity: np.ndarray,
                 body_rates: np.ndarray, flapping: bool = True) -> RotorWrench:
        """Thrust vectors, flapping angles and the total body force and moment.

        Args:
            rotor_speeds: (4,) signed rotor speeds [rad/s] (sign convention in the module).
            air_velocity: (3,) vehicle velocity relative to the air, in A [m/s].
            body_rates: (3,) body angular velocity (p, q, r) [rad/s].
            flapping: if False, ``a1s = b1s = 0`` (thrust along -z of A).
        """
        thrust, a1s, b1s, force, moment = rotor_wrench(
            *(np.ascontiguousarray(a, dtype=float)
              for a in (rotor_speeds, air_velocity, body_rates)),
            flapping, *self.kernel_constants())
        return RotorWrench(thrust=thrust, a1s=a1s, b1s=b1s, force=force, moment=moment)

    def kernel_constants(self) -> tuple:
        """The arguments of :func:`rotor_wrench` after ``flapping``, from this model."""
        return (self._positions, self.thrust_constant, self.torque_constant, self.radius,
                self._beta_gain, self._rate_gain, self.limits.max_advance_ratio,
                self.limits.max_flapping_angle)


@njit(cache=True, error_model="numpy")
def rotor_wrench(w, v_air, omega, flapping, positions, b, k, radius, beta_gain, rate_gain,
                 max_mu, max_angle):
    """The four rotors at one instant, one rotor at a time in machine code (numba): thrust
    vectors (4, 3) [N], flapping angles ``a1s``, ``b1s`` (4,) [rad], total force (3,) [N] and
    moment about the CoG (3,) [N m], all in A (module docstring's formulas).

    ``w`` (4,) signed speeds [rad/s], ``v_air`` (3,) the vehicle's air velocity in A [m/s],
    ``omega`` (3,) body rates [rad/s]; ``positions`` (4, 3) the hubs D_i [m], ``b`` and ``k``
    the thrust and torque constants, ``radius`` [m], ``beta_gain = 8/3 theta0 + 2 theta1``,
    ``rate_gain = 16 / gamma``, ``max_mu`` and ``max_angle`` the caps
    (:class:`~slung_drake.params.FlappingLimits`)."""
    thrust = np.zeros((NUM_ROTORS, 3))
    a1s, b1s = np.zeros(NUM_ROTORS), np.zeros(NUM_ROTORS)
    force, moment = np.zeros(3), np.zeros(3)
    p, q, r = omega[0], omega[1], omega[2]
    for i in range(NUM_ROTORS):
        dx, dy, dz = positions[i, 0], positions[i, 1], positions[i, 2]
        w_abs = abs(w[i])
        if flapping and w_abs > 0.0:  # a stopped rotor does not flap
            tip_speed = w_abs * radius
            # V_r = omega x D_i + v_air
            vx = q * dz - r * dy + v_air[0]
            vy = r * dx - p * dz + v_air[1]
            vz = p * dy - q * dx + v_air[2]
            mu = min(math.hypot(vx, vy) / tip_speed, max_mu)
            lambda_c = vz / tip_speed
            j = math.atan2(vy, vx)
            beta = (beta_gain * mu - 2.0 * lambda_c * mu) / (1.0 - 0.5 * mu * mu)
            rate_term = rate_gain / w_abs
            a1s[i] = min(max(beta * math.cos(j) - rate_term * q, -max_angle), max_angle)
            b1s[i] = min(max(-beta * math.sin(j) - rate_term * p, -max_angle), max_angle)
        magnitude = b * w[i] * w[i]
        cos_b1s = math.cos(b1s[i])
        tx = -magnitude * cos_b1s * math.sin(a1s[i])
        ty = magnitude * math.sin(b1s[i])
        tz = -magnitude * math.cos(a1s[i]) * cos_b1s
        thrust[i, 0], thrust[i, 1], thrust[i, 2] = tx, ty, tz
        force[0] += tx
        force[1] += ty
        force[2] += tz
        # D_i x T_i, and the reaction torque -k w |w| about z
        moment[0] += dy * tz - dz * ty
        moment[1] += dz * tx - dx * tz
        moment[2] += dx * ty - dy * tx - k * w[i] * w_abs
    return thrust, a1s, b1s, force, moment
