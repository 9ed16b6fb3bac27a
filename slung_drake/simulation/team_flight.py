"""One team flight: a team scenario's closed loop built around one registered controller's
team factory and flown, its metrics and its record.

The team counterpart of :mod:`slung_drake.simulation.flight` (which it reuses for the
reference and the progress bar): :func:`fly_team` builds the loop
(:func:`team_closed_loop`, :func:`slung_drake.simulation.team_wiring.build_team_loop`),
simulates it and returns a
:class:`~slung_drake.simulation.flight.ControllerRun` with ``metrics.json``'s keys
(:data:`slung_drake.simulation.team_metrics.TEAM_METRIC_KEYS` and ``vehicles``) and the
:class:`~slung_drake.simulation.team_record.TeamRecord` the plots and the replay draw.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from slung_drake import controllers as registry
from slung_drake.control.reference import YawSchedule
from slung_drake.layouts import PlantState
from slung_drake.params.scenario import TeamScenario
from slung_drake.physics.clearance import quad_radius
from slung_drake.physics.frames import rotation_matrix
from slung_drake.scenario import team_start, team_start_attitudes
from slung_drake.simulation.closed_loop import SimulationResult
from slung_drake.simulation.flight import ControllerRun, ProgressBar, build_reference, plan_info
from slung_drake.simulation.metrics import Course
from slung_drake.simulation.team_metrics import TeamLog, compute_team_metrics
from slung_drake.simulation.team_record import TeamRecord
from slung_drake.simulation.team_wiring import (
    TeamLoop,
    build_team_loop,
    cable_signal,
    vehicle_signal,
)

__all__ = ["fly_team", "team_closed_loop", "team_course", "team_record"]


def team_closed_loop(scenario: TeamScenario, controller_name: str, live_meshcat: Any = None,
                     **options: Any) -> TeamLoop:
    """The team loop :func:`fly_team` simulates, around the team controller that
    ``controller_name``'s ``team`` factory builds, every vehicle starting at its hover
    attitude (:func:`~slung_drake.scenario.team_start_attitudes`); a controller
    without one is refused (``ValueError``, one line)."""
    problem = registry.unsupported_problem(controller_name, scenario)
    if problem is not None:
        raise ValueError(f"{scenario.name}: {problem}")
    found = registry.entry(controller_name)
    payload, vehicles = team_start(scenario)
    return build_team_loop(
        scenario.vehicle, scenario.environment, scenario.payload, scenario.members,
        found.team(scenario, **registry.options_for(controller_name, **options)),
        build_reference(scenario), YawSchedule(scenario.yaw_schedule), payload, vehicles,
        team_start_attitudes(scenario), gust=scenario.gust, low_level=scenario.low_level,
        constraints=scenario.constraints, controller_logs=True, meshcat=live_meshcat,
        obstacles=scenario.obstacles)


def _vehicles(result: SimulationResult, count: int, name: str) -> np.ndarray:
    """(K, N, n): a per-vehicle signal stacked over the vehicles."""
    return np.stack([result[vehicle_signal(i, name)] for i in range(1, count + 1)], axis=1)


def team_record(scenario: TeamScenario, result: SimulationResult) -> TeamRecord:
    """The record of one team flight (:class:`TeamRecord`)."""
    count = scenario.num_vehicles
    payload = result["payload_state"]
    attachments = scenario.attachments
    attached = np.stack([payload[k, :3] + attachments @ rotation_matrix(*payload[k, 3:6]).T
                         for k in range(len(result.time))])
    vehicles = _vehicles(result, count, "quad_state")
    return TeamRecord(
        t=result.time, payload_position=payload[:, :3], payload_rpy=payload[:, 3:6],
        vehicle_position=vehicles[:, :, PlantState.POSITION],
        vehicle_euler=vehicles[:, :, PlantState.EULER], attachment_position=attached,
        tension=np.column_stack([result[cable_signal(i)][:, 0] for i in range(1, count + 1)]),
        slack=result["slack"], inputs=_vehicles(result, count, "u"),
        reference=result["payload_reference"], wind_velocity=result["wind"],
        payload=scenario.payload)


def team_course(scenario: TeamScenario) -> Course | None:
    """What a team's flight is scored against: its obstacles, its plan's goal for the
    payload, each quad's sphere and the payload's reach; None with neither obstacles nor a
    plan (:func:`slung_drake.simulation.flight.scenario_course`)."""
    if not scenario.obstacles and scenario.plan is None:
        return None
    return Course(scenario.obstacles, None if scenario.plan is None else scenario.plan.goal,
                  quad_radius(scenario.vehicle), scenario.payload.reach)


def fly_team(scenario: TeamScenario, controller_name: str, solver: str | None = None,
             duration: float | None = None, progress: bool = True,
             live_meshcat: Any = None,
             on_progress: Callable[[float], None] | None = None) -> ControllerRun:
    """Fly one controller's team law through ``scenario`` on the detailed plants.

    ``live_meshcat`` (a ``pydrake.geometry.Meshcat``) shows the flight while it simulates.
    ``on_progress``, when there is no progress bar, is called with the simulated time [s]
    after each hundredth of the flight; an exception it raises ends the flight. A controller
    with a ``"solve_time"`` output [s] (one periodic update) and a cumulative ``"failures"``
    one, the single NMPC's diagnostics, has them in ``solve_ms_*`` and ``solver_failures``
    (whatever its registry entry says: the team wiring logs every output but the commands)."""
    duration = scenario.duration if duration is None else duration
    closed = team_closed_loop(scenario, controller_name, live_meshcat, solver=solver)
    bar = ProgressBar(f"{scenario.name}/{controller_name}", duration) if progress else None
    result = closed.simulate(duration, on_progress=on_progress if bar is None else bar.update,
                             stop_on_model_error=True)
    if bar is not None:
        bar.close()
    # the controller's diagnostics, logged under their port names when it has them
    solve_times = (closed.controller_solve_times(result) if "solve_time" in result.signals
                   else np.array([]))
    failures = int(result["failures"][-1, 0]) if "failures" in result.signals else 0
    record = team_record(scenario, result)
    log = TeamLog(
        record=record,
        clipped_count=_vehicles(result, scenario.num_vehicles, "clipped_count")[:, :, 0],
        slack_events=result["slack_events"][:, 0], slack_time=result["slack_time"][:, 0],
        solve_times=solve_times, solver_failures=failures,
        rmsd_window=scenario.metrics.rmsd_window,
        tension_bounds=(scenario.team.min_tension, scenario.max_tension),
        min_distance=scenario.team.min_vehicle_distance, course=team_course(scenario),
        plan_info=plan_info(scenario))
    metrics = compute_team_metrics(log, scenario.constraints, result.wall_time)
    return ControllerRun(controller_name, result, metrics, solve_times, record)
