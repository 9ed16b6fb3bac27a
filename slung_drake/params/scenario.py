"""One flight's parameters together: the :class:`Scenario`, and the reference specs of its
``[reference]`` table.

A :class:`Scenario` is what a scenario file (:mod:`slung_drake.scenario`) reads into: the
vehicle, load, environment, constraints, weights, initial state, reference, gust, NMPC,
low-level, sensor, estimator and model-belief sets of one flight, each validated by its own
parameter set. The reference specs (:class:`HoverSpec`, :class:`WaypointSpec`,
:class:`LoadCircleSpec`, :class:`FigureEightSpec`) are the file format's schema, one shape per
``kind``, turned into a :class:`slung_drake.control.reference.Reference` by
:func:`slung_drake.simulation.flight.build_reference`; no block takes one. The controllers'
factories take a Scenario (:mod:`slung_drake.controllers`); the blocks of
:mod:`slung_drake.systems` never do: they take its parameter sets.

Frames and units: the paper's inertial frame (z down), SI.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import ClassVar

import numpy as np

from slung_drake.params.base import ParamSet, Range, ranged
from slung_drake.params.control import (
    ControlConstraints,
    CostWeights,
    LowLevelSettings,
    NmpcSettings,
)
from slung_drake.params.course import ObstacleParams, PlanParams, PlanSpec
from slung_drake.params.estimation import EstimatorParams, SensorParams
from slung_drake.params.physical import (
    COORDINATE,
    EnvironmentParams,
    GustParams,
    InitialCondition,
    LoadParams,
    ModelBelief,
    VehicleParams,
)
from slung_drake.params.team import (
    TEAM_NMPC_DEFAULTS,
    PayloadParams,
    TeamGains,
    TeamInitial,
    TeamMember,
    TeamParams,
    TeamWeights,
    default_max_tension,
)

__all__ = ["DEFAULT_FIGURE_EIGHT_PERIOD", "FigureEightSpec", "HoverSpec", "LoadCircleSpec",
           "MetricsSettings", "ReferenceSpec", "Scenario", "TeamScenario", "WaypointSpec"]


@dataclass(frozen=True)
class HoverSpec(ParamSet):
    """Hold a point with the load at rest straight below."""

    position: tuple[float, float, float] = ranged((0.0, 0.0, -2.0), COORDINATE,
                                                  "hover position [m] (z down)")


@dataclass(frozen=True)
class WaypointSpec:
    """Fly straight segments through waypoints at constant speed, then hold the last one."""

    waypoints: tuple[tuple[float, float, float], ...]
    segment_time: float  #: time per segment [s]
    start_time: float    #: time the quad leaves the first waypoint [s]
    profile: str = "constant_speed"  #: motion along a segment (WAYPOINT_PROFILES)


@dataclass(frozen=True)
class LoadCircleSpec(ParamSet):
    """Quad holds ``position``; the load follows r = R cos(2 pi t / P), s = R sin(2 pi t / P)."""

    position: tuple[float, float, float] = ranged((0.0, 0.0, -2.0), COORDINATE,
                                                  "quad hover position [m] (z down)")
    radius: float = ranged(1.0, Range(0.0, 10.0, lo_open=True), "load circle radius [m]")
    period: float = ranged(3.0, Range(0.0, 1e3, lo_open=True), "load circle period [s]")

    #: NMPC settings a load circle gets unless its file sets them: Table 2's printed 0.4 s step
    #: (with N = 30, a 12 s horizon) so the swing-up from rest is planned as a whole, two RK4
    #: substeps for accuracy at that step, and a simulation budget for the NLP solvers on the
    #: long horizon. Measured on five circles (docs/scenarios.md#scenario-4).
    NMPC_DEFAULTS: ClassVar[Mapping[str, float]] = MappingProxyType(
        {"step": 0.4, "substeps": 2, "time_budget": 10.0})


#: The figure-eight's lap time a file giving neither ``period`` nor ``peak_speed`` flies [s].
DEFAULT_FIGURE_EIGHT_PERIOD = 12.0


@dataclass(frozen=True)
class FigureEightSpec(ParamSet):
    """Fly a figure-eight of ``size`` [m] (width) around ``centre``, once per ``period`` [s]
    or at ``peak_speed`` [m/s] at the crossing (at most one of them; neither: a 12 s lap),
    the phase rate rising smoothly over ``ramp_time`` [s] (0: at once)
    (:class:`~slung_drake.control.reference.FigureEightReference`)."""

    centre: tuple[float, float, float] = ranged((0.0, 0.0, -2.0), COORDINATE,
                                                "centre and altitude of the figure [m] (z down)")
    size: float = ranged(4.0, Range(0.0, 1e3, lo_open=True), "width of the figure [m]")
    period: float | None = ranged(None, Range(0.0, 1e3, lo_open=True),
                                  "time for one figure [s]")
    start_time: float = ranged(1.0, Range(0.0, 1e3), "hover time before the figure starts [s]")
    peak_speed: float | None = ranged(None, Range(0.0, 20.0, lo_open=True),
                                      "speed at the crossing, instead of a period [m/s]")
    ramp_time: float = ranged(0.0, Range(0.0, 1e3),
                              "time the phase rate takes to rise from 0 to full [s]")

    def _check_relations(self) -> None:
        if self.period is not None and self.peak_speed is not None:
            self._fail("peak_speed", self.peak_speed,
                       "no peak_speed with a period (one of period, peak_speed)")

    @property
    def lap_time(self) -> float:
        """The time of one lap at full rate [s]: ``period``, or from ``peak_speed`` ``v`` the
        lap ``2 pi a sqrt(2) / v`` (``a`` = ``size`` / 2), or the default 12 s."""
        if self.peak_speed is not None:
            return 2.0 * math.pi * 0.5 * self.size * math.sqrt(2.0) / self.peak_speed
        return DEFAULT_FIGURE_EIGHT_PERIOD if self.period is None else self.period


@dataclass(frozen=True)
class MetricsSettings(ParamSet):
    """A team file's optional ``[metrics]``: how its flights are scored.

    ``rmsd_window = [t0, t1]`` [s]: the payload's position and attitude RMSDs
    (``rmsd_payload_m``, ``rmsd_payload_attitude_rad``) are taken over ``t0 <= t <= t1``
    only (e.g. the figure-eight's second lap), the whole flight's beside them
    (``..._flight_...``); unset, both are the whole flight's. The file's reader also keeps
    the window inside ``[0, duration]``."""

    rmsd_window: tuple[float, float] | None = ranged(
        None, Range(0.0, 3600.0), "time window [t0, t1] of the RMSDs [s]")

    def __post_init__(self) -> None:
        if isinstance(self.rmsd_window, list):
            object.__setattr__(self, "rmsd_window", tuple(self.rmsd_window))
        super().__post_init__()

    def _check_relations(self) -> None:
        window = self.rmsd_window
        if window is not None and (len(window) != 2 or not window[0] < window[1]):
            self._fail("rmsd_window", list(window), "[t0, t1] [s] with 0 <= t0 < t1")


#: The shapes of a ``[reference]`` table, one per ``kind``.
ReferenceSpec = HoverSpec | WaypointSpec | LoadCircleSpec | FigureEightSpec | PlanSpec


@dataclass(frozen=True)
class Scenario:
    """A fully validated experiment."""

    name: str
    description: str
    path: Path
    duration: float
    controllers: tuple[str, ...]
    vehicle: VehicleParams
    load: LoadParams
    environment: EnvironmentParams
    constraints: ControlConstraints
    weights: CostWeights
    initial: InitialCondition
    reference: ReferenceSpec
    nmpc: NmpcSettings
    low_level: LowLevelSettings
    gust: GustParams | None = None
    sensors: SensorParams = SensorParams()
    estimator: EstimatorParams | None = None  #: None: perfect feedback, no offset-free control
    #: what the controllers and the estimator believe about the load; None: the truth, [load]
    model: ModelBelief | None = None
    #: the obstacles (``[[obstacles]]``; the ground is always one) and the plan through them
    #: (``[plan]``, with ``[reference] kind = "plan"``; docs/planning.md)
    obstacles: tuple[ObstacleParams, ...] = ()
    plan: PlanParams | None = None

    @property
    def believed_load(self) -> LoadParams:
        """The load the controllers and the estimator are designed on: ``[load]`` with the
        ``[model]`` belief's mass and cable length (the truth without ``[model]``)."""
        return self.load if self.model is None else self.model.believed_load(self.load)

    @property
    def identify(self) -> tuple[str, ...]:
        """The load parameters the estimator identifies in flight (empty: none)."""
        return () if self.estimator is None else self.estimator.identify

    @property
    def adaptive(self) -> bool:
        """Whether the controllers use the identified load parameters."""
        return self.estimator is not None and self.estimator.adaptive

    @property
    def feedback(self) -> str:
        """``"perfect"`` (the true state) or ``"estimated"`` (docs/estimation.md)."""
        return "perfect" if self.estimator is None else self.estimator.feedback

    @property
    def offset_free(self) -> bool:
        """Whether the controllers use the estimated disturbance (docs/estimation.md)."""
        return self.estimator is not None and self.estimator.offset_free

    def initial_state(self) -> np.ndarray:
        return self.initial.state()


@dataclass(frozen=True)
class TeamScenario:
    """A fully validated team experiment: N vehicles (each the ``[vehicle]`` with its own
    low-level loop) carrying one payload on N cables
    (docs/model.md#teams-several-vehicles-one-payload). The reference is the payload's position
    (its ``[reference]`` positions are the payload's), with the yaw of a rigid payload from
    ``yaw_schedule``."""

    name: str
    description: str
    path: Path
    duration: float
    controllers: tuple[str, ...]
    vehicle: VehicleParams
    environment: EnvironmentParams
    constraints: ControlConstraints
    payload: PayloadParams
    members: tuple[TeamMember, ...]
    team: TeamParams
    initial: TeamInitial
    reference: ReferenceSpec
    low_level: LowLevelSettings
    #: (t [s], yaw [rad]) knots of the payload's yaw, held before the first and after the last
    yaw_schedule: tuple[tuple[float, float], ...] = ()
    gust: GustParams | None = None
    #: the team LQR's and the team NMPC's weights (a team file's optional ``[weights]``)
    weights: TeamWeights = field(default_factory=TeamWeights)
    #: the team NMPC's settings (a team file's optional ``[nmpc]``, TEAM_NMPC_DEFAULTS)
    nmpc: NmpcSettings = field(default_factory=lambda: NmpcSettings(**TEAM_NMPC_DEFAULTS))
    #: how the flights are scored (a team file's optional ``[metrics]``)
    metrics: MetricsSettings = field(default_factory=MetricsSettings)
    #: the obstacles and the payload's plan through them, as a single scenario's
    obstacles: tuple[ObstacleParams, ...] = ()
    plan: PlanParams | None = None

    @property
    def num_vehicles(self) -> int:
        return len(self.members)

    @property
    def max_tension(self) -> float:
        """The tension ceiling [N]: ``[team] max_tension``, or its default where it is 0."""
        return self.team.max_tension or default_max_tension(
            self.vehicle, self.environment, -self.constraints.thrust_min, self.team.cable_angle)

    @property
    def gains(self) -> TeamGains:
        """The cooperative controller's gains (:class:`~slung_drake.params.team.TeamGains`'
        defaults) holding this team's spread and tension bounds; a ``ParameterError`` where
        the bounds leave the controller no room."""
        return TeamGains(spread_angle=self.team.cable_angle, tension_min=self.team.min_tension,
                         tension_max=self.max_tension)

    @property
    def attachments(self) -> np.ndarray:
        """(N, 3) attachments in the payload body frame [m] (all zero for a point payload)."""
        if not self.payload.rigid:
            return np.zeros((self.num_vehicles, 3))
        return np.array([m.attachment for m in self.members])

    @property
    def cable_lengths(self) -> np.ndarray:
        return np.array([m.cable_length for m in self.members])
