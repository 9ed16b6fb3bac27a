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
is not integrated (and not fed forward). A pitch held at pi/2 drives the plant into its Euler
singularity, where ``QuadrotorPlant`` stops with an error; the bound is Table 1's, not a
flight envelope. Yaw is held at ``psi_d = 0`` by the same PD law about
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

Gains (see :class:`AttitudeGains`; measurements in ``docs/diagram.md``)
-----------------------------------------------------------------------
The defaults are SPEC 5.6's (Corke's example flying the X-4): attitude P = 100 N m/rad,
D = 1 s; yaw P = 20 N m/rad, D = 2 s, with all signs positive in the physical convention.
About each axis the rigid-body loop is ``J s^2 + P D s + P``: with ``Jxx = 0.082 kg m^2`` its
poles are at -1.0 and -1218 rad/s (yaw: -0.5 and -268 rad/s), i.e. heavily overdamped, not
poorly damped. The fast pole makes it a stiff rate loop (gain ``P D`` = 100 N m s/rad) that
follows the commanded rate closely, and the slow pole (-1/D, nearly cancelled by the
feed-forward zero) bleeds an angle error off in about 1 s. That suits the top-level
controllers, whose model takes the rates as inputs and who close their own loop on the
measured angles: in the closed loop with the LQR, when the mixer clips, a loop that instead
forces the angle back onto the integrated command quickly (same P, D = 0.046 s for damping
ratio 0.8: poles at 35 rad/s) overshoots and flips the vehicle even for a 0.3 m load offset,
whereas SPEC's gains damp both the 0.3 m and the paper's 1 m offset. The price is stiffness
(more integrator steps) and a slow return of the angle after a disturbance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, Context, ContinuousState, LeafSystem

from slung_drake.params import ControlConstraints, ParamSet, Range, VehicleParams, _ranged
from slung_drake.systems.quadrotor import BODY_RATES, EULER, NUM_QUAD_STATES

__all__ = ["AttitudeGains", "AttitudeController", "euler_to_body_rates"]

#: Allowed gain ranges: P up to 1e4 N m/rad (SPEC's older 400 is inside), D up to 10 s.
_P_RANGE = Range(0.0, 1e4, lo_open=True)
_D_RANGE = Range(0.0, 10.0, lo_open=True)


@dataclass(frozen=True)
class AttitudeGains(ParamSet):
    """Gains of ``tau = P (e + D (omega_d - omega))`` per body axis (physical sign, all > 0).

    Defaults are SPEC 5.6's: attitude P = 100 N m/rad, D = 1 s; yaw P = 20 N m/rad, D = 2 s
    (module docstring for why they were kept).
    """

    attitude_p: float = _ranged(100.0, _P_RANGE, "roll/pitch proportional gain P [N m/rad]")
    attitude_d: float = _ranged(1.0, _D_RANGE, "roll/pitch rate time constant D [s]")
    yaw_p: float = _ranged(20.0, _P_RANGE, "yaw proportional gain P [N m/rad]")
    yaw_d: float = _ranged(2.0, _D_RANGE, "yaw rate time constant D [s]")

    @property
    def proportional(self) -> np.ndarray:
        """P per body axis (x, y, z) [N m/rad]."""
        return np.array([self.attitude_p, self.attitude_p, self.yaw_p])

    @property
    def derivative(self) -> np.ndarray:
        """D per body axis (x, y, z) [s]."""
        return np.array([self.attitude_d, self.attitude_d, self.yaw_d])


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
            vehicle: the vehicle these gains fly; its inertia gives :meth:`loop_poles`
                (SPEC's gains were tuned for the X-4).
            gains: PD gains; SPEC 5.6's (:class:`AttitudeGains` defaults) when None.
            constraints: Table 1; ``roll_max``/``pitch_max`` bound the integrated desired
                angles (defaults pi/2).
        """
        super().__init__()
        if not isinstance(vehicle, VehicleParams):
            raise TypeError(f"AttitudeController: vehicle must be a VehicleParams, "
                            f"got {type(vehicle).__name__}")
        self.vehicle = vehicle
        self.gains = gains or AttitudeGains()
        constraints = constraints or ControlConstraints()
        self._angle_max = np.array([constraints.roll_max, constraints.pitch_max])
        self._command = self.DeclareVectorInputPort("command", 3)
        self._plant_state = self.DeclareVectorInputPort("plant_state", NUM_QUAD_STATES)
        self.DeclareContinuousState(2)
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

    def loop_poles(self) -> np.ndarray:
        """Poles of the rigid-body loop ``J s^2 + P D s + P`` about body x, y, z: (3, 2) [rad/s].

        The linear small-angle model without flapping or clipping; SPEC's defaults give
        about (-1.0, -1218) for roll and pitch and (-0.5, -268) for yaw. The fastest pole sets
        the largest stable step of an explicit integrator.
        """
        g = self.gains
        return np.array([np.roots([inertia, p_gain * d_gain, p_gain]) for inertia, p_gain, d_gain
                         in zip(self.vehicle.inertia, g.proportional, g.derivative)])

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
        phi, theta, psi = x[EULER]
        omega = x[BODY_RATES]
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
