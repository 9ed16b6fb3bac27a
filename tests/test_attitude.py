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
from slung_drake.systems.attitude import AttitudeController, AttitudeGains, euler_to_body_rates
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


def _fly(gains: AttitudeGains, command: PiecewisePolynomial, duration: float,
         initial_euler: tuple[float, float, float] = (0.0, 0.0, 0.0)):
    """Plant + mixer + attitude loop under a command trajectory; logs at 2 ms."""
    vehicle, env = VehicleParams(), EnvironmentParams()
    builder = DiagramBuilder()
    plant = builder.AddSystem(QuadrotorPlant(vehicle, env))
    mixer = builder.AddSystem(ControlMixer(vehicle, env))
    attitude = builder.AddSystem(AttitudeController(vehicle, gains))
    source = builder.AddSystem(TrajectorySource(command))
    builder.Connect(source.get_output_port(), attitude.GetInputPort("command"))
    builder.Connect(plant.GetOutputPort("state"), attitude.GetInputPort("plant_state"))
    builder.Connect(attitude.GetOutputPort("thrust"), mixer.GetInputPort("thrust"))
    builder.Connect(attitude.GetOutputPort("torques"), mixer.GetInputPort("torques"))
    builder.Connect(mixer.GetOutputPort("rotor_speeds"), plant.GetInputPort("rotor_speeds"))
    state_log = LogVectorOutput(plant.GetOutputPort("state"), builder, 0.002)
    desired_log = LogVectorOutput(attitude.GetOutputPort("desired_angles"), builder, 0.002)
    clip_log = LogVectorOutput(mixer.GetOutputPort("clipped_count"), builder, 0.002)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    x0 = np.zeros(12)
    x0[EULER] = initial_euler
    plant.GetMyContextFromRoot(simulator.get_mutable_context()).SetContinuousState(x0)
    simulator.AdvanceTo(duration)
    context = simulator.get_context()
    return (state_log.FindLog(context).sample_times(), state_log.FindLog(context).data(),
            desired_log.FindLog(context).data(), clip_log.FindLog(context).data()[0])


HOVER_T = -VehicleParams().mass * EnvironmentParams().gravity
HOLD = PiecewisePolynomial(np.array([0.0, 0.0, HOVER_T]))  # zero rates, hover thrust


def _slow_pole(gains: AttitudeGains, axis: int) -> float:
    """The slower root of ``J s^2 + P D s + P`` about a body axis [rad/s] (~ -1/D here)."""
    poles = AttitudeController(VehicleParams(), gains).loop_poles()[axis]
    return float(poles[np.argmin(np.abs(poles))].real)


def test_loop_poles_are_the_roots_of_the_rigid_body_loop(vehicle) -> None:
    gains = AttitudeGains()
    poles = AttitudeController(vehicle, gains).loop_poles()
    for axis, (p_gain, d_gain) in enumerate(zip(gains.proportional, gains.derivative)):
        inertia = vehicle.inertia[axis]
        residual = inertia * poles[axis] ** 2 + p_gain * d_gain * poles[axis] + p_gain
        # Roots of a quadratic whose terms are ~1e2 at the slow and ~1e5 at the fast root.
        scale = p_gain * d_gain * np.abs(poles[axis]).max()
        np.testing.assert_allclose(residual, 0.0, atol=1e-9 * scale)
    # Overdamped: real poles, the slow one near -1/D (P D^2 >> 4 J).
    assert np.all(np.isreal(poles))
    np.testing.assert_allclose(np.abs(poles).min(axis=1), 1.0 / gains.derivative, rtol=0.01)


@pytest.mark.parametrize("axis", [0, 1])
def test_smooth_rate_command_is_tracked_as_the_linear_loop_predicts(axis: int, vehicle) -> None:
    """A sinusoidal rate command: the angle error matches E/theta_d = J s^2 / (J s^2 + PDs + P)."""
    gains = AttitudeGains()
    amplitude, period = 0.5, 1.5  # rad/s, s
    omega = 2.0 * math.pi / period
    times = np.arange(0.0, 4.0 * period + 1e-9, 0.002)
    commands = np.zeros((3, times.size))
    commands[axis] = amplitude * np.sin(omega * times)
    commands[2] = HOVER_T
    t, x, desired, clipped = _fly(gains, PiecewisePolynomial.FirstOrderHold(times, commands),
                                  4.0 * period)
    # The integrated desired angle is (a / w)(1 - cos w t), 0.33 rad peak; integrator error
    # control (accuracy 1e-3) and the 2 ms linear interpolation of the sine keep it to 1e-5.
    np.testing.assert_allclose(desired[axis], amplitude / omega * (1.0 - np.cos(omega * t)),
                               atol=1e-5)
    assert not clipped.any()  # the smooth manoeuvre stays inside the motor range
    s = 1j * omega
    inertia = vehicle.inertia[axis]
    gain = abs(inertia * s**2 / (inertia * s**2 + gains.attitude_p * gains.attitude_d * s
                                 + gains.attitude_p))
    predicted = amplitude / omega * gain  # 4e-4 rad for the defaults
    error = desired[axis] - x[EULER][axis]
    last = t >= 3.0 * period  # the slow mode's start-up transient has decayed (exp(-3 s)=5 %)
    # 10 %: the linear model leaves out the rotor flapping moments from the sideways drift and
    # rates (measured: +7 % with flapping and drag, 0.1 % without); the slow mode's start-up
    # transient is ~1e-6 rad by then.
    assert np.abs(error[last]).max() == pytest.approx(predicted, rel=0.10)
    # The other tilt axis and yaw are not disturbed (< 0.1 mrad).
    assert np.abs(x[EULER][1 - axis]).max() < 1e-4
    assert np.abs(x[EULER][2]).max() < 1e-4


def test_attitude_error_decays_on_the_slow_pole(vehicle) -> None:
    """SPEC's D = 1 s: an initial roll error decays as exp(s_slow t), s_slow ~ -1/D."""
    gains = AttitudeGains()
    t, x, _, _ = _fly(gains, HOLD, 0.6, initial_euler=(0.05, 0.0, 0.0))
    s_slow = _slow_pole(gains, 0)
    fast = t > 0.05  # the -1218 rad/s mode (and the torque clipping it causes) is gone
    # 1 %: the start is clipped by the mixer (100 N m/rad x 0.05 rad = 5 N m demand) and
    # flapping adds a little rate damping; both shift the slow mode's amplitude slightly.
    np.testing.assert_allclose(x[EULER][0][fast], 0.05 * np.exp(s_slow * t[fast]), rtol=0.01)
    # A loop with the same P but D = 2 zeta / sqrt(P / J) (zeta 0.8, poles at 35 rad/s)
    # removes the error in ~0.1 s; it is not the default because it flips the vehicle in the
    # LQR closed loop once the mixer clips (docs/diagram.md).
    damped = AttitudeGains(attitude_d=1.6 / math.sqrt(gains.attitude_p / vehicle.inertia[0]))
    t, x, _, _ = _fly(damped, HOLD, 0.3, initial_euler=(0.05, 0.0, 0.0))
    assert abs(x[EULER][0][-1]) < 0.01 * 0.05  # envelope exp(-28 * 0.3) ~ 2e-4, clipping at start


def test_yaw_is_held_at_zero(vehicle) -> None:
    gains = AttitudeGains()
    t, x, _, _ = _fly(gains, HOLD, 2.0, initial_euler=(0.0, 0.0, 0.1))
    psi = x[EULER][2]
    s_slow = _slow_pole(gains, 2)  # ~ -1/D
    # Yaw decays on its slow pole (time constant ~ D = 2 s). 2 %: the start is torque-limited
    # (yaw authority ~0.2 N m from reaction torques against a 2 N m demand) for ~0.05 s.
    late = t > 0.2
    np.testing.assert_allclose(psi[late], 0.1 * np.exp(s_slow * t[late]), rtol=0.02)
    assert np.all(np.diff(psi) <= 1e-12)  # monotonic, no overshoot
    assert np.abs(x[EULER][:2]).max() < 1e-4  # roll and pitch undisturbed
