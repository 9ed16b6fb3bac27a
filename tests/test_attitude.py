"""AttitudeController: the law itself, the Table 1 clamp, and rate tracking on the real plant."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from slung_drake.params import EnvironmentParams, ParameterError, VehicleParams
from slung_drake.systems.attitude import (
    SPEC_ATTITUDE_GAINS,
    AttitudeController,
    AttitudeGains,
    euler_to_body_rates,
)
from slung_drake.systems.mixer import ControlMixer
from slung_drake.systems.quadrotor import BODY_RATES, EULER, QuadrotorPlant

# --------------------------------------------------------------------------------------------
# The law on fixed inputs


def _controller_context(plant_state: np.ndarray, command: np.ndarray,
                        gains: AttitudeGains | None = None):
    controller = AttitudeController(VehicleParams(), gains)
    context = controller.CreateDefaultContext()
    controller.GetInputPort("plant_state").FixValue(context, plant_state)
    controller.GetInputPort("command").FixValue(context, command)
    return controller, context


def test_default_gains_keep_spec_p_and_damp_at_zeta_0_8(vehicle: VehicleParams) -> None:
    gains = AttitudeGains()
    assert gains.attitude_p == SPEC_ATTITUDE_GAINS.attitude_p
    assert gains.yaw_p == SPEC_ATTITUDE_GAINS.yaw_p
    for p_gain, d_gain, inertia in ((gains.attitude_p, gains.attitude_d, vehicle.inertia[0]),
                                    (gains.yaw_p, gains.yaw_d, vehicle.inertia[2])):
        # J s^2 + P D s + P: zeta = P D / (2 sqrt(P J)); a closed form, so 1e-12.
        assert p_gain * d_gain / (2.0 * math.sqrt(p_gain * inertia)) == pytest.approx(0.8, 1e-12)


def test_restoring_torques_and_rate_feedforward() -> None:
    gains = AttitudeGains()
    x = np.zeros(12)
    x[EULER] = (0.02, -0.03, 0.01)
    controller, context = _controller_context(x, np.array([0.0, 0.0, -40.0]))
    tau = controller.GetOutputPort("torques").Eval(context)
    # Positive angle -> negative (restoring) torque about that axis, physical sign convention.
    assert tau[0] < 0.0 and tau[1] > 0.0 and tau[2] < 0.0
    # At rest and level, a commanded rate gives exactly P D rate (the D-term feed-forward).
    controller, context = _controller_context(np.zeros(12), np.array([0.4, -0.2, -40.0]))
    tau = controller.GetOutputPort("torques").Eval(context)
    np.testing.assert_allclose(tau, [gains.attitude_p * gains.attitude_d * 0.4,
                                     gains.attitude_p * gains.attitude_d * -0.2, 0.0],
                               rtol=1e-12, atol=1e-15)
    # Thrust is the command's T, untouched (no tilt compensation).
    assert controller.GetOutputPort("thrust").Eval(context)[0] == -40.0


def test_thrust_has_no_feedthrough_from_plant_state() -> None:
    controller = AttitudeController(VehicleParams())
    thrust = controller.GetOutputPort("thrust").get_index()
    torques = controller.GetOutputPort("torques").get_index()
    state_in = controller.GetInputPort("plant_state").get_index()
    command_in = controller.GetInputPort("command").get_index()
    assert not controller.HasDirectFeedthrough(state_in, thrust)
    assert controller.HasDirectFeedthrough(command_in, thrust)
    assert controller.HasDirectFeedthrough(state_in, torques)


def test_euler_to_body_rates_is_inverse_of_plant_kinematics() -> None:
    from slung_drake.systems.quadrotor import euler_rates
    rng = np.random.default_rng(7)
    for _ in range(20):
        phi, theta = rng.uniform(-1.2, 1.2, size=2)
        eta_dot = rng.normal(size=3)
        omega = euler_to_body_rates(phi, theta, eta_dot)
        # Two closed-form maps composed; round-off only.
        np.testing.assert_allclose(euler_rates(np.array([phi, theta, 0.0]), omega), eta_dot,
                                   rtol=1e-10, atol=1e-12)


def test_desired_angles_integrate_and_stop_at_table1_bound() -> None:
    controller, context = _controller_context(np.zeros(12), np.array([2.0, -1.0, -40.0]))
    simulator = Simulator(controller, context)
    simulator.AdvanceTo(0.5)
    # Below the bound the integrator is exact for a constant rate (error control 1e-3 relative
    # at most; a constant derivative is integrated exactly by any Runge-Kutta method).
    np.testing.assert_allclose(controller.GetOutputPort("desired_angles").Eval(context),
                               [1.0, -0.5], rtol=1e-9)
    simulator.AdvanceTo(1.5)
    phi_d, theta_d = controller.GetOutputPort("desired_angles").Eval(context)
    assert phi_d == pytest.approx(math.pi / 2, abs=1e-12)  # held at the bound
    assert theta_d == pytest.approx(-1.5, rel=1e-9)       # still inside, still integrating
    derivative = controller.EvalTimeDerivatives(context).CopyToVector()
    assert derivative[0] == 0.0 and derivative[1] == -1.0
    # Turning back is integrated at once.
    controller.GetInputPort("command").FixValue(context, np.array([-1.0, 0.0, -40.0]))
    assert controller.EvalTimeDerivatives(context).CopyToVector()[0] == -1.0


def test_bad_gains_and_initial_angles_are_rejected() -> None:
    with pytest.raises(ParameterError, match=r"AttitudeGains\.attitude_d = -0\.1.*\(0, 10\]"):
        AttitudeGains(attitude_d=-0.1)
    with pytest.raises(ParameterError, match="yaw_p"):
        AttitudeGains(yaw_p=float("nan"))
    controller = AttitudeController(VehicleParams())
    with pytest.raises(ValueError, match="Table 1"):
        controller.set_desired_angles(controller.CreateDefaultContext(), 2.0, 0.0)


# --------------------------------------------------------------------------------------------
# Rate tracking on the real QuadrotorPlant (flapping and body drag on), no load


def _fly(gains: AttitudeGains, breaks: list[float], commands: np.ndarray, duration: float,
         initial_euler: tuple[float, float, float] = (0.0, 0.0, 0.0)):
    """Plant + mixer + attitude loop under a piecewise-constant command; logs at 2 ms."""
    vehicle, env = VehicleParams(), EnvironmentParams()
    builder = DiagramBuilder()
    plant = builder.AddSystem(QuadrotorPlant(vehicle, env))
    mixer = builder.AddSystem(ControlMixer(vehicle, env))
    attitude = builder.AddSystem(AttitudeController(vehicle, gains))
    source = builder.AddSystem(TrajectorySource(
        PiecewisePolynomial.ZeroOrderHold(breaks, commands)))
    builder.Connect(source.get_output_port(), attitude.GetInputPort("command"))
    builder.Connect(plant.GetOutputPort("state"), attitude.GetInputPort("plant_state"))
    builder.Connect(attitude.GetOutputPort("thrust"), mixer.GetInputPort("thrust"))
    builder.Connect(attitude.GetOutputPort("torques"), mixer.GetInputPort("torques"))
    builder.Connect(mixer.GetOutputPort("rotor_speeds"), plant.GetInputPort("rotor_speeds"))
    state_log = LogVectorOutput(plant.GetOutputPort("state"), builder, 0.002)
    desired_log = LogVectorOutput(attitude.GetOutputPort("desired_angles"), builder, 0.002)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    x0 = np.zeros(12)
    x0[EULER] = initial_euler
    plant.GetMyContextFromRoot(simulator.get_mutable_context()).SetContinuousState(x0)
    simulator.AdvanceTo(duration)
    context = simulator.get_context()
    return (state_log.FindLog(context).sample_times(), state_log.FindLog(context).data(),
            desired_log.FindLog(context).data())


HOVER_T = -VehicleParams().mass * EnvironmentParams().gravity


@pytest.mark.parametrize("axis", [0, 1])
def test_rate_step_is_tracked_as_the_linear_loop_predicts(axis: int, vehicle) -> None:
    gains = AttitudeGains()
    rate = 0.5
    step = np.zeros(3)
    step[axis] = rate
    step[2] = HOVER_T
    commands = np.column_stack([step, [0.0, 0.0, HOVER_T], [0.0, 0.0, HOVER_T]])
    t, x, desired = _fly(gains, [0.0, 0.4, 1.0], commands, 1.0)
    error = desired[axis] - x[EULER][axis]
    # The angle ends where the integrated command says: 0.5 rad/s * 0.4 s. The variable-step
    # integrator steps across the command's jump at 0.4 s without a break point; its error
    # control (default accuracy 1e-3 on a ~0.2 rad state) keeps that within 1e-5 rad.
    assert desired[axis][-1] == pytest.approx(rate * 0.4, abs=1e-5)
    # Linear rigid-body loop J s^2 + P D s + P with the rate fed forward: a rate step a gives
    # an angle error a / w_d exp(-zeta w_n t*) sin(w_d t*) at t* = atan(sqrt(1-zeta^2)/zeta)/w_d.
    inertia = vehicle.inertia[axis]
    w_n = math.sqrt(gains.attitude_p / inertia)
    zeta = gains.attitude_p * gains.attitude_d / (2.0 * math.sqrt(gains.attitude_p * inertia))
    w_d = w_n * math.sqrt(1.0 - zeta**2)
    t_peak = math.atan2(math.sqrt(1.0 - zeta**2), zeta) / w_d
    predicted = rate / w_d * math.exp(-zeta * w_n * t_peak) * math.sin(w_d * t_peak)
    # 5 %: the linear model leaves out flapping's aerodynamic rate damping and the Euler-rate
    # map at 0.2 rad, both small for this manoeuvre, and the mixer does not clip here.
    assert np.abs(error[t < 0.4]).max() == pytest.approx(predicted, rel=0.05)
    assert np.abs(error[t >= 0.4]).max() == pytest.approx(predicted, rel=0.05)
    # 0.6 s after the step the linear error has decayed by exp(-zeta w_n 0.6) ~ 1e-7; what is
    # left is the flapping moment at ~1.5 m/s sideways drift over P (well under 0.01 N m).
    assert abs(error[-1]) < 1e-4
    # The other axes and yaw are not disturbed (< 1 mrad).
    assert np.abs(x[EULER][1 - axis]).max() < 1e-3
    assert np.abs(x[EULER][2]).max() < 1e-3


def test_spec_gains_recover_slowly_and_defaults_fast() -> None:
    """SPEC 5.6's D = 1 s puts a pole near -1/D: an attitude error decays in ~1 s."""
    hold = np.column_stack([[0.0, 0.0, HOVER_T]] * 2)
    remaining = {}
    for name, gains in (("spec", SPEC_ATTITUDE_GAINS), ("default", AttitudeGains())):
        t, x, _ = _fly(gains, [0.0, 0.5], hold, 0.3, initial_euler=(0.05, 0.0, 0.0))
        remaining[name] = abs(x[EULER][0][-1]) / 0.05
    # SPEC: slow pole ~ -1/D (-1.0 rad/s): exp(-0.3) = 0.74 left after 0.3 s (> 0.6 allows
    # for the mixer clipping the large initial torque). Default (zeta 0.8, w_n 35 rad/s):
    # envelope exp(-28 * 0.3) ~ 2e-4; 1 % allows for clipping at the start.
    assert remaining["spec"] > 0.6
    assert remaining["default"] < 0.01


def test_yaw_is_held_at_zero() -> None:
    hold = np.column_stack([[0.0, 0.0, HOVER_T]] * 2)
    t, x, _ = _fly(AttitudeGains(), [0.0, 3.0], hold, 2.0, initial_euler=(0.0, 0.0, 0.1))
    psi = x[EULER][2]
    # Yaw torque authority is only ~0.2 N m (reaction torques), so the 0.1 rad error is
    # removed by a saturated manoeuvre: ~2 sqrt(0.1 / (0.2 / 0.149)) ~ 0.55 s, then linear.
    assert abs(psi[-1]) < 1e-3
    assert psi.min() > -0.02  # little overshoot (zeta 0.8 once out of saturation)
    assert np.abs(x[BODY_RATES][2][t > 1.5]).max() < 0.01
