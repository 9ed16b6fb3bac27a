"""N detailed plants and one ``Payload`` wired open loop (no controller), for the team tests.

Each ``QuadrotorPlant`` i: its ``plant_state`` and ``non_cable_force`` to the payload's
``vehicle{i}_plant_state`` and ``vehicle{i}_force``, the payload's ``cable{i}_force`` and
``cable{i}_snap`` back to its ``external_force`` and ``cable_snap``. The rotors run at fixed
speeds (a number or 4 signed speeds per vehicle) or from a function of time, sampled and held.
The closed-loop team wiring belongs to the package; this is the tests' open-loop stand-in.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import (
    Context,
    Diagram,
    DiagramBuilder,
    DiscreteValues,
    EventStatus,
    LeafSystem,
)
from pydrake.systems.primitives import ConstantVectorSource

from slung_drake.params import EnvironmentParams, GustParams, VehicleParams
from slung_drake.physics.rotor import NUM_ROTORS, SPIN_DIRECTIONS
from slung_drake.systems.payload import Payload
from slung_drake.systems.quadrotor import QuadrotorPlant
from slung_drake.systems.wind_gust import WindGust

RotorCommand = float | Sequence[float] | Callable[[float], np.ndarray]


class _TimedRotors(LeafSystem):
    """Signed rotor speeds (4) [rad/s], a function of time sampled and held every ``period``
    [s] (as a controller's command is): a jump of the command then falls on an update time,
    where a step ends, never inside a step (a witness that jumps inside a step cannot be
    isolated: Drake's bisection closes in on the jump and stops on a failed DRAKE_DEMAND)."""

    def __init__(self, speeds: Callable[[float], np.ndarray], period: float) -> None:
        super().__init__()
        self._speeds = speeds
        index = self.DeclareDiscreteState(NUM_ROTORS)
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)
        self.DeclareStateOutputPort("rotor_speeds", index)

    def _sample(self, context: Context, state: DiscreteValues) -> EventStatus:
        state.set_value(np.asarray(self._speeds(context.get_time()), dtype=float))
        return EventStatus.Succeeded()


@dataclass(frozen=True)
class TeamPlant:
    """The built diagram and its subsystems."""

    diagram: Diagram
    vehicles: list[QuadrotorPlant]
    payload: Payload


def team_plant(vehicles: Sequence[VehicleParams], payload: Payload, env: EnvironmentParams,
               rotors: Sequence[RotorCommand], *, flapping: bool = True,
               body_drag: bool = True, command_period: float = 1e-3,
               gust: GustParams | None = None) -> TeamPlant:
    """The team: vehicle i with ``rotors[i]``: a magnitude (every rotor at it, signed by its
    spin direction), 4 signed speeds, or a function of time returning 4 signed speeds,
    sampled and held every ``command_period`` [s]; an optional gust blows on every vehicle
    and on the payload."""
    if not len(vehicles) == len(rotors) == payload.num_cables:
        raise ValueError("team_plant: one vehicle and one rotor command per cable")
    if list(payload.vehicle_masses) != [vehicle.mass for vehicle in vehicles]:
        raise ValueError("team_plant: the payload's vehicle masses are not the vehicles'")
    builder = DiagramBuilder()
    plants = []
    for i, (vehicle, command) in enumerate(zip(vehicles, rotors, strict=True), start=1):
        plant = builder.AddSystem(QuadrotorPlant(vehicle, env, flapping=flapping,
                                                 body_drag=body_drag))
        plant.set_name(f"vehicle{i}")
        if callable(command):
            source = builder.AddSystem(_TimedRotors(command, command_period))
        else:
            speeds = np.asarray(command, dtype=float)
            source = builder.AddSystem(ConstantVectorSource(
                SPIN_DIRECTIONS * speeds if speeds.ndim == 0 else speeds))
        builder.Connect(source.get_output_port(), plant.GetInputPort("rotor_speeds"))
        plants.append(plant)
    builder.AddSystem(payload)
    payload.set_name("payload")
    for i, plant in enumerate(plants, start=1):
        builder.Connect(plant.GetOutputPort("plant_state"),
                        payload.GetInputPort(f"vehicle{i}_plant_state"))
        builder.Connect(plant.GetOutputPort("non_cable_force"),
                        payload.GetInputPort(f"vehicle{i}_force"))
        builder.Connect(payload.GetOutputPort(f"cable{i}_force"),
                        plant.GetInputPort("external_force"))
        builder.Connect(payload.GetOutputPort(f"cable{i}_snap"), plant.GetInputPort("cable_snap"))
    if gust is not None:
        wind = builder.AddSystem(WindGust(gust))
        for plant in plants:
            builder.Connect(wind.GetOutputPort("wind"), plant.GetInputPort("wind"))
        builder.Connect(wind.GetOutputPort("wind"), payload.GetInputPort("wind"))
    return TeamPlant(diagram=builder.Build(), vehicles=plants, payload=payload)


def team_block_context(block: LeafSystem, x: np.ndarray, flat: np.ndarray,
                       preview: np.ndarray | None = None, vehicle_yaw: float = 0.0) -> Context:
    """A context of a team controller ``block`` (its ``model``'s ports) with the model state
    ``x`` written on its detailed inputs: the payload's state, each vehicle's plant state
    (yaw ``vehicle_yaw``: the attitude loop's, not the model's), the flat reference ``flat``
    and, if given, the ``"reference_preview"`` (flat references node by node)."""
    from slung_drake.layouts import PayloadState, PlantState

    model, layout = block.model, block.model.layout
    context = block.CreateDefaultContext()
    payload = np.zeros(PayloadState.SIZE)
    payload[PayloadState.POSITION] = x[layout.payload_position]
    payload[PayloadState.VELOCITY] = x[layout.payload_velocity]
    if model.rigid:
        payload[PayloadState.EULER] = x[PayloadState.EULER]
        payload[PayloadState.ANGULAR_VELOCITY] = x[PayloadState.ANGULAR_VELOCITY]
    block.GetInputPort("payload_state").FixValue(context, payload)
    for i in range(model.num_vehicles):
        vehicle = np.zeros(PlantState.SIZE)
        v = x[layout.vehicle(i)]
        vehicle[PlantState.POSITION], vehicle[PlantState.VELOCITY] = v[0:3], v[3:6]
        vehicle[PlantState.PHI], vehicle[PlantState.THETA] = v[6], v[7]
        vehicle[PlantState.PSI] = vehicle_yaw
        block.GetInputPort(f"vehicle{i + 1}_plant_state").FixValue(context, vehicle)
    block.GetInputPort("flat_reference").FixValue(context, flat)
    if preview is not None:
        block.GetInputPort("reference_preview").FixValue(context, np.ravel(preview))
    return context
