"""The closed-loop diagram: wiring, initial conditions, hover trim, model consistency, LQR."""

from __future__ import annotations

import numpy as np
import pytest
from meshcat_probe import sent_pose
from pydrake.systems.framework import BasicVector, Context, LeafSystem
from pydrake.trajectories import PiecewisePolynomial

from slung_drake.control.reference import ConstantReference
from slung_drake.layouts import NUM_PREDICTION_STATES as NX
from slung_drake.layouts import (
    LayoutMismatchError,
    PlantState,
    require_same_layout,
)
from slung_drake.params import (
    STATE_NAMES,
    CostWeights,
    EnvironmentParams,
    LoadParams,
    LowLevelSettings,
    VehicleParams,
)
from slung_drake.physics.dynamics import PredictionModel
from slung_drake.physics.envelope import GimbalLockError, StopReason
from slung_drake.simulation.closed_loop import ClosedLoop
from slung_drake.simulation.prediction_loop import build_prediction_loop
from slung_drake.simulation.wiring import LOGGED_SIGNALS, build_closed_loop
from slung_drake.systems.lqr import LqrController, design_lqr
from slung_drake.systems.measurement import StateMeasurement
from slung_drake.systems.prediction_plant import SlungLoadPredictionPlant
from slung_drake.systems.quadrotor import QuadrotorPlant

IDX = {name: i for i, name in enumerate(STATE_NAMES)}
ALTITUDE = 2.0  # m; the paper's scenarios hover at z = -2 (z down)


class Playback(LeafSystem):
    """A stand-in controller: inputs "prediction_state", "reference" (both ignored) and
    output "u" = a trajectory."""

    def __init__(self, command: PiecewisePolynomial) -> None:
        super().__init__()
        self._command = command
        self.DeclareVectorInputPort("prediction_state", NX)
        self.DeclareVectorInputPort("reference", NX)
        self.DeclareVectorOutputPort("u", 3, self._calc, {self.time_ticket()})

    def _calc(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._command.value(context.get_time())[:, 0])


@pytest.fixture
def hover(model: PredictionModel) -> np.ndarray:
    return model.hover_state((0.0, 0.0, -ALTITUDE))


def _offset(hover: np.ndarray, r: float) -> np.ndarray:
    x0 = hover.copy()
    x0[IDX["r"]] = r
    return x0


def _hold(model: PredictionModel) -> Playback:
    return Playback(PiecewisePolynomial(model.hover_input()))


# --------------------------------------------------------------------------------------------
# Wiring and initial conditions


def test_named_subsystems_and_initial_conditions(vehicle, load, env, model, hover) -> None:
    x0 = hover.copy()
    x0[[IDX["vx"], IDX["phi"], IDX["theta"], IDX["r"], IDX["s"], IDX["s_dot"]]] = (
        0.5, 0.1, -0.2, 0.3, -0.1, 0.4)
    loop = build_closed_loop(vehicle, load, env, _hold(model), ConstantReference(hover),
                             initial_state=x0)
    names = {loop.diagram.GetSubsystemByName(n).get_name() for n in
             ("plant", "load", "mixer", "attitude", "gust", "controller", "reference",
              "measurement")}
    assert len(names) == 8
    context = loop.create_context()
    measured = loop.systems["measurement"].GetOutputPort("prediction_state").Eval(
        loop.systems["measurement"].GetMyContextFromRoot(context))
    np.testing.assert_array_equal(measured, x0)  # plant and load set from x0, exactly
    attitude = loop.systems["attitude"]
    np.testing.assert_array_equal(
        attitude.GetOutputPort("desired_angles").Eval(attitude.GetMyContextFromRoot(context)),
        x0[[IDX["phi"], IDX["theta"]]])  # integrator starts on the quad's attitude


def test_no_algebraic_loop(vehicle, load, env, hover) -> None:
    """Drake's Build refuses algebraic loops; the LQR (direct feedthrough) loop must build."""
    design = design_lqr(vehicle, load, env, CostWeights())
    loop = build_closed_loop(vehicle, load, env, LqrController(design), ConstantReference(hover))
    plant = loop.systems["plant"]
    external = plant.GetInputPort("external_force").get_index()
    # The one loop of feedthrough ports (plant -> load -> plant) is cut here:
    for k in range(plant.num_output_ports()):
        assert not plant.HasDirectFeedthrough(external, k)
    controller = loop.systems["controller"]
    assert controller.HasDirectFeedthrough(0, 0)  # the LQR's u does depend on state directly


def test_bad_arguments_are_rejected(vehicle, load, env, model, hover) -> None:
    with pytest.raises(ValueError, match=r"r\^2 \+ s\^2 < l\^2"):
        build_closed_loop(vehicle, load, env, _hold(model), ConstantReference(hover),
                          initial_state=_offset(hover, 1.6))
    with pytest.raises(ValueError, match="12 finite numbers"):
        build_closed_loop(vehicle, load, env, _hold(model), ConstantReference(hover),
                          initial_state=np.zeros(11))
    not_a_controller = SlungLoadPredictionPlant(vehicle, load, env)  # input "u" only
    with pytest.raises(ValueError, match="lacks input 'prediction_state', input 'reference', "
                                         "'reference_preview' or 'flat_reference', output 'u'"):
        build_closed_loop(vehicle, load, env, not_a_controller, ConstantReference(hover))
    with pytest.raises(ValueError, match="log_period"):
        build_closed_loop(vehicle, load, env, _hold(model), ConstantReference(hover),
                          log_period=0.0)


class PlantStateController(LeafSystem):
    """A controller written against the wrong layout: it reads the detailed plant's state."""

    def __init__(self) -> None:
        super().__init__()
        self.DeclareVectorInputPort("plant_state", PlantState.SIZE)
        self.DeclareVectorInputPort("reference", NX)
        self.DeclareVectorOutputPort("u", 3, lambda context, output: output.SetFromVector(
            np.zeros(3)))


def test_a_controller_that_reads_the_plant_layout_is_refused(vehicle, load, env, hover) -> None:
    with pytest.raises(LayoutMismatchError, match="has input 'plant_state', which carries the "
                       r"detailed-plant layout \(x, y, z, phi, theta, psi, .*prediction-model "
                       r"layout \(x, y, z, vx, vy, vz,"):
        build_closed_loop(vehicle, load, env, PlantStateController(), ConstantReference(hover))


def test_wiring_the_plant_state_into_a_controller_is_refused(vehicle, load, env) -> None:
    plant = QuadrotorPlant(vehicle, env)
    lqr = LqrController(design_lqr(vehicle, load, env, CostWeights()))
    plant.set_name("plant")
    lqr.set_name("controller")
    source, sink = plant.GetOutputPort("plant_state"), lqr.GetInputPort("prediction_state")
    # The sizes agree, so Drake's Connect alone would accept this wiring:
    assert source.size() == sink.size()
    with pytest.raises(LayoutMismatchError) as refused:
        require_same_layout(source, sink)
    message = str(refused.value)
    assert "plant.plant_state" in message and "controller.prediction_state" in message
    assert "detailed-plant layout (x, y, z, phi, theta, psi, vx, vy, vz, omega_x" in message
    assert "prediction-model layout (x, y, z, vx, vy, vz, phi, theta, r, s" in message
    measurement = StateMeasurement()
    require_same_layout(measurement.GetOutputPort("prediction_state"), sink)  # same layout
    require_same_layout(plant.GetOutputPort("plant_state"),
                        measurement.GetInputPort("plant_state"))


class CountingController(LeafSystem):
    """A periodic stand-in for the NMPC: u = hover; "solve_time" = 1 ms x update number."""

    def __init__(self, model: PredictionModel, period: float) -> None:
        super().__init__()
        self._u = model.hover_input()
        self.DeclareVectorInputPort("prediction_state", NX)
        self.DeclareVectorInputPort("reference", NX)
        count = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort("u", 3, lambda c, o: o.SetFromVector(self._u))
        self.DeclareVectorOutputPort(
            "solve_time", 1,
            lambda c, o: o.SetAtIndex(0, 1e-3 * c.get_discrete_state(count).GetAtIndex(0)),
            {self.discrete_state_ticket(count)})
        self._count = count

    def _update(self, context: Context, discrete_state) -> None:
        value = context.get_discrete_state(self._count).GetAtIndex(0)
        discrete_state.get_mutable_vector(self._count).SetAtIndex(0, value + 1.0)


def test_controller_logs_and_solve_time_per_update(vehicle, load, env, model, hover) -> None:
    period = 0.02
    loop = build_closed_loop(vehicle, load, env, CountingController(model, period),
                             ConstantReference(hover), controller_logs=True)
    result = loop.simulate(0.2)
    assert result.columns["solve_time"] == ("solve_time",)
    # Updates at 0, 0.02, ..., 0.18 s (the one at 0.2 s is after the last sample is taken):
    # the k-th reports k ms, each read exactly once.
    np.testing.assert_array_equal(loop.controller_solve_times(result),
                                  1e-3 * np.arange(1, 11))
    coarse = build_closed_loop(vehicle, load, env, CountingController(model, period),
                               ConstantReference(hover), controller_logs=True, log_period=0.05)
    with pytest.raises(ValueError, match="exceeds the controller period"):
        coarse.controller_solve_times(coarse.simulate(0.1))


class BuggyController(LeafSystem):
    """A controller with a bug: u = hover until ``after`` [s], then ``error`` is raised."""

    def __init__(self, model: PredictionModel, after: float, error: Exception) -> None:
        super().__init__()
        self._u, self._after, self._error = model.hover_input(), after, error
        self.DeclareVectorInputPort("prediction_state", NX)
        self.DeclareVectorInputPort("reference", NX)
        self.DeclareVectorOutputPort("u", 3, self._calc, {self.time_ticket()})

    def _calc(self, context: Context, output: BasicVector) -> None:
        if context.get_time() > self._after:
            raise self._error
        output.SetFromVector(self._u)


@pytest.mark.parametrize("error", [ZeroDivisionError("float division by zero"),
                                   RuntimeError("a bug, not a flight event")],
                         ids=["ZeroDivisionError", "RuntimeError"])
def test_a_bug_mid_flight_propagates_and_is_not_reported_as_a_stop(
        vehicle, load, env, model, hover, error) -> None:
    loop = build_closed_loop(vehicle, load, env, BuggyController(model, 0.05, error),
                             ConstantReference(hover))
    with pytest.raises(type(error)) as raised:
        loop.simulate(0.2, stop_on_model_error=True)
    assert raised.value is error  # Drake hands back the very exception the block raised


def test_leaving_the_envelope_stops_the_run_with_a_structured_reason(
        vehicle, load, env, model, hover) -> None:
    # Pitched 1.5 rad and commanded to pitch up at 2 rad/s: the attitude loop takes theta to
    # pi/2, where the ZYX kinematics are singular, after about 0.3 s.
    x0 = hover.copy()
    x0[IDX["theta"]] = 1.5
    u = model.hover_input()
    u[1] = 2.0
    loop = build_closed_loop(vehicle, load, env, Playback(PiecewisePolynomial(u)),
                             ConstantReference(hover), initial_state=x0)
    with pytest.raises(GimbalLockError):  # without stop_on_model_error it is an error
        loop.simulate(0.5)
    result = loop.simulate(0.5, stop_on_model_error=True)
    reason = result.stopped
    assert isinstance(reason, StopReason)
    assert (reason.kind, reason.block) == ("gimbal_lock", "plant")
    assert 0.1 < reason.time < 0.5 and "singularity" in reason.message
    assert result.time[-1] <= reason.time  # the logs end where the flight left the envelope
    assert str(reason).startswith(f"stopped at t = {reason.time:.3f} s")
    assert loop.simulate(0.05, stop_on_model_error=True).stopped is None  # before it: flies


def test_a_load_swung_over_the_quads_plane_flies_on(vehicle, load, env, model, hover) -> None:
    # The load 0.1 m inside the cable's reach, swinging outwards at 3 m/s: it reaches the
    # quad's horizontal plane within about 0.1 / 3 = 0.033 s, where the (r, s) chart ends;
    # the cable holds it on the sphere and the flight goes on.
    x0 = _offset(hover, 1.4)
    x0[IDX["r_dot"]] = 3.0
    loop = build_closed_loop(vehicle, load, env, _hold(model), ConstantReference(hover),
                             initial_state=x0)
    result = loop.simulate(0.2, stop_on_model_error=True)
    assert result.stopped is None
    depth = result["load_position"][:, 2] - result["quad_state"][:, 2]
    assert np.min(depth) < 0.0  # over the top (z down)
    np.testing.assert_allclose(np.linalg.norm(result["load_position"]
                                              - result["quad_state"][:, :3], axis=1),
                               load.cable_length, rtol=1e-5)  # taut throughout
    # (rtol: one step's drift at the default accuracy 1e-3, measured 1.8e-6; every step
    # starts projected back onto the sphere)


# --------------------------------------------------------------------------------------------
# Hover trim, open loop


def test_open_loop_hover_trim_stays_put(vehicle, load, env, model, hover) -> None:
    """Mixer's hover speeds, no controller motion: quad and load stay at rest for 2 s."""
    loop = build_closed_loop(vehicle, load, env, _hold(model), ConstantReference(hover))
    progress: list[float] = []
    result = loop.simulate(2.0, on_progress=progress.append, progress_chunks=4)
    np.testing.assert_allclose(progress, [0.5, 1.0, 1.5, 2.0], rtol=1e-12)
    assert result.time[-1] == pytest.approx(2.0)
    np.testing.assert_allclose(np.diff(result.time), loop.log_period, rtol=1e-9)
    assert set(result.signals) == set(LOGGED_SIGNALS)
    hover_speed = np.sqrt(-model.hover_thrust / (4.0 * vehicle.thrust_constant(env)))
    # Hover is an exact equilibrium of plant + load (thrust vertical, no airspeed, so no
    # flapping or drag); what remains is round-off in the mixer's 4x4 inverse (~1e-16
    # relative), integrated twice over 2 s: far below 1e-9 m.
    np.testing.assert_allclose(np.abs(result["rotor_speeds"]), hover_speed, rtol=1e-12)
    drift = np.abs(result["state"] - hover).max(axis=0)
    assert drift.max() < 1e-9
    np.testing.assert_allclose(result["cable_tension"], load.mass * env.gravity, rtol=1e-12)
    assert not result["clipped_count"].any()
    assert not result["slack_events"].any()


# --------------------------------------------------------------------------------------------
# Detailed diagram vs prediction model


def test_detailed_diagram_flies_like_the_prediction_model(vehicle, load, env, model,
                                                          hover) -> None:
    """Flapping, drags and wind off: both models fly the same (phi_dot, theta_dot, T) history.

    Measured (3 s, 4 m of lateral travel, 0.2 m initial swing): angle mismatch 0.25 mrad,
    quad position 1.5 mm, load offset (r, s) 1.5 mm.
    """
    duration = 3.0
    times = np.arange(0.0, duration + 1e-9, 0.002)
    command = np.vstack([0.3 * np.sin(np.pi * times), 0.2 * np.sin(2.0 * np.pi * times / 1.5),
                         model.hover_thrust * (1.0 + 0.05 * np.sin(2.0 * np.pi * times / 2.5))])
    history = PiecewisePolynomial.FirstOrderHold(times, command)
    x0 = _offset(hover, 0.2)

    loop = build_closed_loop(vehicle, load, env, Playback(history), ConstantReference(hover),
                             initial_state=x0, flapping=False, body_drag=False,
                             load_drag=False)
    detailed = loop.simulate(duration)

    predicted = build_prediction_loop(vehicle, load, env, Playback(history),
                                      ConstantReference(hover), x0,
                                      log_period=loop.log_period).simulate(duration)["state"]

    assert predicted.shape == detailed["state"].shape
    mismatch = np.abs(detailed["state"] - predicted)
    assert not detailed["clipped_count"].any()
    assert detailed["cable_tension"].min() > 0.0
    # The only modelled difference left is the attitude loop: the angles lag the integrated
    # command by the loop's tracking error E / eta_d = J s^2 / (J s^2 + P D s + P) (2.3 mrad
    # for the roll sine, 2.1 mrad for the pitch one); 30 % covers the start-up transient.
    attitude = loop.systems["attitude"]
    predicted = []
    for axis, (amplitude, frequency) in enumerate(((0.3, np.pi), (0.2, 2.0 * np.pi / 1.5))):
        J, P, D = (vehicle.inertia[axis], attitude.proportional[axis],
                   attitude.derivative[axis])
        s = 1j * frequency
        predicted.append(amplitude / frequency * abs(J * s * s / (J * s * s + P * D * s + P)))
    angle_error = mismatch[:, [IDX["phi"], IDX["theta"]]].max()
    assert angle_error < 1.3 * max(predicted)
    # A tilt error d gives a lateral acceleration error of at most g d; integrated twice over
    # the run that bounds the position and load-offset mismatch by g d t^2 / 2 (~1 cm here).
    bound = env.gravity * angle_error * duration**2 / 2.0
    for block in (["x", "y", "z"], ["r", "s"]):
        assert np.abs(mismatch[:, [IDX[n] for n in block]]).max() < bound
    # Yaw held: the yaw loop (w_n = 2 rad/s, sized to the rotors' small yaw authority) lets
    # the body-yaw coupling of simultaneous roll and pitch rates through as a few mrad.
    assert np.abs(detailed["quad_state"][:, PlantState.PSI]).max() < 1e-2


# --------------------------------------------------------------------------------------------
# The paper's LQR on the detailed plant (flapping, body and load drag on, still air)


@pytest.fixture(scope="module")
def lqr_runs() -> dict[float, object]:
    vehicle, load, env = VehicleParams(), LoadParams(), EnvironmentParams()
    design = design_lqr(vehicle, load, env, CostWeights())
    hover = PredictionModel.from_params(vehicle, load, env).hover_state((0.0, 0.0, -ALTITUDE))
    runs = {}
    for r0 in (0.3, 1.0):
        # The paper's finding is about the paper's loop: per-rotor clipping, Corke's gains.
        loop: ClosedLoop = build_closed_loop(vehicle, load, env, LqrController(design),
                                             ConstantReference(hover),
                                             low_level=LowLevelSettings.paper(vehicle),
                                             initial_state=_offset(hover, r0))
        runs[r0] = loop.simulate(10.0)
    return runs


def _swing(result) -> np.ndarray:
    return np.hypot(result.column("state", "r"), result.column("state", "s"))


def _lqr_slowest_decay(vehicle, load, env) -> float:
    """Slowest decay rate of the LQR closed loop on the linearised prediction model [1/s]."""
    from pydrake.systems.primitives import Linearize
    plant = SlungLoadPredictionPlant(vehicle, load, env)
    context = plant.CreateDefaultContext()
    context.SetContinuousState(plant.model.hover_state())
    plant.get_input_port(0).FixValue(context, plant.model.hover_input())
    linear = Linearize(plant, context)
    K = design_lqr(vehicle, load, env, CostWeights()).K
    return float(-np.linalg.eigvals(linear.A() - linear.B() @ K).real.max())


def test_lqr_damps_a_small_load_offset(lqr_runs, vehicle, load, env) -> None:
    result = lqr_runs[0.3]
    t = result.time
    # Bound: the design's own slowest closed-loop decay (0.33 1/s) applied to the 0.3 m start,
    # 0.3 exp(-0.33 * 8) ~ 2 cm after 8 s. The detailed plant must do at least that well.
    bound = 0.3 * np.exp(-_lqr_slowest_decay(vehicle, load, env) * 8.0)
    assert _swing(result)[t >= 8.0].max() < bound
    assert result["slack_events"][-1, 0] == 0
    assert np.abs(result["quad_state"][:, PlantState.PSI]).max() < 0.05  # yaw stays near zero
    # The start already asks for more than the motors give (u = (0, -7.9 rad/s, ...)).
    assert result["clipped_count"][0, 0] > 0


def test_lqr_saturates_the_mixer_for_the_papers_one_metre_offset(lqr_runs) -> None:
    small, large = lqr_runs[0.3], lqr_runs[1.0]
    period = small.time[1] - small.time[0]
    clipped_small = np.count_nonzero(small["clipped_count"][:, 0]) * period
    clipped_large = np.count_nonzero(large["clipped_count"][:, 0]) * period
    # The LQR ignores the motor limits (the paper's point), so the larger offset clips for
    # longer and from the first instant (measured with Table 4 as read in CostWeights: about
    # 0.3 s for 0.3 m and 2 s for 1 m).
    assert large["clipped_count"][0, 0] > 0
    assert clipped_large > 2.0 * clipped_small
    assert clipped_large > 1.0
    # It loses altitude and the load touches the ground (z >= 0), as in the paper, yet the
    # load swing is still damped by the end.
    assert large.column("state", "z").max() > -ALTITUDE + 0.5
    assert large["load_position"][:, 2].max() >= 0.0
    assert _swing(large)[large.time >= 8.0].max() < 0.05


def test_live_meshcat_view_draws_the_flight(vehicle, load, env, model, hover) -> None:
    from slung_drake.view.scene import start_meshcat

    meshcat = start_meshcat(0)
    controller = LqrController(design_lqr(vehicle, load, env, CostWeights()))
    closed = build_closed_loop(vehicle, load, env, controller, ConstantReference(hover),
                               initial_state=_offset(hover, 0.3), meshcat=meshcat)
    assert "meshcat" in closed.systems
    result = closed.simulate(0.2)
    # The last frame drawn (30 Hz: t = 0.2 s is a frame) shows the simulated load, exactly.
    assert result["load_position"][-1, 0] > 0.2  # the displaced load (r0 = 0.3 m), not 0
    np.testing.assert_allclose(sent_pose(meshcat, "/slung_load/load").translation(),
                               result["load_position"][-1], atol=1e-12)
    assert meshcat.HasPath("/slung_load/cable")


class RunawayController(BuggyController):
    """From ``after`` [s] on, evaluating it fails as Drake's error-controlled integrator does
    when a state runs away (the message it raises; a real runaway, the estimate of a diverged
    filter fed to the LQR, was seen in load_toss with estimated feedback)."""

    def __init__(self, model: PredictionModel, after: float) -> None:
        super().__init__(model, after, RuntimeError(
            "Error control wants to select step smaller than minimum allowed (1e-14). This "
            "is typically an indication that some part of your system *with continuous "
            "state* is going unstable"))


def test_an_integration_failure_ends_the_run_with_a_reason(vehicle, load, env, model,
                                                           hover) -> None:
    loop = build_closed_loop(vehicle, load, env, RunawayController(model, 0.05),
                             ConstantReference(hover))
    with pytest.raises(RuntimeError, match="step smaller than minimum"):
        loop.simulate(0.2)
    result = loop.simulate(0.2, stop_on_model_error=True)
    assert result.stopped is not None and result.stopped.kind == "integration_failure"
    assert 0.05 <= result.stopped.time < 0.2 and result.stopped.block is None
    assert result.stopped.message.startswith("Error control wants")
    assert result.time[-1] <= result.stopped.time
