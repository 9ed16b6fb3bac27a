"""The scenario runner: one code path for the CLI, the scenario scripts and the notebooks.

:func:`run_scenario` flies each requested controller through a :class:`Scenario` on the
detailed closed-loop diagram (:func:`slung_drake.diagram.build_closed_loop`), with a progress
bar, and writes into the output folder:

* ``metrics.json`` — one object per controller (keys :data:`slung_drake.metrics.METRIC_KEYS`);
* ``signals_<controller>.csv`` — every logged signal, one column per component;
* the plots (paper figures 6-10 style, controllers overlaid) as PNG;
* ``replay.html`` — a self-contained Meshcat replay of every controller's flight.

JSON outputs are strict (:func:`write_json`): a non-finite number, e.g. ``realtime_factor`` when
the wall time is 0, is written as ``null``.
"""

from __future__ import annotations

import csv
import json
import math
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from pydrake.systems.framework import System

from slung_drake import controllers as registry
from slung_drake.aero import drag_force
from slung_drake.diagram import ClosedLoop, SimulationResult, build_closed_loop
from slung_drake.dynamics import load_positions
from slung_drake.envelope import StopReason
from slung_drake.feasibility import feasibility_warnings
from slung_drake.layouts import NUM_PREDICTION_STATES, PlantState, PredictionState
from slung_drake.metrics import STEADY_DELAY_S, FlightLog, compute_metrics, format_table
from slung_drake.record import FlightRecord, reference_record
from slung_drake.reference import (
    ConstantReference,
    FigureEightReference,
    LoadCircleReference,
    Reference,
    WaypointReference,
)
from slung_drake.scenario import FigureEightSpec, HoverSpec, LoadCircleSpec, Scenario, WaypointSpec

__all__ = ["ControllerRun", "build_reference", "build_controller", "flight_record", "fly",
           "scenario_closed_loop",
           "run_scenario", "stop_record", "write_json"]


@dataclass(frozen=True)
class ControllerRun:
    """One controller's flight through a scenario."""

    controller: str
    result: SimulationResult
    metrics: dict[str, Any]
    solve_times: np.ndarray       #: per-control-step solve times [s] (empty if it reports none)
    record: FlightRecord          #: what the plots and the replay draw (:func:`flight_record`)

    @property
    def stopped(self) -> StopReason | None:
        """Why the run ended early (it left the models' envelope), or None."""
        return self.result.stopped


def build_reference(scenario: Scenario) -> Reference:
    """The reference object a scenario's ``[reference]`` table describes."""
    spec = scenario.reference
    if isinstance(spec, HoverSpec):
        state = np.zeros(NUM_PREDICTION_STATES)
        state[PredictionState.POSITION] = spec.position
        return ConstantReference(state)
    if isinstance(spec, WaypointSpec):
        return WaypointReference(spec.waypoints, spec.segment_time, spec.start_time,
                                 spec.profile)
    if isinstance(spec, LoadCircleSpec):
        return LoadCircleReference(spec.position, spec.radius, spec.period)
    if isinstance(spec, FigureEightSpec):
        return FigureEightReference(spec.centre, spec.size, spec.period, spec.start_time)
    raise TypeError(f"unknown reference spec {type(spec).__name__}")


def build_controller(name: str, scenario: Scenario, **options: Any) -> System:
    """The registered controller ``name`` (:mod:`slung_drake.controllers`) for ``scenario``,
    built by its factory with those of ``options`` it takes (e.g. the NMPC's ``solver``;
    None values are dropped), designed on the load the scenario's ``[model]`` believes in.

    It does not hold the reference: the diagram feeds it (:func:`build_closed_loop`)."""
    return registry.entry(name).factory(scenario, **registry.options_for(name, **options))


class ProgressBar:
    """A one-line text progress bar on a stream (redrawn in place on a terminal)."""

    def __init__(self, label: str, total: float, stream: TextIO | None = None,
                 width: int = 30) -> None:
        self.label, self.total, self.width = label, total, width
        self.stream = sys.stderr if stream is None else stream
        self.start = time.perf_counter()
        self.interactive = self.stream.isatty()
        self._last_decile = -1

    def update(self, done: float) -> None:
        fraction = min(max(done / self.total, 0.0), 1.0)
        decile = int(fraction * 10)
        if not self.interactive and decile == self._last_decile:
            return  # in logs, one line per 10 %
        self._last_decile = decile
        filled = int(round(fraction * self.width))
        bar = "#" * filled + "." * (self.width - filled)
        wall = time.perf_counter() - self.start
        line = (f"{self.label:<22} [{bar}] {fraction * 100:5.1f}%  t = {done:6.2f} / "
                f"{self.total:g} s  wall {wall:6.1f} s")
        self.stream.write(("\r" + line) if self.interactive else (line + "\n"))
        self.stream.flush()

    def close(self) -> None:
        if self.interactive:
            self.stream.write("\n")
            self.stream.flush()


def _flight_log(scenario: Scenario, result: SimulationResult, solve_times: np.ndarray,
                failures: int, suboptimal: int) -> FlightLog:
    return FlightLog(
        time=result.time, state=result["state"], reference=result["reference"], u=result["u"],
        euler=result["quad_state"][:, PlantState.EULER], load_position=result["load_position"],
        clipped_count=result["clipped_count"][:, 0], cable_tension=result["cable_tension"][:, 0],
        slack_events=result["slack_events"][:, 0], slack_time=result["slack_time"][:, 0],
        solve_times=solve_times,
        solver_failures=failures, solver_suboptimal=suboptimal,
        estimate=result["estimate"] if scenario.feedback == "estimated" else None,
        steady_time=(None if scenario.gust is None else scenario.gust.start_time
                     + scenario.gust.rise_duration + STEADY_DELAY_S),
        load_parameters=result["load_parameters"] if scenario.identify else None,
        identified=scenario.identify)


def scenario_closed_loop(scenario: Scenario, controller_name: str, solver: str | None = None,
                         live_meshcat: Any = None) -> ClosedLoop:
    """The detailed closed loop ``fly`` simulates: ``scenario``'s vehicle, load, gust, low-level
    loop and feedback around the registered controller ``controller_name`` (``solver``: the
    option of a controller that takes one). A controller that lacks an input the scenario's
    ``[estimator]`` needs is refused (``ValueError``, one line)."""
    problem = registry.unsupported_problem(controller_name, scenario)
    if problem is not None:
        raise ValueError(f"{scenario.name}: {problem}")
    return build_closed_loop(
        scenario.vehicle, scenario.load, scenario.environment,
        build_controller(controller_name, scenario, solver=solver), build_reference(scenario),
        gust=scenario.gust, initial_state=scenario.initial_state(),
        constraints=scenario.constraints, low_level=scenario.low_level,
        controller_logs=registry.entry(controller_name).logs,
        meshcat=live_meshcat, feedback=scenario.feedback, sensors=scenario.sensors,
        estimator=scenario.estimator, belief=scenario.believed_load)


def fly(scenario: Scenario, controller_name: str, solver: str | None = None,
        duration: float | None = None, progress: bool = True,
        live_meshcat: Any = None,
        on_progress: Callable[[float], None] | None = None) -> ControllerRun:
    """Fly one controller through ``scenario`` on the detailed closed loop.

    ``live_meshcat`` (a ``pydrake.geometry.Meshcat``) shows the flight while it simulates.
    ``on_progress``, when there is no progress bar, is called with the simulated time [s]
    after each hundredth of the flight; an exception it raises ends the flight.
    """
    duration = scenario.duration if duration is None else duration
    closed = scenario_closed_loop(scenario, controller_name, solver, live_meshcat)
    bar = ProgressBar(f"{scenario.name}/{controller_name}", duration) if progress else None
    result = closed.simulate(duration, on_progress=on_progress if bar is None else bar.update,
                             stop_on_model_error=True)
    if bar is not None:
        bar.close()
    found = registry.entry(controller_name)
    solve_times = (closed.controller_solve_times(result) if found.solve_times
                   else np.array([]))
    failures, suboptimal = ((int(result["failures"][-1, 0]), int(result["suboptimal"][-1, 0]))
                            if found.failures else (0, 0))
    horizon = (result["predicted_states"].shape[1] // NUM_PREDICTION_STATES - 1
               if found.plans else None)
    metrics = compute_metrics(_flight_log(scenario, result, solve_times, failures, suboptimal),
                              scenario.constraints, scenario.load.cable_length, result.wall_time)
    return ControllerRun(controller_name, result, metrics, solve_times,
                         flight_record(scenario, result, horizon))


def stop_record(stopped: StopReason | None) -> dict[str, Any] | None:
    """A run's stop reason for JSON (:meth:`StopReason.as_dict`), None if it flew to the end."""
    return None if stopped is None else stopped.as_dict()


def _finite_or_null(value: Any) -> Any:
    """``value`` with every non-finite float (nan, inf, -inf) in it replaced by None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {key: _finite_or_null(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_null(item) for item in value]
    return value


def write_json(data: Any, path: Path) -> Path:
    """``data`` as strict JSON (no NaN or Infinity tokens: non-finite numbers become null)."""
    path.write_text(json.dumps(_finite_or_null(data), indent=2, allow_nan=False) + "\n")
    return path


def write_signals_csv(result: SimulationResult, path: Path) -> Path:
    """Every logged signal as CSV: ``time`` then ``<signal>.<column>`` columns, except the
    NMPC's plans and the estimator's covariance (hundreds of columns; in ``result``)."""
    names = [n for n in result.signals if n not in ("predicted_states", "covariance")]
    header = ["time"] + [f"{n}.{c}" for n in names for c in result.columns[n]]
    table = np.column_stack([result.time] + [result[n] for n in names])
    with path.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(header)
        writer.writerows(np.round(table, 9).tolist())
    return path


def _drags(scenario: Scenario, result: SimulationResult) -> tuple[np.ndarray, np.ndarray]:
    """Drag on the vehicle and on the load (K, 3) [N], recomputed from the logged motion."""
    wind, rho = result["wind"], scenario.environment.air_density
    vehicle, load = scenario.vehicle, scenario.load
    quad = drag_force(result["quad_state"][:, PlantState.VELOCITY], wind, vehicle.drag_coeff,
                      vehicle.drag_area, rho)
    on_load = drag_force(result["load_velocity"], wind, load.drag_coeff, load.drag_area, rho)
    return quad, on_load


def flight_record(scenario: Scenario, result: SimulationResult,
                  horizon: int | None = None) -> FlightRecord:
    """The record of one flight: positions, attitude, commands, wind, drags, NMPC plans.

    ``horizon`` N: a planning controller's (the NMPC's), whose logged
    ``"predicted_states"`` ((N + 1) * 12 per sample, node-major) become the predicted quad
    and load paths (K, N + 1, 3) [m], the load's from
    :func:`slung_drake.dynamics.load_positions`; None for a controller without plans. A plan
    node beyond the cable's sphere (seen when the NMPC is losing the vehicle) has no load
    position; its load is drawn on the quad's horizontal plane, level with the quad.
    """
    predicted_quad = predicted_load = None
    if horizon is not None:
        plans = result["predicted_states"].reshape(-1, NUM_PREDICTION_STATES)
        shape = (len(result.time), horizon + 1, 3)
        predicted_quad = plans[:, PredictionState.POSITION].reshape(shape)
        with np.errstate(invalid="ignore"):  # NaN depth beyond the sphere, handled below
            predicted_load = load_positions(plans, scenario.load.cable_length).reshape(shape)
        beyond = np.isnan(predicted_load[..., 2])
        predicted_load[..., 2][beyond] = predicted_quad[..., 2][beyond]
    quad_drag, load_drag = _drags(scenario, result)
    return FlightRecord(
        t=result.time, quad_position=result["quad_state"][:, PlantState.POSITION],
        load_position=result["load_position"],
        quad_euler=result["quad_state"][:, PlantState.EULER],
        inputs=result["u"], wind_velocity=result["wind"], quad_drag=quad_drag,
        load_drag=load_drag, predicted_quad=predicted_quad, predicted_load=predicted_load,
        slack=result["slack"][:, 0])


def write_plots(scenario: Scenario, runs: dict[str, ControllerRun], out_dir: Path) -> list[Path]:
    """The paper-style figures for this scenario, every controller overlaid."""
    from slung_drake import plots

    records = {name: run.record for name, run in runs.items()}
    t = next(iter(runs.values())).result.time
    reference = reference_record(build_reference(scenario), t, scenario.load)
    title = scenario.description or scenario.name
    paths = [plots.plot_time_histories(records, out_dir / "time_histories.png", reference,
                                       scenario.constraints, title=title)]
    if scenario.gust is not None:
        paths.append(plots.plot_wind_and_drag(records, out_dir / "wind_and_drag.png"))
    if isinstance(scenario.reference, WaypointSpec):
        paths.append(plots.plot_waypoint_circuit(
            records, out_dir / "waypoint_circuit.png",
            waypoints=np.array(scenario.reference.waypoints), reference=reference))
    if isinstance(scenario.reference, LoadCircleSpec):
        paths.append(plots.plot_load_circle(records, out_dir / "load_circle.png", reference))
    if scenario.identify:
        histories = {name: (run.result.time, run.result["load_parameters"],
                            run.result["load_parameter_sigma"]) for name, run in runs.items()}
        paths.append(plots.plot_identification(
            histories, out_dir / "identification.png",
            (scenario.load.mass, scenario.load.cable_length), scenario.identify))
    return paths


def write_replay(scenario: Scenario, runs: dict[str, ControllerRun], out_dir: Path) -> Path:
    """``replay.html``: every controller's flight overlaid on one clock (NMPC plan drawn)."""
    from slung_drake import visualization as vis

    # A private server, unannounced: the page is all that is kept (no live view asked for).
    meshcat = vis.start_meshcat(0, announce=False)
    reference = build_reference(scenario)
    end = max(run.result.time[-1] for run in runs.values())
    path = np.stack([reference.at(t)[PredictionState.POSITION]
                     for t in np.linspace(0.0, end, 400)])
    path = path if np.ptp(path, axis=0).max() > 1e-9 else None  # a hover has no path
    vis.record_replay(meshcat, {name: run.record for name, run in runs.items()},
                      scenario.vehicle, scenario.load, reference_path=path)
    return vis.save_replay_html(meshcat, out_dir / "replay.html")


def run_scenario(scenario: Scenario, controllers: tuple[str, ...] | None = None,
                 solver: str | None = None, duration: float | None = None,
                 out_dir: Path | None = None, meshcat: Any = None, progress: bool = True,
                 stream: TextIO | None = None, plots: bool = True,
                 replay: bool = True) -> dict[str, ControllerRun]:
    """Fly ``controllers`` (default: the scenario's), print the table, write the outputs.

    ``meshcat``: a Meshcat server for a live view of each flight as it simulates. ``plots``
    / ``replay``: write the PNG plots / ``replay.html`` (off for batch runs). Before
    flying, every steady thrust the scenario needs beyond what the vehicle (or the NMPC's
    plan) allows is reported on stderr, one line each (:mod:`slung_drake.feasibility`).
    """
    controllers = controllers or scenario.controllers
    stream = sys.stdout if stream is None else stream
    warnings = feasibility_warnings(scenario)
    for line in warnings:
        print(f"slung-drake: warning: {line}", file=sys.stderr)
    runs = {name: fly(scenario, name, solver, duration, progress, meshcat)
            for name in controllers}
    stream.write(f"\n{scenario.name}: {scenario.description}\n")
    stream.write(format_table({n: r.metrics for n, r in runs.items()}) + "\n")
    for name, run in runs.items():
        if run.stopped:
            stream.write(f"{name}: {run.stopped}\n")
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        write_json({n: r.metrics for n, r in runs.items()}, out_dir / "metrics.json")
        info = {"scenario": scenario.name, "file": str(scenario.path),
                "duration_s": duration or scenario.duration,
                "controller_options": {n: registry.options_for(n, solver=solver)
                                       for n in runs},
                "stopped": {n: stop_record(r.stopped) for n, r in runs.items()},
                "feasibility_warnings": warnings}
        write_json(info, out_dir / "run_info.json")
        for name, run in runs.items():
            write_signals_csv(run.result, out_dir / f"signals_{name}.csv")
        if plots:
            write_plots(scenario, runs, out_dir)
        if replay:
            write_replay(scenario, runs, out_dir)
        stream.write(f"outputs written to {out_dir}\n")
    return runs
