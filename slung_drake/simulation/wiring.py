"""``build_closed_loop``: wires the closed-loop simulation diagram (paper figures 3 and 5).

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
    estimator.load_parameters -> cable_belief.source_parameters (estimated, l identified, not
                                 adaptive) or .target_parameters (perfect, adaptive)
    estimator.load_parameters -> controller.load_parameters   (an adaptive controller)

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
:mod:`slung_drake.simulation.closed_loop`;
the optional live Meshcat view: :mod:`slung_drake.view.live`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort, System
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Demultiplexer,
    LogVectorOutput,
    Multiplexer,
)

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
           "build_closed_loop"]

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
        if adaptive or not identified:
            return None  # the controller believes the estimator's own cable
        return CableBelief(None, belief.cable_length)  # from the identified cable
    target = None if adaptive and identified else belief.cable_length
    if target == load.cable_length:
        return None
    return CableBelief(load.cable_length, target)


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
                      belief: LoadParams | None = None) -> ClosedLoop:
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
            reference path over the first minute.
        feedback: ``"perfect"`` (the true state, the paper's y = x) or ``"estimated"`` (the
            estimator's estimate from ``sensors``); see the module docstring.
        sensors, estimator: the sensors and the filter (defaults ``SensorParams()``,
            ``EstimatorParams()``); used with ``feedback="estimated"``, a controller that
            reads ``"disturbance"`` or ``"load_parameters"``, or ``estimator.identify``.
        belief: the load the controller (built by the caller) and the estimator believe in;
            ``load`` (the truth) if None. See the module docstring.
    """
    if feedback not in FEEDBACKS:
        raise ValueError(f"feedback = {feedback!r} is invalid; allowed: "
                         f"{', '.join(map(repr, FEEDBACKS))}")
    if not (math.isfinite(log_period) and log_period > 0.0):
        raise ValueError(f"log_period = {log_period!r} s is invalid; allowed: a finite number > 0")
    preview = require_controller_ports(controller)
    builder = DiagramBuilder()

    def add(name: str, system: System) -> System:
        system.set_name(name)
        return builder.AddSystem(system)

    plant = add("plant", QuadrotorPlant(vehicle, env, flapping=flapping, body_drag=body_drag))
    load_block = add("load", SlungLoad(vehicle, load, env, load_drag=load_drag))
    low_level = low_level or LowLevelSettings()
    mixer = add("mixer", ControlMixer(vehicle, env, low_level.mixer))
    attitude = add("attitude", AttitudeController(vehicle, low_level, constraints, env))
    if gust is None:
        wind = add("gust", ConstantVectorSource(np.zeros(3)))
        wind_port = wind.get_output_port()
    else:
        wind = add("gust", WindGust(gust) if isinstance(gust, GustParams) else gust)
        wind_port = wind.GetOutputPort("wind")
    add("controller", controller)
    belief = load if belief is None else belief
    flat = belief.cable_length if controller.HasInputPort("flat_reference") else None
    reference_source = add("reference", ReferenceSource(reference, preview, flat))
    measurement = add("measurement", StateMeasurement())

    def connect(source: OutputPort, sink: InputPort) -> None:
        require_same_layout(source, sink)
        builder.Connect(source, sink)

    plant_state = plant.GetOutputPort(PlantState.PORT)
    connect(plant_state, load_block.GetInputPort(PlantState.PORT))
    connect(plant.GetOutputPort("non_cable_force"), load_block.GetInputPort("quad_force"))
    connect(load_block.GetOutputPort("cable_force"), plant.GetInputPort("external_force"))
    connect(load_block.GetOutputPort("cable_snap"), plant.GetInputPort("cable_snap"))
    connect(wind_port, plant.GetInputPort("wind"))
    connect(wind_port, load_block.GetInputPort("wind"))
    connect(plant_state, measurement.GetInputPort(PlantState.PORT))
    connect(load_block.GetOutputPort("load_state"), measurement.GetInputPort("load_state"))
    connect_reference(builder, reference_source, controller)
    connect(controller.GetOutputPort("u"), attitude.GetInputPort("command"))
    connect(plant_state, attitude.GetInputPort(PlantState.PORT))
    connect(attitude.GetOutputPort("thrust"), mixer.GetInputPort("thrust"))
    connect(attitude.GetOutputPort("torques"), mixer.GetInputPort("torques"))
    connect(mixer.GetOutputPort("rotor_speeds"), plant.GetInputPort("rotor_speeds"))

    systems = {"plant": plant, "load": load_block, "mixer": mixer, "attitude": attitude,
               "gust": wind, "controller": controller, "reference": reference_source,
               "measurement": measurement}
    offset_free = controller.HasInputPort("disturbance")
    adaptive = controller.HasInputPort("load_parameters")
    identify = () if estimator is None else estimator.identify
    if adaptive and not identify:
        raise ValueError(f"controller {controller.get_name()!r} reads 'load_parameters' but "
                         "the estimator identifies nothing; allowed: estimator.identify set")
    if feedback == "estimated" or offset_free or identify:
        estimated = feedback == "estimated"
        sensor_params = (sensors or SensorParams()) if estimated else SensorParams.perfect()
        sensor_block = add("sensors", Sensors(sensor_params, vehicle, load, env))
        filter_block = add("estimator", SlungLoadEstimator(
            vehicle, belief, env, sensor_params, estimator or EstimatorParams(),
            initial_load_known=not estimated))
        connect(plant_state, sensor_block.GetInputPort(PlantState.PORT))
        connect(load_block.GetOutputPort("load_state"), sensor_block.GetInputPort("load_state"))
        for force in ("non_cable_force", "cable_force"):
            source = (plant if force == "non_cable_force" else load_block).GetOutputPort(force)
            connect(source, sensor_block.GetInputPort(force))
        for channel in sensor_block.channels:
            connect(sensor_block.GetOutputPort(channel), filter_block.GetInputPort(channel))
        # The filter predicts with what the vehicle receives: the commanded rates, and the
        # thrust the rotors deliver (less than the command whenever the mixer saturates; with
        # the command, a saturating LQR's missing lift reads as a disturbance and runs away).
        split = builder.AddSystem(Demultiplexer([Input.THRUST, Input.SIZE - Input.THRUST]))
        received = builder.AddSystem(Multiplexer([Input.THRUST, Input.SIZE - Input.THRUST]))
        connect(controller.GetOutputPort("u"), split.get_input_port(0))
        connect(split.get_output_port(0), received.get_input_port(0))
        connect(mixer.GetOutputPort("applied_thrust"), received.get_input_port(1))
        connect(received.get_output_port(0), filter_block.GetInputPort("u"))
        if offset_free:
            connect(filter_block.GetOutputPort("disturbance"),
                    controller.GetInputPort("disturbance"))
        if adaptive:
            connect(filter_block.GetOutputPort("load_parameters"),
                    controller.GetInputPort("load_parameters"))
        systems.update(sensors=sensor_block, estimator=filter_block)
    if feedback == "perfect" and controller.HasInputPort("load_modelled"):
        connect(load_block.GetOutputPort("load_modelled"), controller.GetInputPort("load_modelled"))
    feedback_source = systems["estimator" if feedback == "estimated" else "measurement"]
    feedback_port = feedback_source.GetOutputPort(PredictionState.PORT)
    view = _cable_belief(feedback, load, belief, identify, adaptive)
    if view is not None:
        add("cable_belief", view)
        connect(feedback_port, view.GetInputPort(PredictionState.PORT))
        for side in ("source", "target"):
            if view.HasInputPort(f"{side}_parameters"):
                connect(systems["estimator"].GetOutputPort("load_parameters"),
                        view.GetInputPort(f"{side}_parameters"))
        feedback_port = view.GetOutputPort(PredictionState.PORT)
        systems["cable_belief"] = view
    connect(feedback_port, controller.GetInputPort(PredictionState.PORT))
    if meshcat is not None:
        systems["meshcat"] = add_live_view(builder, meshcat, vehicle, load, reference,
                                           plant, load_block)
    sources = {name: wind_port if name == "wind" else systems[system].GetOutputPort(port)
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
        for k in range(controller.num_output_ports()):
            port = controller.get_output_port(k)
            name = port.get_name()
            if name == "u":
                continue
            if name in sources:
                raise ValueError(f"controller output {name!r} clashes with a logged signal")
            sources[name] = port
            columns[name] = ((name,) if port.size() == 1
                             else tuple(f"{name}[{i}]" for i in range(port.size())))
    loggers = {}
    for name, source in sources.items():
        loggers[name] = LogVectorOutput(source, builder, log_period)
        loggers[name].set_name(f"{LOG_PREFIX}{name}")
    diagram = builder.Build()
    diagram.set_name("slung_load_closed_loop")
    x0 = reference.at(0.0) if initial_state is None else initial_state
    return ClosedLoop(diagram=diagram, systems=systems, loggers=loggers, columns=columns,
                      initial_state=validated_initial_state(x0, load.cable_length),
                      cable_length=load.cable_length, log_period=log_period,
                      max_step=integration_step_cap(log_period, attitude.fastest_rate()))
