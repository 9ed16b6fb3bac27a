"""``build_team_loop``: N vehicles' loops around one payload and one team controller.

Frames, units and signs: the paper's inertial frame I (x forward, y right, **z down**), SI,
thrust negative; the payload's state is :class:`slung_drake.layouts.PayloadState`.

The diagram is the single vehicle's parts (:mod:`slung_drake.simulation.wiring`) N times plus
what couples them::

    vehicle{i}_plant, _mixer, _attitude     add_vehicle(prefix="vehicle{i}_"), i = 1..N
    vehicle{i}_plant.plant_state      -> payload.vehicle{i}_plant_state, controller.(same)
    vehicle{i}_plant.non_cable_force  -> payload.vehicle{i}_force
    payload.cable{i}_force            -> vehicle{i}_plant.external_force
    payload.cable{i}_snap             -> vehicle{i}_plant.cable_snap
    gust.wind                         -> every plant's wind, payload.wind
    payload.payload_state             -> controller.payload_state
    reference.flat_reference          -> controller.flat_reference
    reference.reference_preview       -> controller.reference_preview  (if it plans ahead)
    controller.vehicle{i}_u           -> vehicle{i}_attitude.command

* ``"payload"``: :class:`~slung_drake.systems.payload.Payload` (point or rigid, N hybrid
  cables, the tensions solved together).
* ``"controller"``: any system with inputs ``"payload_state"`` (12),
  ``"vehicle{i}_plant_state"`` (12 each) and ``"flat_reference"``
  (:data:`~slung_drake.control.reference.TEAM_FLAT_REFERENCE_SIZE`) and outputs
  ``"vehicle{i}_u"`` (3 each, (phi_dot, theta_dot, T)): a registered controller's ``team``
  factory builds one (:mod:`slung_drake.controllers`). A controller that plans ahead (the
  team NMPC) also has an input ``"reference_preview"`` and says where it samples the
  reference by its attribute ``preview`` (a :class:`~slung_drake.control.reference.
  PreviewGrid` of the flat reference's width).
* ``"reference"``: :class:`~slung_drake.control.reference.TeamReferenceSource`.

The controller is fed the true states (a team flies on perfect feedback: sensors and
estimators per vehicle are the next step). No algebraic loop, for the single vehicle's reason:
a plant's ``non_cable_force`` does not depend on its ``external_force``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import Context, DiagramBuilder, System
from pydrake.systems.primitives import Demultiplexer

from slung_drake.control.reference import Reference, TeamReferenceSource, YawSchedule
from slung_drake.layouts import (
    INPUT_NAMES,
    NUM_PLANT_STATES,
    PLANT_STATE_NAMES,
    PlantState,
)
from slung_drake.params import (
    ControlConstraints,
    EnvironmentParams,
    GustParams,
    LowLevelSettings,
    PayloadParams,
    TeamMember,
    VehicleParams,
)
from slung_drake.params.course import ObstacleParams
from slung_drake.simulation.closed_loop import SimulatedLoop, integration_step_cap
from slung_drake.simulation.wiring import (
    _add,
    _connect,
    add_controller_signals,
    add_loggers,
    add_vehicle,
    add_wind,
)
from slung_drake.systems.payload import Payload
from slung_drake.view.team_scene import add_team_live_view

__all__ = ["TeamLoop", "build_team_loop", "PAYLOAD_COLUMNS", "vehicle_signal", "cable_signal"]

#: Columns of the logged payload state (the CSV's ``payload_state.<column>``).
PAYLOAD_COLUMNS = ("x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "wx", "wy", "wz")
_XYZ = ("x", "y", "z")
_ROTORS = ("w1", "w2", "w3", "w4")
#: What each vehicle logs: signal -> (its subsystem's suffix, output port, columns).
_VEHICLE_SIGNALS: Mapping[str, tuple[str, str, tuple[str, ...]]] = {
    "quad_state": ("plant", PlantState.PORT, PLANT_STATE_NAMES),
    "non_cable_force": ("plant", "non_cable_force", _XYZ),
    "rotor_speeds": ("mixer", "rotor_speeds", _ROTORS),
    "clipped_count": ("mixer", "clipped_count", ("count",)),
    "torque_scale": ("attitude", "torque_scale", ("scale",)),
}


def vehicle_signal(index: int, name: str) -> str:
    """The logged signal ``name`` of vehicle ``index`` (1-based): ``"vehicle1.quad_state"``."""
    return f"vehicle{index}.{name}"


def cable_signal(index: int) -> str:
    """The logged tension of cable ``index`` (1-based): ``"cable1"`` (column ``tension``)."""
    return f"cable{index}"


@dataclass(kw_only=True)
class TeamLoop(SimulatedLoop):
    """A team's built diagram and its start: the payload's state, the vehicles' positions
    and their roll and pitch (every vehicle at rest, yaw 0, its attitude integrator there)."""

    payload_state: np.ndarray      #: (12,) :class:`~slung_drake.layouts.PayloadState`
    vehicle_positions: np.ndarray  #: (N, 3) [m] in I
    vehicle_attitudes: np.ndarray  #: (N, 2) roll and pitch [rad]

    @property
    def num_vehicles(self) -> int:
        return len(self.vehicle_positions)

    def set_initial_conditions(self, context: Context) -> None:
        payload = self.systems["payload"]
        payload.set_payload_state(payload.GetMyMutableContextFromRoot(context),
                                  self.payload_state)
        for i, (position, (phi, theta)) in enumerate(
                zip(self.vehicle_positions, self.vehicle_attitudes), start=1):
            state = np.zeros(NUM_PLANT_STATES)
            state[PlantState.POSITION] = position
            state[PlantState.PHI], state[PlantState.THETA] = phi, theta
            plant = self.systems[f"vehicle{i}_plant"]
            plant.GetMyMutableContextFromRoot(context).SetContinuousState(state)
            attitude = self.systems[f"vehicle{i}_attitude"]
            attitude.set_desired_angles(attitude.GetMyMutableContextFromRoot(context), phi, theta)


def build_team_loop(vehicle: VehicleParams, env: EnvironmentParams, payload: PayloadParams,
                    members: tuple[TeamMember, ...], controller: System, reference: Reference,
                    yaw: YawSchedule, payload_state: np.ndarray, vehicle_positions: np.ndarray,
                    vehicle_attitudes: np.ndarray | None = None, *,
                    gust: GustParams | System | None = None,
                    low_level: LowLevelSettings | None = None,
                    constraints: ControlConstraints | None = None, flapping: bool = True,
                    body_drag: bool = True, payload_drag: bool = True,
                    log_period: float = 0.01, controller_logs: bool = False,
                    meshcat: Meshcat | None = None,
                    obstacles: Sequence[ObstacleParams] = ()) -> TeamLoop:
    """Wire the team's closed loop (module docstring) and its loggers.

    Args:
        vehicle, env: every vehicle's parameters and the world's.
        payload, members: the payload and each vehicle's cable (N = ``len(members)``).
        controller: the team controller (module docstring's ports).
        reference, yaw: the payload's position and yaw over time.
        payload_state, vehicle_positions: the start
            (:func:`slung_drake.scenario.team_start`).
        vehicle_attitudes: each vehicle's roll and pitch at the start (N, 2) [rad]; level
            if None.
        gust: as :func:`~slung_drake.simulation.wiring.build_closed_loop`'s; it blows on
            every vehicle and on the payload.
        low_level, constraints, flapping, body_drag: each vehicle's loop and plant.
        payload_drag: drag on the payload (its ``drag_coeff`` and ``drag_area``).
        log_period: logging period [s].
        controller_logs: also log the controller's outputs other than the commands.
        meshcat: if given, a live view (subsystem ``"meshcat"``, 30 Hz) of every vehicle,
            cable and the payload, with the payload's reference path over the first minute.
        obstacles: what the live view draws besides (a scenario's ``[[obstacles]]``).
    """
    if not (math.isfinite(log_period) and log_period > 0.0):
        raise ValueError(f"log_period = {log_period!r} s is invalid; allowed: a finite number > 0")
    count = len(members)
    builder = DiagramBuilder()
    low_level = low_level or LowLevelSettings()
    loops = [add_vehicle(builder, vehicle, env, low_level, constraints, flapping=flapping,
                         body_drag=body_drag, prefix=f"vehicle{i}_")
             for i in range(1, count + 1)]
    attachments = ([m.attachment for m in members] if payload.rigid
                   else [(0.0, 0.0, 0.0)] * count)
    payload_block = _add(builder, "payload", Payload(
        payload.mass, [m.cable_length for m in members], [vehicle.mass] * count,
        kind=payload.kind, inertia=payload.inertia, attachments=attachments,
        restitution=[m.restitution for m in members],
        drag_coeff=payload.drag_coeff if payload_drag else 0.0,
        drag_area=payload.drag_area if payload_drag else 0.0, env=env))
    wind, wind_port = add_wind(builder, gust)
    _add(builder, "controller", controller)
    # A controller that plans ahead says where it samples the reference (its ``preview``).
    preview = getattr(controller, "preview", None)
    source = _add(builder, "reference", TeamReferenceSource(reference, yaw, preview))
    connect = partial(_connect, builder)
    for i, loop in enumerate(loops, start=1):
        connect(loop.plant_state, payload_block.GetInputPort(f"vehicle{i}_plant_state"))
        connect(loop.plant.GetOutputPort("non_cable_force"),
                payload_block.GetInputPort(f"vehicle{i}_force"))
        connect(payload_block.GetOutputPort(f"cable{i}_force"),
                loop.plant.GetInputPort("external_force"))
        connect(payload_block.GetOutputPort(f"cable{i}_snap"),
                loop.plant.GetInputPort("cable_snap"))
        connect(wind_port, loop.plant.GetInputPort("wind"))
        connect(loop.plant_state,
                controller.GetInputPort(f"vehicle{i}_plant_state"))
        connect(controller.GetOutputPort(f"vehicle{i}_u"), loop.command)
    connect(wind_port, payload_block.GetInputPort("wind"))
    connect(payload_block.GetOutputPort("payload_state"),
            controller.GetInputPort("payload_state"))
    connect(source.GetOutputPort("flat_reference"),
            controller.GetInputPort("flat_reference"))
    if preview is not None:
        connect(source.GetOutputPort("reference_preview"),
                controller.GetInputPort("reference_preview"))

    systems: dict[str, System] = {"payload": payload_block, "gust": wind,
                                  "controller": controller, "reference": source}
    for i, loop in enumerate(loops, start=1):
        systems.update(loop.systems(f"vehicle{i}_"))
    if meshcat is not None:
        path = reference.positions(np.linspace(0.0, 60.0, 601))
        systems["meshcat"] = add_team_live_view(
            builder, meshcat, vehicle, payload, np.asarray(attachments), path, payload_block,
            [loop.plant for loop in loops], obstacles)
    sources, columns = _team_signals(builder, systems, loops, wind_port, controller,
                                     controller_logs)
    loggers = add_loggers(builder, sources, log_period)
    diagram = builder.Build()
    diagram.set_name("team_closed_loop")
    fastest = max(loop.attitude.fastest_rate() for loop in loops)
    return TeamLoop(diagram=diagram, systems=systems, loggers=loggers, columns=columns,
                    log_period=log_period, max_step=integration_step_cap(log_period, fastest),
                    payload_state=np.asarray(payload_state, dtype=float),
                    vehicle_positions=np.asarray(vehicle_positions, dtype=float),
                    vehicle_attitudes=(np.zeros((count, 2)) if vehicle_attitudes is None
                                       else np.asarray(vehicle_attitudes, dtype=float)))


def _team_signals(builder: DiagramBuilder, systems: Mapping[str, System], loops: list,
                  wind_port, controller: System, controller_logs: bool):
    """Every logged signal's source port and columns: the payload, its reference, each
    vehicle's (:data:`_VEHICLE_SIGNALS` and its command), each cable's tension, the wind and
    the cables' counters."""
    payload, count = systems["payload"], len(loops)
    sources = {"payload_state": payload.GetOutputPort("payload_state"),
               "payload_reference": systems["reference"].GetOutputPort("payload_reference")}
    columns = {"payload_state": PAYLOAD_COLUMNS, "payload_reference": ("x", "y", "z", "yaw")}
    for i in range(1, count + 1):
        for name, (part, port, names) in _VEHICLE_SIGNALS.items():
            signal = vehicle_signal(i, name)
            sources[signal] = systems[f"vehicle{i}_{part}"].GetOutputPort(port)
            columns[signal] = names
        sources[vehicle_signal(i, "u")] = controller.GetOutputPort(f"vehicle{i}_u")
        columns[vehicle_signal(i, "u")] = INPUT_NAMES
    tensions = builder.AddSystem(Demultiplexer(count, 1))
    builder.Connect(payload.GetOutputPort("cable_tensions"), tensions.get_input_port(0))
    for i in range(1, count + 1):
        sources[cable_signal(i)] = tensions.get_output_port(i - 1)
        columns[cable_signal(i)] = ("tension",)
    cables = tuple(f"cable{i}" for i in range(1, count + 1))
    sources.update(wind=wind_port, slack=payload.GetOutputPort("slack"),
                   slack_events=payload.GetOutputPort("slack_events"),
                   slack_time=payload.GetOutputPort("slack_time"),
                   snaps=payload.GetOutputPort("snaps"))
    columns.update(wind=_XYZ, slack=cables, slack_events=("events",),
                   slack_time=("seconds",), snaps=("snaps",))
    if controller_logs:
        commands = {f"vehicle{i}_u" for i in range(1, count + 1)}
        add_controller_signals(controller, commands, sources, columns)
    return sources, columns
