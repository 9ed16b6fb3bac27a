"""``QuadrotorPlant``: the detailed X-4 Flyer Mk II rigid body with rotor aerodynamics.

This is the "truth" vehicle of the simulation, deliberately richer than the controllers'
prediction model (rotor flapping, body drag, full attitude dynamics). The model and its
sources: docs/model.md#detailed-quadrotor.

Frames, units and signs
-----------------------
* Inertial frame I: x forward/north, y right/east, **z down**; gravity is ``+g e3``.
* Body frame A: x forward, y right, z down, origin at the CoG.
* Euler angles ``(phi, theta, psi)`` (roll, pitch, yaw) with ``R = Rz(psi) Ry(theta) Rx(phi)``
  mapping A to I. Positive roll lowers the right side, positive pitch raises the nose,
  positive yaw turns the nose right.
* Rotor geometry, spin signs, thrust and flapping: see :mod:`slung_drake.physics.rotor`.

State (12, continuous), the detailed-plant layout :class:`slung_drake.layouts.PlantState`:
``POSITION`` (x, y, z) in I [m]; ``EULER`` (phi, theta, psi) [rad]; ``VELOCITY``
(vx, vy, vz) in I [m/s]; ``BODY_RATES`` (p, q, r) in A [rad/s], named omega_x, omega_y, omega_z.

Ports
-----
Inputs: ``"rotor_speeds"`` (4, signed rad/s); ``"external_force"`` (3, N, in I, applied at the
CoG -- the cable force); ``"wind"`` (3, m/s, air velocity in I); ``"cable_snap"`` (4: a guard
g [m] and a velocity jump dv (3) [m/s] in I, ``SlungLoad``'s output of that name).
``external_force`` and ``wind`` read as zero when not connected; ``rotor_speeds`` must be
connected.

The cable's jerk: when a slack cable snaps taut its impulse on the quad (applied at the CoG)
changes the quad's velocity at an instant, ``v -> v + dv``. The velocity is this block's state,
so this block applies it, in an unrestricted update of its own at the instant the load block
resolves the snap: at the start of every step, and at the witness function ``g`` crossing zero
upward when the context has an accuracy (the load block's own witness is the same function, so
Drake isolates both at once and both updates read the same pre-snap context; g is -inf while
the cable is taut, and then there is no witness). dv is non-zero only at a snap. Unconnected,
nothing happens.
Outputs: ``"plant_state"`` (12, the state above); ``"non_cable_force"`` (3, N, in I) =
``R sum T_i + M g e3 + drag``.
``non_cable_force`` depends on the state, ``rotor_speeds`` and ``wind`` only, never on
``external_force``, so a load block can compute the cable force from it without an algebraic
loop.

Equations (docs/model.md#rigid-body)
------------------------------------
``p_dot = v``;  ``v_dot = g e3 + (R sum T_i + F_drag + F_ext) / M``;
``J omega_dot = -omega x J omega + sum D_i x T_i + sum Q_i``;
``eta_dot = W(phi, theta) omega`` with the ZYX kinematic matrix::

    phi_dot   = p + (q sin phi + r cos phi) tan theta
    theta_dot =      q cos phi - r sin phi
    psi_dot   =     (q sin phi + r cos phi) / cos theta

``W`` is singular at ``|theta| = pi/2`` (gimbal lock): the derivative raises
:class:`~slung_drake.physics.envelope.GimbalLockError` (a ``ModelEnvelopeError``, ``block`` = this
system's name) once ``|cos theta|`` falls below :data:`GIMBAL_LOCK_COS` rather than returning
huge rates.
The rotor airspeed is ``v_air = R^T (v - wind)`` plus ``omega x D_i``; body drag is
:func:`slung_drake.physics.aero.drag_force` with the vehicle's ``drag_coeff`` and ``drag_area``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    ContinuousState,
    EventStatus,
    LeafSystem,
    State,
    UnrestrictedUpdateEvent,
    ValueProducer,
    WitnessFunctionDirection,
)

from slung_drake.layouts import NUM_PLANT_STATES, PlantState
from slung_drake.params import EnvironmentParams, FlappingLimits, VehicleParams
from slung_drake.physics.aero import STILL_AIR, drag_gain, gained_drag
from slung_drake.physics.envelope import GimbalLockError
from slung_drake.physics.frames import euler_rates_kernel, rotation_matrix
from slung_drake.physics.rotor import NUM_ROTORS, RotorModel, RotorWrench, rotor_wrench

__all__ = [
    "QuadrotorPlant",
    "GIMBAL_LOCK_COS",
    "euler_rates",
    "check_gimbal",
]

#: ``|cos theta|`` below which the Euler-angle kinematics are refused (|theta| > 89.94 deg).
GIMBAL_LOCK_COS = 1e-3
# Layout indices as plain ints, for the compiled kernel.
_PHI, _THETA, _PSI = (int(i) for i in (PlantState.PHI, PlantState.THETA, PlantState.PSI))
_X, _VX, _P = int(PlantState.X), int(PlantState.VX), int(PlantState.OMEGA_X)
_N = int(NUM_PLANT_STATES)


def euler_rates(euler: np.ndarray, body_rates: np.ndarray) -> np.ndarray:
    """ZYX Euler-angle rates (phi_dot, theta_dot, psi_dot) [rad/s] from body rates (p, q, r).

    Raises:
        GimbalLockError: at gimbal lock, ``|cos theta| < GIMBAL_LOCK_COS`` (its ``block`` is
            None: the caller's system sets it).
    """
    check_gimbal(euler[1])
    p, q, r = body_rates
    return np.array(euler_rates_kernel(euler[0], euler[1], p, q, r))


def check_gimbal(theta: float) -> None:
    """Raises :class:`GimbalLockError` where ``|cos theta| < GIMBAL_LOCK_COS``."""
    cos_theta = math.cos(theta)
    if abs(cos_theta) < GIMBAL_LOCK_COS:
        raise GimbalLockError(
            f"QuadrotorPlant: pitch theta = {theta:.6f} rad is at the Euler-angle singularity "
            f"(|cos theta| = {abs(cos_theta):.2e} < {GIMBAL_LOCK_COS:g}); the ZYX "
            "kinematics are undefined at |theta| = pi/2")


@njit(cache=True, error_model="numpy")
def _derivatives(x, force, moment, gyro, inertia, mass):
    """The state's derivative (12,) [SI] of x (12,) under the total force in I (3,) [N] and
    the rotors' moment in A (3,) [N m] (module docstring's equations; ``gyro`` the inertia
    differences of ``-omega x J omega``)."""
    p, q, r = x[_P], x[_P + 1], x[_P + 2]
    xdot = np.empty(_N)
    phi_dot, theta_dot, psi_dot = euler_rates_kernel(x[_PHI], x[_THETA], p, q, r)
    xdot[_PHI], xdot[_THETA], xdot[_PSI] = phi_dot, theta_dot, psi_dot
    products = (q * r, r * p, p * q)
    for i in range(3):
        xdot[_X + i] = x[_VX + i]
        xdot[_VX + i] = force[i] / mass
        xdot[_P + i] = (gyro[i] * products[i] + moment[i]) / inertia[i]
    return xdot


@njit(cache=True, error_model="numpy")
def _wrench(x, w, wind, weight, drag, flapping, *rotor_constants):
    """The rotors' wrench and the non-cable force at state x (12,), signed rotor speeds w (4,)
    [rad/s] and wind (3,) in I [m/s], in machine code (numba): the rotors' thrusts (4, 3),
    ``a1s``, ``b1s`` (4,), body force and moment (3,) in A
    (:func:`slung_drake.physics.rotor.rotor_wrench`
    at the airspeed ``R' (v - wind)``) and ``R F + weight + drag |wind - v| (wind - v)`` (3,) in
    I [N] (``drag`` = :func:`slung_drake.physics.aero.drag_gain`, 0 for none: the drag is
    :func:`slung_drake.physics.aero.gained_drag`)."""
    R = rotation_matrix(x[_PHI], x[_THETA], x[_PSI])
    relative = np.empty(3)  # wind - v, in I
    v_air = np.empty(3)     # R' (v - wind), in A
    for i in range(3):
        relative[i] = wind[i] - x[_VX + i]
    for i in range(3):
        v_air[i] = -(R[0, i] * relative[0] + R[1, i] * relative[1] + R[2, i] * relative[2])
    thrust, a1s, b1s, body_force, moment = rotor_wrench(
        w, v_air, x[_P:_P + 3].copy(), flapping, *rotor_constants)
    body_drag = gained_drag(drag, relative)
    force = np.empty(3)
    for i in range(3):
        force[i] = (R[i, 0] * body_force[0] + R[i, 1] * body_force[1] + R[i, 2] * body_force[2]
                    + weight[i] + body_drag[i])
    return thrust, a1s, b1s, body_force, moment, force


class QuadrotorPlant(LeafSystem):
    """The X-4 Flyer Mk II with rotor flapping and body drag (see module docstring).

    .. pydrake_system::

        name: QuadrotorPlant
        input_ports:
        - rotor_speeds
        - external_force
        - wind
        - cable_snap
        output_ports:
        - plant_state
        - non_cable_force

    ``rotor_speeds`` (4) signed [rad/s]; ``external_force`` (3) [N] and ``wind`` (3) [m/s] in
    I, zero when unconnected; ``cable_snap`` (4): the cable's guard [m] and the velocity jump
    (3) [m/s] of a snap (module docstring). ``plant_state`` (12): position [m], Euler angles [rad],
    inertial velocity [m/s], body rates [rad/s]; ``non_cable_force`` (3) [N] in I.
    """

    def __init__(self, vehicle: VehicleParams, env: EnvironmentParams, flapping: bool = True,
                 body_drag: bool = True, flapping_limits: FlappingLimits | None = None) -> None:
        """
        Args:
            vehicle: the airframe and rotors (validated by :class:`VehicleParams`).
            env: gravity and air density.
            flapping: model blade flapping (docs/model.md#rotor-thrust-and-blade-flapping);
                if False the thrust is along body -z.
            body_drag: apply quadratic drag on the body from the relative wind.
            flapping_limits: caps of the flapping model at low rotor speed (defaults if None).
        """
        super().__init__()
        _require(vehicle, VehicleParams, "vehicle")
        _require(env, EnvironmentParams, "env")
        _require(flapping, bool, "flapping")
        _require(body_drag, bool, "body_drag")
        if flapping_limits is not None:
            _require(flapping_limits, FlappingLimits, "flapping_limits")
        self.vehicle = vehicle
        self.env = env
        self.flapping = flapping
        self.body_drag = body_drag
        self.rotors = RotorModel.from_params(vehicle, env, flapping_limits)
        self._inertia = np.array(vehicle.inertia, dtype=float)
        # (J_y - J_z, J_z - J_x, J_x - J_y): -omega x J omega for a diagonal J.
        self._gyro = np.array([self._inertia[1] - self._inertia[2],
                               self._inertia[2] - self._inertia[0],
                               self._inertia[0] - self._inertia[1]])
        self._weight = vehicle.mass * np.array([0.0, 0.0, env.gravity])
        self._drag_gain = drag_gain(vehicle.drag_coeff, vehicle.drag_area, env.air_density)

        state_index = self.DeclareContinuousState(NUM_PLANT_STATES)
        self._rotor_speeds = self.DeclareVectorInputPort("rotor_speeds", NUM_ROTORS)
        self._external_force = self.DeclareVectorInputPort("external_force", 3)
        self._wind = self.DeclareVectorInputPort("wind", 3)
        self._cable_snap = self.DeclareVectorInputPort("cable_snap", 4)
        self.DeclareStateOutputPort(PlantState.PORT, state_index)
        self.DeclarePerStepUnrestrictedUpdateEvent(self._apply_snap)
        self._snap_witness = self.MakeWitnessFunction(
            "slack cable reaches its length", WitnessFunctionDirection.kNegativeThenNonNegative,
            lambda context: self._cable_snap.Eval(context)[0],
            UnrestrictedUpdateEvent(self._on_snap))
        # The rotor wrench is needed by the derivatives and by "non_cable_force" at the same
        # context: computed once per (state, rotor speeds, wind) and shared.
        self._wrench_cache = self.DeclareCacheEntry(
            "rotor wrench",
            ValueProducer(allocate=lambda: AbstractValue.Make(object()),
                          calc=self._calc_wrench),
            {self.xc_ticket(), self._rotor_speeds.ticket(), self._wind.ticket()})
        self.DeclareVectorOutputPort("non_cable_force", 3, self._calc_non_cable_force,
                                     {self._wrench_cache.ticket()})

    # Physics -----------------------------------------------------------------------------
    def _calc_wrench(self, context: Context, value: AbstractValue) -> None:
        x = context.get_continuous_state_vector().CopyToVector()
        wind = self._wind.Eval(context) if self._wind.HasValue(context) else STILL_AIR
        thrust, a1s, b1s, body_force, moment, force = _wrench(
            x, self._rotor_speeds.Eval(context), wind, self._weight,
            self._drag_gain if self.body_drag else 0.0, self.flapping,
            *self.rotors.kernel_constants())
        value.set_value((RotorWrench(thrust=thrust, a1s=a1s, b1s=b1s, force=body_force,
                                     moment=moment), force))

    def rotor_wrench(self, context: Context) -> tuple[RotorWrench, np.ndarray]:
        """``(wrench, non_cable_force)`` at this context (cached: computed once per state,
        rotor speeds and wind).

        ``wrench`` holds the rotors' body-frame thrusts, flapping angles, force and moment;
        ``non_cable_force`` = rotor thrust in I + weight ``M g e3`` + body drag [N]
        (everything but ``external_force``).
        """
        return self._wrench_cache.Eval(context)

    def DoCalcTimeDerivatives(self, context: Context, derivatives: ContinuousState) -> None:
        x = context.get_continuous_state_vector().CopyToVector()
        wrench, non_cable = self._wrench_cache.Eval(context)
        force = (non_cable + self._external_force.Eval(context)
                 if self._external_force.HasValue(context) else non_cable)
        try:
            check_gimbal(x[PlantState.THETA])
        except GimbalLockError as error:
            raise error.in_block(self.get_name()) from None
        derivatives.get_mutable_vector().SetFromVector(_derivatives(
            x, force, wrench.moment, self._gyro, self._inertia, self.vehicle.mass))

    # The cable's jerk (module docstring) ---------------------------------------------------
    def _apply_snap(self, context: Context, state: State) -> EventStatus:
        """``v -> v + dv`` when the cable snaps taut at this instant."""
        if not self._cable_snap.HasValue(context):
            return EventStatus.DidNothing()
        snap = self._cable_snap.Eval(context)
        if snap[0] == -math.inf:  # taut: the guard says no snap can be due
            return EventStatus.DidNothing()
        jump = snap[1:]
        if not jump.any():
            return EventStatus.DidNothing()
        x = context.get_continuous_state_vector().CopyToVector()
        x[PlantState.VELOCITY] += jump
        state.get_mutable_continuous_state().SetFromVector(x)
        return EventStatus.Succeeded()

    def _on_snap(self, context: Context, event: UnrestrictedUpdateEvent, state: State
                 ) -> EventStatus:
        return self._apply_snap(context, state)

    def DoGetWitnessFunctions(self, context: Context) -> list:
        """The snap's witness while the cable is slack (a finite guard on ``cable_snap``) and
        the context has an accuracy (an error-controlled ``Simulator`` needs one to isolate
        witnesses). Drake asks again after every state-changing event, e.g. the cable going
        slack."""
        if context.get_accuracy() is None or not self._cable_snap.HasValue(context):
            return []
        return [self._snap_witness] if math.isfinite(self._cable_snap.Eval(context)[0]) else []

    def _calc_non_cable_force(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._wrench_cache.Eval(context)[1])


def _require(value: object, kind: type, name: str) -> None:
    if not isinstance(value, kind):
        raise TypeError(f"QuadrotorPlant: {name} must be a {kind.__name__}, "
                        f"got {type(value).__name__} ({value!r})")
