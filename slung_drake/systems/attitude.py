"""``AttitudeController``: the paper's low-level loop, from (phi_dot, theta_dot, T) to torques.

Frames, units and signs
-----------------------
* Inertial frame I z down; body frame x forward, y right, z down; Euler angles
  ``eta = (phi, theta, psi)`` with ``R = Rz(psi) Ry(theta) Rx(phi)`` (body to I), as in
  ``QuadrotorPlant``. Body rates ``omega = (p, q, r)`` [rad/s].
* Torques are body-frame [N m] in the **physical** sign convention: a positive torque about a
  body axis gives a positive angular acceleration about it (``J omega_dot = tau + ...``). This
  is the ``D_i x T_i`` convention of SPEC 5.4, not the mirrored ``T_i x D_i`` of the published
  MATLAB model (whose controller therefore carries negated gains); here every gain is positive.
* Thrust [N] is along body +z, so lifting thrust is negative.

What it does (paper section 4, Fig. 4; SPEC 1 item 2 and 5.6)
-------------------------------------------------------------
The top-level controller commands Euler rates ``(phi_dot_c, theta_dot_c)`` and collective thrust
``T``. Two continuous states integrate the rates into desired angles ``(phi_d, theta_d)``
(initial value settable with :meth:`AttitudeController.set_desired_angles`, default 0). Each
desired angle is held inside the Table 1 bound ``|phi_d| <= roll_max``, ``|theta_d| <=
pitch_max`` (pi/2 by default) by conditional integration: at the bound, a rate pushing outwards
is not integrated (and not fed forward). Yaw is held at ``psi_d = 0`` by the same PD law about
body z (the paper's separate minimal yaw loop; the top-level controllers assume yaw = 0).

The law is SPEC 5.6's "P (error + D rate error)" form, per body axis::

    omega_d = W(phi, theta)^-1 (phi_dot_d, theta_dot_d, 0)        desired body rates
    e       = W(phi, theta)^-1 (phi_d - phi, theta_d - theta, wrap(0 - psi))
    tau     = P * (e + D * (omega_d - omega))

with ``P = (attitude_p, attitude_p, yaw_p)`` [N m/rad], ``D = (attitude_d, attitude_d, yaw_d)``
[s] and ``W^-1`` the Euler-rate-to-body-rate map (``p = phi_dot - sin(theta) psi_dot``,
``q = cos(phi) theta_dot + sin(phi) cos(theta) psi_dot``,
``r = -sin(phi) theta_dot + cos(phi) cos(theta) psi_dot``). At small angles ``W^-1 = I`` and
the law is the plain per-axis PD with the commanded rate fed forward in the D term; at large
angles the map keeps the yaw loop from fighting the body-z rate a pitch rate needs while
rolled. There is no gyroscopic (``omega x J omega``) compensation: with ``Jxx = Jyy`` the term
is ``(Jzz - Jyy) q r`` and ``r`` stays near zero.

Thrust is passed through unchanged (no tilt compensation): the prediction model's ``T`` is the
thrust magnitude along body z, which is exactly what the mixer realises. Rate commands are not
limited here (the LQR ignores Table 1 on purpose; the mixer clips what the motors cannot give).

Ports: inputs ``"command"`` (3: phi_dot [rad/s], theta_dot [rad/s], T [N]) and
``"plant_state"`` (12, ``QuadrotorPlant`` order: position, Euler angles, inertial velocity,
body rates); outputs ``"thrust"`` (1 N; depends on ``"command"`` only), ``"torques"`` (3 body
N m) and ``"desired_angles"`` (2: phi_d, theta_d [rad]; state only).

Gains (see :class:`AttitudeGains` and ``docs/diagram.md``)
---------------------------------------------------------
SPEC 5.6 (Corke's example flying the X-4) gives attitude P = 100, D = 1 s and yaw P = 20,
D = 2 s. With ``J_xx = 0.082 kg m^2`` that loop has closed-loop poles at -1.0 and -1218 rad/s:
the commanded rate is followed (the slow pole nearly cancels the feed-forward zero at -1/D), but
any attitude error or torque disturbance decays with a 1 s time constant and the 1218 rad/s pole
makes the simulation stiff (yaw: poles at -0.5 and -268 rad/s). The defaults keep SPEC's P and
re-choose D for a damping ratio of 0.8 (``D = 2 zeta / sqrt(P / J)``): roll/pitch D = 0.0458 s
(poles at ``omega_n = 34.9 rad/s``), yaw D = 0.138 s (``omega_n = 11.6 rad/s``). An attitude
error then decays in about 0.1 s instead of seconds, with the same stiffness against torque
disturbances (same P). Measured numbers are in ``docs/diagram.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, Context, ContinuousState, LeafSystem

from slung_drake.params import ControlConstraints, ParamSet, Range, VehicleParams, _ranged

__all__ = ["AttitudeGains", "AttitudeController", "SPEC_ATTITUDE_GAINS", "euler_to_body_rates"]

#: ``QuadrotorPlant`` state slices (position, Euler angles, inertial velocity, body rates).
_EULER = slice(3, 6)
_BODY_RATES = slice(9, 12)
_PLANT_STATES = 12


#: SPEC 5.6's proportional gains [N m/rad], kept; the damping ratio picks D.
SPEC_ATTITUDE_P, SPEC_YAW_P = 100.0, 20.0
DEFAULT_ZETA = 0.8

#: Allowed gain ranges: P up to 1e4 N m/rad (SPEC's older 400 is inside), D up to 10 s.
_P_RANGE = Range(0.0, 1e4, lo_open=True)
_D_RANGE = Range(0.0, 10.0, lo_open=True)


def damped_rate_constant(p_gain: float, zeta: float, inertia: float) -> float:
    """D [s] giving ``J s^2 + P D s + P`` the damping ratio ``zeta``: ``2 zeta / sqrt(P / J)``."""
    return 2.0 * zeta / math.sqrt(p_gain / inertia)


_DEFAULT_J = VehicleParams().inertia


@dataclass(frozen=True)
class AttitudeGains(ParamSet):
    """Gains of ``tau = P (e + D (omega_d - omega))`` per body axis (physical sign, all > 0).

    Defaults: :meth:`for_vehicle` of the default X-4: SPEC 5.6's P (100 and 20 N m/rad) with D
    re-chosen for damping ratio 0.8 (0.0458 s, 0.138 s; poles at ``omega_n`` = 34.9 and
    11.6 rad/s). :data:`SPEC_ATTITUDE_GAINS` holds SPEC 5.6's values (100, 1, 20, 2).
    """

    attitude_p: float = _ranged(SPEC_ATTITUDE_P, _P_RANGE,
                                "roll/pitch proportional gain P [N m/rad]")
    attitude_d: float = _ranged(
        damped_rate_constant(SPEC_ATTITUDE_P, DEFAULT_ZETA, 0.5 * (_DEFAULT_J[0] + _DEFAULT_J[1])),
        _D_RANGE, "roll/pitch rate time constant D [s]")
    yaw_p: float = _ranged(SPEC_YAW_P, _P_RANGE, "yaw proportional gain P [N m/rad]")
    yaw_d: float = _ranged(damped_rate_constant(SPEC_YAW_P, DEFAULT_ZETA, _DEFAULT_J[2]),
                           _D_RANGE, "yaw rate time constant D [s]")

    @classmethod
    def for_vehicle(cls, vehicle: VehicleParams, attitude_p: float = SPEC_ATTITUDE_P,
                    yaw_p: float = SPEC_YAW_P, zeta: float = DEFAULT_ZETA) -> "AttitudeGains":
        """Gains with the given P [N m/rad] and D chosen for damping ratio ``zeta`` [-].

        The rigid-body loop about each axis is ``J s^2 + P D s + P``; roll and pitch share one
        gain pair, placed with the mean of ``Jxx`` and ``Jyy``.
        """
        jxx, jyy, jzz = vehicle.inertia
        return cls(attitude_p=attitude_p,
                   attitude_d=damped_rate_constant(attitude_p, zeta, 0.5 * (jxx + jyy)),
                   yaw_p=yaw_p, yaw_d=damped_rate_constant(yaw_p, zeta, jzz))

    @property
    def proportional(self) -> np.ndarray:
        """P per body axis (x, y, z) [N m/rad]."""
        return np.array([self.attitude_p, self.attitude_p, self.yaw_p])

    @property
    def derivative(self) -> np.ndarray:
        """D per body axis (x, y, z) [s]."""
        return np.array([self.attitude_d, self.attitude_d, self.yaw_d])


#: SPEC 5.6: Corke's published X-4 example (attitude P = 100, D = 1; yaw P = 20, D = 2).
SPEC_ATTITUDE_GAINS = AttitudeGains(attitude_p=100.0, attitude_d=1.0, yaw_p=20.0, yaw_d=2.0)


def euler_to_body_rates(phi: float, theta: float, euler_rates: np.ndarray) -> np.ndarray:
    """Body rates (p, q, r) [rad/s] for Euler-angle rates (phi_dot, theta_dot, psi_dot)."""
    phi_dot, theta_dot, psi_dot = euler_rates
    sphi, cphi = math.sin(phi), math.cos(phi)
    stheta, ctheta = math.sin(theta), math.cos(theta)
    return np.array([
        phi_dot - stheta * psi_dot,
        cphi * theta_dot + sphi * ctheta * psi_dot,
        -sphi * theta_dot + cphi * ctheta * psi_dot,
    ])


class AttitudeController(LeafSystem):
    """Rate/thrust command to body torques and thrust (see module docstring)."""

    def __init__(self, vehicle: VehicleParams, gains: AttitudeGains | None = None,
                 constraints: ControlConstraints | None = None) -> None:
        """
        Args:
            vehicle: the vehicle; when ``gains`` is None they are placed for its inertia
                (:meth:`AttitudeGains.for_vehicle`).
            gains: PD gains.
            constraints: Table 1; ``roll_max``/``pitch_max`` bound the integrated desired
                angles (defaults pi/2).
        """
        super().__init__()
        self.gains = gains or AttitudeGains.for_vehicle(vehicle)
        constraints = constraints or ControlConstraints()
        self._angle_max = np.array([constraints.roll_max, constraints.pitch_max])
        self._command = self.DeclareVectorInputPort("command", 3)
        self._plant_state = self.DeclareVectorInputPort("plant_state", _PLANT_STATES)
        self._desired = self.DeclareContinuousState(2)
        self.DeclareVectorOutputPort("thrust", 1, self._calc_thrust,
                                     {self._command.ticket()})
        self.DeclareVectorOutputPort("torques", 3, self._calc_torques)
        self.DeclareVectorOutputPort("desired_angles", 2, self._calc_desired,
                                     {self.all_state_ticket()})

    def set_desired_angles(self, context: Context, phi_d: float, theta_d: float) -> None:
        """Set the integrator's desired roll and pitch [rad] in this system's context."""
        if abs(phi_d) > self._angle_max[0] or abs(theta_d) > self._angle_max[1]:
            raise ValueError(
                f"desired angles ({phi_d:g}, {theta_d:g}) rad outside the Table 1 bounds "
                f"|phi| <= {self._angle_max[0]:g}, |theta| <= {self._angle_max[1]:g}")
        context.get_mutable_continuous_state_vector().SetFromVector([phi_d, theta_d])

    # Internals ---------------------------------------------------------------------------
    def _desired_angles(self, context: Context) -> np.ndarray:
        angles = context.get_continuous_state_vector().CopyToVector()
        return np.clip(angles, -self._angle_max, self._angle_max)

    def _integrated_rates(self, context: Context) -> np.ndarray:
        """Commanded (phi_dot, theta_dot), zeroed where the bound would be pushed outwards."""
        rates = np.array(self._command.Eval(context)[:2], dtype=float)
        angles = context.get_continuous_state_vector().CopyToVector()
        blocked = ((angles >= self._angle_max) & (rates > 0.0)) | (
            (angles <= -self._angle_max) & (rates < 0.0))
        rates[blocked] = 0.0
        return rates

    def DoCalcTimeDerivatives(self, context: Context, derivatives: ContinuousState) -> None:
        derivatives.get_mutable_vector().SetFromVector(self._integrated_rates(context))

    def _calc_thrust(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._command.Eval(context)[2])

    def _calc_torques(self, context: Context, output: BasicVector) -> None:
        x = self._plant_state.Eval(context)
        phi, theta, psi = x[_EULER]
        omega = x[_BODY_RATES]
        phi_d, theta_d = self._desired_angles(context)
        rates = self._integrated_rates(context)
        yaw_error = math.remainder(-psi, 2.0 * math.pi)
        error = euler_to_body_rates(phi, theta, np.array([phi_d - phi, theta_d - theta,
                                                          yaw_error]))
        omega_d = euler_to_body_rates(phi, theta, np.array([rates[0], rates[1], 0.0]))
        g = self.gains
        output.SetFromVector(g.proportional * (error + g.derivative * (omega_d - omega)))

    def _calc_desired(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._desired_angles(context))
