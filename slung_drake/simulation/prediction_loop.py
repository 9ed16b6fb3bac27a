"""A controller flying its own prediction model: the loop the LQR demo, the benchmark and tests fly.

:func:`build_prediction_loop` wires a :class:`~slung_drake.systems.SlungLoadPredictionPlant`
(the controllers' 12-state model, docs/model.md#prediction-model) to a top-level controller
and a reference, without the detailed plant, attitude loop or mixer of
:func:`slung_drake.simulation.wiring.build_closed_loop`::

    reference.reference(_preview) -> controller.reference(_preview)
    plant.prediction_state        -> controller.prediction_state
    controller.u                  -> plant.u

The state is the model's (:class:`slung_drake.layouts.PredictionState`; inertial frame,
z down, SI units); the command is ``u = (phi_dot, theta_dot [rad/s], T [N])``, negative
thrust lifting. :meth:`PredictionLoop.simulate` returns the same
:class:`~slung_drake.simulation.closed_loop.SimulationResult` as the detailed loop, with the signals
``"state"`` (the prediction state), ``"u"``, ``"cable_tension"`` and any controller outputs
asked for.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, System
from pydrake.systems.primitives import LogVectorOutput, VectorLogSink

from slung_drake.control.reference import Reference, ReferenceSource
from slung_drake.layouts import INPUT_NAMES, PREDICTION_STATE_NAMES, PredictionState
from slung_drake.params import EnvironmentParams, LoadParams, VehicleParams
from slung_drake.simulation.closed_loop import SimulationResult
from slung_drake.simulation.wiring import connect_reference, require_controller_ports
from slung_drake.systems.prediction_plant import SlungLoadPredictionPlant

__all__ = ["PredictionLoop", "build_prediction_loop"]


@dataclass
class PredictionLoop:
    """The built loop: diagram, its blocks, loggers and the initial state."""

    diagram: Diagram
    plant: SlungLoadPredictionPlant
    controller: System
    loggers: dict[str, VectorLogSink]
    columns: dict[str, tuple[str, ...]]  #: column names of every logged signal
    initial_state: np.ndarray            #: (12,) prediction-model layout
    log_period: float                    #: [s]

    def simulate(self, duration: float) -> SimulationResult:
        """Simulate ``duration`` [s] from :attr:`initial_state` with Drake's default integrator."""
        if not (math.isfinite(duration) and duration > 0.0):
            raise ValueError(f"duration = {duration!r} s is invalid; allowed: a finite number > 0")
        simulator = Simulator(self.diagram)
        context = simulator.get_mutable_context()
        self.plant.GetMyMutableContextFromRoot(context).SetContinuousState(self.initial_state)
        start = time.perf_counter()
        simulator.AdvanceTo(duration)
        wall = time.perf_counter() - start
        logs = {name: logger.FindLog(context) for name, logger in self.loggers.items()}
        return SimulationResult(
            time=logs["state"].sample_times().copy(),
            signals={name: log.data().T.copy() for name, log in logs.items()},
            columns=dict(self.columns),
            num_steps=simulator.get_integrator().get_num_steps_taken(), wall_time=wall)


def build_prediction_loop(vehicle: VehicleParams, load: LoadParams, env: EnvironmentParams,
                          controller: System, reference: Reference,
                          initial_state: Sequence[float], *, log_period: float = 0.01,
                          controller_logs: Sequence[str] = ()) -> PredictionLoop:
    """Wire ``controller`` to the prediction plant and a ``ReferenceSource(reference)``.

    Args:
        vehicle, load, env: the prediction plant's parameters.
        controller: any system the closed loop accepts (input ``"prediction_state"``, the
            reference as ``"reference"``, ``"reference_preview"`` and/or
            ``"flat_reference"``, output ``"u"``),
            e.g. ``LqrController`` or ``NmpcController``.
        reference: the desired state over time.
        initial_state: (12,) prediction-model layout, the load strictly inside the sphere.
        log_period: period of every logger [s].
        controller_logs: controller output ports to log besides ``"u"`` (e.g. the NMPC's
            ``"solve_time"``, ``"status"``), each under its port name.
    """
    x0 = np.asarray(initial_state, dtype=float)
    if x0.shape != (PredictionState.SIZE,) or not np.all(np.isfinite(x0)) or not (
            x0[PredictionState.R] ** 2 + x0[PredictionState.S] ** 2 < load.cable_length**2):
        raise ValueError(f"initial_state must be {PredictionState.SIZE} finite numbers "
                         f"({PredictionState.TITLE}) with r^2 + s^2 < l^2; got {initial_state!r}")
    preview = require_controller_ports(controller)
    if not (math.isfinite(log_period) and log_period > 0.0):
        raise ValueError(f"log_period = {log_period!r} s is invalid; allowed: a finite number > 0")
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", SlungLoadPredictionPlant(vehicle, load, env))
    builder.AddNamedSystem("controller", controller)
    flat = load.cable_length if controller.HasInputPort("flat_reference") else None
    source = builder.AddNamedSystem("reference", ReferenceSource(reference, preview, flat))
    builder.Connect(plant.GetOutputPort(PredictionState.PORT),
                    controller.GetInputPort(PredictionState.PORT))
    connect_reference(builder, source, controller)
    builder.Connect(controller.GetOutputPort("u"), plant.GetInputPort("u"))
    ports = {"state": plant.GetOutputPort(PredictionState.PORT),
             "u": controller.GetOutputPort("u"),
             "cable_tension": plant.GetOutputPort("cable_tension")}
    columns = {"state": PREDICTION_STATE_NAMES, "u": INPUT_NAMES,
               "cable_tension": ("tension",)}
    for name in controller_logs:
        port = controller.GetOutputPort(name)
        ports[name] = port
        columns[name] = ((name,) if port.size() == 1
                         else tuple(f"{name}[{i}]" for i in range(port.size())))
    loggers = {name: LogVectorOutput(port, builder, log_period) for name, port in ports.items()}
    return PredictionLoop(diagram=builder.Build(), plant=plant, controller=controller,
                          loggers=loggers, columns=columns, initial_state=x0,
                          log_period=log_period)
