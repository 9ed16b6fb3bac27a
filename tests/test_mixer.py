"""ControlMixer: allocation signs, inversion, the desaturation strategies, and the round trip
through the plant."""

from __future__ import annotations

import numpy as np
import pytest

from slung_drake.layouts import PlantState
from slung_drake.params import EnvironmentParams, LoadParams, VehicleParams
from slung_drake.physics.rotor import SPIN_DIRECTIONS, RotorModel
from slung_drake.systems.mixer import ControlMixer, allocation_matrix
from slung_drake.systems.quadrotor import QuadrotorPlant

VEHICLE = VehicleParams()
ENV = EnvironmentParams()
LOAD = LoadParams()
B = VEHICLE.thrust_constant(ENV)
K = VEHICLE.torque_constant(ENV)
D = VEHICLE.arm_length
HOVER_THRUST = -(VEHICLE.mass + LOAD.mass) * ENV.gravity
# Every exact identity below is a handful of float operations on O(1..1e6) numbers through a
# 4x4 matrix with condition number ~b/k ~ 1e2, so round-off is ~1e-13 relative; 1e-9 leaves
# a wide margin while still catching any wrong coefficient or sign (those are O(1) errors).
RTOL = 1e-9


@pytest.fixture(scope="module")
def mixer() -> ControlMixer:
    return ControlMixer(VEHICLE, ENV)


@pytest.fixture(scope="module")
def clip_mixer() -> ControlMixer:
    """The paper-era mixer: invert, then clip each rotor on its own."""
    return ControlMixer(VEHICLE, ENV, "clip")


def test_hover_speed_is_sqrt_of_weight_over_4b(mixer: ControlMixer) -> None:
    out = mixer.mix(HOVER_THRUST, np.zeros(3))
    expected = np.sqrt((VEHICLE.mass + LOAD.mass) * ENV.gravity / (4.0 * B))
    np.testing.assert_allclose(np.abs(out.rotor_speeds), expected, rtol=RTOL)
    np.testing.assert_array_equal(np.sign(out.rotor_speeds), SPIN_DIRECTIONS)
    np.testing.assert_array_equal(out.clipping, 0.0)
    assert out.clipped_count == 0


def test_allocation_matrix_is_spec_5_5() -> None:
    """B w^2 equals the thrust/roll/pitch/yaw formulas of docs/model.md#mixer for arbitrary
    squared speeds."""
    allocation = allocation_matrix(RotorModel.from_params(VEHICLE, ENV))
    rng = np.random.default_rng(1)
    for w_sq in rng.uniform(0.0, 1.2e6, size=(5, 4)):
        w1, w2, w3, w4 = w_sq
        spec = np.array([-B * w_sq.sum(), D * B * (w4 - w2), D * B * (w1 - w3),
                         K * (w1 - w2 + w3 - w4)])
        np.testing.assert_allclose(allocation @ w_sq, spec, rtol=RTOL, atol=RTOL * abs(spec[0]))


def test_round_trip_through_plant_rotor_model(mixer: ControlMixer) -> None:
    """Mixer then the plant's own thrust/torque computation (flapping on, at rest in still
    air, where flapping vanishes) returns the demanded thrust and torques."""
    plant = QuadrotorPlant(VEHICLE, ENV)
    rng = np.random.default_rng(2)
    for _ in range(20):
        thrust = rng.uniform(-1.4, -0.6) * VEHICLE.mass * ENV.gravity
        torques = rng.uniform(-1.0, 1.0, 3) * np.array([0.5, 0.5, 0.05])
        out = mixer.mix(thrust, torques)
        assert out.clipped_count == 0
        wrench = plant.rotors.evaluate(out.rotor_speeds, np.zeros(3), np.zeros(3))
        np.testing.assert_allclose(wrench.force, [0.0, 0.0, thrust], rtol=RTOL,
                                   atol=RTOL * abs(thrust))
        np.testing.assert_allclose(wrench.moment, torques, rtol=RTOL)


# Demands small enough not to clip at hover (the yaw lever k/b is ~100x weaker than d).
@pytest.mark.parametrize("axis, torque", [(0, 0.3), (1, 0.3), (2, 0.03)])
def test_positive_torque_demand_gives_positive_angular_acceleration(
        mixer: ControlMixer, axis: int, torque: float) -> None:
    """At rest, omega_dot = tau / J exactly about the demanded axis, zero about the others."""
    plant = QuadrotorPlant(VEHICLE, ENV)
    context = plant.CreateDefaultContext()
    torques = np.zeros(3)
    torques[axis] = torque
    out = mixer.mix(HOVER_THRUST, torques)
    assert out.clipped_count == 0
    plant.GetInputPort("rotor_speeds").FixValue(context, out.rotor_speeds)
    omega_dot = plant.EvalTimeDerivatives(context).CopyToVector()[PlantState.BODY_RATES]
    np.testing.assert_allclose(omega_dot, torques / np.array(VEHICLE.inertia), rtol=RTOL,
                               atol=RTOL * torque / min(VEHICLE.inertia))


def test_clipping_at_max_rotor_speed(mixer: ControlMixer) -> None:
    w_request = 1200.0  # above the 1090 rad/s limit on every rotor
    out = mixer.mix(-4.0 * B * w_request**2, np.zeros(3))
    np.testing.assert_allclose(np.abs(out.rotor_speeds), VEHICLE.max_rotor_speed, rtol=RTOL)
    np.testing.assert_allclose(out.clipping, w_request**2 - VEHICLE.max_rotor_speed**2,
                               rtol=RTOL)
    assert out.clipped_count == 4


def test_single_rotor_clipped_leaves_others_exact(clip_mixer: ControlMixer) -> None:
    """Hover thrust plus 2 N m of pitch asks w1^2 = wh^2 + 2/(2 d b) > 1090^2; only rotor 1."""
    out = clip_mixer.mix(HOVER_THRUST, np.array([0.0, 2.0, 0.0]))
    w_hover_sq = -HOVER_THRUST / (4.0 * B)
    assert out.clipped_count == 1
    assert out.clipping[0] == pytest.approx(w_hover_sq + 2.0 / (2 * D * B)
                                            - VEHICLE.max_rotor_speed**2, rel=RTOL)
    np.testing.assert_array_equal(out.clipping[1:], 0.0)
    assert abs(out.rotor_speeds[0]) == VEHICLE.max_rotor_speed


def test_clipping_at_min_rotor_speed() -> None:
    vehicle = VehicleParams(min_rotor_speed=200.0)
    out = ControlMixer(vehicle, ENV, "clip").mix(-4.0 * B * 100.0**2, np.zeros(3))
    np.testing.assert_allclose(np.abs(out.rotor_speeds), 200.0, rtol=RTOL)
    np.testing.assert_allclose(out.clipping, 100.0**2 - 200.0**2, rtol=RTOL)
    assert out.clipped_count == 4


def test_negative_request_gives_stopped_rotor_not_nan(clip_mixer: ControlMixer) -> None:
    """A roll demand larger than the thrust allows asks w2^2 < 0: rotor 2 stops (speed 0)."""
    out = clip_mixer.mix(-0.1 * VEHICLE.mass * ENV.gravity, np.array([2.0, 0.0, 0.0]))
    assert out.requested_sq[1] < 0.0
    assert out.rotor_speeds[1] == 0.0
    assert np.all(np.isfinite(out.rotor_speeds))
    assert out.clipping[1] == out.requested_sq[1]
    assert out.clipped_count == 1


def test_drake_ports_match_mix(clip_mixer: ControlMixer) -> None:
    mixer = clip_mixer
    context = mixer.CreateDefaultContext()
    torques = np.array([0.0, 2.0, 0.01])
    mixer.GetInputPort("thrust").FixValue(context, [HOVER_THRUST])
    mixer.GetInputPort("torques").FixValue(context, torques)
    expected = mixer.mix(HOVER_THRUST, torques)
    np.testing.assert_array_equal(mixer.GetOutputPort("rotor_speeds").Eval(context),
                                  expected.rotor_speeds)
    np.testing.assert_array_equal(mixer.GetOutputPort("clipping").Eval(context),
                                  expected.clipping)
    assert mixer.GetOutputPort("clipped_count").Eval(context)[0] == expected.clipped_count == 1
    np.testing.assert_array_equal(mixer.GetOutputPort("unmet_demand").Eval(context),
                                  expected.unmet)


# --------------------------------------------------------------------------------------------
# Desaturation (PX4 / ArduPilot style priorities)

W_MAX_SQ = VEHICLE.max_rotor_speed**2


def _wrench(out) -> np.ndarray:
    return out.applied


def test_priority_at_full_throttle_keeps_pitch_and_gives_up_lift(mixer, clip_mixer) -> None:
    """Hover with the load plus 2 N m of pitch: the clip mixer loses pitch torque and lift
    together; the priority mixer realises the full pitch and gives up only the lift needed."""
    torques = np.array([0.0, 2.0, 0.0])
    clipped = clip_mixer.mix(HOVER_THRUST, torques)
    prioritised = mixer.mix(HOVER_THRUST, torques)
    assert clipped.applied[2] < 2.0 - 0.1  # the paper's mixer falls short on pitch
    np.testing.assert_allclose(prioritised.applied[1:], torques, rtol=RTOL, atol=1e-12)
    # Lift given up: exactly what makes the front rotor fit, w1^2 = wmax^2:
    # |T| = 4 b (wmax^2 - tau_y / (2 d b)).
    expected_lift = 4.0 * B * (W_MAX_SQ - 2.0 / (2.0 * D * B))
    assert -prioritised.applied[0] == pytest.approx(expected_lift, rel=RTOL)
    assert prioritised.applied_sq.max() == pytest.approx(W_MAX_SQ, rel=RTOL)
    np.testing.assert_allclose(prioritised.unmet, prioritised.requested - prioritised.applied)


def test_priority_at_low_throttle_keeps_thrust_and_scales_roll_pitch_together(mixer) -> None:
    """At 10 % thrust a large roll/pitch demand does not fit: thrust kept, torque scaled
    with its direction kept (no added lift unless airmode)."""
    thrust = -0.1 * VEHICLE.mass * ENV.gravity
    torques = np.array([3.0, -1.5, 0.0])
    out = mixer.mix(thrust, torques)
    assert out.applied[0] == pytest.approx(thrust, rel=RTOL)
    scale = out.applied[1] / torques[1 - 1]
    assert 0.0 < scale < 1.0
    np.testing.assert_allclose(out.applied[1:3], scale * torques[:2], rtol=1e-9)
    assert out.applied_sq.min() == pytest.approx(0.0, abs=1e-6)  # a rotor at its floor
    airmode = ControlMixer(VEHICLE, ENV, "airmode").mix(thrust, torques)
    np.testing.assert_allclose(airmode.applied[1:3], torques[:2], rtol=1e-9)
    assert airmode.applied[0] < thrust  # lift added to make room


def test_yaw_is_given_up_first(mixer) -> None:
    """Near full throttle a yaw demand is scaled into what roll and pitch leave; roll and
    pitch are met exactly."""
    torques = np.array([0.5, -0.5, 0.3])  # 0.3 N m of yaw is far beyond the reaction torque
    out = mixer.mix(HOVER_THRUST, torques)
    np.testing.assert_allclose(out.applied[1:3], torques[:2], rtol=1e-9)
    assert 0.0 <= out.applied[3] < 0.3 and out.unmet[3] > 0.0
    assert out.applied[0] == pytest.approx(HOVER_THRUST, rel=RTOL)  # no lift lost for yaw


@pytest.mark.parametrize("mode", ["priority", "airmode", "clip"])
def test_every_strategy_stays_in_the_motor_box_and_reports_what_it_applies(mode) -> None:
    rng = np.random.default_rng(3)
    mixer = ControlMixer(VEHICLE, ENV, mode)
    plant = QuadrotorPlant(VEHICLE, ENV)
    for _ in range(200):
        thrust = rng.uniform(-2.0, 0.0) * VEHICLE.mass * ENV.gravity
        torques = rng.normal(size=3) * np.array([2.0, 2.0, 0.2])
        out = mixer.mix(thrust, torques)
        assert np.all(out.applied_sq >= -1e-9) and np.all(out.applied_sq <= W_MAX_SQ * (1 + 1e-12))
        # What it reports as applied is what the plant's rotors produce (still air, at rest).
        wrench = plant.rotors.evaluate(out.rotor_speeds, np.zeros(3), np.zeros(3))
        np.testing.assert_allclose(wrench.force[2], out.applied[0], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(wrench.moment, out.applied[1:], rtol=1e-9, atol=1e-9)


def test_a_demand_that_fits_is_the_same_in_every_mode() -> None:
    thrust, torques = HOVER_THRUST, np.array([0.3, -0.2, 0.01])
    outs = [ControlMixer(VEHICLE, ENV, mode).mix(thrust, torques)
            for mode in ("priority", "airmode", "clip")]
    for out in outs:
        assert out.clipped_count == 0
        np.testing.assert_allclose(out.applied_sq, outs[2].applied_sq, rtol=RTOL)
        np.testing.assert_allclose(out.unmet, 0.0, atol=1e-9)


def test_thrust_with_reserve_leaves_the_reserve() -> None:
    """The strongest thrust that keeps 0.75 N m of roll and pitch is 4 b wmax^2 - 2 tau / d
    for the "+" layout, and at it each axis reaches exactly the reserve."""
    envelope = ControlMixer(VEHICLE, ENV).envelope
    thrust = envelope.thrust_with_reserve(0.75)
    assert -thrust == pytest.approx(4.0 * B * W_MAX_SQ - 2.0 * 0.75 / D, rel=1e-9)
    np.testing.assert_allclose(envelope.torque_limits(thrust)[:2], 0.75, rtol=1e-8)


def test_unknown_mode_is_refused() -> None:
    with pytest.raises(ValueError, match="mode = 'fast'.*'priority', 'airmode', 'clip'"):
        ControlMixer(VEHICLE, ENV, "fast")


@pytest.mark.parametrize("vehicle, env, name", [
    (None, ENV, "vehicle"), (VEHICLE, {"gravity": 9.81}, "env")])
def test_invalid_constructor_args(vehicle, env, name: str) -> None:
    with pytest.raises(TypeError, match=name):
        ControlMixer(vehicle, env)
