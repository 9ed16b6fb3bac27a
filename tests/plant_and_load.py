"""The detailed plant and the load block wired as the closed loop wires them, open loop.

``QuadrotorPlant`` and ``SlungLoad``: the plant's state and non-cable force to the load, the
cable force and the snap's share of its jerk back to the plant (slung_drake/simulation/wiring.py),
the rotors held at one speed, an optional gust on both. Shared by the load block's and the cable's
tests.
"""

from __future__ import annotations

from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from slung_drake.params import EnvironmentParams, GustParams, LoadParams, VehicleParams
from slung_drake.physics.rotor import SPIN_DIRECTIONS
from slung_drake.systems.quadrotor import QuadrotorPlant
from slung_drake.systems.slung_load import SlungLoad
from slung_drake.systems.wind_gust import WindGust


def plant_with_load(vehicle: VehicleParams, load: LoadParams, env: EnvironmentParams,
                    rotor_speed: float, *, flapping: bool = True, body_drag: bool = True,
                    load_drag: bool = True, gust: GustParams | None = None
                    ) -> tuple[Diagram, QuadrotorPlant, SlungLoad]:
    """The pair, every rotor at ``rotor_speed`` [rad/s] (signed by its spin direction);
    Drake's ``Build`` would refuse an algebraic loop here."""
    builder = DiagramBuilder()
    quad = builder.AddSystem(QuadrotorPlant(vehicle, env, flapping=flapping,
                                            body_drag=body_drag))
    cable = builder.AddSystem(SlungLoad(vehicle, load, env, load_drag=load_drag))
    rotors = builder.AddSystem(ConstantVectorSource(SPIN_DIRECTIONS * rotor_speed))
    builder.Connect(rotors.get_output_port(), quad.GetInputPort("rotor_speeds"))
    builder.Connect(quad.GetOutputPort("plant_state"), cable.GetInputPort("plant_state"))
    builder.Connect(quad.GetOutputPort("non_cable_force"), cable.GetInputPort("quad_force"))
    builder.Connect(cable.GetOutputPort("cable_force"), quad.GetInputPort("external_force"))
    builder.Connect(cable.GetOutputPort("cable_snap"), quad.GetInputPort("cable_snap"))
    if gust is not None:
        wind = builder.AddSystem(WindGust(gust))
        builder.Connect(wind.GetOutputPort("wind"), quad.GetInputPort("wind"))
        builder.Connect(wind.GetOutputPort("wind"), cable.GetInputPort("wind"))
    return builder.Build(), quad, cable
