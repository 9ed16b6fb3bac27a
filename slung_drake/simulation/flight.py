"""One flight: a scenario's detailed closed loop built around one registered controller and
flown, its metrics and its record.

:func:`fly` builds the loop (:func:`scenario_closed_loop`: the scenario's vehicle, load, gust,
low-level loop and feedback, :func:`slung_drake.simulation.wiring.build_closed_loop`) around
the controller the registry builds (:func:`build_controller`) and the reference the scenario
names (:func:`build_reference`), simulates it with a progress bar and returns a
:class:`ControllerRun`: the logs, ``metrics.json``'s keys
(:data:`slung_drake.simulation.metrics.METRIC_KEYS`) and the :class:`FlightRecord` the plots
and the replay draw. Writing outputs is :mod:`slung_drake.report.outputs`'s.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TextIO

import numpy as np
from pydrake.systems.framework import System

from slung_drake import controllers as registry
from slung_drake.control.planning.planner import (
    Plan,
    PlanningError,
    plan_course,
    vehicle_footprint,
    vertical_acceleration_bound,
)
from slung_drake.control.planning.reference import PlanReference
from slung_drake.control.planning.regions import Footprint, tilt_bound
from slung_drake.control.reference import (
    ConstantReference,
    FigureEightReference,
    LoadCircleReference,
    Reference,
    WaypointReference,
)
from slung_drake.layouts import NUM_PREDICTION_STATES, PlantState, PredictionState
from slung_drake.params.course import PlanParams, PlanSpec
from slung_drake.params.scenario import TeamScenario
from slung_drake.params.team import rotor_span
from slung_drake.physics.aero import drag_force
from slung_drake.physics.clearance import load_radius, quad_radius
from slung_drake.physics.dynamics import PredictionModel, load_depth, load_positions
from slung_drake.physics.envelope import StopReason
from slung_drake.scenario import FigureEightSpec, HoverSpec, LoadCircleSpec, Scenario, WaypointSpec
from slung_drake.simulation.closed_loop import ClosedLoop, SimulationResult
from slung_drake.simulation.metrics import STEADY_DELAY_S, Course, FlightLog, compute_metrics
from slung_drake.simulation.record import FlightRecord
from slung_drake.simulation.team_record import TeamRecord
from slung_drake.simulation.wiring import build_closed_loop
from slung_drake.systems.nmpc import reserved_thrust_bound

__all__ = ["ControllerRun", "ProgressBar", "build_reference", "build_controller", "plan_scenario",
           "plan_info", "flight_record", "fly", "scenario_closed_loop", "scenario_course",
           "stop_record"]


@dataclass(frozen=True)
class ControllerRun:
    """One controller's flight through a scenario."""

    controller: str
    result: SimulationResult
    metrics: dict[str, Any]
    solve_times: np.ndarray       #: per-control-step solve times [s] (empty if it reports none)
    #: what the plots and the replay draw (:func:`flight_record`; a team's: :class:`TeamRecord`)
    record: FlightRecord | TeamRecord

    @property
    def stopped(self) -> StopReason | None:
        """Why the run ended early (it left the models' envelope), or None."""
        return self.result.stopped


_PLANS: dict[str, Plan] = {}


def plan_scenario(scenario: Scenario | TeamScenario) -> Plan:
    """The plan through ``scenario``'s course (docs/planning.md): the load's (a team: the
    payload's) from its ``[initial]`` position to ``[plan] goal``, the vertical acceleration
    bound and the thrust cap from the NMPC's reserved thrust; one vehicle checked by flatness
    on its prediction model, a team by its formation's footprint (the cables at the spread).
    Planned once per course (cached). Raises :class:`PlanningError` (one line), also when
    the plan would not end before ``duration``."""
    plan, env = scenario.plan, scenario.environment
    team = isinstance(scenario, TeamScenario)
    if team:
        count = scenario.num_vehicles
        share = scenario.vehicle.mass + scenario.payload.mass / count
        start = np.asarray(scenario.initial.payload_position, dtype=float)
        start_field, model = "initial.payload_position", None
    else:
        share = scenario.vehicle.mass + scenario.believed_load.mass
        r, s = scenario.initial.load_offset
        start = np.asarray(scenario.initial.position, dtype=float) + np.array(
            [r, s, load_depth(r, s, scenario.load.cable_length)])
        start_field = "initial.position"
        model = PredictionModel.from_params(scenario.vehicle, scenario.believed_load, env)
    key = repr((start.tolist(), scenario.obstacles, plan, scenario.vehicle, env,
                scenario.constraints, scenario.nmpc, model,
                scenario.team if team else None, scenario.members if team else None))
    if key in _PLANS:
        return _within_duration(scenario, _PLANS[key])
    cap = reserved_thrust_bound(scenario.vehicle, env, scenario.nmpc, -share * env.gravity)

    def plan_with(params: PlanParams) -> Plan:
        vertical = vertical_acceleration_bound(params, share, env.gravity, cap,
                                               scenario.constraints.thrust_max)
        return plan_course(start, scenario.obstacles, params,
                           _footprint(scenario, params, vertical), env.gravity, vertical,
                           model=model, constraints=scenario.constraints, thrust_cap=cap,
                           start_field=start_field)

    # The inflation grows with the cable's tilt, so the file's acceleration bound can close a
    # passage a gentler plan flies through: where no plan exists at the bound itself,
    # GENTLE_SHARES of it are tried in turn (each within the file's bounds; plan_s counts every
    # attempt; the bound's own reason is the one reported if none plans).
    clock, failure = time.perf_counter(), None
    for share_of_bound in (1.0, *GENTLE_SHARES):
        try:
            planned = plan_with(dataclasses.replace(
                plan, max_acceleration=share_of_bound * plan.max_acceleration))
            break
        except PlanningError as error:
            failure = failure or error
    else:
        raise failure
    planned = dataclasses.replace(planned, plan_s=time.perf_counter() - clock)
    _PLANS[key] = planned
    return _within_duration(scenario, planned)


def _within_duration(scenario: Scenario | TeamScenario, planned: Plan) -> Plan:
    """``planned``, or the one-line refusal of a flight that ends before it does (checked on
    every call: the cached plan serves flights of any duration)."""
    end = scenario.plan.start_time + planned.duration
    if end > scenario.duration:
        raise PlanningError("duration", f"{scenario.duration:g} s ends before the plan "
                            f"(start {scenario.plan.start_time:g} s + {planned.duration:.2f} "
                            f"s); allowed: >= {end:.2f} s")
    return planned


#: Fractions of a file's horizontal acceleration bound the planner tries in turn where no plan
#: exists at the bound itself: a gentler plan tilts the cable less, so the obstacles are
#: inflated less (a 1.3 m door, closed to a 1.5 m cable's vehicle tilted at 2 m/s^2 by 0.94 m
#: of inflation each side, is open at 0.2 m/s^2, 0.61 m).
GENTLE_SHARES = (0.25, 0.1)


def _footprint(scenario: Scenario | TeamScenario, plan: PlanParams,
               vertical: float) -> Footprint:
    """The vehicle's (a team: its formation's) footprint under ``plan``'s bounds."""
    env = scenario.environment
    quad_radius = 0.5 * rotor_span(scenario.vehicle)
    if not isinstance(scenario, TeamScenario):
        return vehicle_footprint(load_radius(scenario.load),
                                 scenario.believed_load.cable_length, quad_radius, plan,
                                 vertical, env.gravity)
    count, lengths = scenario.num_vehicles, scenario.cable_lengths
    angle = scenario.team.cable_angle
    reach = float(np.max(np.hypot(scenario.attachments[:, 0], scenario.attachments[:, 1])))
    return Footprint(
        load_radius=scenario.payload.reach,
        cable_height=float(np.max(lengths)) * np.cos(angle),
        quad_radius=quad_radius, tilt_max=tilt_bound(plan.max_acceleration, vertical,
                                                     env.gravity),
        spread_radius=reach + float(np.max(lengths)) * np.sin(angle),
        azimuths=tuple(2.0 * np.pi * k / count for k in range(count)))


def plan_info(scenario: Scenario | TeamScenario) -> dict[str, float] | None:
    """The plan's ``plan_s`` (planning wall time) and ``plan_duration_s`` [s] for the course
    metrics, None without a plan."""
    if not isinstance(scenario.reference, PlanSpec):
        return None
    planned = plan_scenario(scenario)
    return {"plan_s": planned.plan_s, "plan_duration_s": planned.duration}


def build_reference(scenario: Scenario | TeamScenario) -> Reference:
    """The reference object a scenario's ``[reference]`` table describes (a plan: planned
    first, :func:`plan_scenario`)."""
    spec = scenario.reference
    if isinstance(spec, PlanSpec):
        model = (None if isinstance(scenario, TeamScenario) else PredictionModel.from_params(
            scenario.vehicle, scenario.believed_load, scenario.environment))
        return PlanReference(plan_scenario(scenario), scenario.plan.start_time, model)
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
        return FigureEightReference(spec.centre, spec.size, spec.lap_time, spec.start_time,
                                    spec.ramp_time)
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


def scenario_course(scenario: Scenario) -> Course | None:
    """What ``scenario``'s flight is scored against (:class:`Course`: its obstacles, its plan's
    goal, the quad's and the load's clearance spheres), None with neither obstacles nor a
    plan (the course metrics are then null)."""
    if not scenario.obstacles and scenario.plan is None:
        return None
    return Course(scenario.obstacles, None if scenario.plan is None else scenario.plan.goal,
                  quad_radius(scenario.vehicle), load_radius(scenario.load))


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
        identified=scenario.identify, course=scenario_course(scenario),
        plan_info=plan_info(scenario))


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
        estimator=scenario.estimator, belief=scenario.believed_load,
        obstacles=scenario.obstacles)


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
    :func:`slung_drake.physics.dynamics.load_positions`; None for a controller without plans. A plan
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
