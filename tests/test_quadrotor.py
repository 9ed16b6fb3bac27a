"""QuadrotorPlant and the rotor model: equilibrium, moment signs, flapping, free motion."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Gain

from slung_drake.layouts import PlantState
from slung_drake.params import (
    EnvironmentParams,
    FlappingLimits,
    LoadParams,
    ParameterError,
    VehicleParams,
)
from slung_drake.physics.aero import drag_force
from slung_drake.physics.envelope import GimbalLockError, ModelEnvelopeError
from slung_drake.physics.frames import rotation_matrix
from slung_drake.physics.rotor import SPIN_DIRECTIONS, RotorModel
from slung_drake.systems.mixer import ControlMixer
from slung_drake.systems.quadrotor import QuadrotorPlant, euler_rates

VEHICLE = VehicleParams()
ENV = EnvironmentParams()
LOAD = LoadParams()
B = VEHICLE.thrust_constant(ENV)
K = VEHICLE.torque_constant(ENV)
D = VEHICLE.arm_length
H = VEHICLE.rotor_height
J = np.array(VEHICLE.inertia)
G = ENV.gravity
GAMMA = VEHICLE.lock_number(ENV)
W_HOVER = math.sqrt((VEHICLE.mass + LOAD.mass) * G / (4.0 * B))
HOVER_SPEEDS = W_HOVER * SPIN_DIRECTIONS
# Exact identities (a few float operations on O(1..1e6) numbers): round-off ~1e-14 relative.
RTOL = 1e-9


def _plant_context(plant: QuadrotorPlant, state=None, speeds=HOVER_SPEEDS,
                   external=(0.0, 0.0, 0.0), wind=(0.0, 0.0, 0.0)):
    context = plant.CreateDefaultContext()
    if state is not None:
        context.SetContinuousState(state)
    plant.GetInputPort("rotor_speeds").FixValue(context, np.asarray(speeds, float))
    plant.GetInputPort("external_force").FixValue(context, np.asarray(external, float))
    plant.GetInputPort("wind").FixValue(context, np.asarray(wind, float))
    return context


def _derivatives(plant: QuadrotorPlant, **kwargs) -> np.ndarray:
    context = _plant_context(plant, **kwargs)
    return plant.EvalTimeDerivatives(context).CopyToVector()


@pytest.fixture(scope="module")
def plant() -> QuadrotorPlant:
    return QuadrotorPlant(VEHICLE, ENV)


def test_ports_and_state_layout(plant: QuadrotorPlant) -> None:
    assert plant.num_continuous_states() == PlantState.SIZE
    sizes = {plant.get_input_port(i).get_name(): plant.get_input_port(i).size()
             for i in range(plant.num_input_ports())}
    assert sizes == {"rotor_speeds": 4, "external_force": 3, "wind": 3, "cable_snap": 4}
    assert plant.GetOutputPort("plant_state").size() == 12
    assert plant.GetOutputPort("non_cable_force").size() == 3


def test_hover_with_cable_weight_stays_put() -> None:
    """Mixer at -(M+m) g feeding the plant, cable force +m g e3: all accelerations cancel
    analytically, so over 2 s only float round-off (~1e-15 m/s^2 -> ~1e-15 m) can move it;
    1e-9 m / 1e-9 rad are far below anything physical and far above round-off."""
    builder = DiagramBuilder()
    plant = builder.AddSystem(QuadrotorPlant(VEHICLE, ENV))
    mixer = builder.AddSystem(ControlMixer(VEHICLE, ENV))
    thrust = builder.AddSystem(ConstantVectorSource([-(VEHICLE.mass + LOAD.mass) * G]))
    torques = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    cable = builder.AddSystem(ConstantVectorSource([0.0, 0.0, LOAD.mass * G]))
    builder.Connect(thrust.get_output_port(), mixer.GetInputPort("thrust"))
    builder.Connect(torques.get_output_port(), mixer.GetInputPort("torques"))
    builder.Connect(mixer.GetOutputPort("rotor_speeds"), plant.GetInputPort("rotor_speeds"))
    builder.Connect(cable.get_output_port(), plant.GetInputPort("external_force"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant_context = plant.GetMyContextFromRoot(simulator.get_mutable_context())
    start = np.zeros(PlantState.SIZE)
    start[PlantState.POSITION] = (1.0, -2.0, -2.0)
    plant_context.SetContinuousState(start)
    np.testing.assert_allclose(np.abs(mixer.GetOutputPort("rotor_speeds").Eval(
        mixer.GetMyContextFromRoot(simulator.get_context()))), W_HOVER, rtol=RTOL)
    simulator.AdvanceTo(2.0)
    final = plant.GetOutputPort("plant_state").Eval(plant_context)
    np.testing.assert_allclose(final, start, atol=1e-9)


def test_non_cable_force_at_hover_is_minus_load_weight(plant: QuadrotorPlant) -> None:
    context = _plant_context(plant, external=(5.0, -3.0, 100.0))
    np.testing.assert_allclose(plant.GetOutputPort("non_cable_force").Eval(context),
                               [0.0, 0.0, -LOAD.mass * G], atol=RTOL * VEHICLE.mass * G)


def test_non_cable_force_has_no_feedthrough_from_external_force(plant: QuadrotorPlant) -> None:
    ext = plant.GetInputPort("external_force").get_index()
    out = plant.GetOutputPort("non_cable_force").get_index()
    assert not plant.HasDirectFeedthrough(ext, out)
    assert plant.HasDirectFeedthrough(plant.GetInputPort("rotor_speeds").get_index(), out)
    assert plant.HasDirectFeedthrough(plant.GetInputPort("wind").get_index(), out)
    # Closing the loop non_cable_force -> external_force must build (no algebraic loop).
    builder = DiagramBuilder()
    quad = builder.AddSystem(QuadrotorPlant(VEHICLE, ENV))
    speeds = builder.AddSystem(ConstantVectorSource(HOVER_SPEEDS))
    loop = builder.AddSystem(Gain(-0.5, 3))
    builder.Connect(speeds.get_output_port(), quad.GetInputPort("rotor_speeds"))
    builder.Connect(quad.GetOutputPort("non_cable_force"), loop.get_input_port())
    builder.Connect(loop.get_output_port(), quad.GetInputPort("external_force"))
    Simulator(builder.Build()).AdvanceTo(0.01)


def test_more_front_rotor_speed_pitches_nose_up(plant: QuadrotorPlant) -> None:
    """Rotor 1 (front) +50 rad/s: q_dot = d b (w1^2 - wh^2) / Jyy > 0 (nose up in z-down ZYX),
    no roll; its reaction torque (w1 < 0) yaws the body by +k (w1^2 - wh^2) / Jzz."""
    speeds = HOVER_SPEEDS.copy()
    speeds[0] = -(W_HOVER + 50.0)
    xdot = _derivatives(plant, speeds=speeds)
    extra = speeds[0] ** 2 - W_HOVER**2
    omega_dot = xdot[PlantState.BODY_RATES]
    assert omega_dot[1] > 0.0
    np.testing.assert_allclose(omega_dot, [0.0, D * B * extra / J[1], K * extra / J[2]],
                               rtol=RTOL, atol=1e-12)


def test_more_right_rotor_speed_rolls_left(plant: QuadrotorPlant) -> None:
    """Rotor 2 (right) +50 rad/s lifts the right side: p_dot = -d b dw^2 / Jxx < 0."""
    speeds = HOVER_SPEEDS.copy()
    speeds[1] = W_HOVER + 50.0
    omega_dot = _derivatives(plant, speeds=speeds)[PlantState.BODY_RATES]
    extra = speeds[1] ** 2 - W_HOVER**2
    np.testing.assert_allclose(omega_dot, [-D * B * extra / J[0], 0.0, -K * extra / J[2]],
                               rtol=RTOL, atol=1e-12)


def test_spin_pattern_gives_yaw_sign(plant: QuadrotorPlant) -> None:
    """Speeding up 1 and 3 (negative spin) yaws nose right, +2 k dw^2 / Jzz, and nothing
    else; speeding up 2 and 4 yaws left. This is the k (w1^2 - w2^2 + w3^2 - w4^2) of
    docs/model.md#mixer."""
    for rotors, sign in (((0, 2), 1.0), ((1, 3), -1.0)):
        speeds = HOVER_SPEEDS.copy()
        speeds[list(rotors)] *= 1.05
        extra = (1.05**2 - 1.0) * W_HOVER**2
        omega_dot = _derivatives(plant, speeds=speeds)[PlantState.BODY_RATES]
        np.testing.assert_allclose(omega_dot, [0.0, 0.0, sign * 2 * K * extra / J[2]],
                                   rtol=RTOL, atol=1e-12)


def _spec_flapping(mu: float, lambda_c: float = 0.0) -> float:
    """Longitudinal flapping beta(mu, lambda_c), docs/model.md#rotor-thrust-and-blade-flapping."""
    theta0 = VEHICLE.root_angle
    theta1 = VEHICLE.tip_angle - VEHICLE.root_angle
    return ((8.0 / 3.0 * theta0 + 2.0 * theta1) * mu - 2.0 * lambda_c * mu) / (1.0 - mu**2 / 2.0)


def test_forward_flight_flapping_tilts_thrust_back() -> None:
    """Moving +x through still air: every rotor flaps back, a1s = beta(mu) > 0 with
    b1s = 0, and its thrust gets a -x component b w^2 sin(a1s)."""
    rotors = RotorModel.from_params(VEHICLE, ENV)
    speed = 5.0
    wrench = rotors.evaluate(HOVER_SPEEDS, np.array([speed, 0.0, 0.0]), np.zeros(3))
    expected = _spec_flapping(speed / (W_HOVER * VEHICLE.rotor_radius))
    assert expected > 0.0
    np.testing.assert_allclose(wrench.a1s, expected, rtol=RTOL)
    np.testing.assert_allclose(wrench.b1s, 0.0, atol=1e-15)
    np.testing.assert_allclose(wrench.thrust[:, 0], -B * W_HOVER**2 * np.sin(expected),
                               rtol=RTOL)
    # Sideways flight (+y) flaps the discs towards -y: b1s = -beta < 0.
    side = rotors.evaluate(HOVER_SPEEDS, np.array([0.0, speed, 0.0]), np.zeros(3))
    np.testing.assert_allclose(side.b1s, -expected, rtol=RTOL)
    assert np.all(side.thrust[:, 1] < 0.0)
    # Adding a body-z velocity enters through lambda_c = V_z / (|w| r) (the published sign,
    # docs/model.md#where-the-paper-is-silent-or-unreadable).
    tip = W_HOVER * VEHICLE.rotor_radius
    sinking = rotors.evaluate(HOVER_SPEEDS, np.array([speed, 0.0, 2.0]), np.zeros(3))
    np.testing.assert_allclose(sinking.a1s, _spec_flapping(speed / tip, 2.0 / tip), rtol=RTOL)


def test_airspeed_uses_body_frame_and_wind() -> None:
    """The rotors see R^T (v - wind): flying +x, flying +y with yaw 90 deg, and hovering in a
    -x wind give the same flapping (body drag off so only rotor forces differ)."""
    plant = QuadrotorPlant(VEHICLE, ENV, body_drag=False)
    moving = np.zeros(PlantState.SIZE)
    moving[PlantState.VELOCITY] = (5.0, 0.0, 0.0)
    yawed = np.zeros(PlantState.SIZE)
    yawed[PlantState.EULER] = (0.0, 0.0, math.pi / 2)
    yawed[PlantState.VELOCITY] = (0.0, 5.0, 0.0)
    reference = plant.rotor_wrench(_plant_context(plant, state=moving))[0]
    for context in (_plant_context(plant, state=yawed),
                    _plant_context(plant, wind=(-5.0, 0.0, 0.0))):
        wrench = plant.rotor_wrench(context)[0]
        np.testing.assert_allclose(wrench.a1s, reference.a1s, rtol=1e-12)
        np.testing.assert_allclose(wrench.force, reference.force, rtol=1e-12, atol=1e-12)
    assert reference.force[0] < 0.0


def test_flapping_rate_terms_damp_body_rates() -> None:
    """With a body rate, the rate terms -16 q / (gamma |w|) tilt each thrust so that, acting
    at the rotor height h < 0 (above the CoG), the moment opposes the rate: per axis
    ~ 4 h b w (16 / gamma) rate. The neglected terms (omega x D_i inflow, sin/cos beyond first
    order) are < 1e-3 of it at 1 rad/s, so a 1 % tolerance is generous but sign-exact."""
    rotors = RotorModel.from_params(VEHICLE, ENV)
    linear = 4.0 * H * B * W_HOVER * 16.0 / GAMMA
    for axis in (0, 1):
        rates = np.zeros(3)
        rates[axis] = 1.0
        flapped = rotors.evaluate(HOVER_SPEEDS, np.zeros(3), rates).moment
        rigid = rotors.evaluate(HOVER_SPEEDS, np.zeros(3), rates, flapping=False).moment
        damping = flapped[axis] - rigid[axis]
        assert damping < 0.0
        assert damping == pytest.approx(linear, rel=1e-2)


def test_flapping_limits_inactive_in_normal_flight() -> None:
    """10 m/s airspeed and 2 rad/s rates at hover speed: caps at their widest change nothing."""
    state = (HOVER_SPEEDS, np.array([8.0, -6.0, 1.0]), np.array([2.0, -2.0, 1.0]))
    default = RotorModel.from_params(VEHICLE, ENV).evaluate(*state)
    wide = RotorModel.from_params(VEHICLE, ENV, FlappingLimits(1.414, 1.57)).evaluate(*state)
    np.testing.assert_array_equal(default.a1s, wide.a1s)
    np.testing.assert_array_equal(default.b1s, wide.b1s)


def test_stopped_and_slow_rotors_are_finite() -> None:
    """w = 0 gives exactly no thrust and no flapping; very slow rotors give tiny finite
    forces (<= b w^2) rather than the 1/|w| blow-up of the uncapped formulas."""
    rotors = RotorModel.from_params(VEHICLE, ENV)
    air, rates = np.array([3.0, 1.0, -2.0]), np.array([1.0, -1.0, 0.5])
    stopped = rotors.evaluate(np.zeros(4), air, rates)
    np.testing.assert_array_equal(stopped.thrust, 0.0)
    np.testing.assert_array_equal(stopped.a1s, 0.0)
    np.testing.assert_array_equal(stopped.moment, 0.0)
    slow = rotors.evaluate(np.array([-1e-3, 2.0, -0.5, 1e-6]), air, rates)
    assert np.all(np.isfinite(slow.thrust))
    assert np.all(np.abs(slow.a1s) <= FlappingLimits().max_flapping_angle)
    np.testing.assert_allclose(np.linalg.norm(slow.thrust, axis=1),
                               B * np.array([1e-3, 2.0, 0.5, 1e-6]) ** 2, rtol=1e-12)


def test_free_fall_without_drag_accelerates_at_g() -> None:
    """Zero rotor speeds, no drag: z = z0 + g t^2 / 2 exactly (the integrator is exact for a
    constant acceleration, so only round-off remains)."""
    plant = QuadrotorPlant(VEHICLE, ENV, body_drag=False)
    simulator = Simulator(plant)
    context = simulator.get_mutable_context()
    _fix_inputs(plant, context, np.zeros(4))
    t = 1.0
    simulator.AdvanceTo(t)
    x = context.get_continuous_state_vector().CopyToVector()
    np.testing.assert_allclose(x[PlantState.POSITION], [0.0, 0.0, 0.5 * G * t**2], rtol=1e-9,
                               atol=1e-12)
    np.testing.assert_allclose(x[PlantState.VELOCITY], [0.0, 0.0, G * t], rtol=1e-9, atol=1e-12)


def test_free_fall_with_body_drag_matches_tanh_law() -> None:
    """Quadratic drag: v(t) = v_t tanh(g t / v_t), v_t = sqrt(g / c), c = rho Cd A / (2 M);
    integrator accuracy 1e-10 makes 1e-7 relative a safe bound."""
    plant = QuadrotorPlant(VEHICLE, ENV)
    simulator = Simulator(plant)
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    context = simulator.get_mutable_context()
    _fix_inputs(plant, context, np.zeros(4))
    t = 1.5
    simulator.AdvanceTo(t)
    c = 0.5 * ENV.air_density * VEHICLE.drag_coeff * VEHICLE.drag_area / VEHICLE.mass
    v_terminal = math.sqrt(G / c)
    vz = context.get_continuous_state_vector().CopyToVector()[PlantState.VZ]
    assert vz == pytest.approx(v_terminal * math.tanh(G * t / v_terminal), rel=1e-7)
    assert vz < G * t - 0.1  # and the drag is not negligible here (about 0.6 m/s lost)


def test_torque_free_tumble_conserves_momentum_and_energy() -> None:
    """Stopped rotors, asymmetric inertia, initial body rates: inertial angular momentum
    R J omega and 0.5 omega' J omega stay constant. This checks the Euler equations, the ZYX
    kinematics and R together; at accuracy 1e-10 over 1 s, 1e-7 relative is safe."""
    vehicle = VehicleParams(inertia=(0.082, 0.11, 0.149))
    plant = QuadrotorPlant(vehicle, ENV, body_drag=False)
    simulator = Simulator(plant)
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    context = simulator.get_mutable_context()
    start = np.zeros(PlantState.SIZE)
    start[PlantState.EULER] = (0.2, -0.3, 0.4)
    start[PlantState.BODY_RATES] = (0.4, 0.3, 1.0)
    context.SetContinuousState(start)
    _fix_inputs(plant, context, np.zeros(4))
    inertia = np.array(vehicle.inertia)

    def invariants(x: np.ndarray) -> tuple[np.ndarray, float]:
        omega = x[PlantState.BODY_RATES]
        spin = inertia * omega
        return rotation_matrix(*x[PlantState.EULER]) @ spin, 0.5 * omega @ spin

    h0, e0 = invariants(start)
    simulator.AdvanceTo(1.0)
    x = context.get_continuous_state_vector().CopyToVector()
    assert abs(x[PlantState.EULER][1]) < 1.2  # stayed clear of gimbal lock
    h1, e1 = invariants(x)
    # It really tumbled:
    assert np.linalg.norm(x[PlantState.BODY_RATES] - start[PlantState.BODY_RATES]) > 0.05
    np.testing.assert_allclose(h1, h0, rtol=0, atol=1e-7 * np.linalg.norm(h0))
    assert e1 == pytest.approx(e0, rel=1e-7)


def test_euler_rates_reproduce_body_rates() -> None:
    """R(eta + eps eta_dot) ~ R (I + eps [omega]x): central differences, error O(eps^2)."""
    euler = np.array([0.3, -0.7, 1.1])
    omega = np.array([0.5, -1.2, 0.8])
    eta_dot = euler_rates(euler, omega)
    eps = 1e-6
    r_dot = (rotation_matrix(*(euler + eps * eta_dot))
             - rotation_matrix(*(euler - eps * eta_dot))) / (2 * eps)
    skew = rotation_matrix(*euler).T @ r_dot
    np.testing.assert_allclose([skew[2, 1], skew[0, 2], skew[1, 0]], omega, atol=1e-8)
    np.testing.assert_allclose(skew + skew.T, 0.0, atol=1e-8)


def test_body_drag_enters_non_cable_force() -> None:
    wind = np.array([3.0, -1.0, 0.5])
    with_drag = QuadrotorPlant(VEHICLE, ENV)
    without = QuadrotorPlant(VEHICLE, ENV, body_drag=False)
    difference = (with_drag.GetOutputPort("non_cable_force").Eval(
        _plant_context(with_drag, wind=wind))
        - without.GetOutputPort("non_cable_force").Eval(_plant_context(without, wind=wind)))
    np.testing.assert_allclose(
        difference, drag_force(np.zeros(3), wind, VEHICLE.drag_coeff, VEHICLE.drag_area,
                               ENV.air_density), rtol=RTOL)


def test_gimbal_lock_is_refused_as_leaving_the_model_envelope(plant: QuadrotorPlant) -> None:
    state = np.zeros(PlantState.SIZE)
    state[PlantState.EULER] = (0.0, math.pi / 2, 0.0)
    plant.set_name("the_plant")
    with pytest.raises(GimbalLockError, match="singularity") as raised:
        _derivatives(plant, state=state)
    assert isinstance(raised.value, ModelEnvelopeError)
    assert raised.value.kind == "gimbal_lock" and raised.value.block == "the_plant"
    with pytest.raises(GimbalLockError) as direct:  # the bare function knows no block
        euler_rates(state[PlantState.EULER], np.zeros(3))
    assert direct.value.block is None


@pytest.mark.parametrize("kwargs, name", [
    ({"vehicle": None}, "vehicle"), ({"env": 9.81}, "env"), ({"flapping": "yes"}, "flapping"),
    ({"body_drag": 1}, "body_drag"), ({"flapping_limits": (0.5, 0.3)}, "flapping_limits")])
def test_invalid_constructor_args(kwargs: dict, name: str) -> None:
    args = {"vehicle": VEHICLE, "env": ENV, **kwargs}
    with pytest.raises(TypeError, match=name):
        QuadrotorPlant(**args)


@pytest.mark.parametrize("field, value", [
    ("max_advance_ratio", 1.5), ("max_advance_ratio", 0.0), ("max_flapping_angle", -0.1)])
def test_invalid_flapping_limits(field: str, value: float) -> None:
    with pytest.raises(ParameterError, match=rf"FlappingLimits\.{field}.*allowed"):
        FlappingLimits(**{field: value})


def _fix_inputs(plant: QuadrotorPlant, context, speeds: np.ndarray) -> None:
    plant.GetInputPort("rotor_speeds").FixValue(context, speeds)
    plant.GetInputPort("external_force").FixValue(context, np.zeros(3))
    plant.GetInputPort("wind").FixValue(context, np.zeros(3))


def _one_rotor(w: float, position: np.ndarray, air: np.ndarray, rates: np.ndarray,
               limits: FlappingLimits) -> tuple[np.ndarray, float, float]:
    """Rotor i alone, scalar by scalar from the rotor module's docstring: (T_i, a1s, b1s)."""
    if w == 0.0:
        return np.zeros(3), 0.0, 0.0
    p, q, r = rates
    lever = (q * position[2] - r * position[1], r * position[0] - p * position[2],
             p * position[1] - q * position[0])  # omega x D_i
    vx, vy, vz = (lever[k] + air[k] for k in range(3))
    tip = abs(w) * VEHICLE.rotor_radius
    mu = min(math.hypot(vx, vy) / tip, limits.max_advance_ratio)
    j = math.atan2(vy, vx)
    beta = _spec_flapping(mu, vz / tip)
    cap = limits.max_flapping_angle
    a1s = min(max(beta * math.cos(j) - 16.0 * q / (GAMMA * abs(w)), -cap), cap)
    b1s = min(max(-beta * math.sin(j) - 16.0 * p / (GAMMA * abs(w)), -cap), cap)
    thrust = B * w * w * np.array([-math.cos(b1s) * math.sin(a1s), math.sin(b1s),
                                   -math.cos(a1s) * math.cos(b1s)])
    return thrust, a1s, b1s


def test_vectorised_rotors_equal_the_rotor_by_rotor_formulas() -> None:
    """The four rotors evaluated as arrays equal the docstring's formulas applied to one rotor
    at a time (plain floats, no shared arrays) over random flight conditions, stopped and
    capped rotors included. The same operations in another order differ by round-off
    (~1e-16 relative of O(1..50) N and N m quantities), so 1e-12 is tight yet safe."""
    rng = np.random.default_rng(7)
    rotors = RotorModel.from_params(VEHICLE, ENV)
    positions = rotors.positions
    for trial in range(300):
        w = SPIN_DIRECTIONS * rng.uniform(0.0, VEHICLE.max_rotor_speed, 4)
        if trial % 5 == 0:
            w[rng.integers(4)] = 0.0  # a stopped rotor
        if trial % 7 == 0:
            w[rng.integers(4)] = 1.0  # a slow rotor: the caps bind
        air, rates = rng.normal(0.0, 6.0, 3), rng.normal(0.0, 2.0, 3)
        got = rotors.evaluate(w, air, rates)
        singles = [_one_rotor(w[i], positions[i], air, rates, rotors.limits) for i in range(4)]
        thrust = np.array([s[0] for s in singles])
        moment = sum(np.cross(positions[i], thrust[i]) for i in range(4)) \
            - K * np.array([0.0, 0.0, sum(w[i] * abs(w[i]) for i in range(4))])
        np.testing.assert_allclose(got.a1s, [s[1] for s in singles], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got.b1s, [s[2] for s in singles], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got.thrust, thrust, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got.force, thrust.sum(axis=0), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got.moment, moment, rtol=1e-12, atol=1e-12)
