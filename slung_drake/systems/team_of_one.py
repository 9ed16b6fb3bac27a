"""A team of one flown by a single vehicle's controller: the team's ports around its ports.

With one vehicle and a point payload a team is the single vehicle with its slung load, so
its controller is the single vehicle's (:class:`~slung_drake.systems.geometric.
GeometricController`), not a cooperative law degenerate at N = 1. :func:`team_of_one` wraps
such a controller in a Drake ``Diagram`` with the team controller's ports:

* input ``"payload_state"`` (12, :class:`~slung_drake.layouts.PayloadState`) and
  ``"vehicle1_plant_state"`` (12, :class:`~slung_drake.layouts.PlantState`), turned by
  :class:`TeamOfOneMeasurement` into the controller's ``"prediction_state"``;
* input ``"flat_reference"`` (the team's, :data:`~slung_drake.control.reference.
  TEAM_FLAT_REFERENCE_SIZE`), of which the payload's flat output (the first
  :data:`~slung_drake.control.reference.FLAT_REFERENCE_SIZE`) is the load's flat output the
  controller reads (the yaw has no meaning for a point);
* output ``"vehicle1_u"`` (3): the controller's ``"u"``.

Frames and units: the paper's inertial frame (z down), SI.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Demultiplexer

from slung_drake.control.reference import FLAT_REFERENCE_SIZE, TEAM_FLAT_REFERENCE_SIZE
from slung_drake.layouts import NUM_PLANT_STATES, PayloadState, PlantState, PredictionState

__all__ = ["TeamOfOneMeasurement", "team_of_one"]


class TeamOfOneMeasurement(LeafSystem):
    """The prediction-model state of one vehicle and its point payload (perfect feedback).

    .. pydrake_system::

        name: TeamOfOneMeasurement
        input_ports:
        - payload_state
        - vehicle1_plant_state
        output_ports:
        - prediction_state

    The vehicle's position, velocity, roll and pitch; the load offset ``(r, s)`` and its rate
    are the payload's horizontal position and velocity relative to the vehicle's, as
    :class:`~slung_drake.systems.measurement.StateMeasurement` reads them off the load block.
    """

    def __init__(self) -> None:
        super().__init__()
        self._payload = self.DeclareVectorInputPort(PayloadState.PORT, PayloadState.SIZE)
        self._vehicle = self.DeclareVectorInputPort("vehicle1_plant_state", NUM_PLANT_STATES)
        self.DeclareVectorOutputPort(PredictionState.PORT, PredictionState.SIZE, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        payload, vehicle = self._payload.Eval(context), self._vehicle.Eval(context)
        x = np.empty(PredictionState.SIZE)
        x[PredictionState.POSITION] = vehicle[PlantState.POSITION]
        x[PredictionState.VELOCITY] = vehicle[PlantState.VELOCITY]
        x[PredictionState.PHI] = vehicle[PlantState.PHI]
        x[PredictionState.THETA] = vehicle[PlantState.THETA]
        x[PredictionState.LOAD_OFFSET] = (payload[PayloadState.POSITION][:2]
                                          - vehicle[PlantState.POSITION][:2])
        x[PredictionState.LOAD_RATE] = (payload[PayloadState.VELOCITY][:2]
                                        - vehicle[PlantState.VELOCITY][:2])
        output.SetFromVector(x)


def team_of_one(controller: LeafSystem) -> Diagram:
    """``controller`` (input ``"prediction_state"`` and ``"flat_reference"``, output ``"u"``)
    with a team controller's ports (module docstring)."""
    builder = DiagramBuilder()
    measurement = builder.AddSystem(TeamOfOneMeasurement())
    builder.AddSystem(controller)
    split = builder.AddSystem(Demultiplexer(
        [FLAT_REFERENCE_SIZE, TEAM_FLAT_REFERENCE_SIZE - FLAT_REFERENCE_SIZE]))
    builder.Connect(measurement.get_output_port(), controller.GetInputPort(PredictionState.PORT))
    builder.Connect(split.get_output_port(0), controller.GetInputPort("flat_reference"))
    builder.ExportInput(measurement.GetInputPort(PayloadState.PORT), PayloadState.PORT)
    builder.ExportInput(measurement.GetInputPort("vehicle1_plant_state"), "vehicle1_plant_state")
    builder.ExportInput(split.get_input_port(), "flat_reference")
    builder.ExportOutput(controller.GetOutputPort("u"), "vehicle1_u")
    diagram = builder.Build()
    diagram.set_name("team_of_one")
    return diagram
