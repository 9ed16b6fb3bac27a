"""``build_closed_loop``: wires the closed-loop simulation diagram (paper figures 3 and 5).

Built from parts, so that a diagram with several vehicles is several calls of the first:
:func:`add_vehicle` (one vehicle's loop: plant, mixer, attitude loop, connected among
themselves; a :class:`VehicleLoop`), :func:`hang_load` (a load block coupled to a vehicle by
its cable), :func:`add_wind` (the gust), :func:`add_estimation` (one vehicle's sensors and
estimator), :func:`connect_reference` (the reference source to the controller) and the
loggers; :func:`build_closed_loop` is one vehicle, one load and one controller wired that way.

Frames, units and signs
-----------------------
Everything is in the paper's inertial frame I (x forward, y right, **z down**; altitude is
``-z``), SI units. Thrust is negative (upward). Two 12-states travel through the diagram
(:mod:`slung_drake.layouts`): the detailed plant's, on ports named ``"plant_state"``, and the
prediction model's ``(x, y, z, vx, vy, vz, phi, theta, r, s, r_dot, s_dot)``, on ports named
``"prediction_state"``, which is what the top-level controllers see and what
:func:`build_closed_loop` takes as the initial condition. Every connection is checked: a port
of one layout wired into a port of the other is refused
(:func:`slung_drake.layouts.require_same_layout`).

Block layout (named subsystems) and connections
-----------------------------------------------
::

    reference.reference          -> controller.reference            (the LQR)
    reference.reference_preview  -> controller.reference_preview    (the NMPC)
    reference.flat_reference     -> controller.flat_reference       (the geometric controller)
    measurement.prediction_state -> controller.prediction_state
    controller.u                 -> attitude.command
    attitude.thrust, .torques    -> mixer.thrust, .torques
    mixer.rotor_speeds           -> plant.rotor_speeds
    plant.plant_state            -> attitude.plant_state, load.plant_state,
                                    measurement.plant_state
    plant.non_cable_force        -> load.quad_force
    load.cable_force             -> plant.external_force
    load.cable_snap              -> plant.cable_snap    (the quad's share of a snap's jerk)
    load.load_state              -> measurement.load_state
    load.load_modelled           -> controller.load_modelled (if it has the input; perfect
                                    feedback: the cable's true mode is part of the state)
    gust.wind                    -> plant.wind, load.wind

* ``"plant"``: :class:`~slung_drake.systems.quadrotor.QuadrotorPlant` (detailed X-4).
* ``"load"``: :class:`~slung_drake.systems.slung_load.SlungLoad`.
* ``"mixer"``: :class:`~slung_drake.systems.mixer.ControlMixer`.
* ``"attitude"``: :class:`~slung_drake.systems.attitude.AttitudeController`.
* ``"gust"``: :class:`~slung_drake.systems.wind_gust.WindGust`, or a zero-wind source.
* ``"controller"``: any system with input ``"prediction_state"`` (12), output ``"u"`` (3) =
  (phi_dot, theta_dot, T), and the reference as input ``"reference"`` (12, the reference now:
  the LQR), ``"reference_preview"`` (the reference over a horizon: the NMPC; the controller's
  attribute ``preview``, a :class:`~slung_drake.control.reference.PreviewGrid`, says where it is
  sampled), ``"flat_reference"`` (the load's position and first five derivatives on the
  cable the controller believes in, :meth:`~slung_drake.control.reference.Reference.flat_output`: a
  flatness-based controller), or several. The reference reaches the controller only through
  these ports.
* ``"reference"``: :class:`~slung_drake.control.reference.ReferenceSource`, with the controller's
  preview grid when it has one, and its flat output when it reads one.
* ``"measurement"``: :class:`~slung_drake.systems.measurement.StateMeasurement` (y = x).

Estimated feedback and offset-free control (docs/estimation.md), only when asked for::

    plant.plant_state, load.load_state -> sensors.plant_state, .load_state
    plant.non_cable_force, load.cable_force -> sensors.non_cable_force, .cable_force
    sensors.position, .attitude, .rates, .acceleration[, .cable] -> estimator.(same names)
    controller.u (rates), mixer.applied_thrust -> estimator.u (what the vehicle receives)
    estimator.prediction_state         -> controller.prediction_state   (instead of measurement)
    estimator.disturbance              -> controller.disturbance        (if it has the input)

A wrong model (docs/estimation.md#wrong-models): with ``belief`` (the load the controllers
and the estimator believe in) the controllers and the estimator are built on it by the caller
and the plant, the load block and the sensors keep the truth. The controllers get the state
with the load on the cable they believe in through ``"cable_belief"``
(:class:`~slung_drake.systems.cable_belief.CableBelief`: the measured cable direction kept,
the offset rescaled), added only where source and target cables can differ::

    measurement or estimator .prediction_state -> cable_belief -> controller.prediction_state
    estimator.load_parameters -> cable_belief.source_parameters (estimated, l identified)
    estimator.confident_parameters -> cable_belief.target_parameters (adaptive, l identified)
    estimator.confident_parameters -> controller.load_parameters   (an adaptive controller)

An adaptive controller flies on ``confident_parameters``: each identified parameter once its
sigma is at most ``[estimator] adaptation_sigma`` of it, the belief until then
(docs/estimation.md#adaptation-that-waits).

With ``estimator.identify`` the estimator runs even with perfect feedback: on noise-free
sensors, as a parameter observer.

* ``"sensors"``: :class:`~slung_drake.systems.sensors.Sensors`; ``"estimator"``:
  :class:`~slung_drake.systems.estimator.SlungLoadEstimator`. With ``feedback="perfect"``
  and a controller that reads ``"disturbance"`` they are a disturbance observer: noise-free
  sensors with the cable encoder (:meth:`~slung_drake.params.SensorParams.perfect`), the
  controller still fed by ``"measurement"``. The estimator's output is a discrete state, so
  ``controller.u -> estimator.u`` closes no algebraic loop.

Feedthrough: the only loop through direct-feedthrough ports would be
``plant.non_cable_force -> load.cable_force -> plant.external_force``, and the plant's
``external_force`` reaches no output directly; every other loop passes through the plant's,
the load's or the attitude integrator's state. So the diagram has no algebraic loop
(``docs/diagram.md``).

The built diagram, its initial conditions and its simulation:
:mod:`slung_drake.simulation.closed_loop`; the optional live Meshcat view:
:mod:`slung_drake.view.live`; a team's wiring: :mod:`slung_drake.simulation.team_wiring`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort, System
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Demultiplexer,
    LogVectorOutput,
    Multiplexer,
)

from slung_drake.control.planning.reference import CorridorSource, PlanReference
from slung_drake.control.reference import PreviewGrid, Reference, ReferenceSource
from slung_drake.layouts import (
    INPUT_NAMES,
    PLANT_STATE_NAMES,
    PREDICTION_STATE_NAMES,
    Input,
    LayoutMismatchError,
    PlantState,
    PredictionState,
    describe_layout,
    port_layout,
    require_same_layout,
)
from slung_drake.params import (
    ControlConstraints,
    EnvironmentParams,
    EstimatorParams,
    LoadParams,
    SensorParams,
    VehicleParams,
)
from slung_drake.params.course import ObstacleParams
from slung_drake.params.estimation import FEEDBACKS
from slung_drake.physics.dynamics import DISTURBANCE_NAMES
from slung_drake.simulation.closed_loop import (
    ClosedLoop,
    integration_step_cap,
    validated_initial_state,
)
from slung_drake.systems.attitude import AttitudeController, LowLevelSettings
from slung_drake.systems.cable_belief import CableBelief
from slung_drake.systems.estimator import NUM_ESTIMATED, SlungLoadEstimator
from slung_drake.systems.measurement import StateMeasurement
from slung_drake.systems.mixer import ControlMixer
from slung_drake.systems.quadrotor import QuadrotorPlant
from slung_drake.systems.sensors import Sensors
from slung_drake.systems.slung_load import SlungLoad
from slung_drake.systems.wind_gust import GustParams, WindGust
from slung_drake.view.live import add_live_view

__all__ = ["LOGGED_SIGNALS", "ESTIMATOR_SIGNALS", "IDENTIFICATION_SIGNALS", "LOG_PREFIX",
           "VehicleLoop", "add_vehicle", "add_wind", "hang_load", "add_estimation",
           "add_controller_signals", "add_loggers", "build_closed_loop"]

LOG_PREFIX = "log_"  #: logger system names, e.g. "log_state"
_XYZ = ("x", "y", "z")
_ROTORS = ("w1", "w2", "w3", "w4")

#: Logged signals: name -> (subsystem, output port, column names, description with units).
LOGGED_SIGNALS: Mapping[str, tuple[str, str, tuple[str, ...], str]] = {
    "state": ("measurement", PredictionState.PORT, PREDICTION_STATE_NAMES,
              "controllers' measured state, prediction-model layout [m, m/s, rad]"),
    "quad_state": ("plant", PlantState.PORT, PLANT_STATE_NAMES,
                   "detailed plant state: position [m], Euler angles [rad], inertial "
                   "velocity [m/s], body rates [rad/s]"),
    "load_position": ("load", "load_position", _XYZ, "load position in I [m]"),
    "load_velocity": ("load", "load_velocity", _XYZ, "load velocity in I [m/s]"),
    "reference": ("reference", "reference", PREDICTION_STATE_NAMES,
                  "reference state, prediction-model layout"),
    "u": ("controller", "u", INPUT_NAMES,
          "top-level command: phi_dot, theta_dot [rad/s], T [N] (negative = up)"),
    "torques": ("attitude", "torques", _XYZ, "attitude loop's body torque demand [N m]"),
    "desired_angles": ("attitude", "desired_angles", ("phi_d", "theta_d"),
                       "integrated desired roll and pitch [rad]"),
    "rotor_speeds": ("mixer", "rotor_speeds", _ROTORS, "signed rotor speeds [rad/s]"),
    "clipping": ("mixer", "clipping", _ROTORS,
                 "requested minus applied w_i^2 [rad^2/s^2]; 0 when not clipped"),
    "clipped_count": ("mixer", "clipped_count", ("count",),
                      "rotors whose unconstrained request exceeds the motor range"),
    "unmet_demand": ("mixer", "unmet_demand", ("thrust", "tau_x", "tau_y", "tau_z"),
                     "demand the mixer gave up: requested minus realised wrench [N, N m]"),
    "torque_scale": ("attitude", "torque_scale", ("scale",),
                     "fraction of the roll/pitch torque demand the motors give (1 = all)"),
    "cable_tension": ("load", "cable_tension", ("tension",), "cable tension [N]"),
    "slack": ("load", "slack", ("slack",), "1 while the cable is slack"),
    "slack_events": ("load", "slack_events", ("events",), "taut-to-slack transitions so far"),
    "slack_time": ("load", "slack_time", ("seconds",), "time spent slack so far [s]"),
    "snaps": ("load", "snaps", ("snaps",), "slack-to-taut snaps (jerks) so far"),
    "wind": ("gust", "wind", _XYZ, "wind velocity in I [m/s]"),
    "non_cable_force": ("plant", "non_cable_force", _XYZ,
                        "force on the quad except the cable's: thrust + weight + drag [N]"),
}


#: Logged when the diagram has an estimator: name -> (estimator output, columns, description).
ESTIMATOR_SIGNALS: Mapping[str, tuple[str, tuple[str, ...], str]] = {
    "estimate": (PredictionState.PORT, PREDICTION_STATE_NAMES,
                 "estimated state, prediction-model layout [m, m/s, rad]"),
    "disturbance": ("disturbance", DISTURBANCE_NAMES,
                    "estimated disturbance forces on quad and load in I [N]"),
    "covariance": ("covariance", tuple(f"P[{i}]" for i in range(NUM_ESTIMATED**2)),
                   "estimate covariance (x, d[, identified m, l]), row-major [SI units "
                   "squared]"),
}
#: Logged when the estimator identifies load parameters (same form as ESTIMATOR_SIGNALS).
IDENTIFICATION_SIGNALS: Mapping[str, tuple[str, tuple[str, ...], str]] = {
    "load_parameters": ("load_parameters", ("load_mass", "cable_length"),
                        "identified load mass [kg] and cable length [m] (the belief where "
                        "not identified)"),
    "load_parameter_sigma": ("load_parameter_sigma", ("load_mass", "cable_length"),
                             "their standard deviations [kg, m] (0 where not identified)"),
}

_REFERENCE_PORTS = ("reference", "reference_preview", "flat_reference")


def connect_reference(builder: DiagramBuilder, source: ReferenceSource,
                      controller: System) -> None:
    """Connect every reference input the controller has to the source's matching output."""
    for port in _REFERENCE_PORTS:
        if controller.HasInputPort(port):
            builder.Connect(source.GetOutputPort(port), controller.GetInputPort(port))


def require_controller_ports(controller: System) -> PreviewGrid | None:
    """Refuse a controller that cannot sit where the closed loop puts it (module docstring);
    return its preview grid if it reads ``"reference_preview"``."""
    name = controller.get_name()
    for k in range(controller.num_input_ports()):
        port = controller.get_input_port(k).get_name()
        if port_layout(port) not in (None, PredictionState):
            raise LayoutMismatchError(
                f"controller {name!r} has input {port!r}, which carries "
                f"{describe_layout(port_layout(port))}; the closed loop feeds its controller "
                f"{describe_layout(PredictionState)} on input {PredictionState.PORT!r}")
    missing = [] if controller.HasInputPort(PredictionState.PORT) else [
        f"input {PredictionState.PORT!r}"]
    if not any(controller.HasInputPort(port) for port in _REFERENCE_PORTS):
        missing.append("input 'reference', 'reference_preview' or 'flat_reference'")
    missing += [] if controller.HasOutputPort("u") else ["output 'u'"]
    if missing:
        raise ValueError(f"controller {name!r} lacks {', '.join(missing)}; a controller needs "
                         f"input {PredictionState.PORT!r} (12, {describe_layout(PredictionState)})"
                         ", the reference as 'reference' (12), 'reference_preview' or "
                         "'flat_reference' (18), and output 'u' (3)")
    if not controller.HasInputPort("reference_preview"):
        return None
    preview = getattr(controller, "preview", None)
    size = controller.GetInputPort("reference_preview").size()
    if not isinstance(preview, PreviewGrid) or preview.size != size:
        raise ValueError(f"controller {name!r} reads 'reference_preview' ({size}) but its "
                         f"'preview' attribute, {preview!r}, is not a PreviewGrid of that size")
    return preview


def _cable_belief(feedback: str, load: LoadParams, belief: LoadParams,
                  identify: tuple[str, ...], adaptive: bool) -> CableBelief | None:
    """The block that puts the fed-back load on the controllers' cable, or None where the two
    cables are the same (module docstring). The source is the truth (perfect feedback) or
    the estimator's cable (the belief, or identified); the target the belief, or the
    identified length for an adaptive controller."""
    identified = "cable_length" in identify
    if feedback == "estimated":
        if not identified:
            return None  # the controller believes the estimator's own cable
        # from the identified cable to the belief, or for an adaptive controller to the
        # length it flies on (the estimator's confident one)
        return CableBelief(None, None if adaptive else belief.cable_length)
    target = None if adaptive and identified else belief.cable_length
    if target == load.cable_length:
        return None
    return CableBelief(load.cable_length, target)


@dataclass(frozen=True)
class VehicleLoop:
    """One vehicle's low-level loop in a builder: the detailed plant, its mixer and its attitude
    loop, connected among themselves (``attitude -> mixer -> plant -> attitude``).

    What the rest of the diagram connects to: :attr:`command` (the attitude loop's input,
    ``u`` = (phi_dot, theta_dot, T)), the plant's ``"plant_state"`` and ``"non_cable_force"``
    outputs and its ``"external_force"``, ``"cable_snap"`` and ``"wind"`` inputs, and the
    mixer's ``"applied_thrust"`` (what the estimator predicts with)."""

    plant: QuadrotorPlant
    mixer: ControlMixer
    attitude: AttitudeController

    @property
    def command(self) -> InputPort:
        return self.attitude.GetInputPort("command")

    @property
    def plant_state(self) -> OutputPort:
        return self.plant.GetOutputPort(PlantState.PORT)

    def systems(self, prefix: str = "") -> dict[str, System]:
        """The three blocks by their subsystem names."""
        return {f"{prefix}plant": self.plant, f"{prefix}mixer": self.mixer,
                f"{prefix}attitude": self.attitude}


def _connect(builder: DiagramBuilder, source: OutputPort, sink: InputPort) -> None:
    """``builder.Connect`` after checking that both ports carry the same layout."""
    require_same_layout(source, sink)
    builder.Connect(source, sink)


def _add(builder: DiagramBuilder, name: str, system: System) -> System:
    system.set_name(name)
    return builder.AddSystem(system)


def add_vehicle(builder: DiagramBuilder, vehicle: VehicleParams, env: EnvironmentParams,
                low_level: LowLevelSettings, constraints: ControlConstraints | None = None, *,
                flapping: bool = True, body_drag: bool = True,
                prefix: str = "") -> VehicleLoop:
    """Add one vehicle's loop (:class:`VehicleLoop`) to ``builder``: subsystems
    ``<prefix>plant``, ``<prefix>mixer``, ``<prefix>attitude``. ``constraints`` (Table 1)
    bound the attitude integrator; ``flapping`` and ``body_drag`` are the plant's."""
    plant = _add(builder, f"{prefix}plant",
                 QuadrotorPlant(vehicle, env, flapping=flapping, body_drag=body_drag))
    mixer = _add(builder, f"{prefix}mixer", ControlMixer(vehicle, env, low_level.mixer))
    attitude = _add(builder, f"{prefix}attitude",
                    AttitudeController(vehicle, low_level, constraints, env))
    loop = VehicleLoop(plant, mixer, attitude)
    _connect(builder, loop.plant_state, attitude.GetInputPort(PlantState.PORT))
    _connect(builder, attitude.GetOutputPort("thrust"), mixer.GetInputPort("thrust"))
    _connect(builder, attitude.GetOutputPort("torques"), mixer.GetInputPort("torques"))
    _connect(builder, mixer.GetOutputPort("rotor_speeds"), plant.GetInputPort("rotor_speeds"))
    return loop


def hang_load(builder: DiagramBuilder, loop: VehicleLoop, load_block: System,
              wind: OutputPort) -> None:
    """Couple a :class:`~slung_drake.systems.slung_load.SlungLoad` to a vehicle's plant (the
    module docstring's four cable connections) and put both in ``wind``."""
    plant = loop.plant
    _connect(builder, loop.plant_state, load_block.GetInputPort(PlantState.PORT))
    _connect(builder, plant.GetOutputPort("non_cable_force"), load_block.GetInputPort("quad_force"))
    _connect(builder, load_block.GetOutputPort("cable_force"), plant.GetInputPort("external_force"))
    _connect(builder, load_block.GetOutputPort("cable_snap"), plant.GetInputPort("cable_snap"))
    _connect(builder, wind, plant.GetInputPort("wind"))
    _connect(builder, wind, load_block.GetInputPort("wind"))


def add_wind(builder: DiagramBuilder,
             gust: GustParams | System | None) -> tuple[System, OutputPort]:
    """The subsystem ``"gust"`` and its wind output (3, m/s in I): a :class:`WindGust` for
    ``GustParams``, the given system (with an output ``"wind"``), or still air for None."""
    if gust is None:
        wind = _add(builder, "gust", ConstantVectorSource(np.zeros(3)))
        return wind, wind.get_output_port()
    wind = _add(builder, "gust", WindGust(gust) if isinstance(gust, GustParams) else gust)
    return wind, wind.GetOutputPort("wind")


def add_estimation(builder: DiagramBuilder, loop: VehicleLoop, load_block: System,
                   controller: System, vehicle: VehicleParams, load: LoadParams,
                   belief: LoadParams, env: EnvironmentParams, estimated: bool,
                   sensors: SensorParams | None,
                   estimator: EstimatorParams | None) -> tuple[System, System]:
    """One vehicle's sensors and estimator (subsystems ``"sensors"``, ``"estimator"``), fed
    by its plant and load and by what the vehicle receives (the controller's rates, the
    mixer's applied thrust), the estimate's disturbance and load parameters connected to the
    controller where it reads them (module docstring)."""
    sensor_params = (sensors or SensorParams()) if estimated else SensorParams.perfect()
    sensor_block = _add(builder, "sensors", Sensors(sensor_params, vehicle, load, env))
    filter_block = _add(builder, "estimator", SlungLoadEstimator(
        vehicle, belief, env, sensor_params, estimator or EstimatorParams(),
        initial_load_known=not estimated))
    _connect(builder, loop.plant_state, sensor_block.GetInputPort(PlantState.PORT))
    _connect(builder, load_block.GetOutputPort("load_state"),
             sensor_block.GetInputPort("load_state"))
    for force in ("non_cable_force", "cable_force"):
        source = (loop.plant if force == "non_cable_force" else load_block).GetOutputPort(force)
        _connect(builder, source, sensor_block.GetInputPort(force))
    for channel in sensor_block.channels:
        _connect(builder, sensor_block.GetOutputPort(channel), filter_block.GetInputPort(channel))
    # The filter predicts with what the vehicle receives: the commanded rates, and the
    # thrust the rotors deliver (less than the command whenever the mixer saturates; with
    # the command, a saturating LQR's missing lift reads as a disturbance and runs away).
    split = builder.AddSystem(Demultiplexer([Input.THRUST, Input.SIZE - Input.THRUST]))
    received = builder.AddSystem(Multiplexer([Input.THRUST, Input.SIZE - Input.THRUST]))
    _connect(builder, controller.GetOutputPort("u"), split.get_input_port(0))
    _connect(builder, split.get_output_port(0), received.get_input_port(0))
    _connect(builder, loop.mixer.GetOutputPort("applied_thrust"), received.get_input_port(1))
    _connect(builder, received.get_output_port(0), filter_block.GetInputPort("u"))
    # an adaptive controller flies on the parameters the estimator is confident of
    for port, output in (("disturbance", "disturbance"),
                         ("load_parameters", "confident_parameters")):
        if controller.HasInputPort(port):
            _connect(builder, filter_block.GetOutputPort(output), controller.GetInputPort(port))
    return sensor_block, filter_block


def _loggers(builder: DiagramBuilder, systems: Mapping[str, System], wind: OutputPort,
             controller: System, identify: tuple[str, ...], controller_logs: bool,
             log_period: float) -> tuple[dict[str, System], dict[str, tuple[str, ...]]]:
    """A ``VectorLogSink`` per logged signal (:data:`LOGGED_SIGNALS`, the estimator's, the
    controller's diagnostics when asked) and every signal's column names."""
    sources = {name: wind if name == "wind" else systems[system].GetOutputPort(port)
               for name, (system, port, _, _) in LOGGED_SIGNALS.items()}
    columns = {name: spec[2] for name, spec in LOGGED_SIGNALS.items()}
    if "estimator" in systems:
        estimator_block = systems["estimator"]
        signals = dict(ESTIMATOR_SIGNALS)
        if identify:
            signals.update(IDENTIFICATION_SIGNALS)
        for name, (port, names, _) in signals.items():
            sources[name] = estimator_block.GetOutputPort(port)
            columns[name] = names
        if estimator_block.size != NUM_ESTIMATED:
            columns["covariance"] = tuple(f"P[{i}]" for i in range(estimator_block.size**2))
    if controller_logs:
        add_controller_signals(controller, {"u"}, sources, columns)
    return add_loggers(builder, sources, log_period), columns


def add_controller_signals(controller: System, commands: set[str],
                           sources: dict[str, OutputPort],
                           columns: dict[str, tuple[str, ...]]) -> None:
    """Add every output of ``controller`` but its ``commands`` to the logged ``sources``
    under the port's name, with its ``columns`` (``name`` or ``name[i]``); a name clashing
    with a signal already logged is an error."""
    for k in range(controller.num_output_ports()):
        port = controller.get_output_port(k)
        name = port.get_name()
        if name in commands:
            continue
        if name in sources:
            raise ValueError(f"controller output {name!r} clashes with a logged signal")
        sources[name] = port
        columns[name] = ((name,) if port.size() == 1
                         else tuple(f"{name}[{i}]" for i in range(port.size())))


def add_loggers(builder: DiagramBuilder, sources: Mapping[str, OutputPort],
                log_period: float) -> dict[str, System]:
    """A ``VectorLogSink`` per signal, publishing every ``log_period`` [s], named
    ``log_<signal>``."""
    loggers = {}
    for name, source in sources.items():
        loggers[name] = LogVectorOutput(source, builder, log_period)
        loggers[name].set_name(f"{LOG_PREFIX}{name}")
    return loggers


def build_closed_loop(vehicle: VehicleParams, load: LoadParams, env: EnvironmentParams,
                      controller: System, reference: Reference,
                      gust: GustParams | System | None = None,
                      low_level: LowLevelSettings | None = None,
                      initial_state: Sequence[float] | None = None, *,
                      constraints: ControlConstraints | None = None,
                      flapping: bool = True, body_drag: bool = True, load_drag: bool = True,
                      log_period: float = 0.01, controller_logs: bool = False,
                      meshcat: Meshcat | None = None, feedback: str = "perfect",
                      sensors: SensorParams | None = None,
                      estimator: EstimatorParams | None = None,
                      belief: LoadParams | None = None,
                      obstacles: Sequence[ObstacleParams] = ()) -> ClosedLoop:
    """Wire the detailed closed loop (module docstring) and its loggers.

    Args:
        vehicle, load, env: physical parameters, shared by every block.
        controller: top-level controller (input ``"prediction_state"``, the reference as
            ``"reference"`` and/or ``"reference_preview"``, output ``"u"``); it becomes the
            subsystem ``"controller"`` and, like any Drake system, can belong to one diagram
            only.
        reference: the desired 12-state over time, played by a ``ReferenceSource`` into the
            controller's reference input(s).
        gust: the wind: ``GustParams`` (a ``WindGust`` is built), any system with an output
            ``"wind"`` (3, m/s in I), or None for still air.
        low_level: attitude loop, saturation handling and mixer mode;
            ``LowLevelSettings()`` (PX4-style priorities) if None, ``LowLevelSettings.paper()``
            for the paper-era loop.
        initial_state: prediction-model state (12,); ``reference.at(0)`` if None.
        constraints: Table 1; its roll/pitch bounds limit the attitude integrator.
        flapping, body_drag: the detailed plant's rotor flapping and body drag.
        load_drag: drag on the load.
        log_period: logging period [s] of every ``VectorLogSink``.
        controller_logs: also log every controller output other than ``"u"`` (e.g. the
            NMPC's ``"solve_time"``, ``"status"``, ``"failures"``, ``"predicted_states"``),
            under the port's name; a name clashing with :data:`LOGGED_SIGNALS` is an error.
        meshcat: if given, a live view: a ``SlungLoadMeshcatPublisher`` (subsystem
            ``"meshcat"``) draws quad, cable and load at 30 Hz while simulating, with the
            reference path over the first minute and ``obstacles``.
        feedback: ``"perfect"`` (the true state, the paper's y = x) or ``"estimated"`` (the
            estimator's estimate from ``sensors``); see the module docstring.
        sensors, estimator: the sensors and the filter (defaults ``SensorParams()``,
            ``EstimatorParams()``); used with ``feedback="estimated"``, a controller that
            reads ``"disturbance"`` or ``"load_parameters"``, or ``estimator.identify``.
        belief: the load the controller (built by the caller) and the estimator believe in;
            ``load`` (the truth) if None. See the module docstring.
        obstacles: what the live view draws besides (a scenario's ``[[obstacles]]``).
    """
    if feedback not in FEEDBACKS:
        raise ValueError(f"feedback = {feedback!r} is invalid; allowed: "
                         f"{', '.join(map(repr, FEEDBACKS))}")
    if not (math.isfinite(log_period) and log_period > 0.0):
        raise ValueError(f"log_period = {log_period!r} s is invalid; allowed: a finite number > 0")
    preview = require_controller_ports(controller)
    identify = () if estimator is None else estimator.identify
    adaptive = controller.HasInputPort("load_parameters")
    if adaptive and not identify:
        raise ValueError(f"controller {controller.get_name()!r} reads 'load_parameters' but "
                         "the estimator identifies nothing; allowed: estimator.identify set")
    builder = DiagramBuilder()
    connect = partial(_connect, builder)
    systems: dict[str, System] = {}
    loop = add_vehicle(builder, vehicle, env, low_level or LowLevelSettings(), constraints,
                       flapping=flapping, body_drag=body_drag)
    load_block = _add(builder, "load", SlungLoad(vehicle, load, env, load_drag=load_drag))
    wind, wind_port = add_wind(builder, gust)
    hang_load(builder, loop, load_block, wind_port)
    _add(builder, "controller", controller)
    belief = load if belief is None else belief
    flat = belief.cable_length if controller.HasInputPort("flat_reference") else None
    reference_source = _add(builder, "reference", ReferenceSource(reference, preview, flat))
    connect_reference(builder, reference_source, controller)
    if controller.HasInputPort("corridor"):
        if not isinstance(reference, PlanReference):
            raise ValueError(f"controller {controller.get_name()!r} reads 'corridor' but the "
                             f"reference is a {type(reference).__name__}; allowed: a "
                             "PlanReference (a [reference] kind = \"plan\")")
        systems["corridor"] = _add(builder, "corridor", CorridorSource(reference, preview))
        connect(systems["corridor"].GetOutputPort("corridor"),
                controller.GetInputPort("corridor"))
    connect(controller.GetOutputPort("u"), loop.command)
    measurement = _add(builder, "measurement", StateMeasurement())
    connect(loop.plant_state, measurement.GetInputPort(PlantState.PORT))
    connect(load_block.GetOutputPort("load_state"), measurement.GetInputPort("load_state"))
    systems.update({**loop.systems(), "load": load_block, "gust": wind,
                    "controller": controller, "reference": reference_source,
                    "measurement": measurement})

    if feedback == "estimated" or controller.HasInputPort("disturbance") or identify:
        systems["sensors"], systems["estimator"] = add_estimation(
            builder, loop, load_block, controller, vehicle, load, belief, env,
            feedback == "estimated", sensors, estimator)
    if feedback == "perfect" and controller.HasInputPort("load_modelled"):
        connect(load_block.GetOutputPort("load_modelled"), controller.GetInputPort("load_modelled"))
    feedback_source = systems["estimator" if feedback == "estimated" else "measurement"]
    feedback_port = feedback_source.GetOutputPort(PredictionState.PORT)
    view = _cable_belief(feedback, load, belief, identify, adaptive)
    if view is not None:
        systems["cable_belief"] = _add(builder, "cable_belief", view)
        connect(feedback_port, view.GetInputPort(PredictionState.PORT))
        for side, output in (("source", "load_parameters"),
                             ("target", "confident_parameters")):
            if view.HasInputPort(f"{side}_parameters"):
                connect(systems["estimator"].GetOutputPort(output),
                        view.GetInputPort(f"{side}_parameters"))
        feedback_port = view.GetOutputPort(PredictionState.PORT)
    connect(feedback_port, controller.GetInputPort(PredictionState.PORT))
    if meshcat is not None:
        systems["meshcat"] = add_live_view(builder, meshcat, vehicle, load, reference,
                                           loop.plant, load_block, obstacles)
    loggers, columns = _loggers(builder, systems, wind_port, controller, identify,
                                controller_logs, log_period)
    diagram = builder.Build()
    diagram.set_name("slung_load_closed_loop")
    x0 = reference.at(0.0) if initial_state is None else initial_state
    return ClosedLoop(diagram=diagram, systems=systems, loggers=loggers, columns=columns,
                      initial_state=validated_initial_state(x0, load.cable_length),
                      cable_length=load.cable_length, log_period=log_period,
                      max_step=integration_step_cap(log_period, loop.attitude.fastest_rate()))
