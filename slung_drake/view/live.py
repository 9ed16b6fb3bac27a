"""The live Meshcat view of a closed loop: quad, cable and load drawn while it simulates.

The view draws in Drake's world frame (z up); :mod:`slung_drake.view.scene` places the
paper's frame (z down) in it. The reference path is sampled over its first minute.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import Context, DiagramBuilder, EventStatus, LeafSystem, System
from pydrake.systems.primitives import Selector, SelectorParams

from slung_drake.control.reference import Reference
from slung_drake.layouts import NUM_PLANT_STATES, PlantState
from slung_drake.params import LoadParams, ParameterError, VehicleParams
from slung_drake.params.course import ObstacleParams
from slung_drake.view.scene import SlungLoadVisualizer

__all__ = ["SlungLoadMeshcatPublisher", "add_live_view"]


class SlungLoadMeshcatPublisher(LeafSystem):
    """Live view: draws one frame of a :class:`SlungLoadVisualizer` on each periodic publish.

    .. pydrake_system::

        name: SlungLoadMeshcatPublisher
        input_ports:
        - quad_position
        - quad_euler
        - load_position
        - slack

    Input ports (all in I, z down): ``quad_position`` (3) [m], ``quad_euler`` (3)
    (phi, theta, psi) [rad], ``load_position`` (3) [m], ``slack`` (1, optional: 1 while the
    cable is slack, ``SlungLoad``'s output). No outputs, no state. Each publish also
    reports the simulation time to Meshcat (real-time-rate display) and passes it as
    ``time_in_recording``, which Meshcat ignores unless it is recording.
    """

    def __init__(self, visualizer: SlungLoadVisualizer, publish_period: float = 1.0 / 30.0
                 ) -> None:
        super().__init__()
        if not (np.isfinite(publish_period) and publish_period > 0.0):
            raise ParameterError(
                f"SlungLoadMeshcatPublisher.publish_period = {publish_period!r} is invalid; "
                "allowed: a finite number in (0, inf) [s]")
        self._visualizer = visualizer
        self._quad_position = self.DeclareVectorInputPort("quad_position", 3)
        self._quad_euler = self.DeclareVectorInputPort("quad_euler", 3)
        self._load_position = self.DeclareVectorInputPort("load_position", 3)
        self._slack = self.DeclareVectorInputPort("slack", 1)
        self.DeclarePeriodicPublishEvent(publish_period, 0.0, self._publish)
        self.DeclareForcedPublishEvent(self._publish)

    def _publish(self, context: Context) -> EventStatus:
        time = context.get_time()
        self._visualizer.meshcat.SetSimulationTime(time)
        self._visualizer.draw_frame(
            self._quad_position.Eval(context), self._quad_euler.Eval(context),
            self._load_position.Eval(context), time_in_recording=time,
            slack=self._slack.HasValue(context) and self._slack.Eval(context)[0] > 0.5)
        return EventStatus.Succeeded()


def add_live_view(builder: DiagramBuilder, meshcat: Meshcat, vehicle: VehicleParams,
                  load: LoadParams, reference: Reference, plant: System,
                  load_block: System, obstacles: Sequence[ObstacleParams] = ()) -> System:
    """Wire a live Meshcat view of the plant and load states into ``builder``.

    Adds a ``SlungLoadMeshcatPublisher`` (subsystem ``"meshcat"``, 30 Hz) fed by the plant's
    state and the load's position, and returns it; ``obstacles`` are drawn in the scene.
    """
    visualizer = SlungLoadVisualizer(meshcat, vehicle, load)
    path = reference.positions(np.linspace(0.0, 60.0, 601))
    if np.ptp(path, axis=0).max() > 1e-9:
        visualizer.set_reference_path(path)
    visualizer.set_obstacles(obstacles)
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
