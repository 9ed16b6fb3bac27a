"""Sweep files: a TOML description of many flights, validated completely at load time.

A sweep takes a base scenario (a bundled name or a scenario file; one vehicle or a team) and
varies any of its keys by path: a ``[grid]`` of values (the Cartesian product) and/or
``[random]`` draws. Each combination is a *variant*: the base scenario's table with the values
written in, validated by the scenario validator itself
(:func:`slung_drake.scenario.scenario_from_data`). Every flight is one variant flown by one
controller. Every mistake in the file, and every variant that makes an invalid scenario, raises
:class:`~slung_drake.scenario.ScenarioError` with ONE line (the file, the key, what is allowed)
before anything is flown; a variant's line names its index and the scenario key it broke.

File layout (``sweeps/*.toml``)::

    name = "load_robustness"       # a label, as a scenario's name; defaults to the file stem
    description = "..."
    scenario = "load_displacement" # bundled scenario name, or a TOML file relative to this one
    controllers = ["nmpc", "lqr"]  # default: the scenario's; a team's: every team controller
    duration = 10.0                # simulated time per flight [s]; default: the scenario's
    flight_timeout = 1800.0        # wall-clock limit per flight [s]; default 3600
    signals = false                # also write each flight's signals CSV (default false)

    [set]                          # fixed overrides applied to every variant
    "initial.load_offset" = [0.5, 0.0]

    [grid]                         # the Cartesian product, the first key varying slowest
    "load.mass" = [0.5, 1.5, 2.5]
    "gust.amplitude[1]" = [0.0, 2.0]   # one element of a list-valued key
    "load.cable_length" = {scale = [0.8, 1.0, 1.2]}  # factors on the base value

    [random]                       # ``count`` draws of every key below; variant j of a grid
    count = 20                     # point takes draw j, drawn with the generator seeded by
    seed = 1                       # (seed, j): independent of count and of the grid
    "load.cable_length" = {uniform = [0.75, 2.5]}     # [low, high)
    "initial.load_offset[0]" = {normal = [0.5, 0.1]}  # [mean, standard deviation]
    "nmpc.horizon" = {choice = [20, 30, 40]}          # equally likely values
    "weights.state_diag" = {scale = {uniform = [0.5, 2.0]}}  # a drawn factor

**Paths.** A path is ``key`` (a top-level scenario key, e.g. ``duration``) or
``section.key``, either followed by ``[i]``, an element of a list-valued key (0-based; the
base scenario's value, or the default of its parameter set when the file leaves it out).
``name``, ``description`` and ``controllers`` cannot be varied (the sweep's own
``controllers`` choose the controllers). A team's (``[[vehicles]]``) keys:

* ``vehicles[i].key`` — vehicle ``i``'s ``[[vehicles]]`` key, **0-based** as the scenario
  reader's own keys and TOML lists (``vehicles[0]`` is the first table in the file, the
  diagram's ``vehicle1`` ports); ``vehicles[*].key`` — every vehicle's (each gets the value,
  or each its own base value scaled); either with ``[j]`` for a list element:
  ``vehicles[0].attachment[1]``, ``vehicles[*].attachment[2]``;
* ``payload.key`` / ``team.key`` and the other sections as for one vehicle
  (``payload.mass``, ``payload.inertia[2]``);
* ``vehicles.count`` — the team size, an integer from 1 to
  :data:`~slung_drake.scenario.MAX_TEAM_SIZE` (not a scenario key: the variant's
  ``[[vehicles]]`` become :func:`~slung_drake.params.team.even_team` of the base file's, i.e.
  unchanged for the base's count; else every new vehicle with the mean cable length and
  restitution, its attachment on the circle of the mean attachment radius at the mean height,
  evenly in azimuth from the first attachment's, all at the centre for a point payload).
  The new team goes through the reader's checks as any variant (``min_vehicle_distance``
  against the start geometry, the tension bounds, the controllers' team capability).

A team key (``vehicles``, ``payload``, ``team``) on a single-vehicle base, ``[i]`` or ``[*]``
after anything but ``vehicles``, ``vehicles`` without one (but ``vehicles.count``) and a vehicle
index beyond the team are refused, each one line naming the key and what is allowed.

**Scaling.** ``{scale = ...}`` in place of a value multiplies the variant's current value at
the path (the base file's, else its parameter set's default) by a factor; ``{scale = ...,
of = "other.path"}`` multiplies the variant's value at another path instead (after every
other value is written: ``"model.load_mass" = {scale = {uniform = [0.6, 1.4]}, of =
"load.mass"}`` believes each drawn load 40 % lighter to 40 % heavier; its column is
``model.load_mass/load.mass``): ``[grid]``
``{scale = [0.5, 1.0, 1.5]}`` (distinct factors), ``[random]`` ``{scale = {uniform = [0.5,
1.5]}}`` (any distribution of the factor), ``[set]`` ``{scale = 1.2}``. A number is scaled, a
list of numbers element by element (``payload.inertia`` scaled by 1.5 scales all three
moments), ``vehicles[*].cable_length`` each vehicle's own; anything else (a string, a list of
lists, a key the base does not have) is refused, as is a scaled ``vehicles.count``. A scaled
path's column in ``keys`` and ``results.csv`` is the path with :data:`SCALE_SUFFIX`
(``payload.inertia:scale``) and its cells are the factors.

**Order.** A variant's table is the base file's, then the team size (``vehicles.count``, from
whichever table sets it), then ``[set]``, then the ``duration`` override, then the grid and
random values; so ``vehicles[*]`` keys and scales apply to the team of the variant's size.
No scenario value may be set twice (by two tables, as a whole and by an element, or for one
vehicle and by ``[*]``). With both ``[grid]`` and ``[random]``, every grid point is flown
with every draw.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from slung_drake import controllers as registry
from slung_drake.params import Range
from slung_drake.params.scenario import TeamScenario
from slung_drake.params.team import even_team
from slung_drake.scenario import (
    DURATION,
    MAX_TEAM_SIZE,
    Scenario,
    ScenarioError,
    TableReader,
    bundled_files,
    bundled_scenarios,
    controllers_problem,
    read_name,
    read_toml,
    resolve_bundled,
    scenario_from_data,
)

__all__ = ["Sweep", "Variant", "Flight", "load_sweep", "bundled_sweeps", "resolve_sweep",
           "FLIGHT_TIMEOUT", "SWEEP_PACKAGE", "SCALE_SUFFIX"]

#: The package holding the bundled sweeps: the top-level ``sweeps/`` folder (pyproject.toml).
SWEEP_PACKAGE = "slung_drake.sweeps"
#: Allowed wall-clock limit per flight [s] (the ``flight_timeout`` key).
FLIGHT_TIMEOUT = Range(0.0, 7 * 24 * 3600.0, lo_open=True)
_COUNT = Range(1, 1_000_000)
_SEED = Range(0, 2**63 - 1)
_TOP_KEYS = {"name", "description", "scenario", "controllers", "duration", "flight_timeout",
             "signals", "set", "grid", "random"}
_PATH = re.compile(r"(?:([a-z_]+)(?:\[(\d+|\*)\])?\.)?([a-z_]+)(?:\[(\d+)\])?")
_VEHICLE_RULE = ("vehicles[i].key (vehicle i, 0-based), vehicles[*].key (every vehicle), "
                 "vehicles.count (the team size)")
_PATH_RULE = ("a scenario key as key or section.key, optionally [i] for a list element "
              f"(0-based); for a team also {_VEHICLE_RULE}")
#: The sections only a team scenario has (a team key on a single-vehicle base is refused).
_TEAM_SECTIONS = ("vehicles", "payload", "team")
#: Allowed team sizes (``vehicles.count``): the scenario reader's.
_TEAM_SIZE = Range(1, MAX_TEAM_SIZE)
#: Appended to a scaled path's column in ``keys`` and ``results.csv``: its cells are factors.
SCALE_SUFFIX = ":scale"
#: Between a path and the one whose value its factor multiplies (``{scale = ..., of = ...}``),
#: in its column: ``model.load_mass/load.mass``, the cells the factors.
RATIO_SEPARATOR = "/"
_FIXED_KEYS = {"name", "description", "controllers"}
_DISTRIBUTIONS = ("uniform", "normal", "choice")


@dataclass(frozen=True)
class Variant:
    """One combination of the varied values and the scenario it makes."""

    index: int                     #: position in the sweep's variant list
    values: dict[str, Any]         #: varied path -> value, in the sweep's key order
    data: dict[str, Any]           #: the scenario's table (base + [set] + values)
    scenario: Scenario | TeamScenario  #: ``data`` validated


@dataclass(frozen=True)
class Flight:
    """One variant flown by one controller; ``key`` identifies it in ``results.csv``."""

    variant: Variant
    controller: str
    key: str  #: 16 hex digits of the SHA-256 of the variant's scenario table and controller


@dataclass(frozen=True)
class Sweep:
    """A fully validated sweep: every variant checked, nothing flown."""

    name: str
    description: str
    path: Path
    base: Path                       #: the base scenario's file
    controllers: tuple[str, ...]
    keys: tuple[str, ...]            #: the varied paths: grid keys, then random keys
    variants: tuple[Variant, ...]
    flight_timeout: float            #: wall-clock limit per flight [s]
    signals: bool                    #: write each flight's signals CSV
    team: bool = False               #: the base scenario is a team (its flights fly_team)

    def flights(self) -> list[Flight]:
        """Every flight, variant-major, controllers in the sweep's order."""
        return [Flight(v, c, flight_key(v.data, c)) for v in self.variants
                for c in self.controllers]

    def resolved(self) -> dict[str, Any]:
        """The sweep as plain data for ``sweep.json``: settings, then every variant's values."""
        return {"name": self.name, "description": self.description, "file": str(self.path),
                "scenario": str(self.base), "controllers": list(self.controllers),
                "keys": list(self.keys), "flight_timeout_s": self.flight_timeout,
                "signals": self.signals,
                "variants": [{"index": v.index, "values": v.values,
                              "duration_s": v.scenario.duration} for v in self.variants]}


def _json(value: Any) -> str:
    """Canonical JSON of TOML data; a TOML date or time is written as its ISO text."""
    return json.dumps(value, sort_keys=True, default=str)


def flight_key(data: Mapping[str, Any], controller: str) -> str:
    """The flight's identity: a hash of its scenario table (canonical JSON) and controller."""
    text = _json({"scenario": data, "controller": controller})
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class _Path:
    """A parsed key path (module docstring): ``section.key[index]``, ``key[index]`` (section
    None) or ``vehicles[vehicle].key[index]`` (vehicle a 0-based index or ``"*"``)."""

    text: str
    section: str | None
    key: str
    index: int | None
    vehicle: int | str | None = None

    @property
    def count(self) -> bool:
        """Whether this is ``vehicles.count``, the team size (not a scenario key)."""
        return self.section == "vehicles" and self.vehicle is None

    def overlaps(self, other: _Path) -> bool:
        """Whether the two paths write one scenario value (or one holds the other)."""
        def meet(a: object, b: object, whole: object) -> bool:
            return a == b or whole in (a, b)
        return ((self.section, self.key) == (other.section, other.key)
                and meet(self.vehicle, other.vehicle, "*")
                and meet(self.index, other.index, None))


@dataclass(frozen=True)
class _Varied:
    """A path written by a table of the sweep: its value itself, or (``scale``) the factor its
    current value -- or, with ``of``, another path's value -- is multiplied by; ``column``
    names it in ``keys`` and ``results.csv``."""

    path: _Path
    scale: bool
    of: _Path | None = None

    @property
    def column(self) -> str:
        if self.of is not None:
            return f"{self.path.text}{RATIO_SEPARATOR}{self.of.text}"
        return self.path.text + (SCALE_SUFFIX if self.scale else "")


def _parse_path(reader: TableReader, where: str, text: str, team: bool) -> _Path:
    """``text`` as a :class:`_Path` of a ``team`` (or single-vehicle) base scenario."""
    match = _PATH.fullmatch(text)
    key_name = f"{where}.{text}"
    if match is None:
        raise reader.fail(key_name, f"not a key path; allowed: {_PATH_RULE}")
    first, vehicle, second, index = match.groups()
    section, key = (first, second) if first else (None, second)
    if section is None and key in _FIXED_KEYS:
        raise reader.fail(key_name, "cannot be varied; allowed: any scenario key "
                          "but name, description, controllers (use the sweep's controllers)")
    if vehicle is not None and section != "vehicles":
        raise reader.fail(key_name, f"{section} is not a list of tables; allowed: [i] or [*] "
                          "after vehicles only (vehicles[i].key, vehicles[*].key)")
    if "vehicles" in (section, key) and vehicle is None and (key != "count" or index is not None):
        raise reader.fail(key_name, "the vehicles are a list of tables; allowed: "
                          f"{_VEHICLE_RULE}")
    if not team and (section in _TEAM_SECTIONS or key == "vehicles"):
        raise reader.fail(key_name, "is a team key but the base scenario has one vehicle; "
                          "allowed: the keys of a single-vehicle scenario (load.mass, ...)")
    return _Path(text, section, key, None if index is None else int(index),
                 vehicle if vehicle in (None, "*") else int(vehicle))


def _value_spec(reader: TableReader, where: str, text: str, value: Any, team: bool
                ) -> tuple[_Varied, Any]:
    """A table's entry: the path, and the value itself or, for ``{scale = ...}``, what
    follows ``scale`` (a factor, a list of factors, a distribution of factors)."""
    path = _parse_path(reader, where, text, team)
    scale = isinstance(value, Mapping) and set(value) in ({"scale"}, {"scale", "of"})
    if scale and path.count:
        raise reader.fail(f"{where}.{text}", "cannot be scaled; allowed: the team sizes "
                          f"themselves, integers in {_TEAM_SIZE}")
    of = None
    if scale and "of" in value:
        named = value["of"]
        if not isinstance(named, str):
            raise reader.fail(f"{where}.{text}.of", f"{named!r} is not allowed; allowed: a "
                              "key path (the value the factor multiplies)")
        of = _parse_path(reader, f"{where}.{text}.of", named, team)
        if of.count or of.overlaps(path):
            raise reader.fail(f"{where}.{text}.of", f"{named!r} is not allowed; allowed: "
                              "another key path than the scaled one, not vehicles.count")
    return _Varied(path, scale, of), value["scale"] if scale else value


def _number(value: Any) -> bool:
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


def _scaled(reader: TableReader, key: str, current: Any, factor: Any) -> Any:
    """``current`` (a number or a list of numbers, every element) times ``factor``."""
    if not _number(factor):
        raise reader.fail(key, f"scale {factor!r} is not allowed; allowed: a finite number "
                          "(the factor on the base value)")
    if _number(current):
        return current * factor
    if isinstance(current, (list, tuple)) and current and all(map(_number, current)):
        return [c * factor for c in current]
    found = ("no value in the base scenario" if current is None
             else f"{current!r}, not a number or a list of numbers")
    raise reader.fail(key, f"scales {found}; allowed: scale on a key whose base value is a "
                      "number or a list of numbers")


class _Writer:
    """Writes one variant's values into its scenario table, the team size first."""

    def __init__(self, reader: TableReader, base: Scenario | TeamScenario) -> None:
        self.reader, self.base = reader, base
        #: the resolved vehicles of the table's ``[[vehicles]]`` (a team's)
        self.members = base.members if isinstance(base, TeamScenario) else ()

    def team_size(self, data: dict[str, Any], count: Any, where: str) -> None:
        """``vehicles.count``: ``count`` vehicles made from the base file's (:func:`even_team`)."""
        if isinstance(count, bool) or not isinstance(count, int) or not _TEAM_SIZE.contains(count):
            raise self.reader.fail(f"{where}.vehicles.count", f"{count!r} is not allowed; "
                                   f"allowed: an integer in {_TEAM_SIZE} (the team size)")
        if count != len(self.members):
            self.members = even_team(self.members, count)
            data["vehicles"] = [m.to_dict() for m in self.members]

    def _targets(self, data: dict[str, Any], path: _Path, key: str
                 ) -> list[tuple[dict[str, Any], Any]]:
        """The tables ``path`` writes into, each with the parameter set its defaults are in."""
        if path.section is None:
            return [(data, self.base)]
        if path.section != "vehicles":
            table = data.setdefault(path.section, {})
            if not isinstance(table, dict):
                raise self.reader.fail(key, f"{path.section} is not a table in the base "
                                       f"scenario; allowed: {_PATH_RULE}")
            return [(table, getattr(self.base, path.section, None))]
        tables = data["vehicles"]
        if path.vehicle == "*":
            return list(zip(tables, self.members))
        if path.vehicle >= len(tables):
            raise self.reader.fail(key, f"vehicle {path.vehicle} is beyond the team of "
                                   f"{len(tables)}; allowed: vehicles[0] to vehicles["
                                   f"{len(tables) - 1}] (0-based) or vehicles[*]")
        return [(tables[path.vehicle], self.members[path.vehicle])]

    def read(self, data: dict[str, Any], path: _Path, key: str) -> Any:
        """The variant's current value at ``path`` (a ``[*]`` path: the first vehicle's)."""
        table, owner = self._targets(data, path, key)[0]
        current = table.get(path.key, getattr(owner, path.key, None))
        if path.index is None:
            return current
        if not isinstance(current, (list, tuple)) or path.index >= len(current):
            return None
        return current[path.index]

    def write(self, data: dict[str, Any], varied: _Varied, value: Any, where: str) -> None:
        """Write ``value`` (or scale by it) at ``varied``'s path into ``data`` (in place)."""
        path, key = varied.path, f"{where}.{varied.column}"
        if path.count:
            self.team_size(data, value, where)
            return
        if varied.of is not None:  # the factor on another path's value, written as a value
            base = self.read(data, varied.of, key)
            varied, value = _Varied(path, False), _scaled(self.reader, key, base, value)
        for table, owner in self._targets(data, path, key):
            if path.index is None:
                current = table.get(path.key, getattr(owner, path.key, None))
                table[path.key] = (_scaled(self.reader, key, current, value) if varied.scale
                                   else value)
                continue
            items = table.get(path.key, getattr(owner, path.key, None))
            if not isinstance(items, (list, tuple)) or path.index >= len(items):
                size = ("not a list" if not isinstance(items, (list, tuple))
                        else f"a list of {len(items)}")
                raise self.reader.fail(key, f"indexes a value that is {size} in the base "
                                       "scenario; allowed: an index into a list-valued key")
            items = list(items)
            items[path.index] = (_scaled(self.reader, key, items[path.index], value)
                                 if varied.scale else value)
            table[path.key] = items


def _finite_pair(reader: TableReader, key: str, value: Any, what: str) -> tuple[float, float]:
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                       and math.isfinite(v) for v in value)):
        raise reader.fail(key, f"{value!r} is not allowed; allowed: {what}")
    return float(value[0]), float(value[1])


def _distribution(reader: TableReader, key: str, spec: Any) -> tuple[str, Any]:
    """``{uniform = [lo, hi]}``, ``{normal = [mean, std]}`` or ``{choice = [...]}``."""
    allowed = "a table with one of uniform = [low, high], normal = [mean, std], choice = [...]"
    if not isinstance(spec, Mapping) or len(spec) != 1 or next(iter(spec)) not in _DISTRIBUTIONS:
        raise reader.fail(key, f"{spec!r} is not allowed; allowed: {allowed}")
    kind, value = next(iter(spec.items()))
    if kind == "choice":
        if not isinstance(value, list) or not value:
            raise reader.fail(f"{key}.choice", f"{value!r} is not allowed; allowed: a "
                              "non-empty list of values")
        return kind, value
    if kind == "uniform":
        lo, hi = _finite_pair(reader, f"{key}.uniform", value, "[low, high], finite, low < high")
        if not lo < hi:
            raise reader.fail(f"{key}.uniform", f"{value!r} is not allowed; allowed: [low, "
                              "high], finite, low < high")
        return kind, (lo, hi)
    mean, std = _finite_pair(reader, f"{key}.normal", value, "[mean, std], finite, std > 0")
    if not std > 0.0:
        raise reader.fail(f"{key}.normal", f"{value!r} is not allowed; allowed: [mean, std], "
                          "finite, std > 0")
    return kind, (mean, std)


def _draw(rng: np.random.Generator, kind: str, args: Any) -> Any:
    if kind == "uniform":
        return float(rng.uniform(*args))
    if kind == "normal":
        return float(rng.normal(*args))
    return args[int(rng.integers(len(args)))]  # the TOML value itself


def _integer(reader: TableReader, data: Mapping[str, Any], key: str, where: str,
             allowed: Range, default: int | None = None) -> int:
    value = data.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or not allowed.contains(value):
        state = "missing" if key not in data else f"{value!r} is not allowed"
        raise reader.fail(f"{where}{key}", f"{state}; allowed: an integer in {allowed}")
    return value


def _base_path(reader: TableReader, path: Path) -> Path:
    bundled = bundled_scenarios()
    name = reader.string(reader.data, "scenario", "")
    if name in bundled:
        return bundled[name]
    candidate = path.parent / name
    if not candidate.is_file():
        raise reader.fail("scenario", f"{name!r} is not found; allowed: a bundled scenario "
                          f"({', '.join(bundled)}) or a scenario file relative to the sweep's")
    return candidate


def _read_grid(reader: TableReader, team: bool) -> dict[str, tuple[_Varied, list[Any]]]:
    """``[grid]``: by column, each path with its non-empty list of distinct values (or, for
    ``{scale = [...]}``, of factors)."""
    grid = {}
    for text, entry in reader.section("grid").items():
        varied, values = _value_spec(reader, "grid", text, entry, team)
        key = f"grid.{text}" + (".scale" if varied.scale else "")
        if not isinstance(values, list) or not values:
            raise reader.fail(key, f"{values!r} is not allowed; allowed: a non-empty list of "
                              "values, or {scale = [factors]}")
        if len({_json(v) for v in values}) != len(values):
            raise reader.fail(key, f"{values!r} repeats a value; allowed: distinct values (a "
                              "repeated one would be the same flight)")
        grid[varied.column] = (varied, values)
    return grid


def _read_random(reader: TableReader, team: bool
                 ) -> tuple[int, int, dict[str, tuple[_Varied, tuple[str, Any]]]]:
    """``[random]``: the draw count, the seed and, by column, each path with its distribution
    (of the value, or for ``{scale = {...}}`` of the factor)."""
    table = reader.section("random")
    if not table:
        return 0, 0, {}
    count = _integer(reader, table, "count", "random.", _COUNT)
    seed = _integer(reader, table, "seed", "random.", _SEED, 0)
    draws = {}
    for text, entry in table.items():
        if text in ("count", "seed"):
            continue
        varied, spec = _value_spec(reader, "random", text, entry, team)
        key = f"random.{text}" + (".scale" if varied.scale else "")
        draws[varied.column] = (varied, _distribution(reader, key, spec))
    if not draws:
        raise reader.fail("random", "draws nothing; allowed: count, seed and at least one "
                          "key path = {uniform | normal | choice = ...}")
    return count, seed, draws


def load_sweep(path: Path | str, duration: float | None = None) -> Sweep:
    """Read and validate a sweep file and every variant it makes; raises ScenarioError.

    ``duration`` [s] (the CLI's ``--duration``), when given, overrides the sweep's and the
    scenario's duration of every flight.
    """
    path = Path(path)
    reader = TableReader(path, read_toml(path))
    data = reader.data
    reader.check_keys(data, _TOP_KEYS, "")
    name = read_name(reader)
    base_file = _base_path(reader, path)
    base_data = read_toml(base_file)
    base = scenario_from_data(base_data, base_file)
    team = isinstance(base, TeamScenario)

    controllers = data.get("controllers", list(registry.team_names() if team
                                                else base.controllers))
    problem = controllers_problem(controllers)
    if problem is not None:
        raise reader.fail("controllers", problem)
    if "duration" in data:
        own = reader.number(data, "duration", "", DURATION)
        duration = own if duration is None else duration
    timeout = reader.number(data, "flight_timeout", "", FLIGHT_TIMEOUT, 3600.0)
    signals = data.get("signals", False)
    if not isinstance(signals, bool):
        raise reader.fail("signals", f"{signals!r} is not allowed; allowed: true or false")

    fixed = [_value_spec(reader, "set", text, value, team)
             for text, value in reader.section("set").items()]
    grid = _read_grid(reader, team)
    count, seed, draws = _read_random(reader, team)
    if not grid and not draws:
        raise reader.fail("grid", "missing; required: a [grid] and/or a [random] table of "
                          "key paths to vary")
    varied = {column: entry for column, (entry, _) in {**grid, **draws}.items()}
    _check_overlaps(reader, [v.path for v, _ in fixed] + [v.path for v in varied.values()])

    points = itertools.product(*(values for _, values in grid.values()))
    samples = [{column: _draw(np.random.default_rng([seed, j]), *dist)
                for column, (_, dist) in draws.items()} for j in range(count)] or [{}]
    variants = []
    for point, sample in itertools.product(points, samples):
        values = {**dict(zip(grid, point)), **sample}
        writes = [("grid" if column in grid else "random", varied[column], value)
                  for column, value in values.items()]
        variant_data = _variant_table(_Writer(reader, base), base_data,
                                      [("set", entry, value) for entry, value in fixed],
                                      writes, duration)
        index = len(variants)
        try:
            scenario = scenario_from_data(variant_data, base_file)
        except ScenarioError as error:
            raise reader.fail(f"variant {index} {_json(values)}: {error.key}",
                              error.problem) from None
        for controller in controllers:
            problem = registry.unsupported_problem(controller, scenario)
            if problem is not None:
                raise reader.fail(f"variant {index} {_json(values)}: controllers", problem)
        variants.append(Variant(index, values, variant_data, scenario))
    return Sweep(name=name, description=reader.string(data, "description", "", default=""),
                 path=path, base=base_file, controllers=tuple(controllers), keys=tuple(varied),
                 variants=tuple(variants), flight_timeout=timeout, signals=signals, team=team)


_Write = tuple[str, _Varied, Any]  # (the sweep's table, the path, the value or factor)


def _variant_table(writer: _Writer, base_data: Mapping[str, Any], fixed: list[_Write],
                   varied: list[_Write], duration: float | None) -> dict[str, Any]:
    """A variant's scenario table: the base file's with the team size (``vehicles.count``)
    made first, then the ``[set]`` values, the duration override [s], the varied values,
    and last the factors of other paths' values (``of``)."""
    data = copy.deepcopy(dict(base_data))
    sizes = [w for w in fixed + varied if w[1].path.count]
    relative = [w for w in fixed + varied if w[1].of is not None]
    for where, entry, value in sizes + [w for w in fixed if not w[1].path.count
                                        and w[1].of is None]:
        writer.write(data, entry, value, where)
    if duration is not None:
        data["duration"] = duration
    for where, entry, value in varied:
        if not entry.path.count and entry.of is None:
            writer.write(data, entry, value, where)
    # the factors of another path's value last, when that value is the variant's own
    for where, entry, value in relative:
        writer.write(data, entry, value, where)
    return data


def _check_overlaps(reader: TableReader, paths: list[_Path]) -> None:
    """No scenario value may be set twice: by two tables, as a whole and by an element, or
    for one vehicle and for every vehicle (``[*]``)."""
    for i, later in enumerate(paths):
        for earlier in paths[:i]:
            if later.overlaps(earlier):
                raise reader.fail(later.text, f"overlaps {earlier.text}; allowed: each "
                                  "scenario key (or list element, or vehicle's key) in one of "
                                  "[set], [grid], [random] once")


def bundled_sweeps() -> dict[str, Path]:
    """Bundled sweep names and their files (``sweeps/*.toml``, in the installed package)."""
    return bundled_files(SWEEP_PACKAGE)


def resolve_sweep(name_or_path: str) -> Path:
    """A bundled sweep name or a path to a sweep file."""
    return resolve_bundled(name_or_path, bundled_sweeps(), "sweep")
