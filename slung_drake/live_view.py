"""The live Meshcat view of a closed loop: quad, cable and load drawn while it simulates.

The view draws in Drake's world frame (z up); :mod:`slung_drake.visualization` places the
paper's frame (z down) in it. The reference path is sampled over its first minute.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import DiagramBuilder, System
from pydrake.systems.primitives import Selector, SelectorParams

from slung_drake.layouts import NUM_PLANT_STATES, PlantState, PredictionState
from slung_drake.params import LoadParams, VehicleParams
from slung_drake.reference import Reference

__all__ = ["add_live_view"]


def add_live_view(builder: DiagramBuilder, meshcat: Meshcat, vehicle: VehicleParams,
                  load: LoadParams, reference: Reference, plant: System,
                  load_block: System) -> System:
    """Wire a live Meshcat view of the plant and load states into ``builder``.

    Adds a ``SlungLoadMeshcatPublisher`` (subsystem ``"meshcat"``, 30 Hz) fed by the plant's
    state and the load's position, and returns it.
    """
    from slung_drake.visualization import SlungLoadMeshcatPublisher, SlungLoadVisualizer

    visualizer = SlungLoadVisualizer(meshcat, vehicle, load)
    path = np.stack([reference.at(t)[PredictionState.POSITION]
                     for t in np.linspace(0.0, 60.0, 601)])
    if np.ptp(path, axis=0).max() > 1e-9:
        visualizer.set_reference_path(path)
    visualizer.set_camera(np.vstack([path, path + [0.0, 0.0, load.cable_length]]))
    publisher = builder.AddSystem(SlungLoadMeshcatPublisher(visualizer))
    publisher.set_name("meshcat")
    split = builder.AddSystem(_plant_state_split())
    split.set_name("plant_state_split")
    builder.Connect(plant.GetOutputPort(PlantState.PORT), split.get_input_port())
    for port in ("quad_position", "quad_euler"):
        builder.Connect(split.GetOutputPort(port), publisher.GetInputPort(port))
    builder.Connect(load_block.GetOutputPort("load_position"),
                    publisher.GetInputPort("load_position"))
    builder.Connect(load_block.GetOutputPort("slack"), publisher.GetInputPort("slack"))
    return publisher


def _plant_state_split() -> Selector:
    """Input ``"plant_state"`` (12); outputs ``"quad_position"`` (3) and ``"quad_euler"`` (3)."""
    params = SelectorParams

    def picked(entries: slice) -> list[SelectorParams.OutputSelection]:
        return [params.OutputSelection(input_port_index=0, input_offset=i)
                for i in range(NUM_PLANT_STATES)[entries]]

    return Selector(params(
        inputs=[params.InputPortParams(name=PlantState.PORT, size=NUM_PLANT_STATES)],
        outputs=[params.OutputPortParams(name="quad_position",
                                         selections=picked(PlantState.POSITION)),
                 params.OutputPortParams(name="quad_euler", selections=picked(PlantState.EULER))]))
