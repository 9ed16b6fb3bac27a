"""Scenario files: a TOML description of one experiment, validated completely at load time.

A scenario names the vehicle, load, environment, constraint and weight overrides (each section
goes through the parameter dataclass of the same name), the initial state, the reference, an
optional gust, the controllers to fly and the NMPC settings. Every mistake — TOML syntax,
unknown or missing key, wrong type, non-finite or out-of-range number, empty waypoint list,
unknown controller or solver — raises :class:`ScenarioError` with ONE line naming the file, the
key and what is allowed. Nothing is simulated before the whole file has been checked. A file
that cannot be read — missing, a folder, not readable, not UTF-8 text — is a ScenarioError too.

``name`` is a label, never a path: ASCII letters, digits, ``_``, ``-`` and ``.``, at most 64
characters, not starting with ``.`` (the CLI's default output folder is
``runs/<name>-<time>``). Without it the name is the file stem, which is one path component.

File layout (all sections but ``[reference]`` optional; see ``scenarios/*.toml``)::

    name = "load_displacement"          # a label (see above); defaults to the file stem
    description = "..."
    duration = 10.0                     # simulated time [s], required
    controllers = ["nmpc", "lqr"]       # registered names (slung_drake.controllers); this default
    [vehicle] / [load] / [environment] / [constraints] / [weights]   # parameter overrides
    [model]     load_mass, cable_length: what the controllers and the estimator believe
                about the load (ModelBelief; each defaults to [load]'s value)
    [initial]   position = [x, y, z] (z down), velocity, attitude = [phi, theta],
                load_offset = [r, s], load_rate = [r_dot, s_dot]
    [reference] kind = "hover" | "waypoints" | "load_circle" | "figure_eight" and its keys
    [gust]      start_time, amplitude = [Vx, Vy, Vz], rise_time or rise_length + nominal_airspeed
    [nmpc]      solver, horizon, step, control_period, ... (NmpcSettings)
    [low_level] preset = "autopilot" | "paper", then mixer = "priority" | "airmode" | "clip"
                and the attitude loop's keys (LowLevelSettings)
    [sensors]   rates, noise densities, biases, latencies, cable_encoder (SensorParams)
    [estimator] feedback = "estimated" | "perfect", offset_free, the filter's noise,
                identify = ["load_mass", "cable_length"] (any non-empty subset), adaptive
                (EstimatorParams); without it the controllers see the true state (y = x)

Every table but ``[reference]`` is read into its parameter set of :mod:`slung_drake.params`
(``VehicleParams``, ``LoadParams``, ``EnvironmentParams``, ``ControlConstraints``,
``CostWeights``, ``InitialCondition``, ``GustParams``, ``NmpcSettings``,
``LowLevelSettings``). The ``[reference]`` specs (:class:`HoverSpec`, :class:`WaypointSpec`,
:class:`LoadCircleSpec`, :class:`FigureEightSpec`) are this file format's schema, one shape per
``kind``, read only to build a :class:`slung_drake.control.reference.Reference`
(``slung_drake.simulation.flight.build_reference``), not parameters of any block; they and the
:class:`Scenario` itself live in :mod:`slung_drake.params.scenario` (the registry's factories
take a Scenario, and this reader checks the registry's names) and are re-exported here.

A file with ``[[vehicles]]`` is a team (:class:`TeamScenario`;
docs/model.md#teams-several-vehicles-one-payload): ``[payload]``, one ``[[vehicles]]`` table
per vehicle (attachment, cable length, restitution), ``[team]`` (spread, spacing, tension
bounds), ``[initial]`` ``payload_position`` and ``payload_rpy``, a ``[reference]`` of the
payload with a ``yaw_schedule`` for a rigid one, and the shared ``[vehicle]``,
``[environment]``, ``[constraints]``, ``[weights]`` (the team LQR's and NMPC's), ``[gust]``,
``[low_level]``, ``[nmpc]`` (the team NMPC's: the keys of ``TEAM_NMPC_KEYS`` over
``TEAM_NMPC_DEFAULTS``, :mod:`slung_drake.params.team`) and ``[metrics]``
``rmsd_window = [t0, t1]`` [s] (the RMSDs over that window, :class:`MetricsSettings`; a team
file's only).
"""

from __future__ import annotations

import importlib.resources
import math
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from slung_drake import controllers as registry
from slung_drake.control.reference import WAYPOINT_PROFILES
from slung_drake.layouts import TEAM_VEHICLE_STATE_NAMES, TeamPredictionLayout
from slung_drake.params import (
    COORDINATE,
    ControlConstraints,
    CostWeights,
    EnvironmentParams,
    EstimatorParams,
    GustParams,
    InitialCondition,
    LoadParams,
    LowLevelSettings,
    ModelBelief,
    NmpcSettings,
    ParameterError,
    ParamSet,
    Range,
    SensorParams,
    VehicleParams,
)
from slung_drake.params.course import ObstacleParams, PlanParams, PlanSpec
from slung_drake.params.scenario import (
    FigureEightSpec,
    HoverSpec,
    LoadCircleSpec,
    MetricsSettings,
    ReferenceSpec,
    Scenario,
    TeamScenario,
    WaypointSpec,
)
from slung_drake.params.team import (
    TEAM_NMPC_DEFAULTS,
    TEAM_NMPC_KEYS,
    PayloadParams,
    TeamInitial,
    TeamMember,
    TeamParams,
    TeamWeights,
    rotor_span,
)
from slung_drake.physics.team import spread_start
from slung_drake.physics.team_model import TeamPredictionModel
from slung_drake.systems.payload import MAX_VEHICLES

__all__ = [
    "ScenarioError", "Scenario", "TeamScenario", "HoverSpec", "WaypointSpec",
    "LoadCircleSpec", "FigureEightSpec", "load_scenario", "read_toml", "scenario_from_data",
    "bundled_scenarios", "bundled_files", "resolve_bundled", "TableReader", "read_name",
    "resolve_scenario", "controllers_problem", "team_start", "DURATION", "number_problem",
    "load_offset_limit", "MAX_TEAM_SIZE",
]

#: The package holding the bundled ``*.toml`` files: the top-level ``scenarios/`` folder,
#: mapped into the package at build time (pyproject.toml).
SCENARIO_PACKAGE = "slung_drake.scenarios"
#: Allowed simulated time [s] of a scenario (its ``duration`` key, the CLI's ``--duration``).
DURATION = Range(0.0, 3600.0, lo_open=True)
_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]{0,63}")
_NAME_RULE = ("a label of at most 64 ASCII letters, digits, '_', '-', '.', not starting "
              "with '.'")



def printable(text: str) -> str:
    """``text`` with every character that is not printable (a newline, a control character)
    written as its Python escape, so that a message stays one readable line."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


class ScenarioError(ValueError):
    """A scenario file is malformed; the message is one line: file, key, what is allowed.

    The parts are made :func:`printable`: a key or value from the file may hold a newline.
    """

    def __init__(self, path: Path | str, key: str, problem: str) -> None:
        self.path, self.key, self.problem = printable(str(path)), printable(key), printable(problem)
        super().__init__(f"{self.path}: {self.key}: {self.problem}")


def number_problem(value: Any, allowed: Range) -> str | None:
    """Why ``value`` is not a finite number in ``allowed``, or None if it is one.

    The one wording for a number in a scenario file and in a command-line option.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f"{value!r} is not a number; allowed: a number in {allowed}"
    if not math.isfinite(value) or not allowed.contains(value):
        return f"{value!r} is outside the allowed range {allowed}"
    return None


def load_offset_limit(cable_length: float, other: float, swing_ratio_max: float) -> float:
    """Bound [m] on one load offset (r or s) given the other: swing_ratio_max sqrt(l^2 - other^2).

    An initial offset must be strictly inside it (the load below the quad's horizontal plane).
    """
    return swing_ratio_max * math.sqrt(max(cable_length**2 - other**2, 0.0))


_TOP_KEYS = {"name", "description", "duration", "controllers", "vehicle", "load",
             "environment", "constraints", "weights", "initial", "reference", "gust", "nmpc",
             "low_level", "sensors", "estimator", "model", "obstacles", "plan"}
_PARAM_SECTIONS: dict[str, type[ParamSet]] = {
    "vehicle": VehicleParams, "load": LoadParams, "environment": EnvironmentParams,
    "weights": CostWeights, "initial": InitialCondition,
}
_REFERENCE_KINDS = ("hover", "waypoints", "load_circle", "figure_eight", "plan")


class TableReader:
    """Validates one parsed file, turning every problem into a one-line ScenarioError.

    Shared with the sweep files (:mod:`slung_drake.sweep.spec`), which follow the same rules."""

    def __init__(self, path: Path, data: Mapping[str, Any]) -> None:
        self.path, self.data = path, data

    def fail(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError(self.path, key, problem)

    def section(self, name: str) -> Mapping[str, Any]:
        value = self.data.get(name, {})
        if not isinstance(value, Mapping):
            raise self.fail(name, f"must be a table ([{name}]), got {type(value).__name__}; "
                            f"allowed: a table [{name}] of its keys")
        return value

    def params(self, name: str, cls: type[ParamSet], data: Mapping[str, Any] | None = None,
               **base: Any) -> Any:
        data = self.section(name) if data is None else data
        try:
            return cls.from_dict({**base, **data})
        except ParameterError as error:
            key = f"{name}.{error.field}" if error.field else name
            raise self.fail(key, str(error)) from None
        except TypeError as error:  # e.g. a None that from_dict could not place
            raise self.fail(name, f"{error}; allowed: the keys of {cls.__name__} with their "
                            "values") from None

    def number(self, data: Mapping[str, Any], key: str, where: str, allowed: Range,
               default: float | None = None) -> float:
        if key not in data:
            if default is None:
                raise self.fail(f"{where}{key}", f"missing; required: a number in {allowed}")
            return default
        problem = number_problem(data[key], allowed)
        if problem is not None:
            raise self.fail(f"{where}{key}", problem)
        return float(data[key])

    def string(self, data: Mapping[str, Any], key: str, where: str,
               choices: tuple[str, ...] | None = None, default: str | None = None) -> str:
        if key not in data:
            if default is None:
                allowed = f"one of {', '.join(choices)}" if choices else "a string"
                raise self.fail(f"{where}{key}", f"missing; required: {allowed}")
            return default
        value = data[key]
        if not isinstance(value, str) or (choices and value not in choices):
            allowed = f"one of {', '.join(map(repr, choices))}" if choices else "a string"
            raise self.fail(f"{where}{key}", f"{value!r} is not allowed; allowed: {allowed}")
        return value

    def check_keys(self, data: Mapping[str, Any], allowed: set[str], where: str) -> None:
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise self.fail(f"{where}{unknown[0]}",
                            f"unknown key; allowed keys: {', '.join(sorted(allowed))}")


def _read_reference(reader: TableReader, load: LoadParams | None,
                    kinds: tuple[str, ...] = _REFERENCE_KINDS) -> ReferenceSpec:
    """The ``[reference]`` spec, one of ``kinds`` (a team's: no load circle, and a
    ``yaw_schedule`` read by :func:`_read_yaw_schedule`)."""
    if "reference" not in reader.data:
        raise reader.fail("reference", "missing; required: a [reference] table with kind = "
                          + " | ".join(map(repr, kinds)))
    data = dict(reader.section("reference"))
    kind = reader.string(data, "kind", "reference.", kinds)
    data.pop("kind")
    if load is None:
        data.pop("yaw_schedule", None)
    if kind == "hover":
        return reader.params("reference", HoverSpec, data)
    if kind == "figure_eight":
        return reader.params("reference", FigureEightSpec, data)
    if kind == "plan":
        if data:
            raise reader.fail(f"reference.{sorted(data)[0]}", "is not a key of kind = 'plan' "
                              "(the plan is [plan]'s: goal, bounds, clearance, start_time); "
                              "allowed: no other [reference] key")
        if "plan" not in reader.data:
            raise reader.fail("plan", "missing; required: a [plan] table (goal, bounds, "
                              "clearance) for [reference] kind = 'plan'")
        return PlanSpec()
    if kind == "load_circle":
        spec = reader.params("reference", LoadCircleSpec, data)
        if spec.radius >= load.cable_length:
            raise reader.fail("reference.radius", f"{spec.radius:g} m is not less than the "
                              f"cable length; allowed: a radius in (0, {load.cable_length:g}) m")
        return spec
    reader.check_keys(data, {"waypoints", "segment_time", "start_time", "profile"},
                      "reference.")
    points = data.get("waypoints")
    if not isinstance(points, list) or not points:
        raise reader.fail("reference.waypoints", f"{points!r} is not allowed; allowed: a "
                          "non-empty list of [x, y, z] points")
    checked = []
    for i, point in enumerate(points):
        if (not isinstance(point, list) or len(point) != 3
                or not all(isinstance(c, (int, float)) and not isinstance(c, bool)
                           and math.isfinite(c) and COORDINATE.contains(c) for c in point)):
            raise reader.fail(f"reference.waypoints[{i}]",
                              f"{point!r} is not a point; allowed: [x, y, z] with finite "
                              f"coordinates in {COORDINATE} m")
        checked.append(tuple(float(c) for c in point))
    return WaypointSpec(
        waypoints=tuple(checked),
        segment_time=reader.number(data, "segment_time", "reference.",
                                   Range(0.0, 1e3, lo_open=True)),
        start_time=reader.number(data, "start_time", "reference.", Range(0.0, 1e3), 0.0),
        profile=reader.string(data, "profile", "reference.", WAYPOINT_PROFILES,
                              "constant_speed"))


_LOW_LEVEL_PRESETS = ("autopilot", "paper")


def _read_low_level(reader: TableReader, vehicle: VehicleParams) -> LowLevelSettings:
    """``[low_level]``: ``preset = "autopilot"`` (default) or ``"paper"``, then overrides."""
    data = dict(reader.section("low_level"))
    preset = reader.string(data, "preset", "low_level.", _LOW_LEVEL_PRESETS, "autopilot")
    data.pop("preset", None)
    base = LowLevelSettings.paper(vehicle) if preset == "paper" else LowLevelSettings()
    return reader.params("low_level", LowLevelSettings, data, **base.to_dict())


def _read_text(path: Path) -> str:
    """The file's text; anything but a readable UTF-8 regular file is a ScenarioError."""
    allowed = "allowed: a readable UTF-8 TOML file"
    try:
        if path.exists() and not path.is_file():  # a folder, a device, a pipe: never read
            kind = "a folder" if path.is_dir() else "not a regular file"
            raise ScenarioError(path, "file", f"is {kind}; {allowed}")
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(path, "file", f"not found; {allowed}") from None
    except UnicodeDecodeError as error:
        raise ScenarioError(path, "file", f"not UTF-8 text (byte 0x{error.object[error.start]:02x} "
                            f"at offset {error.start}); {allowed}") from None
    except OSError as error:  # e.g. permission denied
        raise ScenarioError(path, "file", f"cannot be read ({error.strerror}); {allowed}") from None


def read_name(reader: TableReader) -> str:
    """``name``: a label (:data:`_NAME_RULE`), or the file stem when the key is absent."""
    name = reader.string(reader.data, "name", "", default=reader.path.stem)
    if "name" in reader.data and not _NAME.fullmatch(name):
        raise reader.fail("name", f"{name!r} is not allowed; allowed: {_NAME_RULE}")
    return name


def read_toml(path: Path | str) -> dict[str, Any]:
    """The parsed table of a TOML file; unreadable or not TOML: :class:`ScenarioError`."""
    path = Path(path)
    try:
        return tomllib.loads(_read_text(path))
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(path, "syntax",
                            f"not valid TOML ({error}); allowed: TOML syntax") from None


def load_scenario(path: Path | str) -> Scenario | TeamScenario:
    """Read and validate a scenario file; raises :class:`ScenarioError` (one line)."""
    return scenario_from_data(read_toml(path), path)


def scenario_from_data(data: Mapping[str, Any], path: Path | str) -> Scenario | TeamScenario:
    """Validate a scenario's parsed table (a file's, or one built from it, e.g. a sweep's
    variant); ``path`` names it in errors and becomes ``Scenario.path``. A table with
    ``[[vehicles]]`` is a team (:class:`TeamScenario`, :func:`_team_from_data`)."""
    path = Path(path)
    reader = TableReader(path, data)
    if "vehicles" in data:
        return _team_from_data(reader)
    reader.check_keys(data, _TOP_KEYS, "")
    name = read_name(reader)

    duration = reader.number(data, "duration", "", DURATION)
    controllers = data.get("controllers", list(registry.DEFAULT_CONTROLLERS))
    problem = controllers_problem(controllers)
    if problem is not None:
        raise reader.fail("controllers", problem)
    sections = {name: reader.params(name, cls) for name, cls in _PARAM_SECTIONS.items()}
    vehicle, env = sections["vehicle"], sections["environment"]
    constraints_data = reader.section("constraints")
    defaults = ControlConstraints.for_vehicle(vehicle, env).to_dict()
    constraints = reader.params("constraints", ControlConstraints, constraints_data, **defaults)

    load: LoadParams = sections["load"]
    initial: InitialCondition = sections["initial"]
    r, s = initial.load_offset
    for key, (a, b) in (("r", (r, s)), ("s", (s, r))):
        if abs(a) >= load_offset_limit(load.cable_length, b, constraints.swing_ratio_max):
            raise reader.fail("initial.load_offset",
                              f"{key} = {a:g} m puts the load on or beyond the sphere bound; "
                              f"allowed: |{key}| < sqrt(l^2 - other^2) with l = "
                              f"{load.cable_length:g} m")

    gust = None
    if "gust" in data:
        gust = reader.params("gust", GustParams)
    reference = _read_reference(reader, load)
    nmpc_defaults = reference.NMPC_DEFAULTS if isinstance(reference, LoadCircleSpec) else {}
    nmpc = reader.params("nmpc", NmpcSettings, **nmpc_defaults)
    low_level = _read_low_level(reader, vehicle)
    sensors = reader.params("sensors", SensorParams)
    estimator = reader.params("estimator", EstimatorParams) if "estimator" in data else None
    model = (reader.params("model", ModelBelief, **ModelBelief.of(load).to_dict())
             if "model" in data else None)
    obstacles, plan = _read_course(reader, reference)
    scenario = Scenario(
        name=name,
        description=reader.string(data, "description", "", default=""),
        path=path, duration=duration, controllers=tuple(controllers),
        vehicle=vehicle, load=load, environment=env, constraints=constraints,
        weights=sections["weights"], initial=initial,
        reference=reference, gust=gust, nmpc=nmpc, low_level=low_level,
        sensors=sensors, estimator=estimator, model=model, obstacles=obstacles, plan=plan)
    try:  # degenerate numbers in range (a 5e-324 kg mass): no hover, or a division by zero
        with np.errstate(all="raise"):
            problem = design_problem(scenario)
    except (RuntimeError, ArithmeticError) as error:
        raise reader.fail("vehicle", "the controllers cannot be designed around this vehicle "
                          f"and (believed) load ({' '.join(str(error).split())}); allowed: "
                          "parameters whose hover the prediction model holds") from None
    if problem is not None:
        raise reader.fail("weights.state_diag", problem)
    for controller in controllers:
        problem = registry.unsupported_problem(controller, scenario)
        if problem is not None:
            raise reader.fail("controllers", problem)
    return scenario


_TEAM_KEYS = {"name", "description", "duration", "controllers", "vehicle", "environment",
              "constraints", "payload", "vehicles", "team", "initial", "reference", "gust",
              "low_level", "weights", "nmpc", "metrics", "obstacles", "plan"}
_TEAM_REFERENCE_KINDS = ("hover", "waypoints", "figure_eight", "plan")
#: Most vehicles in one team (the payload block's: its tension LCP is solved exactly).
MAX_TEAM_SIZE = MAX_VEHICLES
_YAW = Range(-100.0, 100.0)


def _team_from_data(reader: TableReader) -> TeamScenario:
    """A team file (module docstring of :mod:`slung_drake.params.team`): every check made
    here, one line each, before anything flies."""
    data = reader.data
    if "load" in data:
        raise reader.fail("load", "a team file carries a [payload]; allowed: [load] (one "
                          "vehicle) or [[vehicles]] with [payload] (a team), not both")
    reader.check_keys(data, _TEAM_KEYS, "")
    name = read_name(reader)
    duration = reader.number(data, "duration", "", DURATION)
    vehicle = reader.params("vehicle", VehicleParams)
    env = reader.params("environment", EnvironmentParams)
    defaults = ControlConstraints.for_vehicle(vehicle, env).to_dict()
    constraints = reader.params("constraints", ControlConstraints, **defaults)
    payload = reader.params("payload", PayloadParams)
    if payload.kind == "point" and payload.shape != "point":
        raise reader.fail("payload.shape", f"{payload.shape!r} is not allowed for a point "
                          "payload; allowed: 'point' (a 'bar', 'triangle' or 'box' is rigid)")
    members = _read_members(reader, payload)
    team = reader.params("team", TeamParams)
    span = rotor_span(vehicle)
    if team.min_vehicle_distance < span:
        raise reader.fail("team.min_vehicle_distance", f"{team.min_vehicle_distance:g} m is "
                          f"below the rotor span; allowed: at least {span:g} m (2 (arm + "
                          "rotor radius): closer, two vehicles' blades would cross)")
    initial = reader.params("initial", TeamInitial)
    reference = _read_reference(reader, None, _TEAM_REFERENCE_KINDS)
    obstacles, plan = _read_course(reader, reference)
    yaw_schedule = _read_yaw_schedule(reader, payload)
    controllers = data.get("controllers", list(registry.team_names()))
    problem = controllers_problem(controllers)
    if problem is not None:
        raise reader.fail("controllers", problem)
    scenario = TeamScenario(
        name=name, description=reader.string(data, "description", "", default=""),
        path=reader.path, duration=duration, controllers=tuple(controllers), vehicle=vehicle,
        environment=env, constraints=constraints, payload=payload, members=members,
        team=team, initial=initial, reference=reference,
        low_level=_read_low_level(reader, vehicle), yaw_schedule=yaw_schedule,
        gust=reader.params("gust", GustParams) if "gust" in data else None,
        weights=reader.params("weights", TeamWeights), nmpc=_read_team_nmpc(reader),
        metrics=_read_metrics(reader, duration), obstacles=obstacles, plan=plan)
    try:
        scenario.gains  # noqa: B018 (checks the spread and the tension bounds together)
    except ParameterError as error:
        raise reader.fail("team", f"the controllers cannot hold this spread within the tension "
                          f"bounds ({error}); allowed: min_tension well below max_tension (the "
                          f"ceiling is {scenario.max_tension:g} N) and a spread below 80 "
                          "deg") from None
    _check_start(reader, scenario)
    for controller in controllers:
        problem = registry.unsupported_problem(controller, scenario)
        if problem is not None:
            raise reader.fail("controllers", problem)
    return scenario


def _read_course(reader: TableReader, reference: ReferenceSpec
                 ) -> tuple[tuple[ObstacleParams, ...], PlanParams | None]:
    """``[[obstacles]]`` (each one line naming ``obstacles[i].key``) and ``[plan]`` (only
    with ``[reference] kind = "plan"``; docs/planning.md)."""
    tables = reader.data.get("obstacles", [])
    if not isinstance(tables, list) or not all(isinstance(t, Mapping) for t in tables):
        raise reader.fail("obstacles", f"{tables!r} is not allowed; allowed: [[obstacles]] "
                          "tables (kind = 'box' with center and size, or 'cylinder' with "
                          "center, radius and height)")
    obstacles = tuple(reader.params(f"obstacles[{i}]", ObstacleParams, table)
                      for i, table in enumerate(tables))
    if "plan" in reader.data and not isinstance(reference, PlanSpec):
        raise reader.fail("plan", "a [plan] is flown only by [reference] kind = 'plan'; "
                          "allowed: kind = 'plan', or no [plan]")
    plan = reader.params("plan", PlanParams) if "plan" in reader.data else None
    return obstacles, plan


def _read_team_nmpc(reader: TableReader) -> NmpcSettings:
    """A team file's ``[nmpc]``: :data:`~slung_drake.params.team.TEAM_NMPC_KEYS` only, over
    :data:`~slung_drake.params.team.TEAM_NMPC_DEFAULTS`."""
    data = reader.section("nmpc")
    for key in data:
        if key not in TEAM_NMPC_KEYS:
            raise reader.fail(f"nmpc.{key}", "is not a team NMPC setting (its QP is the "
                              "Riccati interior point, its integrator RK4); allowed: "
                              f"{', '.join(TEAM_NMPC_KEYS)}")
    return reader.params("nmpc", NmpcSettings, **TEAM_NMPC_DEFAULTS)


def _read_metrics(reader: TableReader, duration: float) -> MetricsSettings:
    """``[metrics]`` (:class:`MetricsSettings`), its window inside ``[0, duration]``."""
    metrics = reader.params("metrics", MetricsSettings)
    window = metrics.rmsd_window
    if window is not None and window[1] > duration:
        raise reader.fail("metrics.rmsd_window", f"{list(window)} ends after the flight; "
                          f"allowed: [t0, t1] [s] with 0 <= t0 < t1 <= duration = {duration:g}")
    return metrics


def _read_members(reader: TableReader, payload: PayloadParams) -> tuple[TeamMember, ...]:
    tables = reader.data["vehicles"]
    if (not isinstance(tables, list) or not tables or len(tables) > MAX_TEAM_SIZE
            or not all(isinstance(table, Mapping) for table in tables)):
        raise reader.fail("vehicles", f"{tables!r} is not allowed; allowed: 1 to "
                          f"{MAX_TEAM_SIZE} [[vehicles]] tables")
    members = tuple(reader.params(f"vehicles[{i}]", TeamMember, table)
                    for i, table in enumerate(tables))
    for i, member in enumerate(members):
        if not payload.rigid and any(member.attachment):
            raise reader.fail(f"vehicles[{i}].attachment", f"{list(member.attachment)} is not "
                              "allowed for a point payload; allowed: [0, 0, 0] (every cable "
                              "at the one point)")
    return members


def _read_yaw_schedule(reader: TableReader, payload: PayloadParams
                       ) -> tuple[tuple[float, float], ...]:
    data = reader.section("reference")
    if "yaw_schedule" not in data:
        return ()
    knots = data["yaw_schedule"]
    rule = ("a non-empty list of [t, yaw] pairs (t [s] >= 0 increasing, yaw [rad] in "
            f"{_YAW})")
    if not payload.rigid:
        raise reader.fail("reference.yaw_schedule", "a point payload has no yaw; allowed: "
                          "no yaw_schedule")
    if not isinstance(knots, list) or not knots:
        raise reader.fail("reference.yaw_schedule", f"{knots!r} is not allowed; allowed: {rule}")
    checked: list[tuple[float, float]] = []
    for i, knot in enumerate(knots):
        if (not isinstance(knot, list) or len(knot) != 2
                or number_problem(knot[0], Range(0.0, 1e4)) is not None
                or number_problem(knot[1], _YAW) is not None
                or (checked and knot[0] <= checked[-1][0])):
            raise reader.fail(f"reference.yaw_schedule[{i}]", f"{knot!r} is not allowed; "
                              f"allowed: {rule}")
        checked.append((float(knot[0]), float(knot[1])))
    return tuple(checked)


def team_start(scenario: TeamScenario) -> tuple[np.ndarray, np.ndarray]:
    """A team file's start: the payload's state (12) at rest at ``[initial]``'s position and
    attitude (a point payload level) and the vehicles' positions (N, 3) [m], every cable taut
    at ``[team] cable_angle_deg`` (:func:`slung_drake.physics.team.spread_start`)."""
    rpy = scenario.initial.payload_rpy if scenario.payload.rigid else (0.0, 0.0, 0.0)
    return spread_start(np.asarray(scenario.initial.payload_position, dtype=float),
                        np.asarray(rpy, dtype=float), scenario.attachments,
                        scenario.cable_lengths, scenario.team.cable_angle)


def team_start_hover(scenario: TeamScenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The team prediction model's hover at the start (its state, input and tensions):
    :meth:`~slung_drake.physics.team_model.TeamPredictionModel.spread_hover` at the start's
    payload position, attitude and spread, whether or not it balances."""
    model = TeamPredictionModel.from_params(scenario.vehicle, scenario.payload,
                                            scenario.members, scenario.environment)
    x, u, t, _ = model.spread_hover(scenario.initial.payload_position,
                                    scenario.team.cable_angle, scenario.initial.payload_rpy)
    return x, u, t


def team_start_attitudes(scenario: TeamScenario) -> np.ndarray:
    """Each vehicle's roll and pitch (N, 2) [rad] at :func:`team_start_hover` (yaw 0), its
    thrust along its body's -z. A team starts there, so that no vehicle has to tilt at once."""
    x, _, _ = team_start_hover(scenario)
    layout = TeamPredictionLayout(scenario.num_vehicles, scenario.payload.rigid)
    angles = slice(TEAM_VEHICLE_STATE_NAMES.index("phi"),
                   TEAM_VEHICLE_STATE_NAMES.index("theta") + 1)
    return np.array([x[layout.vehicle(i)][angles] for i in range(scenario.num_vehicles)])


def _check_start(reader: TableReader, scenario: TeamScenario) -> None:
    """The start geometry: every pair of vehicles ``min_vehicle_distance`` apart, every body
    above the ground (z < 0, the payload's lowest point included), every vehicle's start
    attitude (its hover's, :func:`team_start_attitudes`) inside Table 1's roll and pitch."""
    try:  # degenerate numbers in range (a 5e-324 gravity): no hover to compute
        with np.errstate(all="raise"):
            attitudes = np.abs(team_start_attitudes(scenario))
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as error:
        raise reader.fail("team", "no hover at the start's spread can be computed for this "
                          f"team ({' '.join(str(error).split())}); allowed: masses, lengths "
                          "and gravity whose hover the team prediction model holds") from None
    for k, key in enumerate(("roll_max", "pitch_max")):
        need = float(np.max(attitudes[:, k]))
        bound = getattr(scenario.constraints, key)
        if need > bound:
            raise reader.fail(f"constraints.{key}", f"{bound:g} rad is below the {need:.3g} rad "
                              "a vehicle tilts to hold its cable at the start's spread; "
                              f"allowed: at least {need:.3g} rad")
    payload, vehicles = team_start(scenario)
    least = scenario.team.min_vehicle_distance
    for i in range(len(vehicles)):
        for j in range(i + 1, len(vehicles)):
            distance = float(np.linalg.norm(vehicles[i] - vehicles[j]))
            if distance < least:
                raise reader.fail("team.cable_angle_deg", f"vehicles {i + 1} and {j + 1} start "
                                  f"{distance:.3g} m apart, closer than min_vehicle_distance "
                                  f"= {least:g} m; allowed: a spread, attachments and cables "
                                  "that start them at least that far apart")
    lowest = payload[2] + scenario.payload.reach
    if lowest >= 0.0 or np.any(vehicles[:, 2] >= 0.0):
        raise reader.fail("initial.payload_position", f"{list(payload[:3])} puts the payload "
                          "or a vehicle at or below the ground; allowed: every body above z = "
                          "0 (z down)")


def controllers_problem(controllers: Any) -> str | None:
    """Why ``controllers`` is not a non-empty list of distinct registered names, or None."""
    known = registry.names()
    if (not isinstance(controllers, list) or not controllers
            or any(c not in known for c in controllers)
            or len(set(controllers)) != len(controllers)):
        return (f"{controllers!r} is not allowed; allowed: a non-empty list of distinct names "
                f"from {', '.join(map(repr, known))}")
    return None


def design_problem(scenario: Scenario) -> str | None:
    """Why the scenario's settings give a registered controller no design (e.g. weights with
    no Riccati solution for the LQR's gain or the NMPC's terminal weight), or None: found when
    the file is read, not when a flight starts. Every registered controller's check runs,
    whatever the file lists (``--controller`` may choose another); the designs themselves are
    run (tens of ms)."""
    for found in registry.registry().values():
        problem = None if found.design_problem is None else found.design_problem(scenario)
        if problem is not None:
            return problem
    return None


def bundled_files(package: str) -> dict[str, Path]:
    """Names and files of the TOML files shipped in ``package`` (``slung_drake.scenarios``,
    ``slung_drake.sweeps``).

    Found through the import system, so a wheel install and an editable one both work; an
    installed package is a folder of files (pip unpacks wheels), hence real paths.
    """
    folder = Path(str(importlib.resources.files(package)))
    return {p.stem: p for p in sorted(folder.glob("*.toml"))}


def resolve_bundled(name_or_path: str, bundled: Mapping[str, Path], kind: str) -> Path:
    """The file of a bundled ``kind`` ("scenario", "sweep") named ``name_or_path``, or that
    path itself if it names a TOML file; otherwise a one-line :class:`ScenarioError`."""
    if name_or_path in bundled:
        return bundled[name_or_path]
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        return path
    raise ScenarioError(name_or_path, kind,
                        f"not a bundled {kind} or a file; allowed: a TOML file or a bundled "
                        f"{kind}: {', '.join(bundled)}")


def bundled_scenarios() -> dict[str, Path]:
    """Bundled scenario names and their files (``scenarios/*.toml``, in the installed package)."""
    return bundled_files(SCENARIO_PACKAGE)


def resolve_scenario(name_or_path: str) -> Path:
    """A bundled scenario name or a path to a TOML file."""
    return resolve_bundled(name_or_path, bundled_scenarios(), "scenario")

