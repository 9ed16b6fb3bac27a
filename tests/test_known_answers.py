"""Known answers for every number the toolbox reports and every force its plant applies.

Each expected value is computed here independently of the code under test: by hand from the
definition (the arithmetic written out), in closed form, or by a second method (the cable
coupling from a linear solve of Newton's equations with the constraint, not from its closed
form). Inputs are chosen so that each term of a formula changes the answer: non-zero wind and
velocities together, unequal rotor speeds, errors that vary along a flight. Tolerances: the
arithmetic is a few double-precision operations, exact to ~1e-15 relative; 1e-12 leaves room
for the reordered sums and still catches any wrong sign, factor or term.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from slung_drake.layouts import CableState, Input, PlantState, PredictionState
from slung_drake.params import (
    STATE_NAMES,
    ControlConstraints,
    EnvironmentParams,
    FlappingLimits,
    LoadParams,
    VehicleParams,
)
from slung_drake.physics.aero import drag_force, drag_gain, gained_drag
from slung_drake.physics.dynamics import PredictionModel, cable_coupling, load_positions
from slung_drake.physics.rotor import RotorModel, rotor_positions, rotor_wrench
from slung_drake.simulation.metrics import METRIC_KEYS, FlightLog, compute_metrics
from slung_drake.sweep.report import summary_table
from slung_drake.sweep.spec import Sweep

REL = 1e-12
VEHICLE, LOAD, ENV = VehicleParams(), LoadParams(), EnvironmentParams()


# --- Drag ---------------------------------------------------------------------------------------
def test_drag_is_half_rho_cd_a_times_speed_times_the_relative_wind() -> None:
    # v_rel = wind - v = (3, 4, 12), |v_rel| = 13 m/s.
    velocity, wind = np.array([1.0, -2.0, 0.5]), np.array([4.0, 2.0, 12.5])
    rho, cd, area = 1.184, 1.2, 0.1
    expected = 0.5 * rho * cd * area * 13.0 * np.array([3.0, 4.0, 12.0])
    np.testing.assert_allclose(drag_force(velocity, wind, cd, area, rho), expected, rtol=REL)
    assert drag_gain(cd, area, rho) == pytest.approx(0.5 * 1.184 * 1.2 * 0.1, rel=REL)
    np.testing.assert_allclose(gained_drag(0.25, np.array([3.0, 4.0, 12.0])),
                               0.25 * 13.0 * np.array([3.0, 4.0, 12.0]), rtol=REL)
    # Rows of a batch: the second row's v_rel = (0, -6, 8), |v_rel| = 10.
    batch = drag_force(np.array([velocity, [1.0, 6.0, -8.0]]),
                       np.array([wind, [1.0, 0.0, 0.0]]), cd, area, rho)
    np.testing.assert_allclose(batch[1], 0.5 * rho * cd * area * 10.0 * np.array([0, -6, 8.0]),
                               rtol=REL)


# --- Rotors -------------------------------------------------------------------------------------
B = VEHICLE.thrust_coeff * ENV.air_density * math.pi * VEHICLE.rotor_radius**4  # Ct rho A r^2
K = (VEHICLE.thrust_coeff * math.sqrt(VEHICLE.thrust_coeff / 2.0) * ENV.air_density * math.pi
     * VEHICLE.rotor_radius**5)                                                   # Cq rho A r^3
D, H = VEHICLE.arm_length, VEHICLE.rotor_height
SPEEDS = np.array([-1000.0, 1010.0, -1020.0, 990.0])  # signed: 1 and 3 negative


def _rotors(**limits: float) -> RotorModel:
    return RotorModel.from_params(VEHICLE, ENV, FlappingLimits(**limits) if limits else None)


def test_rotor_constants_are_the_blade_element_closed_forms() -> None:
    rotors = _rotors()
    assert rotors.thrust_constant == pytest.approx(B, rel=REL)
    assert rotors.torque_constant == pytest.approx(K, rel=REL)
    blade_inertia = (VEHICLE.blade_mass * (VEHICLE.rotor_radius - VEHICLE.clamp_offset) ** 2 / 4
                     + VEHICLE.clamp_mass * VEHICLE.clamp_offset**2 / 4)
    gamma = (ENV.air_density * VEHICLE.lift_slope * VEHICLE.blade_chord
             * VEHICLE.rotor_radius**4 / blade_inertia)
    assert rotors.lock_number == pytest.approx(gamma, rel=REL)
    np.testing.assert_array_equal(rotor_positions(VEHICLE),
                                  [[D, 0, H], [0, D, H], [-D, 0, H], [0, -D, H]])


def test_thrust_and_moments_without_flapping_are_b_w2_up_and_the_lever_arms() -> None:
    wrench = _rotors().evaluate(SPEEDS, np.zeros(3), np.zeros(3), flapping=False)
    thrusts = B * SPEEDS**2
    np.testing.assert_allclose(wrench.thrust, np.column_stack(
        [np.zeros(4), np.zeros(4), -thrusts]), rtol=REL)
    np.testing.assert_allclose(wrench.force, [0.0, 0.0, -thrusts.sum()], rtol=REL)
    # D_i x T_i with T_i = (0, 0, -t_i): rotor 2 at +y rolls left, 4 at -y rolls right, ...
    roll = D * (thrusts[3] - thrusts[1])
    pitch = D * (thrusts[0] - thrusts[2])
    yaw = -K * np.sum(SPEEDS * np.abs(SPEEDS))  # Q_i = -k w_i |w_i| e3
    np.testing.assert_allclose(wrench.moment, [roll, pitch, yaw], rtol=1e-10, atol=1e-12)
    assert yaw == pytest.approx(K * (1000.0**2 - 1010.0**2 + 1020.0**2 - 990.0**2), rel=REL)


def _beta(mu: float, lambda_c: float) -> float:
    """Pounds' coning-free flapping magnitude, written out (rotor.py's module docstring)."""
    theta0, theta1 = VEHICLE.root_angle, VEHICLE.tip_angle - VEHICLE.root_angle
    return ((8.0 / 3.0 * theta0 + 2.0 * theta1) * mu - 2.0 * lambda_c * mu) / (1.0 - mu**2 / 2)


def _one_rotor(w: float, v_air, omega, **limits: float):
    """rotor_wrench for one rotor at the CoG (D = 0: no omega x D term) and three stopped."""
    rotors = _rotors(**limits)
    constants = list(rotors.kernel_constants())
    constants[0] = np.zeros((4, 3))
    return rotor_wrench(np.array([w, 0.0, 0.0, 0.0]), np.asarray(v_air, dtype=float),
                        np.asarray(omega, dtype=float), True, *constants)


def test_forward_and_vertical_airspeed_flap_the_thrust_backwards() -> None:
    w, vx, vz = 1000.0, 8.0, -1.5
    thrust, a1s, b1s, _, _ = _one_rotor(w, [vx, 0.0, vz], np.zeros(3))
    tip = w * VEHICLE.rotor_radius
    a = _beta(vx / tip, vz / tip)  # j = atan2(0, vx) = 0: all longitudinal
    assert a1s[0] == pytest.approx(a, rel=REL) and b1s[0] == 0.0
    assert np.all(a1s[1:] == 0.0) and np.all(thrust[1:] == 0.0)  # stopped rotors
    np.testing.assert_allclose(thrust[0], B * w**2 * np.array(
        [-math.sin(a), 0.0, -math.cos(a)]), rtol=REL)


def test_sideways_airspeed_flaps_laterally_and_body_rates_add_their_terms() -> None:
    w, vy, p, q = 1000.0, 6.0, 0.3, -0.2
    thrust, a1s, b1s, _, _ = _one_rotor(w, [0.0, vy, 0.0], [p, q, 0.0])
    tip = w * VEHICLE.rotor_radius
    beta = _beta(vy / tip, 0.0)     # j = atan2(vy, 0) = pi/2
    rate = 16.0 / (_rotors().lock_number * w)
    expected_a = beta * math.cos(math.pi / 2) - rate * q
    expected_b = -beta * math.sin(math.pi / 2) - rate * p
    assert a1s[0] == pytest.approx(expected_a, rel=1e-9)
    assert b1s[0] == pytest.approx(expected_b, rel=REL)
    np.testing.assert_allclose(thrust[0], B * w**2 * np.array(
        [-math.cos(expected_b) * math.sin(expected_a), math.sin(expected_b),
         -math.cos(expected_a) * math.cos(expected_b)]), rtol=1e-9)


def test_body_rates_move_an_off_centre_hub_through_the_air() -> None:
    # Hub velocity omega x D (numpy's cross product, a second method) plus the airspeed, for
    # every rate component and a hub off both axes; then the flapping law written out.
    w, omega, v_air = -1000.0, np.array([0.4, -0.3, 0.5]), np.array([3.0, -2.0, 0.7])
    hub = np.array([D, 0.05, H])
    constants = list(_rotors().kernel_constants())
    constants[0] = np.array([hub, np.zeros(3), np.zeros(3), np.zeros(3)])
    _, a1s, b1s, _, _ = rotor_wrench(np.array([w, 0.0, 0.0, 0.0]), v_air, omega, True,
                                     *constants)
    vx, vy, vz = np.cross(omega, hub) + v_air
    tip = abs(w) * VEHICLE.rotor_radius
    beta = _beta(math.hypot(vx, vy) / tip, vz / tip)
    j = math.atan2(vy, vx)
    rate = 16.0 / (_rotors().lock_number * abs(w))
    assert a1s[0] == pytest.approx(beta * math.cos(j) - rate * omega[1], rel=1e-12)
    assert b1s[0] == pytest.approx(-beta * math.sin(j) - rate * omega[0], rel=1e-12)


def test_the_total_force_and_moment_sum_the_flapped_thrusts_and_their_lever_arms() -> None:
    # Four flapping rotors (forward and side airspeed, all three rates): the totals against
    # numpy's sum and cross products of the per-rotor thrusts, plus the reaction torque.
    wrench = _rotors().evaluate(SPEEDS, np.array([6.0, -3.0, 0.8]), np.array([0.3, -0.4, 0.2]))
    assert np.abs(wrench.thrust[:, :2]).min() > 1e-3  # every rotor tilted both ways
    np.testing.assert_allclose(wrench.force, wrench.thrust.sum(axis=0), rtol=REL)
    positions = rotor_positions(VEHICLE)
    expected = np.cross(positions, wrench.thrust).sum(axis=0)
    expected[2] -= K * np.sum(SPEEDS * np.abs(SPEEDS))
    np.testing.assert_allclose(wrench.moment, expected, rtol=1e-10, atol=1e-12)


def test_the_flapping_caps_bound_the_advance_ratio_and_the_angles() -> None:
    w = 200.0
    tip = w * VEHICLE.rotor_radius
    _, a1s, _, _, _ = _one_rotor(w, [30.0, 0.0, 0.0], np.zeros(3),
                                 max_advance_ratio=0.3, max_flapping_angle=1.0)
    assert 30.0 / tip > 0.3 and a1s[0] == pytest.approx(_beta(0.3, 0.0), rel=REL)
    _, a1s, _, _, _ = _one_rotor(w, [30.0, 0.0, 0.0], np.zeros(3),
                                 max_advance_ratio=0.3, max_flapping_angle=0.05)
    assert a1s[0] == 0.05  # the hinge stop


# --- The cable ----------------------------------------------------------------------------------
def _newton(rho, rho_dot, a_quad, a_load, M: float, m: float, l: float):
    """The second method: Newton for both bodies plus the constraint's second derivative,
    ``M p'' - t rho / l = M a_q``, ``m (p'' + rho'') + t rho / l = m a_l``,
    ``rho . rho'' = -|rho'|^2``, solved as one 7x7 linear system for (p'', rho'', t)."""
    rho, rho_dot = np.asarray(rho, dtype=float), np.asarray(rho_dot, dtype=float)
    A = np.zeros((7, 7))
    b = np.zeros(7)
    A[0:3, 0:3] = M * np.eye(3)
    A[0:3, 6] = -rho / l
    b[0:3] = M * np.asarray(a_quad)
    A[3:6, 0:3] = m * np.eye(3)
    A[3:6, 3:6] = m * np.eye(3)
    A[3:6, 6] = rho / l
    b[3:6] = m * np.asarray(a_load)
    A[6, 3:6] = rho
    b[6] = -rho_dot @ rho_dot
    solution = np.linalg.solve(A, b)
    return solution[0:3], solution[3:6], solution[6]


@pytest.mark.parametrize("seed", range(5))
def test_the_cable_coupling_solves_newtons_equations_with_the_constraint(seed: int) -> None:
    rng = np.random.default_rng(seed)
    l = 1.5
    r, s = rng.uniform(-0.6, 0.6, 2)
    rho = np.array([r, s, math.sqrt(l**2 - r**2 - s**2)])
    rho_dot = np.cross(rng.normal(size=3), rho)  # tangent to the sphere
    a_quad, a_load = rng.normal(0.0, 3.0, 3), np.array([0.0, 0.0, 9.81]) + rng.normal(size=3)
    M, m = 4.0, rng.uniform(0.5, 2.5)
    p_ddot, rho_ddot, tension = cable_coupling(rho, rho_dot, a_quad, a_load, M, m, l)
    expected = _newton(rho, rho_dot, a_quad, a_load, M, m, l)
    np.testing.assert_allclose(p_ddot, expected[0], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(rho_ddot, expected[1], rtol=1e-10, atol=1e-12)
    assert tension == pytest.approx(expected[2], rel=1e-10)


def test_at_hover_the_cable_carries_the_loads_weight_and_nothing_accelerates() -> None:
    model = PredictionModel.from_params(VEHICLE, LOAD, ENV)
    xdot, tension = model.rhs_components(model.hover_state(), model.hover_input())
    assert tension == pytest.approx(LOAD.mass * ENV.gravity, rel=REL)
    np.testing.assert_allclose(np.array(xdot, dtype=float), 0.0, atol=1e-12)


def test_a_load_swinging_at_rest_quad_has_the_centripetal_tension() -> None:
    # Quad and load in free fall together but the load circling at speed v on the cable: the
    # tension is the reduced mass times v^2 / l (gravity cancels in the relative motion).
    M, m, l, v = 4.0, 1.5, 1.5, 2.0
    gravity = np.array([0.0, 0.0, 9.81])
    _, rho_ddot, tension = cable_coupling([0.0, 0.0, l], [v, 0.0, 0.0], gravity, gravity,
                                          M, m, l)
    assert tension == pytest.approx(M * m / (M + m) * v**2 / l, rel=REL)
    np.testing.assert_allclose(rho_ddot, [0.0, 0.0, -v**2 / l], atol=1e-12)


def test_the_prediction_model_is_newton_with_thrust_gravity_and_the_disturbance() -> None:
    # A swinging, tilted state with a disturbance on both bodies: the model's derivative
    # against the 7x7 Newton solve, the thrust direction from Drake's rotation (R e3).
    from pydrake.math import RollPitchYaw

    model = PredictionModel.from_params(VEHICLE, LOAD, ENV)
    M, m, l, g = model.quad_mass, model.load_mass, model.cable_length, model.gravity
    x = np.zeros(12)
    x[PredictionState.VX:PredictionState.VZ + 1] = [1.0, -0.5, 0.2]
    x[[PredictionState.PHI, PredictionState.THETA]] = [0.1, -0.2]
    r, s, r_dot, s_dot = 0.3, -0.4, 0.5, 0.2
    x[[PredictionState.R, PredictionState.S, PredictionState.R_DOT, PredictionState.S_DOT]] = [
        r, s, r_dot, s_dot]
    u = np.array([0.3, -0.1, -60.0])
    disturbance = np.array([1.0, -2.0, 0.5, 0.3, 0.2, -0.4])
    e3 = RollPitchYaw(0.1, -0.2, 0.0).ToRotationMatrix().matrix()[:, 2]
    zeta = math.sqrt(l**2 - r**2 - s**2)
    rho = np.array([r, s, zeta])
    rho_dot = np.array([r_dot, s_dot, -(r * r_dot + s * s_dot) / zeta])
    a_quad = np.array([0.0, 0.0, g]) + (u[2] * e3 + disturbance[:3]) / M
    a_load = np.array([0.0, 0.0, g]) + disturbance[3:] / m
    p_ddot, rho_ddot, tension = _newton(rho, rho_dot, a_quad, a_load, M, m, l)
    xdot, model_tension = model.rhs_components(x, u, disturbance)
    xdot = np.array(xdot, dtype=float)
    np.testing.assert_allclose(xdot[PredictionState.VX:PredictionState.VZ + 1], p_ddot,
                               rtol=1e-10)
    np.testing.assert_allclose(xdot[[PredictionState.R_DOT, PredictionState.S_DOT]],
                               rho_ddot[:2], rtol=1e-10)
    np.testing.assert_allclose(xdot[[PredictionState.X, PredictionState.Y, PredictionState.Z,
                                     PredictionState.PHI, PredictionState.THETA,
                                     PredictionState.R, PredictionState.S]],
                               [1.0, -0.5, 0.2, 0.3, -0.1, r_dot, s_dot], rtol=REL)
    assert model_tension == pytest.approx(tension, rel=1e-10)
    np.testing.assert_allclose(load_positions(x[None, :], l)[0], rho, rtol=REL)


# --- The plant blocks' forces (their public ports) ---------------------------------------------
def test_the_quads_non_cable_force_is_thrust_weight_and_drag_from_its_own_velocity() -> None:
    from slung_drake.systems.quadrotor import QuadrotorPlant

    plant = QuadrotorPlant(VEHICLE, ENV, flapping=False)
    context = plant.CreateDefaultContext()
    x = np.zeros(PlantState.SIZE)
    x[PlantState.VELOCITY] = [1.0, -2.0, 0.5]
    context.SetContinuousState(x)
    plant.GetInputPort("rotor_speeds").FixValue(context, SPEEDS)
    plant.GetInputPort("wind").FixValue(context, [4.0, 2.0, 12.5])  # v_rel = (3, 4, 12)
    gain = 0.5 * ENV.air_density * VEHICLE.drag_coeff * VEHICLE.drag_area
    expected = (np.array([0.0, 0.0, -B * np.sum(SPEEDS**2)])
                + np.array([0.0, 0.0, VEHICLE.mass * ENV.gravity])
                + gain * 13.0 * np.array([3.0, 4.0, 12.0]))
    force = plant.GetOutputPort("non_cable_force").Eval(context)
    np.testing.assert_allclose(force, expected, rtol=REL)


def test_the_load_block_drags_the_load_by_its_absolute_velocity_through_the_cable() -> None:
    from slung_drake.systems.slung_load import SlungLoad

    block = SlungLoad(VEHICLE, LOAD, ENV)
    context = block.CreateDefaultContext()
    M, m, l = VEHICLE.mass, LOAD.mass, LOAD.cable_length
    r, s, r_dot, s_dot = 0.3, -0.2, 0.4, 0.5
    zeta = math.sqrt(l**2 - r**2 - s**2)
    rho = np.array([r, s, zeta])
    rho_dot = np.array([r_dot, s_dot, -(r * r_dot + s * s_dot) / zeta])
    block.set_offset(context, [r, s, r_dot, s_dot])  # taut, below the quad's plane
    plant_state = np.zeros(PlantState.SIZE)
    velocity = np.array([2.0, -1.0, 0.3])
    plant_state[PlantState.VELOCITY] = velocity
    quad_force = np.array([1.0, -2.0, -(M + m) * ENV.gravity])
    wind = np.array([-3.0, 4.0, 1.0])
    block.GetInputPort(PlantState.PORT).FixValue(context, plant_state)
    block.GetInputPort("quad_force").FixValue(context, quad_force)
    block.GetInputPort("wind").FixValue(context, wind)
    relative = wind - (velocity + rho_dot)  # the load's own velocity, not the quad's
    drag = 0.5 * ENV.air_density * LOAD.drag_coeff * LOAD.drag_area * np.linalg.norm(
        relative) * relative
    _, rho_ddot, tension = _newton(rho, rho_dot, quad_force / M,
                                   np.array([0.0, 0.0, ENV.gravity]) + drag / m, M, m, l)
    assert tension > 0.0
    assert block.GetOutputPort("cable_tension").Eval(context)[0] == pytest.approx(tension,
                                                                                  rel=1e-10)
    np.testing.assert_allclose(block.GetOutputPort("cable_force").Eval(context),
                               tension * rho / l, rtol=1e-10)
    derivatives = block.EvalTimeDerivatives(context).CopyToVector()
    np.testing.assert_allclose(derivatives[[CableState.R_DOT, CableState.S_DOT]], rho_ddot[:2],
                               rtol=1e-10)
    np.testing.assert_allclose(derivatives[[CableState.R, CableState.S]], [r_dot, s_dot],
                               rtol=REL)


# --- metrics.json -------------------------------------------------------------------------------
IDX = {name: i for i, name in enumerate(STATE_NAMES)}
LOAD_X = (0.0, 0.1, 0.3, 0.1, 0.1)  #: the load's x [m] at each sample of the hand log


def _hand_log() -> FlightLog:
    """Five samples 0.1 s apart, every column chosen so that each metric is computed by hand
    below (quad errors 0.3, 0.4, 0, 0.5, 0.1 m; swing errors 0.3, 0.04, 0.06, 0.02, 0.01 m)."""
    t = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
    reference = np.zeros((5, 12))
    reference[:, IDX["z"]] = -2.0
    reference[:, IDX["r"]] = 0.1
    state = reference.copy()
    state[:, IDX["x"]] += [0.3, 0.0, 0.0, 0.3, 0.1]
    state[:, IDX["y"]] += [0.0, 0.4, 0.0, 0.4, 0.0]
    state[:, IDX["r"]] += [0.3, 0.0, 0.06, 0.0, 0.0]
    state[:, IDX["s"]] += [0.0, 0.04, 0.0, 0.02, 0.01]
    load = np.zeros((5, 3))
    load[:, 0] = LOAD_X
    load[:, 2] = -0.5
    u = np.zeros((5, 3))
    u[:, Input.THRUST] = [-50.0, -52.0, -48.0, -70.0, -51.0]
    u[1, Input.PHI_DOT] = 10.0  # sample 1 and 3 (thrust) break Table 1's bounds
    euler = np.zeros((5, 3))
    euler[:, 0] = [0.0, 0.1, 0.0, 0.0, 0.0]
    euler[:, 1] = [0.0, 0.2, 0.0, 0.0, 0.0]
    return FlightLog(time=t, state=state, reference=reference, u=u, euler=euler,
                     load_position=load, clipped_count=np.array([0, 1, 0, 4, 0]),
                     cable_tension=np.array([14.7, 12.0, 9.5, 15.0, 14.0]),
                     slack_events=np.array([0, 0, 1, 1, 2]),
                     solve_times=np.array([4e-3, 1e-3, 3e-3, 2e-3, 5e-3]), solver_failures=2,
                     solver_suboptimal=3, estimate=None, steady_time=0.35,
                     load_parameters=np.array([[1.0, 1.2]] * 4 + [[1.4, 1.6]]),
                     identified=("cable_length",))


def test_every_metric_of_a_hand_computed_flight() -> None:
    log = _hand_log()
    l = 1.5
    m = compute_metrics(log, ControlConstraints(), l, wall_s=0.8)
    assert set(m) == set(METRIC_KEYS)
    quad_sq = [0.09, 0.16, 0.0, 0.25, 0.01]
    assert m["rmsd_quad_m"] == pytest.approx(math.sqrt(sum(quad_sq) / 5), rel=REL)
    zeta = math.sqrt(l**2 - 0.1**2)  # the reference load: (0.1, 0, zeta) below the reference
    load_error = [(x - 0.1) ** 2 + 0.0 + (-0.5 - (-2.0 + zeta)) ** 2 for x in LOAD_X]
    assert m["rmsd_load_m"] == pytest.approx(math.sqrt(sum(load_error) / 5), rel=REL)
    assert m["max_tilt_rad"] == pytest.approx(math.acos(math.cos(0.1) * math.cos(0.2)), rel=REL)
    assert (m["thrust_min_n"], m["thrust_max_n"]) == (-70.0, -48.0)
    assert m["motor_clipping_s"] == pytest.approx(2 * 0.1, rel=REL)
    assert m["constraint_violations"] == 2  # the 10 rad/s roll rate and the -70 N thrust
    assert m["ground_contact_s"] is None
    assert m["min_cable_tension_n"] == 9.5
    assert m["slack_events"] == 2
    # swing errors 0.3, 0.04, 0.06, 0.02, 0.01: last >= 5 cm at t = 0.2, settled from 0.3 s
    assert m["load_settling_s"] == pytest.approx(0.3, rel=REL)
    assert m["max_swing_m"] == pytest.approx(0.3, rel=REL)
    # solve times 1..5 ms: median 3, p95 by linear interpolation 4 + 0.8 (5 - 4) = 4.8, max 5
    assert m["solve_ms_median"] == pytest.approx(3.0, rel=REL)
    assert m["solve_ms_p95"] == pytest.approx(4.8, rel=REL)
    assert m["solve_ms_max"] == pytest.approx(5.0, rel=REL)
    assert (m["solver_failures"], m["solver_suboptimal"]) == (2, 3)
    assert m["wall_s"] == 0.8
    assert m["realtime_factor"] == pytest.approx(0.4 / 0.8, rel=REL)
    assert m["estimation_rmse_position_m"] is None
    # the window (0.35 - 1, 0.35]: samples 0..3, mean error (0.15, 0.2, 0): |.| = 0.25
    assert m["steady_offset_m"] == pytest.approx(0.25, rel=REL)
    assert m["estimated_load_mass_kg"] is None  # not identified
    assert m["estimated_cable_length_m"] == 1.6  # the last estimate


def test_ground_contact_is_the_first_sample_at_or_below_the_ground() -> None:
    log = _hand_log()
    log.load_position[3, 2] = 0.0  # z down: z >= 0 is the ground
    log.state[4, IDX["z"]] = 0.01
    m = compute_metrics(log, ControlConstraints(), 1.5, wall_s=0.8)
    assert m["ground_contact_s"] == pytest.approx(0.3, rel=REL)


def test_estimation_errors_are_rms_norms_over_the_flight() -> None:
    log = _hand_log()
    estimate = log.state.copy()
    estimate[:, IDX["x"]] += [0.1, 0.2, 0.0, 0.0, 0.0]    # position errors 0.1, 0.2, 0, 0, 0
    estimate[:, IDX["phi"]] += [0.0, 0.0, 0.03, 0.0, 0.0]
    estimate[:, IDX["theta"]] += [0.0, 0.0, 0.04, 0.0, 0.0]
    estimate[:, IDX["s"]] += [0.0, 0.0, 0.0, 0.0, 0.5]
    m = compute_metrics(FlightLog(**{**log.__dict__, "estimate": estimate}),
                        ControlConstraints(), 1.5, wall_s=0.8)
    assert m["estimation_rmse_position_m"] == pytest.approx(math.sqrt(0.05 / 5), rel=REL)
    assert m["estimation_rmse_attitude_rad"] == pytest.approx(math.sqrt(0.0025 / 5), rel=REL)
    assert m["estimation_rmse_swing_m"] == pytest.approx(math.sqrt(0.25 / 5), rel=REL)


# --- The sweep summary ------------------------------------------------------------------------
def _row(controller: str, status: str, rmsd_quad: str, settling: str = "",
         ground: str = "", slack: str = "") -> dict[str, str]:
    """A results.csv row; ``slack`` [s] is its slack time (one slack event when given)."""
    return {"index": "0", "controller": controller, "status": status, "reason": "",
            "ground_contact_s": ground, "rmsd_quad_m": rmsd_quad,
            "rmsd_load_m": str(2.0 * float(rmsd_quad)) if rmsd_quad else "",
            "load_settling_s": settling, "motor_clipping_s": "0.5" if rmsd_quad else "",
            "slack_events": ("1" if slack else "0") if rmsd_quad else "",
            "slack_time_s": (slack or "0.0") if rmsd_quad else ""}


def test_every_column_of_the_sweep_summary() -> None:
    sweep = Sweep(name="s", description="", path=None, base=None,  # type: ignore[arg-type]
                  controllers=("nmpc", "lqr"), keys=(), variants=(), flight_timeout=1.0,
                  signals=False)
    # nmpc: RMSD 1..5 (np.percentile's linear rule: p10 = 1.4, p50 = 3, p90 = 4.6), one of
    # them touched the ground, one left the envelope, one timed out without metrics; two went
    # slack, for 0.5 and 1.5 s (p10 = 0.6, p50 = 1, p90 = 1.4 of those two).
    rows = [_row("nmpc", "ok", "1.0", settling="2.0", slack="0.5"),
            _row("nmpc", "ok", "2.0", ground="1.0"),
            _row("nmpc", "ok", "3.0", settling="4.0", slack="1.5"),
            _row("nmpc", "envelope", "4.0"), _row("nmpc", "ok", "5.0"),
            _row("nmpc", "timeout", ""), _row("lqr", "error", "")]
    table = summary_table(sweep, rows).splitlines()
    assert table[0].count("|") == 12 and len(table) == 4
    cells = [c.strip() for c in table[2].strip("|").split("|")]
    assert cells == ["nmpc", "6", "50%", "4 / 1 / 1 / 0", "3 [1.4, 4.6]", "6 [2.8, 9.2]",
                     "2/6", "3 [2.2, 3.8]", "0.5 [0.5, 0.5]", "2/6", "1 [0.6, 1.4]"]
    cells = [c.strip() for c in table[3].strip("|").split("|")]
    assert cells == ["lqr", "1", "0%", "0 / 0 / 0 / 1", "-", "-", "0/1", "-", "-", "0/1", "-"]


def test_each_table_1_bound_is_a_violation_just_beyond_it_and_none_at_it() -> None:
    # One sample per bound just beyond it (8), one nominal, two at the bounds or inside the
    # 1e-9 tolerance of the commands (not violations).
    limits = ControlConstraints(roll_max=0.5, pitch_max=0.6, roll_rate_max=2.0,
                                pitch_rate_max=3.0, thrust_min=-70.0, thrust_max=-20.0,
                                swing_ratio_max=0.8)
    l, beyond, within = 1.5, 1e-6, 5e-10
    K = 17
    u = np.zeros((K, 3))
    u[:, Input.THRUST] = -50.0
    x = np.zeros((K, 12))
    x[:, IDX["z"]] = -2.0
    u[1, Input.PHI_DOT] = 2.0 + beyond
    u[2, Input.THETA_DOT] = -(3.0 + beyond)
    u[3, Input.THRUST] = -70.0 - beyond
    u[4, Input.THRUST] = -20.0 + beyond
    x[5, IDX["phi"]] = 0.5 + beyond
    x[6, IDX["theta"]] = -(0.6 + beyond)
    x[7, IDX["r"]] = 0.8 * l + beyond   # |r| / sqrt(l^2 - 0) just above 0.8
    x[8, IDX["s"]] = -(0.8 * l + beyond)
    u[9] = [-(2.0 + within), 3.0 + within, -70.0 - within]
    x[9, [IDX["phi"], IDX["theta"], IDX["r"]]] = [-0.5, 0.6, 0.75]
    u[10, Input.THRUST] = -20.0 + within
    # both offsets at once: each ratio uses the other offset (s = 0.6 m or r = 0.6 m)
    x[11, [IDX["r"], IDX["s"]]] = [0.8 * math.sqrt(l**2 - 0.36) + beyond, 0.6]
    x[12, [IDX["r"], IDX["s"]]] = [0.6, -(0.8 * math.sqrt(l**2 - 0.36) + beyond)]
    u[13] = [2.0 + 1e-9, -(3.0 + 1e-9), -70.0 - 1e-9]  # exactly at bound + tolerance: inside
    u[14, Input.THRUST] = -20.0 + 1e-9
    # just inside the ratio bound with the other offset 0.6 m (r^2 or s^2 taken as 2 r would
    # put them outside)
    x[15, [IDX["r"], IDX["s"]]] = [0.6, 0.79 * math.sqrt(l**2 - 0.36)]
    x[16, [IDX["r"], IDX["s"]]] = [-0.79 * math.sqrt(l**2 - 0.36), 0.6]
    reference = np.zeros((K, 12))
    log = FlightLog(time=np.linspace(0.0, 1.0, K), state=x, reference=reference, u=u,
                    euler=np.zeros((K, 3)), load_position=np.tile([0.0, 0.0, -0.5], (K, 1)),
                    clipped_count=np.zeros(K), cable_tension=np.ones(K),
                    slack_events=np.zeros(K), solve_times=np.array([]), solver_failures=0)
    assert compute_metrics(log, limits, l, wall_s=1.0)["constraint_violations"] == 10


def test_the_steady_offset_is_the_mean_error_over_the_second_before_its_time() -> None:
    # The quad x error equals t on t = 0, 0.1, ..., 2 s; at steady_time 1.5 s the window
    # [0.5, 1.5] s (both ends within the 1e-9 s tolerance) holds 11 samples, mean 1.0 m.
    K = 21
    t = np.linspace(0.0, 2.0, K)
    x = np.zeros((K, 12))
    x[:, IDX["z"]] = -2.0
    reference = x.copy()
    x[:, IDX["x"]] = t
    log = FlightLog(time=t, state=x, reference=reference, u=np.zeros((K, 3)),
                    euler=np.zeros((K, 3)), load_position=np.tile([0.0, 0.0, -0.5], (K, 1)),
                    clipped_count=np.zeros(K), cable_tension=np.ones(K),
                    slack_events=np.zeros(K), solve_times=np.array([]), solver_failures=0,
                    steady_time=1.5)
    m = compute_metrics(log, ControlConstraints(), 1.5, wall_s=1.0)
    assert m["steady_offset_m"] == pytest.approx(1.0, rel=REL)
    assert m["ground_contact_s"] is None and m["realtime_factor"] == pytest.approx(2.0)


def test_the_quad_at_the_ground_is_a_contact_too() -> None:
    log = _hand_log()
    log.state[2, IDX["z"]] = 0.0  # the quad, not the load, at z = 0 at t = 0.2 s
    assert compute_metrics(log, ControlConstraints(), 1.5, wall_s=0.8)[
        "ground_contact_s"] == pytest.approx(0.2, rel=REL)


def test_the_quads_force_with_flapping_uses_its_airspeed_in_the_body_frame() -> None:
    # Tilted, turning and flying through wind: non_cable_force = R (rotor force at the body
    # airspeed R^T (v - wind) and rates) + M g e3 + drag, R from Drake's RollPitchYaw.
    from pydrake.math import RollPitchYaw

    from slung_drake.systems.quadrotor import QuadrotorPlant

    plant = QuadrotorPlant(VEHICLE, ENV)
    context = plant.CreateDefaultContext()
    x = np.zeros(PlantState.SIZE)
    euler, velocity, rates = [0.1, -0.15, 0.3], np.array([5.0, -2.0, 0.5]), [0.2, -0.3, 0.1]
    x[PlantState.EULER], x[PlantState.VELOCITY], x[PlantState.BODY_RATES] = euler, velocity, rates
    context.SetContinuousState(x)
    wind = np.array([-1.0, 3.0, 0.2])
    plant.GetInputPort("rotor_speeds").FixValue(context, SPEEDS)
    plant.GetInputPort("wind").FixValue(context, wind)
    R = RollPitchYaw(*euler).ToRotationMatrix().matrix()
    rotor = _rotors().evaluate(SPEEDS, R.T @ (velocity - wind), np.array(rates))
    relative = wind - velocity
    gain = 0.5 * ENV.air_density * VEHICLE.drag_coeff * VEHICLE.drag_area
    expected = (R @ rotor.force + [0.0, 0.0, VEHICLE.mass * ENV.gravity]
                + gain * np.linalg.norm(relative) * relative)
    assert abs(rotor.a1s).max() > 1e-3  # the flapping is in play
    np.testing.assert_allclose(plant.GetOutputPort("non_cable_force").Eval(context), expected,
                               rtol=1e-12)


def test_a_slack_cable_carries_nothing_and_the_offset_moves_freely() -> None:
    # The quad pushed down at 3 g and sideways: the coupled tension is negative, so the block
    # applies none and the offset accelerates as a_load - a_quad = g e3 - F / M.
    from slung_drake.systems.slung_load import SlungLoad

    block = SlungLoad(VEHICLE, LOAD, ENV)
    context = block.CreateDefaultContext()
    block.set_offset(context, [0.3, -0.2, 0.0, 0.0])
    M, g = VEHICLE.mass, ENV.gravity
    quad_force = np.array([2.0 * M, -1.0 * M, 3.0 * M * g])
    block.GetInputPort(PlantState.PORT).FixValue(context, np.zeros(PlantState.SIZE))
    block.GetInputPort("quad_force").FixValue(context, quad_force)
    block.GetInputPort("wind").FixValue(context, np.zeros(3))
    assert block.GetOutputPort("cable_tension").Eval(context)[0] == 0.0
    np.testing.assert_array_equal(block.GetOutputPort("cable_force").Eval(context), 0.0)
    derivatives = block.EvalTimeDerivatives(context).CopyToVector()
    np.testing.assert_allclose(derivatives[[CableState.R_DOT, CableState.S_DOT]], [-2.0, 1.0],
                               rtol=REL)


def test_metrics_that_depend_on_the_start_time_the_end_and_the_reference_swing() -> None:
    log = _hand_log()
    # The same flight 5 s later: durations and instants shift, the rest stays.
    late = compute_metrics(FlightLog(**{**log.__dict__, "time": log.time + 5.0,
                                        "steady_time": 5.35}),
                           ControlConstraints(), 1.5, wall_s=0.8)
    assert late["realtime_factor"] == pytest.approx(0.5, rel=1e-9)
    assert late["load_settling_s"] == pytest.approx(5.3, rel=REL)
    assert late["steady_offset_m"] == pytest.approx(0.25, rel=1e-9)
    # Measured at the last sample: the window holds all five (mean error (0.14, 0.16, 0)).
    at_end = compute_metrics(FlightLog(**{**log.__dict__, "steady_time": 0.4}),
                             ControlConstraints(), 1.5, wall_s=0.8)
    assert at_end["steady_offset_m"] == pytest.approx(math.hypot(0.14, 0.16), rel=REL)
    # A reference swing s = 0.05 m flown exactly: the swing errors are unchanged.
    swung = _hand_log()
    swung.reference[:, IDX["s"]] += 0.05
    swung.state[:, IDX["s"]] += 0.05
    m = compute_metrics(swung, ControlConstraints(), 1.5, wall_s=0.8)
    assert m["max_swing_m"] == pytest.approx(0.3, rel=REL)
    assert m["load_settling_s"] == pytest.approx(0.3, rel=REL)
    # No slack record: no slack event; one sample: no time, so no clipping time.
    assert compute_metrics(FlightLog(**{**log.__dict__, "slack_events": np.array([])}),
                           ControlConstraints(), 1.5, wall_s=0.8)["slack_events"] == 0
    single = FlightLog(**{key: value[1:2] if isinstance(value, np.ndarray) and key not in (
        "solve_times",) else value for key, value in log.__dict__.items()} | {
            "steady_time": None, "load_parameters": None, "identified": ()})
    assert compute_metrics(single, ControlConstraints(), 1.5, wall_s=0.8)[
        "motor_clipping_s"] == 0.0


def test_a_load_inside_the_sphere_is_a_free_point_mass() -> None:
    # |rho| = 1.0 m < l = 1.5 m: no cable force whatever the quad does; the offset accelerates
    # as g e3 - F / M (no relative wind: no drag), all three components.
    from slung_drake.systems.slung_load import SlungLoad

    block = SlungLoad(VEHICLE, LOAD, ENV)
    context = block.CreateDefaultContext()
    block.set_load_state(context, np.array([0.6, 0.0, 0.8]), np.zeros(3))
    M, g = VEHICLE.mass, ENV.gravity
    quad_force = np.array([1.0 * M, 0.5 * M, -(M + LOAD.mass) * g])
    block.GetInputPort(PlantState.PORT).FixValue(context, np.zeros(PlantState.SIZE))
    block.GetInputPort("quad_force").FixValue(context, quad_force)
    block.GetInputPort("wind").FixValue(context, np.zeros(3))
    assert block.GetOutputPort("slack").Eval(context)[0] == 1.0
    assert block.GetOutputPort("cable_tension").Eval(context)[0] == 0.0
    np.testing.assert_array_equal(block.GetOutputPort("cable_force").Eval(context), 0.0)
    derivatives = block.EvalTimeDerivatives(context).CopyToVector()
    np.testing.assert_allclose(derivatives[CableState.RHO_DOT],
                               np.array([0.0, 0.0, g]) - quad_force / M, rtol=REL)
