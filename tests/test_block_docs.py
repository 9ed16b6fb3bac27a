"""Every block's class docstring lists its ports (Drake's ``.. pydrake_system::`` YAML block),
and the list is the one the block declares, in order, so ``help(Block)`` cannot go stale."""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest

from slung_drake.control.adaptation import AdaptationRule
from slung_drake.control.nmpc.team_ocp import TeamOcpBounds
from slung_drake.control.reference import (
    TEAM_FLAT_REFERENCE_SIZE,
    ConstantReference,
    PreviewGrid,
    ReferenceSource,
    TeamReferenceSource,
    YawSchedule,
)
from slung_drake.params import (
    ControlConstraints,
    CostWeights,
    EnvironmentParams,
    EstimatorParams,
    GustParams,
    LoadParams,
    NmpcSettings,
    PayloadParams,
    SensorParams,
    TeamMember,
    VehicleParams,
)
from slung_drake.physics.dynamics import PredictionModel
from slung_drake.physics.team_model import TeamPredictionModel
from slung_drake.systems import (
    AdaptiveLqrController,
    AttitudeController,
    CableBelief,
    ControlMixer,
    GeometricController,
    LqrController,
    NmpcController,
    QuadrotorPlant,
    Sensors,
    SlungLoad,
    SlungLoadEstimator,
    SlungLoadPredictionPlant,
    StateMeasurement,
    WindGust,
    design_lqr,
)
from slung_drake.systems.payload import Payload
from slung_drake.systems.team_lqr import TeamLqrController
from slung_drake.systems.team_nmpc import TeamNmpcController
from slung_drake.view.live import SlungLoadMeshcatPublisher
from slung_drake.view.scene import SlungLoadVisualizer, start_meshcat
from slung_drake.view.team_scene import TeamMeshcatPublisher, TeamVisualizer

VEHICLE, LOAD, ENV = VehicleParams(), LoadParams(), EnvironmentParams()
HOVER = ConstantReference(np.array([0.0, 0.0, -2.0] + [0.0] * 9))

BLOCKS = {
    "QuadrotorPlant": lambda: QuadrotorPlant(VEHICLE, ENV),
    "SlungLoad": lambda: SlungLoad(VEHICLE, LOAD, ENV),
    "ControlMixer": lambda: ControlMixer(VEHICLE, ENV),
    "AttitudeController": lambda: AttitudeController(VEHICLE),
    "WindGust": lambda: WindGust(GustParams()),
    "StateMeasurement": StateMeasurement,
    "SlungLoadPredictionPlant": SlungLoadPredictionPlant,
    # Optional ports declared (offset-free control, the cable encoder), so all are documented.
    "LqrController": lambda: LqrController(design_lqr(VEHICLE, LOAD, ENV, CostWeights()), True),
    "NmpcController": lambda: NmpcController(VEHICLE, LOAD, ENV, NmpcSettings(horizon=3),
                                             offset_free=True,
                                             adaptation=AdaptationRule(0.5, 0.01), corridor=True),
    "AdaptiveLqrController": lambda: AdaptiveLqrController(
        VEHICLE, LOAD, ENV, CostWeights(), AdaptationRule(0.5, 0.01), offset_free=True),
    "CableBelief": lambda: CableBelief(None, None),
    "Sensors": lambda: Sensors(SensorParams(cable_encoder=True), VEHICLE, LOAD, ENV),
    "SlungLoadEstimator": lambda: SlungLoadEstimator(
        VEHICLE, LOAD, ENV, SensorParams(cable_encoder=True),
        EstimatorParams(identify=("load_mass", "cable_length"))),
    # With a preview grid and a flat output, so that all its documented outputs are declared.
    "ReferenceSource": lambda: ReferenceSource(HOVER, PreviewGrid(0.1, 4), 1.5),
    "GeometricController": lambda: GeometricController(
        PredictionModel.from_params(VEHICLE, LOAD, ENV),
        ControlConstraints.for_vehicle(VEHICLE, ENV)),
    "SlungLoadMeshcatPublisher": lambda: SlungLoadMeshcatPublisher(
        SlungLoadVisualizer(start_meshcat(0))),
    # Teams: the docstrings list the ports of the team sizes built here.
    "Payload": lambda: Payload(1.0, [1.0], [VEHICLE.mass]),
    "TeamLqrController": lambda: TeamLqrController(TeamPredictionModel.from_params(
        VEHICLE, PayloadParams(), [TeamMember()] * 3, ENV), math.radians(30.0)),
    "TeamNmpcController": lambda: TeamNmpcController(
        TeamPredictionModel.from_params(VEHICLE, PayloadParams(),
                                        [TeamMember(cable_length=1.5)] * 3, ENV),
        math.radians(30.0), NmpcSettings(horizon=5),
        TeamOcpBounds(1.0, 25.0, 1.2, math.radians(30.0))),
    "TeamReferenceSource": lambda: TeamReferenceSource(
        HOVER, YawSchedule(), PreviewGrid(0.1, 4, TEAM_FLAT_REFERENCE_SIZE)),
    "TeamMeshcatPublisher": lambda: TeamMeshcatPublisher(
        TeamVisualizer(start_meshcat(0), VEHICLE, PayloadParams(), 2), np.zeros((2, 3))),
}


def documented_ports(doc: str) -> dict[str, object]:
    """``{"name": ..., "input_ports": [...], "output_ports": [...]}`` from the YAML block."""
    lines = inspect.cleandoc(doc).splitlines()
    start = lines.index(".. pydrake_system::") + 1
    found: dict[str, object] = {"input_ports": [], "output_ports": []}
    key = None
    for line in lines[start:]:
        text = line.strip()
        if not text:
            continue
        if not line.startswith("    "):
            break  # the block ends where the indentation does
        if text.startswith("- "):
            found[key].append(text[2:])
        elif text.startswith("name:"):
            found["name"], key = text.split(":", 1)[1].strip(), None
        else:
            key = text.rstrip(":")
            assert key in ("input_ports", "output_ports"), text
    return found


@pytest.mark.parametrize("name", BLOCKS)
def test_docstring_lists_the_declared_ports(name: str) -> None:
    system = BLOCKS[name]()
    documented = documented_ports(type(system).__doc__)
    assert documented["name"] == name
    assert documented["input_ports"] == [system.get_input_port(i).get_name()
                                         for i in range(system.num_input_ports())]
    assert documented["output_ports"] == [system.get_output_port(i).get_name()
                                          for i in range(system.num_output_ports())]
