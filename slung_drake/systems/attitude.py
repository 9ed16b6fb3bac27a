"""``AttitudeController``: the low-level loop, from (phi_dot, theta_dot, T) to body torques.

Frames, units and signs
-----------------------
* Inertial frame I z down; body frame x forward, y right, z down; Euler angles
  ``eta = (phi, theta, psi)`` with ``R = Rz(psi) Ry(theta) Rx(phi)`` (body to I), as in
  ``QuadrotorPlant``. Body rates ``omega = (p, q, r)`` [rad/s].
* Torques are body-frame [N m] in the **physical** sign convention: a positive torque about a
  body axis gives a positive angular acceleration about it (``J omega_dot = tau + ...``). This
  is the ``D_i x T_i`` convention (``docs/model.md#lever-arm-order``), not the mirrored
  ``T_i x D_i`` of the published MATLAB model (whose controller therefore carries negated
  gains); here every gain is positive.
* Thrust [N] is along body +z, so lifting thrust is negative.

What it does (paper section 4, Fig. 4)
--------------------------------------
The top-level controller commands Euler rates ``(phi_dot_c, theta_dot_c)`` and collective thrust
``T``. Two continuous states integrate the rates into desired angles ``(phi_d, theta_d)``
(initial value settable with :meth:`AttitudeController.set_desired_angles`, default 0), held
inside the Table 1 bound ``|phi_d| <= roll_max``, ``|theta_d| <= pitch_max`` (pi/2) by
conditional integration. Yaw is held at ``psi_d = 0`` by the same law about body z (the
paper's separate minimal yaw loop; the top-level controllers assume yaw = 0). Per body axis::

    omega_d = W(phi, theta)^-1 (phi_dot_d, theta_dot_d, 0)        desired body rates
    e       = W(phi, theta)^-1 (phi_d - phi, theta_d - theta, wrap(0 - psi))
    tau     = P * (e + D * (omega_d - omega))

with ``P = (attitude_p, attitude_p, yaw_p)`` [N m/rad], ``D = (attitude_d, attitude_d, yaw_d)``
[s] and ``W^-1`` the Euler-rate-to-body-rate map (:func:`euler_to_body_rates`). About each
axis the rigid-body loop is ``J s^2 + P D s + P``: natural frequency ``sqrt(P / J)``, damping
ratio ``P D / (2 sqrt(P J))``. The commanded rate is fed forward through the D term, so the
angle follows the integrated command with the transfer ``(P D s + P) / (J s^2 + P D s + P)``.

Saturation: torque limit and anti-windup (flying autopilots, not the paper)
---------------------------------------------------------------------------
With ``limit_torque`` the demand is passed through the mixer's own desaturation
(:meth:`slung_drake.control.allocation.MotorEnvelope.allocate`, same ``mixer_mode``) and the torques
the rotors can actually give are output; ``"torque_scale"`` reports the fraction of the roll/pitch
demand kept (1 = unsaturated). Two anti-windup rules keep the integrated desired angles from running
away while the vehicle cannot follow:

* conditional integration: while the roll/pitch torque is saturated, a commanded rate that
  would move ``eta_d`` further from the measured angle is not integrated (nor fed forward);
* back-calculation: the desired angle is pulled back at ``1 / windup_time`` [1/s] wherever it
  is more than ``angle_error_max`` [rad] from the measured angle, so it never leads the vehicle
  by much more than that band.

The paper-era loop (docs/model.md#paper-era-attitude-gains: P = 100, D = 1 s, per-rotor
clipping, no torque limit, no anti-windup) is :meth:`LowLevelSettings.paper`. The default
gains come from the loop analysis in ``docs/attitude_loop.md``
(:mod:`slung_drake.report.loop_analysis`): natural frequency 20 rad/s and damping ratio 0.8 about
roll and pitch, the lowest frequency at which the cascade keeps the top-level loop's damping (10 deg
of phase lag at the LQR's 10.7 rad/s angle gain), so that the torque a rate change asks for stays as
small as the top-level loop allows.

Ports: inputs ``"command"`` (3: phi_dot [rad/s], theta_dot [rad/s], T [N]) and
``"plant_state"`` (12, detailed-plant layout :class:`slung_drake.layouts.PlantState`:
position, Euler angles, inertial velocity, body rates); outputs ``"thrust"`` (1 N; depends on
``"command"`` only), ``"torques"`` (3 body N m), ``"desired_angles"`` (2: phi_d, theta_d
[rad]; state only) and ``"torque_scale"`` (1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    ContinuousState,
    LeafSystem,
    ValueProducer,
)

from slung_drake.control.allocation import MotorEnvelope, allocate_kernel
from slung_drake.layouts import NUM_INPUTS, NUM_PLANT_STATES, Input, PlantState
from slung_drake.params import (
    MIXER_MODES,
    ControlConstraints,
    EnvironmentParams,
    LowLevelSettings,
    VehicleParams,
)
from slung_drake.physics.rotor import RotorModel

__all__ = ["AttitudeController", "euler_to_body_rates"]

# Layout indices as plain ints, for the compiled kernels.
_PHI, _THETA, _PSI = (int(i) for i in (PlantState.PHI, PlantState.THETA, PlantState.PSI))
_P = int(PlantState.OMEGA_X)
_PHI_DOT, _THETA_DOT, _THRUST = (int(i) for i in (Input.PHI_DOT, Input.THETA_DOT, Input.THRUST))

@njit(cache=True)
def euler_to_body_rates(phi: float, theta: float,
                        euler_rates: Sequence[float] | np.ndarray) -> np.ndarray:
    """Body rates (p, q, r) [rad/s] for Euler-angle rates (phi_dot, theta_dot, psi_dot)."""
    phi_dot, theta_dot, psi_dot = euler_rates
    sphi, cphi = math.sin(phi), math.cos(phi)
    stheta, ctheta = math.sin(theta), math.cos(theta)
    return np.array([
        phi_dot - stheta * psi_dot,
        cphi * theta_dot + sphi * ctheta * psi_dot,
        -sphi * theta_dot + cphi * ctheta * psi_dot,
    ])


@njit(cache=True)
def _wrap(angle):
    """``angle`` wrapped into [-pi, pi] [rad] (``math.remainder(angle, 2 pi)``, which numba
    lacks; equal to it within rounding, exactly for |angle| < pi)."""
    return angle - 2.0 * math.pi * np.round(angle / (2.0 * math.pi))


@njit(cache=True, error_model="numpy")
def _axis(stored, rate, measured, limit, anti_windup, angle_error_max, windup_time):
    """One of roll / pitch: ``(desired angle, its rate, fed-forward rate)`` [rad, rad/s] from
    the stored integrator value, the commanded rate and the measured angle (module docstring:
    Table 1's bound, conditional integration, back-calculation)."""
    desired = min(max(stored, -limit), limit)
    # Table 1: a desired angle at its bound is not pushed further out.
    if (stored >= limit and rate > 0.0) or (stored <= -limit and rate < 0.0):
        rate = 0.0
    derivative = feedforward = rate
    if anti_windup:
        lead = desired - measured  # desired minus measured [rad]
        excess = math.copysign(max(abs(lead) - angle_error_max, 0.0), lead)
        derivative = rate - excess / windup_time
        # Outside the band, a commanded rate pushing further out is neither integrated (the
        # pull-back cancels it) nor fed forward: the vehicle is not asked to outrun its limit.
        if excess * rate > 0.0:
            feedforward = 0.0
        # Table 1 again: the pull-back must not push a bounded angle outwards either.
        if (stored >= limit and derivative > 0.0) or (stored <= -limit and derivative < 0.0):
            derivative = 0.0
    return desired, derivative, feedforward


@njit(cache=True, error_model="numpy")
def _law(x, stored, command, angle_max, proportional, derivative, anti_windup,
         angle_error_max, windup_time, limit_torque, mixer, envelope):
    """The law of the module docstring in machine code (numba): ``(desired-angle rates (2,),
    torques (3,), torque_scale)`` for the plant state x (12,), the integrated desired angles
    (2,) and the command (3,); ``mixer`` indexes :data:`~slung_drake.params.MIXER_MODES`,
    ``envelope`` is :meth:`MotorEnvelope.kernel_arguments`."""
    phi, theta, psi = x[_PHI], x[_THETA], x[_PSI]
    phi_d, rate_phi, ff_phi = _axis(stored[0], command[_PHI_DOT], phi, angle_max[0],
                                    anti_windup, angle_error_max, windup_time)
    theta_d, rate_theta, ff_theta = _axis(stored[1], command[_THETA_DOT], theta, angle_max[1],
                                          anti_windup, angle_error_max, windup_time)
    error = euler_to_body_rates(phi, theta, (phi_d - phi, theta_d - theta,
                                             _wrap(-psi)))
    omega_d = euler_to_body_rates(phi, theta, (ff_phi, ff_theta, 0.0))
    demand = np.empty(3)
    for i in range(3):
        demand[i] = proportional[i] * (error[i] + derivative[i] * (omega_d[i] - x[_P + i]))
    rates = np.array([rate_phi, rate_theta])
    if not limit_torque:
        return rates, demand, 1.0
    # The torques the mixer can give for the demand at the commanded thrust.
    wrench = np.array([command[_THRUST], demand[0], demand[1], demand[2]])
    applied = allocate_kernel(wrench, mixer, *envelope)[2]
    wanted = math.hypot(demand[0], demand[1])
    got = math.hypot(applied[1], applied[2])
    scale = 1.0 if wanted <= 1e-12 else min(1.0, got / wanted)
    return rates, applied[1:].copy(), scale


class AttitudeController(LeafSystem):
    """Rate/thrust command to body torques and thrust (see module docstring).

    .. pydrake_system::

        name: AttitudeController
        input_ports:
        - command
        - plant_state
        output_ports:
        - thrust
        - torques
        - desired_angles
        - torque_scale

    ``command`` (3): phi_dot, theta_dot [rad/s], T [N]; ``plant_state`` (12): the
    ``QuadrotorPlant`` state. ``thrust`` (1) [N], ``torques`` (3) body [N m],
    ``desired_angles`` (2) [rad], ``torque_scale`` (1) [-].
    """

    def __init__(self, vehicle: VehicleParams, settings: LowLevelSettings | None = None,
                 constraints: ControlConstraints | None = None,
                 env: EnvironmentParams | None = None) -> None:
        """
        Args:
            vehicle: the airframe (its inertia turns the settings into gains).
            settings: the low-level loop; :class:`LowLevelSettings` defaults when None.
            constraints: Table 1; ``roll_max``/``pitch_max`` bound the integrated desired
                angles (defaults pi/2).
            env: air density and gravity for the motor envelope (defaults when None).
        """
        super().__init__()
        if not isinstance(vehicle, VehicleParams):
            raise TypeError(f"AttitudeController: vehicle must be a VehicleParams, "
                            f"got {type(vehicle).__name__}")
        self.vehicle = vehicle
        self.settings = settings or LowLevelSettings()
        if not isinstance(self.settings, LowLevelSettings):
            raise TypeError(f"AttitudeController: settings must be LowLevelSettings, "
                            f"got {type(self.settings).__name__}")
        self.proportional, self.derivative = self.settings.gains(vehicle.inertia)
        env = env or EnvironmentParams()
        self.envelope = MotorEnvelope(RotorModel.from_params(vehicle, env),
                                      vehicle.min_rotor_speed, vehicle.max_rotor_speed)
        constraints = constraints or ControlConstraints()
        self._angle_max = np.array([constraints.roll_max, constraints.pitch_max])
        self._mixer_mode = MIXER_MODES.index(self.settings.mixer)  # the kernel's mode index
        self._command = self.DeclareVectorInputPort("command", NUM_INPUTS)
        self._plant_state = self.DeclareVectorInputPort(PlantState.PORT, NUM_PLANT_STATES)
        self.DeclareContinuousState(2)
        # The law feeds the derivatives, "torques" and "torque_scale" at the same context:
        # computed once per (state, command, plant state) and shared.
        self._law_cache = self.DeclareCacheEntry(
            "attitude law",
            ValueProducer(allocate=lambda: AbstractValue.Make(object()), calc=self._calc_law),
            {self.xc_ticket(), self._command.ticket(), self._plant_state.ticket()})
        law = {self._law_cache.ticket()}
        self.DeclareVectorOutputPort("thrust", 1, self._calc_thrust,
                                     {self._command.ticket()})
        self.DeclareVectorOutputPort("torques", 3, self._calc_torques, law)
        self.DeclareVectorOutputPort("desired_angles", 2, self._calc_desired,
                                     {self.all_state_ticket()})
        self.DeclareVectorOutputPort("torque_scale", 1, self._calc_torque_scale, law)

    def set_desired_angles(self, context: Context, phi_d: float, theta_d: float) -> None:
        """Set the integrator's desired roll and pitch [rad] in this system's context."""
        if abs(phi_d) > self._angle_max[0] or abs(theta_d) > self._angle_max[1]:
            raise ValueError(
                f"desired angles ({phi_d:g}, {theta_d:g}) rad outside the Table 1 bounds "
                f"|phi| <= {self._angle_max[0]:g}, |theta| <= {self._angle_max[1]:g}")
        context.get_mutable_continuous_state_vector().SetFromVector([phi_d, theta_d])

    def loop_poles(self) -> np.ndarray:
        """Poles of the rigid-body loop ``J s^2 + P D s + P`` about body x, y, z: (3, 2) [rad/s].

        The linear small-angle model without flapping or saturation. The fastest pole sets
        the largest stable step of an explicit integrator.
        """
        return np.array([np.roots([inertia, p_gain * d_gain, p_gain]) for inertia, p_gain, d_gain
                         in zip(self.vehicle.inertia, self.proportional, self.derivative)])

    def fastest_rate(self) -> float:
        """Magnitude of the fastest linear mode of this block [1/s] (loop or anti-windup)."""
        fastest = float(np.abs(self.loop_poles()).max())
        if self.settings.anti_windup:
            fastest = max(fastest, 1.0 / self.settings.windup_time)
        return fastest

    # Internals ---------------------------------------------------------------------------
    def _desired_angles(self, context: Context) -> np.ndarray:
        angles = context.get_continuous_state_vector().CopyToVector()
        return np.clip(angles, -self._angle_max, self._angle_max)

    def _law(self, context: Context) -> tuple[np.ndarray, np.ndarray, float]:
        """``(desired-angle rates, torques, torque_scale)`` at this context (cached)."""
        return self._law_cache.Eval(context)

    def _calc_law(self, context: Context, value: AbstractValue) -> None:
        settings = self.settings
        value.set_value(_law(
            self._plant_state.Eval(context), context.get_continuous_state_vector().CopyToVector(),
            self._command.Eval(context), self._angle_max, self.proportional, self.derivative,
            settings.anti_windup, settings.angle_error_max, settings.windup_time,
            settings.limit_torque, self._mixer_mode, self.envelope.kernel_arguments()))

    def DoCalcTimeDerivatives(self, context: Context, derivatives: ContinuousState) -> None:
        derivatives.get_mutable_vector().SetFromVector(self._law(context)[0])

    def _calc_thrust(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._command.Eval(context)[Input.THRUST])

    def _calc_torques(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._law(context)[1])

    def _calc_torque_scale(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._law(context)[2])

    def _calc_desired(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._desired_angles(context))
