"""The outputs of a scenario's flights: one code path for the CLI, the scenario scripts and the
notebooks.

:func:`run_scenario` flies each requested controller through a :class:`Scenario`
(:func:`slung_drake.simulation.flight.fly`), with a progress bar, prints the metrics table and
writes into the output folder:

* ``metrics.json`` — one object per controller (keys
  :data:`slung_drake.simulation.metrics.METRIC_KEYS`);
* ``signals_<controller>.csv`` — every logged signal, one column per component;
* the plots (paper figures 6-10 style, controllers overlaid) as PNG; with obstacles,
  ``clearance.png`` (the clearance over time, :func:`slung_drake.report.plots.plot_clearance`);
* ``replay.html`` — a self-contained Meshcat replay of every controller's flight.

JSON outputs are strict (:func:`write_json`): a non-finite number, e.g. ``realtime_factor`` when
the wall time is 0, is written as ``null``.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from slung_drake import controllers as registry
from slung_drake.params.scenario import LoadCircleSpec, Scenario, TeamScenario, WaypointSpec
from slung_drake.simulation.closed_loop import SimulationResult
from slung_drake.simulation.feasibility import feasibility_warnings
from slung_drake.simulation.flight import (
    ControllerRun,
    build_reference,
    fly,
    scenario_course,
    stop_record,
)
from slung_drake.simulation.metrics import METRIC_KEYS, format_table, vehicle_clearance_history
from slung_drake.simulation.record import reference_record
from slung_drake.simulation.team_flight import fly_team, team_course
from slung_drake.simulation.team_metrics import TEAM_METRIC_KEYS, team_clearance_history

__all__ = ["run_scenario", "write_json", "write_plots", "write_replay", "write_signals_csv",
           "write_team_plots", "write_team_replay"]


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


def write_plots(scenario: Scenario, runs: dict[str, ControllerRun], out_dir: Path) -> list[Path]:
    """The paper-style figures for this scenario, every controller overlaid."""
    from slung_drake.report import plots  # matplotlib: imported only when a figure is drawn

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
    if scenario.obstacles:
        course = scenario_course(scenario)
        histories = {name: vehicle_clearance_history(course, record.t, record.quad_position,
                                                     record.load_position)
                     for name, record in records.items()}
        paths.append(plots.plot_clearance(histories, out_dir / "clearance.png", _kept(scenario)))
    if scenario.identify:
        histories = {name: (run.result.time, run.result["load_parameters"],
                            run.result["load_parameter_sigma"]) for name, run in runs.items()}
        paths.append(plots.plot_identification(
            histories, out_dir / "identification.png",
            (scenario.load.mass, scenario.load.cable_length), scenario.identify))
    return paths


def _reference_path(scenario: Scenario | TeamScenario,
                    runs: dict[str, ControllerRun]) -> np.ndarray | None:
    """The reference's positions over the longest flight (400 points) [m], None for a hover
    (no path to draw)."""
    reference = build_reference(scenario)
    end = max(run.result.time[-1] for run in runs.values())
    path = reference.positions(np.linspace(0.0, end, 400))
    return path if np.ptp(path, axis=0).max() > 1e-9 else None


def write_replay(scenario: Scenario, runs: dict[str, ControllerRun], out_dir: Path) -> Path:
    """``replay.html``: every controller's flight overlaid on one clock (NMPC plan drawn)."""
    from slung_drake.report.replay import record_replay, save_replay_html
    from slung_drake.view.scene import start_meshcat

    # A private server, unannounced: the page is all that is kept (no live view asked for).
    meshcat = start_meshcat(0, announce=False)
    path = _reference_path(scenario, runs)
    planned = scenario.plan is not None  # a plan's reference path is the load's planned path
    record_replay(meshcat, {name: run.record for name, run in runs.items()},
                  scenario.vehicle, scenario.load, reference_path=None if planned else path,
                  obstacles=scenario.obstacles, planned_path=path if planned else None)
    return save_replay_html(meshcat, out_dir / "replay.html")


def write_team_plots(scenario: TeamScenario, runs: dict[str, ControllerRun],
                     out_dir: Path) -> list[Path]:
    """A team flight's figures: time histories (payload, attitude, tensions, thrusts, spacing)
    and the paths seen from above and from the side, every controller overlaid; with
    obstacles, the clearance over time."""
    from slung_drake.report import team_plots  # matplotlib: imported only when drawn

    records = {name: run.record for name, run in runs.items()}
    title = scenario.description or scenario.name
    paths = [team_plots.plot_team_time_histories(records, out_dir / "time_histories.png",
                                                 title=title),
             team_plots.plot_team_paths(records, out_dir / "paths.png")]
    if scenario.obstacles:
        from slung_drake.report.plots import plot_clearance

        course = team_course(scenario)
        histories = {name: team_clearance_history(course, record)
                     for name, record in records.items()}
        paths.append(plot_clearance(histories, out_dir / "clearance.png", _kept(scenario)))
    return paths


def _kept(scenario: Scenario | TeamScenario) -> float | None:
    """The clearance the scenario's plan keeps [m], None without a plan."""
    return None if scenario.plan is None else scenario.plan.clearance


def write_team_replay(scenario: TeamScenario, runs: dict[str, ControllerRun],
                      out_dir: Path) -> Path:
    """``replay.html``: every controller's team flight overlaid on one clock."""
    from slung_drake.report.replay import save_replay_html
    from slung_drake.report.team_replay import record_team_replay
    from slung_drake.view.scene import start_meshcat

    meshcat = start_meshcat(0, announce=False)
    path = _reference_path(scenario, runs)
    planned = scenario.plan is not None  # the payload's planned path
    record_team_replay(meshcat, {name: run.record for name, run in runs.items()},
                       scenario.vehicle, reference_path=None if planned else path,
                       obstacles=scenario.obstacles, planned_path=path if planned else None)
    return save_replay_html(meshcat, out_dir / "replay.html")


def run_scenario(scenario: Scenario | TeamScenario, controllers: tuple[str, ...] | None = None,
                 solver: str | None = None, duration: float | None = None,
                 out_dir: Path | None = None, meshcat: Any = None, progress: bool = True,
                 stream: TextIO | None = None, plots: bool = True,
                 replay: bool = True) -> dict[str, ControllerRun]:
    """Fly ``controllers`` (default: the scenario's), print the table, write the outputs.
    A team scenario flies its team (:func:`~slung_drake.simulation.team_flight.fly_team`);
    its table has the team's keys, its plots and replay every vehicle and the payload.

    ``meshcat``: a Meshcat server for a live view of each flight as it simulates. ``plots``
    / ``replay``: write the PNG plots / ``replay.html`` (off for batch runs). Before
    flying, every steady thrust the scenario needs beyond what the vehicle (or the NMPC's
    plan) allows is reported on stderr, one line each (:mod:`slung_drake.simulation.feasibility`).
    """
    controllers = controllers or scenario.controllers
    stream = sys.stdout if stream is None else stream
    warnings = feasibility_warnings(scenario)
    for line in warnings:
        print(f"slung-drake: warning: {line}", file=sys.stderr)
    team = isinstance(scenario, TeamScenario)
    if team:
        runs = {name: fly_team(scenario, name, solver, duration, progress, meshcat)
                for name in controllers}
    else:
        runs = {name: fly(scenario, name, solver, duration, progress, meshcat)
                for name in controllers}
    stream.write(f"\n{scenario.name}: {scenario.description}\n")
    stream.write(format_table({n: r.metrics for n, r in runs.items()},
                              TEAM_METRIC_KEYS if team else METRIC_KEYS) + "\n")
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
            (write_team_plots if team else write_plots)(scenario, runs, out_dir)
        if replay:
            (write_team_replay if team else write_replay)(scenario, runs, out_dir)
        stream.write(f"outputs written to {out_dir}\n")
    return runs
