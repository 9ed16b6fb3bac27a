"""ControlMixer: allocation signs, inversion, clipping, and the round trip through the plant."""

from __future__ import annotations

import numpy as np
import pytest

from slung_drake.params import EnvironmentParams, LoadParams, VehicleParams
from slung_drake.rotor import SPIN_DIRECTIONS, RotorModel
from slung_drake.systems.mixer import ControlMixer, allocation_matrix
from slung_drake.systems.quadrotor import BODY_RATES, QuadrotorPlant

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


def test_hover_speed_is_sqrt_of_weight_over_4b(mixer: ControlMixer) -> None:
    out = mixer.mix(HOVER_THRUST, np.zeros(3))
    expected = np.sqrt((VEHICLE.mass + LOAD.mass) * ENV.gravity / (4.0 * B))
    np.testing.assert_allclose(np.abs(out.rotor_speeds), expected, rtol=RTOL)
    np.testing.assert_array_equal(np.sign(out.rotor_speeds), SPIN_DIRECTIONS)
    np.testing.assert_array_equal(out.clipping, 0.0)
    assert out.clipped_count == 0


def test_allocation_matrix_is_spec_5_5() -> None:
    """B w^2 equals SPEC 5.5's thrust/roll/pitch/yaw formulas for arbitrary squared speeds."""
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
    omega_dot = plant.EvalTimeDerivatives(context).CopyToVector()[BODY_RATES]
    np.testing.assert_allclose(omega_dot, torques / np.array(VEHICLE.inertia), rtol=RTOL,
                               atol=RTOL * torque / min(VEHICLE.inertia))


def test_clipping_at_max_rotor_speed(mixer: ControlMixer) -> None:
    w_request = 1200.0  # above the 1090 rad/s limit on every rotor
    out = mixer.mix(-4.0 * B * w_request**2, np.zeros(3))
    np.testing.assert_allclose(np.abs(out.rotor_speeds), VEHICLE.max_rotor_speed, rtol=RTOL)
    np.testing.assert_allclose(out.clipping, w_request**2 - VEHICLE.max_rotor_speed**2,
                               rtol=RTOL)
    assert out.clipped_count == 4


def test_single_rotor_clipped_leaves_others_exact(mixer: ControlMixer) -> None:
    """Hover thrust plus 2 N m of pitch asks w1^2 = wh^2 + 2/(2 d b) > 1090^2; only rotor 1."""
    out = mixer.mix(HOVER_THRUST, np.array([0.0, 2.0, 0.0]))
    w_hover_sq = -HOVER_THRUST / (4.0 * B)
    assert out.clipped_count == 1
    assert out.clipping[0] == pytest.approx(w_hover_sq + 2.0 / (2 * D * B)
                                            - VEHICLE.max_rotor_speed**2, rel=RTOL)
    np.testing.assert_array_equal(out.clipping[1:], 0.0)
    assert abs(out.rotor_speeds[0]) == VEHICLE.max_rotor_speed


def test_clipping_at_min_rotor_speed() -> None:
    vehicle = VehicleParams(min_rotor_speed=200.0)
    out = ControlMixer(vehicle, ENV).mix(-4.0 * B * 100.0**2, np.zeros(3))
    np.testing.assert_allclose(np.abs(out.rotor_speeds), 200.0, rtol=RTOL)
    np.testing.assert_allclose(out.clipping, 100.0**2 - 200.0**2, rtol=RTOL)
    assert out.clipped_count == 4


def test_negative_request_gives_stopped_rotor_not_nan(mixer: ControlMixer) -> None:
    """A roll demand larger than the thrust allows asks w2^2 < 0: rotor 2 stops (speed 0)."""
    out = mixer.mix(-0.1 * VEHICLE.mass * ENV.gravity, np.array([2.0, 0.0, 0.0]))
    assert out.requested_sq[1] < 0.0
    assert out.rotor_speeds[1] == 0.0
    assert np.all(np.isfinite(out.rotor_speeds))
    assert out.clipping[1] == out.requested_sq[1]
    assert out.clipped_count == 1


def test_drake_ports_match_mix(mixer: ControlMixer) -> None:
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


@pytest.mark.parametrize("vehicle, env, name", [
    (None, ENV, "vehicle"), (VEHICLE, {"gravity": 9.81}, "env")])
def test_invalid_constructor_args(vehicle, env, name: str) -> None:
    with pytest.raises(TypeError, match=name):
        ControlMixer(vehicle, env)
