"""Rotor aerodynamics and blade flapping of the X-4 Flyer Mk II, in numpy.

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

Every function here is vectorised over the four rotors; the Drake block
:class:`slung_drake.systems.quadrotor.QuadrotorPlant` calls :meth:`RotorModel.evaluate`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slung_drake.params import EnvironmentParams, FlappingLimits, VehicleParams

__all__ = [
    "NUM_ROTORS",
    "SPIN_DIRECTIONS",
    "RotorModel",
    "RotorWrench",
    "rotor_positions",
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


def _skew(v: np.ndarray) -> np.ndarray:
    """``[v]x`` with ``[v]x u = v x u`` (3, 3)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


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
        # Fixed lever-arm matrices (np.cross costs more than the rest of the model):
        # rows of (lever_rates @ omega).reshape(4, 3) are omega x D_i, and
        # lever_moment @ thrust.ravel() is sum_i D_i x T_i.
        skews = [_skew(position) for position in self.positions]
        object.__setattr__(self, "_lever_rates", -np.vstack(skews))
        object.__setattr__(self, "_lever_moment", np.hstack(skews))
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

    def flapping_angles(self, rotor_speeds: np.ndarray, air_velocity: np.ndarray,
                        body_rates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(a1s, b1s)`` of each rotor [rad] (module docstring); zero for a stopped rotor.

        Args:
            rotor_speeds: (4,) signed rotor speeds [rad/s].
            air_velocity: (3,) vehicle velocity relative to the air, in A [m/s].
            body_rates: (3,) body angular velocity (p, q, r) [rad/s].
        """
        w_abs = np.abs(rotor_speeds)
        turning = w_abs > 0.0
        all_turning = bool(turning.all())  # the usual case: no masking needed
        w_safe = w_abs if all_turning else np.where(turning, w_abs, 1.0)
        tip_speed = w_safe * self.radius
        v_rotor = (self._lever_rates @ body_rates).reshape(NUM_ROTORS, 3) + air_velocity
        vx, vy = v_rotor[:, 0], v_rotor[:, 1]
        mu = np.minimum(np.hypot(vx, vy) / tip_speed, self.limits.max_advance_ratio)
        lambda_c = v_rotor[:, 2] / tip_speed
        j = np.arctan2(vy, vx)
        beta = (self._beta_gain * mu - 2.0 * lambda_c * mu) / (1.0 - 0.5 * mu**2)
        rate_gain = self._rate_gain / w_safe
        limit = self.limits.max_flapping_angle
        a1s = np.minimum(np.maximum(beta * np.cos(j) - rate_gain * body_rates[1], -limit), limit)
        b1s = np.minimum(np.maximum(-beta * np.sin(j) - rate_gain * body_rates[0], -limit),
                         limit)
        if all_turning:
            return a1s, b1s
        return np.where(turning, a1s, 0.0), np.where(turning, b1s, 0.0)

    def evaluate(self, rotor_speeds: np.ndarray, air_velocity: np.ndarray,
                 body_rates: np.ndarray, flapping: bool = True) -> RotorWrench:
        """Thrust vectors, flapping angles and the total body force and moment.

        Args:
            rotor_speeds: (4,) signed rotor speeds [rad/s] (sign convention in the module).
            air_velocity: (3,) vehicle velocity relative to the air, in A [m/s].
            body_rates: (3,) body angular velocity (p, q, r) [rad/s].
            flapping: if False, ``a1s = b1s = 0`` (thrust along -z of A).
        """
        w = np.asarray(rotor_speeds, dtype=float)
        if flapping:
            a1s, b1s = self.flapping_angles(w, np.asarray(air_velocity, dtype=float),
                                            np.asarray(body_rates, dtype=float))
        else:
            a1s = b1s = np.zeros(NUM_ROTORS)
        magnitude = self.thrust_constant * w**2
        cos_b1s = np.cos(b1s)
        thrust = np.empty((NUM_ROTORS, 3))
        thrust[:, 0] = -magnitude * cos_b1s * np.sin(a1s)
        thrust[:, 1] = magnitude * np.sin(b1s)
        thrust[:, 2] = -magnitude * np.cos(a1s) * cos_b1s
        moment = self._lever_moment @ thrust.ravel()
        moment[2] -= self.torque_constant * np.dot(w, np.abs(w))
        return RotorWrench(thrust=thrust, a1s=a1s, b1s=b1s, force=thrust.sum(axis=0),
                           moment=moment)
