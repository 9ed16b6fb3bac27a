"""``ControlMixer``: collective thrust and body torques to four signed rotor speeds (SPEC 5.5).

Frames, units and signs
-----------------------
Body frame A: x forward, y right, z down. ``thrust`` [N] is the collective rotor force along
body z, **negative = up** (hover: ``-(M + m) g``). ``torques`` ``(tau_x, tau_y, tau_z)`` [N m]
are physical moments about the body axes: positive roll lowers the right side, positive pitch
raises the nose, positive yaw turns the nose right -- each produces a positive angular
acceleration of :class:`slung_drake.systems.quadrotor.QuadrotorPlant` about that axis.
Rotor speeds [rad/s] are signed with :data:`slung_drake.rotor.SPIN_DIRECTIONS`.

The allocation
--------------
For a rotor with unflapped thrust ``T_i = -b w_i^2 e3`` at ``D_i`` and reaction torque
``Q_i = -k w_i |w_i| e3 = -k s_i w_i^2 e3`` (spin sign ``s_i``), the plant's wrench is linear in
the squared speeds: ``(thrust, tau) = B w^2`` with column i of ``B`` equal to
``(-b, D_i x (-b e3) + (0, 0, -k s_i))``. :func:`allocation_matrix` builds ``B`` from the same
:class:`slung_drake.rotor.RotorModel` as the plant, which for the "+" layout gives::

    thrust = -b (w1^2 + w2^2 + w3^2 + w4^2)
    tau_x  =  d b (w4^2 - w2^2)
    tau_y  =  d b (w1^2 - w3^2)
    tau_z  =  k (w1^2 - w2^2 + w3^2 - w4^2)

These are exactly SPEC 5.5's formulas: with the physical lever arm ``D_i x T_i`` the
published mixer signs already hold (the mirrored ``T_i x D_i`` of the published plant code
is what needed the negated controller gains). The rotor height ``h`` does not enter, because
unflapped thrust has no x/y component. Flapping and airspeed are not modelled here: the
mixer is exact in still air with zero body rates, and the residual in flight is the model
mismatch the top-level controllers have to absorb.

The mixer solves ``w^2 = B^-1 (thrust, tau)``, clips each ``w_i^2`` to
``[min_rotor_speed^2, max_rotor_speed^2]`` and outputs ``s_i sqrt(w_i^2)``.

Ports: inputs ``"thrust"`` (1), ``"torques"`` (3); outputs ``"rotor_speeds"`` (4, signed
rad/s), ``"clipping"`` (4, requested minus applied ``w_i^2`` [rad^2/s^2], exactly 0 for an
unclipped rotor, positive when the motor limit cut the request) and ``"clipped_count"``
(1, number of clipped rotors).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from slung_drake.params import EnvironmentParams, VehicleParams
from slung_drake.rotor import NUM_ROTORS, SPIN_DIRECTIONS, RotorModel

__all__ = ["ControlMixer", "MixerOutput", "allocation_matrix"]


def allocation_matrix(rotors: RotorModel) -> np.ndarray:
    """``B`` (4, 4) with ``(thrust, tau_x, tau_y, tau_z) = B w^2`` for unflapped rotors."""
    b, k = rotors.thrust_constant, rotors.torque_constant
    unit_thrust = np.array([0.0, 0.0, -b])
    columns = []
    for position, spin in zip(rotors.positions, SPIN_DIRECTIONS):
        torque = np.cross(position, unit_thrust) + np.array([0.0, 0.0, -k * spin])
        columns.append(np.concatenate([[-b], torque]))
    return np.column_stack(columns)


@dataclass(frozen=True)
class MixerOutput:
    """One evaluation of the mixer: requested and applied squared rotor speeds."""

    requested_sq: np.ndarray  #: (4,) w_i^2 the demand asks for [rad^2/s^2] (may be < 0)
    applied_sq: np.ndarray    #: (4,) w_i^2 after clipping to the motor range [rad^2/s^2]

    @property
    def rotor_speeds(self) -> np.ndarray:
        """(4,) signed rotor speeds ``s_i sqrt(applied_sq)`` [rad/s]."""
        return SPIN_DIRECTIONS * np.sqrt(self.applied_sq)

    @property
    def clipping(self) -> np.ndarray:
        """(4,) requested minus applied ``w_i^2`` [rad^2/s^2]; exactly 0 if unclipped."""
        return self.requested_sq - self.applied_sq

    @property
    def clipped_count(self) -> int:
        """Number of rotors whose request lies outside the motor range."""
        return int(np.count_nonzero(self.clipping))


class ControlMixer(LeafSystem):
    """Thrust and torque demand to clipped, signed rotor speeds (see module docstring)."""

    def __init__(self, vehicle: VehicleParams, env: EnvironmentParams) -> None:
        super().__init__()
        for value, kind, name in ((vehicle, VehicleParams, "vehicle"),
                                  (env, EnvironmentParams, "env")):
            if not isinstance(value, kind):
                raise TypeError(f"ControlMixer: {name} must be a {kind.__name__}, "
                                f"got {type(value).__name__} ({value!r})")
        self.vehicle = vehicle
        self.env = env
        self.allocation = allocation_matrix(RotorModel.from_params(vehicle, env))
        self._inverse = np.linalg.inv(self.allocation)
        self._sq_limits = (vehicle.min_rotor_speed**2, vehicle.max_rotor_speed**2)
        self._thrust = self.DeclareVectorInputPort("thrust", 1)
        self._torques = self.DeclareVectorInputPort("torques", 3)
        self.DeclareVectorOutputPort("rotor_speeds", NUM_ROTORS, self._calc_rotor_speeds)
        self.DeclareVectorOutputPort("clipping", NUM_ROTORS, self._calc_clipping)
        self.DeclareVectorOutputPort("clipped_count", 1, self._calc_clipped_count)

    def mix(self, thrust: float, torques: np.ndarray) -> MixerOutput:
        """Mix one demand: ``thrust`` [N] (negative = up), ``torques`` (3,) [N m]."""
        requested = self._inverse @ np.concatenate([[thrust], np.asarray(torques, float)])
        return MixerOutput(requested, np.clip(requested, *self._sq_limits))

    def _evaluate(self, context: Context) -> MixerOutput:
        return self.mix(self._thrust.Eval(context)[0], self._torques.Eval(context))

    def _calc_rotor_speeds(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._evaluate(context).rotor_speeds)

    def _calc_clipping(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._evaluate(context).clipping)

    def _calc_clipped_count(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, float(self._evaluate(context).clipped_count))
