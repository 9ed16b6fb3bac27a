"""Control allocation: the motor envelope and how a demand that does not fit is desaturated.

Frames, units and signs
-----------------------
A *wrench* here is ``v = (thrust, tau_x, tau_y, tau_z)``: collective rotor force along body z
[N], **negative = up** (hover ``-(M + m) g``), and physical body moments [N m] (a positive
torque gives a positive angular acceleration about that axis). Unflapped rotors in still air
realise ``v = B w^2`` with ``w^2`` the four squared rotor speeds [rad^2/s^2] and ``B`` from
:func:`allocation_matrix`. The motor envelope is the box ``w_min^2 <= w_i^2 <= w_max^2``.

Why a strategy is needed
------------------------
``w^2 = B^-1 v`` may leave the box. Clipping each rotor on its own (``"clip"``, what the
paper's Simulink mixer does) changes the wrench in an uncontrolled way: near the top of the
envelope a large pitch demand clips the rotors that should speed up and leaves the others
slow, so collective thrust is lost and the vehicle falls while it tries to turn. Flying
autopilots desaturate in priority order instead (PX4's ``ControlAllocationSequentialDesaturation``,
ArduPilot's ``AP_MotorsMatrix::output_armed_stabilizing``): the squared speeds are split into
the contributions of thrust, roll/pitch and yaw, and each lower-priority part is scaled down
until the sum fits. The strategies (:data:`slung_drake.params.MIXER_MODES`):

``"priority"`` (default)
    Collective thrust clipped to what four rotors can give at all; then roll and pitch
    together: at the top of the envelope lift is given up as far as they need, at the bottom
    none is added and they are scaled by one factor so that the torque keeps its direction;
    then yaw, scaled into what is left (the collective is never moved for yaw).
``"airmode"``
    Roll and pitch first: the collective thrust is shifted (up at low throttle, down at full
    throttle) as far as needed to give the full roll/pitch demand, then yaw is scaled into what
    is left (PX4's "airmode roll/pitch"). It keeps attitude authority at the price of thrust.
``"clip"``
    The paper-era mixer: invert and clip each rotor to the box independently.

Every strategy returns the squared speeds and the wrench they realise, so the demand given up
(``requested - applied``) is always known and reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from slung_drake.loop_linalg import apply
from slung_drake.params import MIXER_MODES
from slung_drake.physics.rotor import SPIN_DIRECTIONS, RotorModel

__all__ = ["allocation_matrix", "Allocation", "MotorEnvelope", "allocate_kernel"]

_MODE_INDEX = {mode: index for index, mode in enumerate(MIXER_MODES)}
_CLIP, _AIRMODE = _MODE_INDEX["clip"], _MODE_INDEX["airmode"]


def allocation_matrix(rotors: RotorModel) -> np.ndarray:
    """``B`` (4, 4) with ``(thrust, tau_x, tau_y, tau_z) = B w^2`` for unflapped rotors.

    Column i is ``(-b, D_i x (-b e3) + (0, 0, -k s_i))`` for rotor i at ``D_i`` with spin
    sign ``s_i``: the same thrust and reaction-torque model as the plant (``RotorModel``).
    """
    b, k = rotors.thrust_constant, rotors.torque_constant
    unit_thrust = np.array([0.0, 0.0, -b])
    columns = []
    for position, spin in zip(rotors.positions, SPIN_DIRECTIONS):
        torque = np.cross(position, unit_thrust) + np.array([0.0, 0.0, -k * spin])
        columns.append(np.concatenate([[-b], torque]))
    return np.column_stack(columns)


@dataclass(frozen=True)
class Allocation:
    """One allocated demand: what was asked, what the rotors give, and the squared speeds."""

    requested: np.ndarray     #: (4,) demanded wrench (thrust [N], torques [N m])
    applied: np.ndarray       #: (4,) wrench the applied squared speeds realise
    requested_sq: np.ndarray  #: (4,) unconstrained ``B^-1 requested`` [rad^2/s^2] (may be < 0)
    applied_sq: np.ndarray    #: (4,) squared speeds inside the motor box [rad^2/s^2]
    box: tuple[float, float]  #: the motor box ``(w_min^2, w_max^2)`` [rad^2/s^2]

    @property
    def rotor_speeds(self) -> np.ndarray:
        """(4,) signed rotor speeds ``s_i sqrt(applied_sq)`` [rad/s]."""
        return SPIN_DIRECTIONS * np.sqrt(self.applied_sq)

    @property
    def clipping(self) -> np.ndarray:
        """(4,) unconstrained minus applied ``w_i^2`` [rad^2/s^2]; 0 where nothing changed
        (``"priority"`` and ``"airmode"`` also move rotors whose own request fits)."""
        return self.requested_sq - self.applied_sq

    @property
    def clipped_count(self) -> int:
        """Rotors whose unconstrained request lies outside the motor range (not the rotors
        the desaturation moved: those are all four whenever it shifts the collective)."""
        lo, hi = self.box
        return int(np.count_nonzero((self.requested_sq < lo) | (self.requested_sq > hi)))

    @property
    def unmet(self) -> np.ndarray:
        """(4,) demand given up: requested minus applied wrench [N, N m]."""
        return self.requested - self.applied


class MotorEnvelope:
    """The motor box in squared-speed space and the desaturation strategies (module docstring).

    Args:
        rotors: the rotor geometry and constants (the plant's own :class:`RotorModel`).
        min_speed, max_speed: motor range [rad/s], ``0 <= min_speed < max_speed``.
    """

    def __init__(self, rotors: RotorModel, min_speed: float, max_speed: float) -> None:
        if not 0.0 <= min_speed < max_speed:
            raise ValueError(f"motor range [{min_speed}, {max_speed}] rad/s is invalid; "
                             "allowed: 0 <= min_speed < max_speed")
        self.matrix = allocation_matrix(rotors)
        self.inverse = np.linalg.inv(self.matrix)
        self.lo, self.hi = min_speed**2, max_speed**2
        # Collective-thrust range: every rotor at the same squared speed (the thrust column
        # of B^-1 is the same for all rotors in a symmetric layout; taken generally here).
        thrust_column = np.ascontiguousarray(self.inverse[:, 0])
        bounds = np.sort(np.stack([self.lo / thrust_column, self.hi / thrust_column]), axis=0)
        self.thrust_range = (float(np.max(bounds[0])), float(np.min(bounds[1])))
        # Per rotor, the box edge that bounds the collective thrust from below / above
        # (which one depends on the sign of the thrust column), for the desaturation.
        self._thrust_column = thrust_column
        self._shift_low = np.where(thrust_column > 0.0, self.lo, self.hi)
        self._shift_high = np.where(thrust_column > 0.0, self.hi, self.lo)
        self._arguments = (self.matrix, self.inverse, self.lo, self.hi, thrust_column,
                           self._shift_low, self._shift_high, *self.thrust_range)

    def _reach(self, base: np.ndarray, direction: np.ndarray) -> float:
        """Largest ``k >= 0`` with ``base + k direction`` inside the box (``base`` inside)."""
        return _reach(base, direction, self.lo, self.hi)

    def torque_limits(self, thrust: float) -> np.ndarray:
        """(3,) largest |tau_x|, |tau_y|, |tau_z| [N m] each axis alone gets at ``thrust``.

        The collective thrust is kept (clipped to :attr:`thrust_range`), as ``"priority"``
        does; the smaller of the positive and negative reach is returned.
        """
        base = self.inverse[:, 0] * float(np.clip(thrust, *self.thrust_range))
        return np.array([min(self._reach(base, self.inverse[:, axis]),
                             self._reach(base, -self.inverse[:, axis])) for axis in (1, 2, 3)])

    def thrust_with_reserve(self, reserve: float) -> float:
        """The strongest collective thrust [N] (most negative) that still leaves ``reserve``
        [N m] of roll and of pitch torque, both signs, with the thrust kept.

        The torque reach is a tent over :attr:`thrust_range` (zero at both ends, largest in
        the middle); if even the middle does not leave ``reserve``, the middle is returned.
        """
        strongest, weakest = self.thrust_range

        def enough(thrust: float) -> bool:
            return bool(np.all(self.torque_limits(thrust)[:2] >= reserve))

        middle = 0.5 * (strongest + weakest)
        if not enough(middle):
            return middle
        lo, hi = strongest, middle  # not enough at lo (unless reserve is 0), enough at hi
        if enough(lo):
            return lo
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if enough(mid) else (mid, hi)
        return hi

    # Strategies --------------------------------------------------------------------------
    def allocate(self, wrench: np.ndarray, mode: str = "priority") -> Allocation:
        """Squared speeds for the demand ``wrench`` (4,) under ``mode``.

        ``mode`` is one of :data:`slung_drake.params.MIXER_MODES`.
        """
        index = _MODE_INDEX.get(mode)
        if index is None:
            raise ValueError(f"mixer mode {mode!r} is unknown; allowed: "
                             + ", ".join(map(repr, MIXER_MODES)))
        wrench = np.ascontiguousarray(wrench, dtype=float)
        requested_sq, applied_sq, applied = allocate_kernel(wrench, index, *self._arguments)
        return Allocation(wrench, applied, requested_sq, applied_sq, (self.lo, self.hi))

    def kernel_arguments(self) -> tuple:
        """This envelope as :func:`allocate_kernel` takes it, after ``wrench`` and ``mode``."""
        return self._arguments


@njit(cache=True, error_model="numpy")
def _reach(base, direction, lo, hi):
    """Largest ``k >= 0`` with ``base + k direction`` inside the box ``[lo, hi]^4`` (``base``
    inside): the nearest edge each rotor moves to."""
    k = math.inf
    for i in range(base.size):
        if direction[i] > 0.0:
            k = min(k, (hi - base[i]) / direction[i])
        elif direction[i] < 0.0:
            k = min(k, (lo - base[i]) / direction[i])
    return max(k, 0.0)


@njit(cache=True, error_model="numpy")
def allocate_kernel(wrench, mode, matrix, inverse, lo, hi, thrust_column, shift_low, shift_high,
              strongest, weakest):
    """The strategies of the module docstring in machine code (numba), for the demand
    ``wrench`` (4,) and ``mode`` the index of a :data:`~slung_drake.params.MIXER_MODES` entry:
    ``(requested_sq, applied_sq, applied)``, each (4,)."""
    requested_sq = apply(inverse, wrench)
    if lo <= requested_sq.min() and requested_sq.max() <= hi:
        applied_sq = requested_sq.copy()  # it fits: every strategy applies it unchanged
    elif mode == _CLIP:
        applied_sq = np.minimum(np.maximum(requested_sq, lo), hi)
    else:
        # Roll/pitch fitted by moving the collective thrust (less lift at the top of the
        # envelope, as PX4 and ArduPilot do; more lift at the bottom only in airmode), then
        # scaled if they still do not fit; yaw scaled into what is left.
        roll_pitch = inverse[:, 1] * wrench[1] + inverse[:, 2] * wrench[2]
        yaw = inverse[:, 3] * wrench[3]
        thrust = min(max(wrench[0], strongest), weakest)  # negative = lift
        # The thrusts t with thrust_column t + roll_pitch inside the box.
        most_lift = ((shift_low - roll_pitch) / thrust_column).max()
        least_lift = ((shift_high - roll_pitch) / thrust_column).min()
        if most_lift > least_lift:
            # It fits at no thrust: aim for the thrust where the scaled demand fits best,
            # midway (continuous with the single thrust where it just fits).
            most_lift = least_lift = 0.5 * (most_lift + least_lift)
        if thrust < most_lift:  # top of the envelope: give up lift for attitude
            thrust = most_lift
        elif thrust > least_lift and mode == _AIRMODE:  # bottom: add lift
            thrust = least_lift
        base = thrust_column * thrust
        base = base + min(1.0, _reach(base, roll_pitch, lo, hi)) * roll_pitch
        applied_sq = base + min(1.0, _reach(base, yaw, lo, hi)) * yaw
        # round-off only: every part fits by design
        applied_sq = np.minimum(np.maximum(applied_sq, lo), hi)
    return requested_sq, applied_sq, apply(matrix, applied_sq)

