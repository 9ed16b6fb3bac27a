"""``ControlMixer``: collective thrust and body torques to four signed rotor speeds.

Frames, units and signs
-----------------------
Body frame A: x forward, y right, z down. ``thrust`` [N] is the collective rotor force along
body z, **negative = up** (hover: ``-(M + m) g``). ``torques`` ``(tau_x, tau_y, tau_z)`` [N m]
are physical moments about the body axes: positive roll lowers the right side, positive pitch
raises the nose, positive yaw turns the nose right -- each produces a positive angular
acceleration of :class:`slung_drake.systems.quadrotor.QuadrotorPlant` about that axis.
Rotor speeds [rad/s] are signed with :data:`slung_drake.physics.rotor.SPIN_DIRECTIONS`.

The allocation
--------------
For a rotor with unflapped thrust ``T_i = -b w_i^2 e3`` at ``D_i`` and reaction torque
``Q_i = -k w_i |w_i| e3 = -k s_i w_i^2 e3`` (spin sign ``s_i``), the plant's wrench is linear in
the squared speeds: ``(thrust, tau) = B w^2`` with column i of ``B`` equal to
``(-b, D_i x (-b e3) + (0, 0, -k s_i))``. :func:`allocation_matrix` builds ``B`` from the same
:class:`slung_drake.physics.rotor.RotorModel` as the plant, which for the "+" layout gives::

    thrust = -b (w1^2 + w2^2 + w3^2 + w4^2)
    tau_x  =  d b (w4^2 - w2^2)
    tau_y  =  d b (w1^2 - w3^2)
    tau_z  =  k (w1^2 - w2^2 + w3^2 - w4^2)

These are exactly the formulas of docs/model.md#mixer: with the physical lever arm ``D_i x T_i`` the
published mixer signs already hold (the mirrored ``T_i x D_i`` of the published plant code
is what needed the negated controller gains). The rotor height ``h`` does not enter, because
unflapped thrust has no x/y component. Flapping and airspeed are not modelled here: the
mixer is exact in still air with zero body rates, and the residual in flight is the model
mismatch the top-level controllers have to absorb.

What it does when the demand does not fit the motors is the ``mode``
(:data:`slung_drake.params.MIXER_MODES`, explained in :mod:`slung_drake.control.allocation`):
``"priority"`` (default, as PX4 and ArduPilot do: thrust, then roll/pitch scaled together,
then yaw), ``"airmode"`` (roll/pitch first, thrust shifted to make room) or ``"clip"`` (the
paper's mixer: ``w^2 = B^-1 (thrust, tau)`` clipped rotor by rotor). The result is
``s_i sqrt(w_i^2)``.

Ports: inputs ``"thrust"`` (1), ``"torques"`` (3); outputs ``"rotor_speeds"`` (4, signed
rad/s), ``"clipping"`` (4, unconstrained minus applied ``w_i^2`` [rad^2/s^2], exactly 0 on
every rotor when the demand fits; ``"clip"`` changes only the rotors whose request does not,
the priority modes move the others too), ``"clipped_count"`` (1, rotors whose unconstrained
request lies outside the motor range: the demand exceeded the motors) and ``"unmet_demand"`` (4, the
wrench given up, requested minus realised ``(thrust [N], tau_x, tau_y, tau_z [N m])``).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem, ValueProducer

from slung_drake.control.allocation import Allocation, MotorEnvelope, allocation_matrix
from slung_drake.params import MIXER_MODES, EnvironmentParams, VehicleParams
from slung_drake.physics.rotor import NUM_ROTORS, RotorModel

__all__ = ["ControlMixer", "allocation_matrix"]


class ControlMixer(LeafSystem):
    """Thrust and torque demand to signed rotor speeds inside the motor range (module docstring).

    .. pydrake_system::

        name: ControlMixer
        input_ports:
        - thrust
        - torques
        output_ports:
        - rotor_speeds
        - clipping
        - clipped_count
        - unmet_demand
        - applied_thrust

    ``thrust`` (1) [N, negative = up], ``torques`` (3) [N m] in body axes; ``rotor_speeds``
    (4) signed [rad/s], ``clipping`` (4) [rad^2/s^2], ``clipped_count`` (1),
    ``unmet_demand`` (4) [N, N m], ``applied_thrust`` (1) [N, negative = up]: the collective
    thrust the allocated rotor speeds give (hover-model ``-b sum w^2``), what a state estimator
    should predict with when the mixer saturates.
    """

    def __init__(self, vehicle: VehicleParams, env: EnvironmentParams,
                 mode: str = "priority") -> None:
        super().__init__()
        for value, kind, name in ((vehicle, VehicleParams, "vehicle"),
                                  (env, EnvironmentParams, "env")):
            if not isinstance(value, kind):
                raise TypeError(f"ControlMixer: {name} must be a {kind.__name__}, "
                                f"got {type(value).__name__} ({value!r})")
        if mode not in MIXER_MODES:
            raise ValueError(f"ControlMixer: mode = {mode!r} is invalid; allowed: "
                             + ", ".join(map(repr, MIXER_MODES)))
        self.vehicle = vehicle
        self.env = env
        self.mode = mode
        self.envelope = MotorEnvelope(RotorModel.from_params(vehicle, env),
                                      vehicle.min_rotor_speed, vehicle.max_rotor_speed)
        self.allocation = self.envelope.matrix
        self._thrust = self.DeclareVectorInputPort("thrust", 1)
        self._torques = self.DeclareVectorInputPort("torques", 3)
        # Every output reads the same allocation: computed once per demand and shared.
        self._allocation_cache = self.DeclareCacheEntry(
            "allocation",
            ValueProducer(allocate=lambda: AbstractValue.Make(object()),
                          calc=self._calc_allocation),
            {self._thrust.ticket(), self._torques.ticket()})
        allocated = {self._allocation_cache.ticket()}
        self.DeclareVectorOutputPort("rotor_speeds", NUM_ROTORS, self._calc_rotor_speeds,
                                     allocated)
        self.DeclareVectorOutputPort("clipping", NUM_ROTORS, self._calc_clipping, allocated)
        self.DeclareVectorOutputPort("clipped_count", 1, self._calc_clipped_count, allocated)
        self.DeclareVectorOutputPort("unmet_demand", 4, self._calc_unmet, allocated)
        self.DeclareVectorOutputPort("applied_thrust", 1, self._calc_applied_thrust, allocated)

    def mix(self, thrust: float, torques: np.ndarray) -> Allocation:
        """Mix one demand: ``thrust`` [N] (negative = up), ``torques`` (3,) [N m]."""
        return self.envelope.allocate(np.array([thrust, *torques], dtype=float), self.mode)

    def _calc_allocation(self, context: Context, value: AbstractValue) -> None:
        value.set_value(self.mix(self._thrust.Eval(context)[0], self._torques.Eval(context)))

    def _evaluate(self, context: Context) -> Allocation:
        return self._allocation_cache.Eval(context)

    def _calc_rotor_speeds(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._evaluate(context).rotor_speeds)

    def _calc_clipping(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._evaluate(context).clipping)

    def _calc_clipped_count(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, float(self._evaluate(context).clipped_count))

    def _calc_unmet(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._evaluate(context).unmet)

    def _calc_applied_thrust(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._evaluate(context).applied[0])
