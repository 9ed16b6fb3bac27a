"""The mixer at and beyond the motor limits: known answers for every mode, derived by hand.

Every expected value here is worked out from the documented allocation rule, not from the
code (``slung_drake/control/allocation.py`` module docstring, ``docs/attitude_loop.md``
"Saturation", ``docs/model.md#mixer``), and is then pushed through the documented rotor
formulas (docs/model.md#mixer, "+" layout, spin signs -, +, -, +)::

    T     = -b (w1^2 + w2^2 + w3^2 + w4^2)
    tau_x =  d b (w4^2 - w2^2)
    tau_y =  d b (w1^2 - w3^2)
    tau_z =  k (w1^2 - w2^2 + w3^2 - w4^2)

with ``b``, ``k``, ``d`` from :class:`VehicleParams` to get the wrench the clipped motors
actually produce.

Working in squared-speed units
------------------------------
A demand is written as ``(S, X, Y, Z) = (-T / b, tau_x / (d b), tau_y / (d b), tau_z / k)``
[rad^2/s^2], so that the formulas above read ``S = sum w^2``, ``X = w4^2 - w2^2``,
``Y = w1^2 - w3^2``, ``Z = w1^2 - w2^2 + w3^2 - w4^2`` and invert by hand to

    w1^2 = S/4 + Y/2 + Z/4        w2^2 = S/4 - X/2 - Z/4
    w3^2 = S/4 - Y/2 + Z/4        w4^2 = S/4 + X/2 - Z/4

i.e. a common part ``s = S/4``, a roll/pitch part ``rp = (Y/2, -X/2, -Y/2, X/2)`` and a yaw
part ``yw = (Z/4, -Z/4, Z/4, -Z/4)``. The motor box is ``lo <= w_i^2 <= hi`` with
``lo = min_rotor_speed^2``, ``hi = max_rotor_speed^2`` (defaults 0 and 1090^2 = 1 188 100).

The documented rule, in these units
-----------------------------------
* A demand inside the box is applied unchanged by every mode.
* ``"clip"``: ``w_i^2 = clip(s + rp_i + yw_i, lo, hi)`` rotor by rotor.
* ``"priority"``: (1) ``s`` is clipped to ``[lo, hi]`` (what four rotors can give at all).
  (2) Roll/pitch fit for ``s`` in ``[lo + m_dn, hi - m_up]``, ``m_up = max(rp)``,
  ``m_dn = max(-rp)``. Above it (top of the envelope) ``s`` is lowered to ``hi - m_up``: lift
  is given up for roll and pitch. Below it (bottom) ``s`` is kept. If the interval is empty
  (the roll/pitch span exceeds the box), ``s`` is lowered to its midpoint
  ``(lo + m_dn + hi - m_up) / 2`` if above it, kept otherwise. (3) ``rp`` is scaled by
  ``min(1, largest c with s + c rp inside the box)`` -- one factor, so the torque keeps its
  direction. (4) ``yw`` is scaled by ``min(1, largest c with s + rp' + c yw inside the box)``:
  yaw gets what is left, and the collective is never moved for yaw.
* ``"airmode"``: as ``"priority"``, and at the bottom ``s`` is also raised, to
  ``lo + m_dn`` (or the midpoint), so roll and pitch are met at the price of added lift.

Why 1e-9: the expected values are a handful of float operations on numbers up to ~5e6 and
the mixer inverts a 4x4 matrix of condition ~1e2, so round-off is ~1e-13 of full scale; any
wrong share, sign or branch is an O(1e-2..1) error. Squared speeds are compared to 1e-9 of
``hi``, each wrench component to 1e-9 of its full-scale value (``4 b hi``, ``d b hi``,
``2 k hi``), so a tiny yaw torque is not hidden behind the thrust's scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from slung_drake.params import MIXER_MODES, EnvironmentParams, LowLevelSettings, VehicleParams
from slung_drake.physics.rotor import SPIN_DIRECTIONS, RotorModel
from slung_drake.systems.mixer import ControlMixer

ENV = EnvironmentParams()
VEHICLES = {"default": VehicleParams(),  # lo = 0, hi = 1 188 100
            "floor": VehicleParams(min_rotor_speed=300.0)}  # lo = 90 000, hi = 1 188 100
HI = VehicleParams().max_rotor_speed**2
assert HI == 1_188_100.0  # the hand derivations below use this number
MODES = ("priority", "airmode", "clip")
RTOL = 1e-9


def _constants(vehicle: VehicleParams) -> tuple[float, float, float]:
    """``(b, k, d)`` of ``vehicle``: thrust and torque constants, arm length."""
    return vehicle.thrust_constant(ENV), vehicle.torque_constant(ENV), vehicle.arm_length


def _demand(vehicle: VehicleParams, S: float, X: float, Y: float, Z: float) -> np.ndarray:
    """The wrench ``(T, tau_x, tau_y, tau_z)`` [N, N m] of a demand in squared-speed units."""
    b, k, d = _constants(vehicle)
    return np.array([-b * S, d * b * X, d * b * Y, k * Z])


def _wrench(vehicle: VehicleParams, w_sq: np.ndarray) -> np.ndarray:
    """The wrench four unflapped rotors at squared speeds ``w_sq`` give (docs/model.md#mixer)."""
    b, k, d = _constants(vehicle)
    w1, w2, w3, w4 = w_sq
    return np.array([-b * (w1 + w2 + w3 + w4), d * b * (w4 - w2), d * b * (w1 - w3),
                     k * (w1 - w2 + w3 - w4)])


def _unconstrained(S: float, X: float, Y: float, Z: float) -> np.ndarray:
    """The hand inverse: ``w_i^2`` that realise the demand exactly (may leave the box)."""
    return np.array([S / 4 + Y / 2 + Z / 4, S / 4 - X / 2 - Z / 4,
                     S / 4 - Y / 2 + Z / 4, S / 4 + X / 2 - Z / 4])


def _full_scale(vehicle: VehicleParams) -> np.ndarray:
    b, k, d = _constants(vehicle)
    return np.array([4 * b * HI, d * b * HI, d * b * HI, 2 * k * HI])


@dataclass(frozen=True)
class Case:
    """A demand ``(S, X, Y, Z)`` [rad^2/s^2] and the hand-derived ``w_i^2`` per mode."""

    name: str
    vehicle: str
    demand: tuple[float, float, float, float]
    expected: dict[str, tuple[float, float, float, float]]


def _same(w_sq: tuple[float, float, float, float]) -> dict[str, tuple]:
    return dict.fromkeys(MODES, w_sq)


CASES = [
    # --- Inside the box: applied unchanged by every mode. s = 1e6, rp = (-5e4, -1e5, 5e4,
    # 1e5), yw = (1e4, -1e4, 1e4, -1e4): w^2 = (9.6e5, 8.9e5, 1.06e6, 1.09e6), all in [0, hi].
    Case("within", "default", (4e6, 2e5, -1e5, 4e4), _same((9.6e5, 8.9e5, 1.06e6, 1.09e6))),
    # --- Exactly at a limit, nothing to desaturate.
    # Top: s = 1e6, Y = 2 (hi - s) = 376 200 puts rotor 1 at hi exactly, rotor 3 at 811 900.
    Case("at top", "default", (4e6, 0.0, 376_200.0, 0.0),
         _same((HI, 1e6, 811_900.0, 1e6))),
    # Bottom: s = 1e5, X = 2e5 puts rotor 2 at 0 = lo exactly, rotor 4 at 2e5.
    Case("at bottom", "default", (4e5, 2e5, 0.0, 0.0), _same((1e5, 0.0, 1e5, 2e5))),
    # Full throttle: S = 4 hi, every rotor at hi. Floor vehicle: S = 4 lo, every rotor at lo.
    Case("full throttle", "default", (4 * HI, 0.0, 0.0, 0.0), _same((HI,) * 4)),
    Case("idle", "floor", (4 * 9e4, 0.0, 0.0, 0.0), _same((9e4,) * 4)),
    # --- Beyond in roll/pitch only, top of the envelope. s = 1.1e6, X = 3e5, Y = -2e5:
    # rp = (-1e5, -1.5e5, 1e5, 1.5e5), unconstrained (1e6, 9.5e5, 1.2e6, 1.25e6) -- rotors 3
    # and 4 above hi. m_up = m_dn = 1.5e5, fit for s in [1.5e5, 1 038 100]: priority and
    # airmode lower s to 1 038 100 (S' = 4 152 400, lift given up) and keep X, Y in full:
    # (938 100, 888 100, 1 138 100, 1 188 100). Clip: (1e6, 9.5e5, hi, hi) -> S' = 4 326 200,
    # X' = 238 100, Y' = -188 100 (both short, direction changed) and Z' = 5e4 from nothing.
    Case("roll/pitch over the top", "default", (4.4e6, 3e5, -2e5, 0.0),
         {"priority": (938_100.0, 888_100.0, 1_138_100.0, HI),
          "airmode": (938_100.0, 888_100.0, 1_138_100.0, HI),
          "clip": (1e6, 9.5e5, HI, HI)}),
    # --- Beyond in roll/pitch only, bottom. s = 1e5, Y = 3e5: rp = (1.5e5, 0, -1.5e5, 0),
    # unconstrained (2.5e5, 1e5, -5e4, 1e5). Priority keeps s and scales rp by
    # min((hi - 1e5) / 1.5e5, (1e5 - 0) / 1.5e5) = 2/3: Y' = 2e5, (2e5, 1e5, 0, 1e5), S kept.
    # Airmode raises s to lo + m_dn = 1.5e5 (S' = 6e5, lift added): (3e5, 1.5e5, 0, 1.5e5).
    # Clip: (2.5e5, 1e5, 0, 1e5): S' = 4.5e5 (lift added anyway), Y' = 2.5e5 (short).
    Case("pitch under the bottom", "default", (4e5, 0.0, 3e5, 0.0),
         {"priority": (2e5, 1e5, 0.0, 1e5), "airmode": (3e5, 1.5e5, 0.0, 1.5e5),
          "clip": (2.5e5, 1e5, 0.0, 1e5)}),
    # Both axes at the bottom: s = 1e5, X = 3e5, Y = -1.5e5: rp = (-7.5e4, -1.5e5, 7.5e4,
    # 1.5e5), unconstrained (2.5e4, -5e4, 1.75e5, 2.5e5). Priority: scale = min(1e5 / 7.5e4,
    # 1e5 / 1.5e5, (hi - 1e5) / 7.5e4, (hi - 1e5) / 1.5e5) = 2/3: X' = 2e5, Y' = -1e5 (same
    # direction), (5e4, 0, 1.5e5, 2e5). Airmode: s = 1.5e5, (7.5e4, 0, 2.25e5, 3e5). Clip:
    # (2.5e4, 0, 1.75e5, 2.5e5): X' = 2.5e5, Y' = -1.5e5 (direction changed), Z' = -5e4.
    Case("roll and pitch under the bottom", "default", (4e5, 3e5, -1.5e5, 0.0),
         {"priority": (5e4, 0.0, 1.5e5, 2e5), "airmode": (7.5e4, 0.0, 2.25e5, 3e5),
          "clip": (2.5e4, 0.0, 1.75e5, 2.5e5)}),
    # Floor vehicle (lo = 9e4): s = 1.5e5, Y = 2e5: rp = (1e5, 0, -1e5, 0), unconstrained
    # (2.5e5, 1.5e5, 5e4, 1.5e5). Priority: scale (1.5e5 - 9e4) / 1e5 = 0.6, Y' = 1.2e5:
    # (2.1e5, 1.5e5, 9e4, 1.5e5). Airmode: s = lo + 1e5 = 1.9e5: (2.9e5, 1.9e5, 9e4, 1.9e5).
    # Clip: (2.5e5, 1.5e5, 9e4, 1.5e5).
    Case("pitch under a floor", "floor", (6e5, 0.0, 2e5, 0.0),
         {"priority": (2.1e5, 1.5e5, 9e4, 1.5e5), "airmode": (2.9e5, 1.9e5, 9e4, 1.9e5),
          "clip": (2.5e5, 1.5e5, 9e4, 1.5e5)}),
    # --- Roll span wider than the box: X = 1.4e6, rp = (0, -7e5, 0, 7e5); fit interval
    # [7e5, hi - 7e5 = 488 100] is empty, midpoint (7e5 + 488 100) / 2 = 594 050 = hi / 2.
    # s = 6e5 is above it: priority and airmode lower s to 594 050, then rp scales by
    # 594 050 / 7e5 (both edges at once): X' = hi, (594 050, 0, 594 050, hi), S' = 2 hi.
    # Clip: unconstrained (6e5, -1e5, 6e5, 1.3e6) -> (6e5, 0, 6e5, hi).
    Case("roll wider than the box, high", "default", (2.4e6, 1.4e6, 0.0, 0.0),
         {"priority": (594_050.0, 0.0, 594_050.0, HI),
          "airmode": (594_050.0, 0.0, 594_050.0, HI),
          "clip": (6e5, 0.0, 6e5, HI)}),
    # s = 5e5 is below the midpoint: priority keeps it, rp scale min(5e5, hi - 5e5) / 7e5 =
    # 5/7, X' = 1e6: (5e5, 0, 5e5, 1e6). Airmode raises s to 594 050: X' = hi, as above.
    # Clip: (5e5, -2e5, 5e5, 1.2e6) -> (5e5, 0, 5e5, hi).
    Case("roll wider than the box, low", "default", (2e6, 1.4e6, 0.0, 0.0),
         {"priority": (5e5, 0.0, 5e5, 1e6), "airmode": (594_050.0, 0.0, 594_050.0, HI),
          "clip": (5e5, 0.0, 5e5, HI)}),
    # --- Beyond in yaw only. s = 1.1e6, Z = 4e5: yw = (1e5, -1e5, 1e5, -1e5), unconstrained
    # (1.2e6, 1e6, 1.2e6, 1e6). Priority and airmode keep s (no roll/pitch to fit) and scale
    # yaw by min((hi - 1.1e6) / 1e5, (1.1e6 - 0) / 1e5) = 0.881: Z' = 352 400,
    # (hi, 1 011 900, hi, 1 011 900), S kept. Clip: (hi, 1e6, hi, 1e6): S' = 4 376 200 (lift
    # lost), Z' = 376 200.
    Case("yaw over the top", "default", (4.4e6, 0.0, 0.0, 4e5),
         {"priority": (HI, 1_011_900.0, HI, 1_011_900.0),
          "airmode": (HI, 1_011_900.0, HI, 1_011_900.0),
          "clip": (HI, 1e6, HI, 1e6)}),
    # Yaw into what roll leaves: s = 1e6, X = 2e5, Z = -4e5: rp = (0, -1e5, 0, 1e5) fits;
    # s + rp = (1e6, 9e5, 1e6, 1.1e6); yw = (-1e5, 1e5, -1e5, 1e5): the yaw scale is
    # min(1e6 / 1e5, (hi - 9e5) / 1e5, (hi - 1.1e6) / 1e5) = 0.881, Z' = -352 400:
    # (911 900, 988 100, 911 900, hi), roll and thrust in full. Clip: unconstrained (9e5, 1e6,
    # 9e5, 1.2e6) -> (9e5, 1e6, 9e5, hi): S' = 3 988 100, X' = 188 100, Z' = -388 100.
    Case("yaw over the top beside roll", "default", (4e6, 2e5, 0.0, -4e5),
         {"priority": (911_900.0, 988_100.0, 911_900.0, HI),
          "airmode": (911_900.0, 988_100.0, 911_900.0, HI),
          "clip": (9e5, 1e6, 9e5, HI)}),
    # Yaw at the bottom (floor vehicle): s = 1.5e5, Z = 4e5, unconstrained (2.5e5, 5e4,
    # 2.5e5, 5e4). Yaw scale (1.5e5 - 9e4) / 1e5 = 0.6 in both priority and airmode (airmode
    # shifts the collective for roll/pitch only): Z' = 2.4e5, (2.1e5, 9e4, 2.1e5, 9e4).
    # Clip: (2.5e5, 9e4, 2.5e5, 9e4): S' = 6.8e5 (lift added), Z' = 3.2e5.
    Case("yaw under a floor", "floor", (6e5, 0.0, 0.0, 4e5),
         {"priority": (2.1e5, 9e4, 2.1e5, 9e4), "airmode": (2.1e5, 9e4, 2.1e5, 9e4),
          "clip": (2.5e5, 9e4, 2.5e5, 9e4)}),
    # --- Collective too high: S = 5.2e6 > 4 hi. Alone: every mode gives hi on every rotor.
    Case("collective too high", "default", (5.2e6, 0.0, 0.0, 0.0), _same((HI,) * 4)),
    # With Y = 2e5: priority and airmode clip s to hi, then lower it to hi - 1e5 = 1 088 100
    # for the pitch: (hi, 1 088 100, 988 100, 1 088 100), pitch in full. Clip: unconstrained
    # (1.4e6, 1.3e6, 1.2e6, 1.3e6), all above hi -> every rotor hi: no pitch at all.
    Case("collective too high with pitch", "default", (5.2e6, 0.0, 2e5, 0.0),
         {"priority": (HI, 1_088_100.0, 988_100.0, 1_088_100.0),
          "airmode": (HI, 1_088_100.0, 988_100.0, 1_088_100.0),
          "clip": (HI,) * 4}),
    # --- Collective too low: S = -4e5 (a push down, T > 0): s clipped to lo = 0, all stop.
    Case("collective too low", "default", (-4e5, 0.0, 0.0, 0.0), _same((0.0,) * 4)),
    # With X = 2e5: priority clips s to 0 and keeps it; rp = (0, -1e5, 0, 1e5) has reach 0
    # (rotor 2 is at its floor): nothing at all. Airmode raises s to lo + 1e5: (1e5, 0, 1e5,
    # 2e5), S' = 4e5 of lift for a demand of none, roll in full. Clip: unconstrained
    # (-1e5, -2e5, -1e5, 0) -> all 0.
    Case("collective too low with roll", "default", (-4e5, 2e5, 0.0, 0.0),
         {"priority": (0.0,) * 4, "airmode": (1e5, 0.0, 1e5, 2e5), "clip": (0.0,) * 4}),
    # Floor vehicle, S = 2e5 < 4 lo = 3.6e5: s clipped to lo = 9e4. With X = 2e5: priority,
    # reach 0, every rotor at lo; airmode s = lo + 1e5 = 1.9e5: (1.9e5, 9e4, 1.9e5, 2.9e5);
    # clip: unconstrained (5e4, -5e4, 5e4, 1.5e5) -> (9e4, 9e4, 9e4, 1.5e5).
    Case("collective under a floor with roll", "floor", (2e5, 2e5, 0.0, 0.0),
         {"priority": (9e4,) * 4, "airmode": (1.9e5, 9e4, 1.9e5, 2.9e5),
          "clip": (9e4, 9e4, 9e4, 1.5e5)}),
]

def _assert_wrench(actual: np.ndarray, expected: np.ndarray, vehicle: VehicleParams,
                   part: slice = slice(None)) -> None:
    """``actual`` equals ``expected``, the components ``part`` of a wrench, to 1e-9 of each
    component's value plus 1e-9 of its full scale (module docstring)."""
    atol = RTOL * _full_scale(vehicle)[part]
    error = np.abs(np.asarray(actual) - expected)
    assert np.all(error <= RTOL * np.abs(expected) + atol), (
        f"wrench {actual} != {expected}: error {error}, allowed {RTOL * np.abs(expected) + atol}")


_MIXERS: dict[tuple[str, str], ControlMixer] = {}


def _mixer(vehicle: str, mode: str) -> ControlMixer:
    key = (vehicle, mode)
    if key not in _MIXERS:
        _MIXERS[key] = ControlMixer(VEHICLES[vehicle], ENV, mode)
    return _MIXERS[key]


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_applied_wrench_is_the_hand_derived_known_answer(case: Case, mode: str) -> None:
    """Through the Drake ports: the squared speeds, the signed rotor speeds, the wrench they
    realise (by the documented rotor formulas and by the plant's own rotor model), the
    demand given up and the applied thrust are the hand-derived values of ``CASES``; the
    clipped count is the number of rotors whose unconstrained request leaves the box."""
    vehicle = VEHICLES[case.vehicle]
    mixer = _mixer(case.vehicle, mode)
    requested = _demand(vehicle, *case.demand)
    expected_sq = np.array(case.expected[mode])
    expected = _wrench(vehicle, expected_sq)

    context = mixer.CreateDefaultContext()
    mixer.GetInputPort("thrust").FixValue(context, requested[:1])
    mixer.GetInputPort("torques").FixValue(context, requested[1:])
    speeds = mixer.GetOutputPort("rotor_speeds").Eval(context)
    np.testing.assert_allclose(speeds, SPIN_DIRECTIONS * np.sqrt(expected_sq), rtol=RTOL,
                               atol=RTOL * np.sqrt(HI))
    allocation = mixer.mix(requested[0], requested[1:])
    np.testing.assert_allclose(allocation.applied_sq, expected_sq, rtol=RTOL, atol=RTOL * HI)
    _assert_wrench(allocation.applied, expected, vehicle)
    # What the motors produce: the plant's rotor model at those speeds (still air, at rest,
    # where flapping vanishes).
    produced = RotorModel.from_params(vehicle, ENV).evaluate(speeds, np.zeros(3), np.zeros(3))
    _assert_wrench([*produced.force[2:], *produced.moment], expected, vehicle)
    np.testing.assert_allclose(produced.force[:2], 0.0, atol=RTOL * _full_scale(vehicle)[0])
    _assert_wrench(mixer.GetOutputPort("unmet_demand").Eval(context), requested - expected,
                   vehicle)
    _assert_wrench(mixer.GetOutputPort("applied_thrust").Eval(context), expected[:1], vehicle,
                   slice(0, 1))
    unconstrained = _unconstrained(*case.demand)
    np.testing.assert_allclose(allocation.requested_sq, unconstrained, rtol=RTOL,
                               atol=RTOL * HI)
    np.testing.assert_allclose(allocation.clipping, unconstrained - expected_sq, rtol=RTOL,
                               atol=RTOL * HI)
    # The documented count: rotors whose unconstrained request leaves the box (in the
    # priority modes more rotors than those are moved, so it is not "rotors changed").
    lo, hi = vehicle.min_rotor_speed**2, vehicle.max_rotor_speed**2
    outside = int(np.count_nonzero((unconstrained < lo) | (unconstrained > hi)))
    assert mixer.GetOutputPort("clipped_count").Eval(context)[0] == outside


@pytest.mark.parametrize("mode", ["priority", "airmode"])
def test_the_yaw_share_granted_when_motors_saturate(mode: str) -> None:
    """The share of a yaw demand applied is the room the box leaves, ``min(1, reach)``, with
    thrust and roll/pitch untouched -- hand values 0.881 (1.1e6 hover-ish, rotors 1, 3 hit
    hi: 88 100 / 1e5), 0.881 beside 2e5 of roll, 0.6 at a 9e4 floor (6e4 / 1e5), and 1 when
    it fits. Pinned as a ratio so a changed share (e.g. yaw given room by the collective,
    or scaled before roll/pitch) cannot hide behind the yaw torque's small size."""
    cases = [("default", (4.4e6, 0.0, 0.0, 4e5), 0.881),
             ("default", (4e6, 2e5, 0.0, -4e5), 0.881),
             ("floor", (6e5, 0.0, 0.0, 4e5), 0.6),
             ("default", (4e6, 0.0, 0.0, 3e5), 1.0)]  # (1.075e6, 9.25e5, ...) fits
    for vehicle, demand, share in cases:
        requested = _demand(VEHICLES[vehicle], *demand)
        out = _mixer(vehicle, mode).mix(requested[0], requested[1:])
        assert out.applied[3] / requested[3] == pytest.approx(share, rel=RTOL)
        _assert_wrench(out.applied[:3], requested[:3], VEHICLES[vehicle], slice(0, 3))


def test_airmode_moves_the_collective_exactly_as_far_as_roll_and_pitch_need() -> None:
    """Airmode's collective shift is ``hi - m_up`` at the top and ``lo + m_dn`` at the bottom
    (hand values: 4 152 400 and 6e5 rad^2/s^2 of ``S``); priority shifts only at the top.
    The shifted thrust is then exactly what the motors give: ``-b S'``."""
    vehicle = VEHICLES["default"]
    b = vehicle.thrust_constant(ENV)
    for demand, airmode_sum, priority_sum in (((4.4e6, 3e5, -2e5, 0.0), 4_152_400.0,
                                               4_152_400.0),
                                              ((4e5, 0.0, 3e5, 0.0), 6e5, 4e5)):
        requested = _demand(vehicle, *demand)
        for mode, total in (("airmode", airmode_sum), ("priority", priority_sum)):
            out = _mixer("default", mode).mix(requested[0], requested[1:])
            assert out.applied[0] == pytest.approx(-b * total, rel=RTOL)
            assert out.applied_sq.sum() == pytest.approx(total, rel=RTOL)


def test_the_modes_tested_here_are_every_mode_a_scenario_can_pick() -> None:
    """``[low_level] mixer`` offers exactly the three modes of this file, "priority" the
    default, so every strategy a scenario can pick has its known answers above."""
    assert LowLevelSettings().mixer == "priority"
    assert MIXER_MODES == MODES
