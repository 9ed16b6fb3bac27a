"""Everything a controller plug-in needs, from one module that stays put.

A plug-in (docs/controllers.md) is a Drake system with the closed loop's ports and a factory
that builds it from a :class:`Scenario`. This module gathers what writing, registering and
flying one takes, whatever folder of the package each piece lives in::

    from slung_drake.plugin import Input, PredictionModel, PredictionState, register

* the layouts of its ports: :class:`PredictionState` (its ``prediction_state`` input and
  ``reference``), :class:`Input` (its ``u`` output), their sizes, :class:`PlantState`;
* the model it may design on: :class:`PredictionModel`
  (``PredictionModel.from_params(scenario.vehicle, scenario.believed_load,
  scenario.environment)``) and the reference's flat output size :data:`FLAT_REFERENCE_SIZE`;
* the registry: :class:`ControllerEntry`, :func:`register`, :func:`registry` and the
  entry-point group :data:`ENTRY_POINT_GROUP` (``slung_drake.controllers``);
* the scenario type its factory takes, :class:`Scenario`, and, to fly it:
  :func:`load_scenario`, :func:`resolve_scenario`, :func:`fly` (one flight: metrics and
  record) and :func:`run_scenario` (the CLI's path: table, metrics.json, plots, replay).

Frames and units: the paper's inertial frame (z down), SI; thrust is negative when it lifts.
This module only re-exports: it sits above the report layer (docs/architecture.md), so that
its names can come from anywhere below.
"""

from slung_drake.control.reference import FLAT_REFERENCE_SIZE
from slung_drake.controllers import ENTRY_POINT_GROUP, ControllerEntry, register, registry
from slung_drake.layouts import (
    NUM_INPUTS,
    NUM_PLANT_STATES,
    NUM_PREDICTION_STATES,
    Input,
    PlantState,
    PredictionState,
)
from slung_drake.params.scenario import Scenario
from slung_drake.physics.dynamics import PredictionModel
from slung_drake.report.outputs import run_scenario
from slung_drake.scenario import load_scenario, resolve_scenario
from slung_drake.simulation.flight import fly

__all__ = [
    "ENTRY_POINT_GROUP",
    "FLAT_REFERENCE_SIZE",
    "NUM_INPUTS",
    "NUM_PLANT_STATES",
    "NUM_PREDICTION_STATES",
    "ControllerEntry",
    "Input",
    "PlantState",
    "PredictionModel",
    "PredictionState",
    "Scenario",
    "fly",
    "load_scenario",
    "register",
    "registry",
    "resolve_scenario",
    "run_scenario",
]
