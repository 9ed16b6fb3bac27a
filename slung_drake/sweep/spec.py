"""Sweep files: a TOML description of many flights, validated completely at load time.

A sweep takes a base scenario (a bundled name or a scenario file) and varies any of its keys by
dotted path: a ``[grid]`` of values (the Cartesian product) and/or ``[random]`` draws. Each
combination is a *variant*: the base scenario's table with the values written in, validated by
the scenario validator itself (:func:`slung_drake.scenario.scenario_from_data`). Every flight is
one variant flown by one controller. Every mistake in the file, and every variant that makes an
invalid scenario, raises :class:`~slung_drake.scenario.ScenarioError` with ONE line (the file,
the key, what is allowed) before anything is flown; a variant's line names its index and the
scenario key it broke.

File layout (``sweeps/*.toml``)::

    name = "load_robustness"       # a label, as a scenario's name; defaults to the file stem
    description = "..."
    scenario = "load_displacement" # bundled scenario name, or a TOML file relative to this one
    controllers = ["nmpc", "lqr"]  # default: the scenario's
    duration = 10.0                # simulated time per flight [s]; default: the scenario's
    flight_timeout = 1800.0        # wall-clock limit per flight [s]; default 3600
    signals = false                # also write each flight's signals CSV (default false)

    [set]                          # fixed overrides applied to every variant
    "initial.load_offset" = [0.5, 0.0]

    [grid]                         # the Cartesian product, the first key varying slowest
    "load.mass" = [0.5, 1.5, 2.5]
    "gust.amplitude[1]" = [0.0, 2.0]   # one element of a list-valued key

    [random]                       # ``count`` draws of every key below; variant j of a grid
    count = 20                     # point takes draw j, drawn with the generator seeded by
    seed = 1                       # (seed, j): independent of count and of the grid
    "load.cable_length" = {uniform = [0.75, 2.5]}     # [low, high)
    "initial.load_offset[0]" = {normal = [0.5, 0.1]}  # [mean, standard deviation]
    "nmpc.horizon" = {choice = [20, 30, 40]}          # equally likely values

A path is ``key`` (a top-level scenario key, e.g. ``duration``), ``section.key`` or either
followed by ``[i]``, an element of a list-valued key (the base scenario's value, or the default
of its parameter set when the file leaves it out). ``name``, ``description`` and
``controllers`` cannot be varied (the sweep's own ``controllers`` choose the controllers).
With both ``[grid]`` and ``[random]``, every grid point is flown with every draw.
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
from slung_drake.scenario import (
    DURATION,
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
           "FLIGHT_TIMEOUT", "SWEEP_PACKAGE"]

#: The package holding the bundled sweeps: the top-level ``sweeps/`` folder (pyproject.toml).
SWEEP_PACKAGE = "slung_drake.sweeps"
#: Allowed wall-clock limit per flight [s] (the ``flight_timeout`` key).
FLIGHT_TIMEOUT = Range(0.0, 7 * 24 * 3600.0, lo_open=True)
_COUNT = Range(1, 1_000_000)
_SEED = Range(0, 2**63 - 1)
_TOP_KEYS = {"name", "description", "scenario", "controllers", "duration", "flight_timeout",
             "signals", "set", "grid", "random"}
_PATH = re.compile(r"([a-z_]+)(?:\.([a-z_]+))?(?:\[(\d+)\])?")
_PATH_RULE = "a scenario key as key, section.key, optionally [i] for a list element"
_FIXED_KEYS = {"name", "description", "controllers"}
_DISTRIBUTIONS = ("uniform", "normal", "choice")


@dataclass(frozen=True)
class Variant:
    """One combination of the varied values and the scenario it makes."""

    index: int                     #: position in the sweep's variant list
    values: dict[str, Any]         #: varied path -> value, in the sweep's key order
    data: dict[str, Any]           #: the scenario's table (base + [set] + values)
    scenario: Scenario             #: ``data`` validated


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
    """A parsed dotted path: ``section.key[index]`` (section None for a top-level key)."""

    text: str
    section: str | None
    key: str
    index: int | None


def _parse_path(reader: TableReader, where: str, text: str) -> _Path:
    match = _PATH.fullmatch(text)
    if match is None:
        raise reader.fail(f"{where}.{text}", f"not a key path; allowed: {_PATH_RULE}")
    first, second, index = match.groups()
    section, key = (first, second) if second else (None, first)
    if section is None and key in _FIXED_KEYS:
        raise reader.fail(f"{where}.{text}", "cannot be varied; allowed: any scenario key "
                          "but name, description, controllers (use the sweep's controllers)")
    return _Path(text, section, key, None if index is None else int(index))


def _base_list(base: Scenario, path: _Path) -> list[Any] | None:
    """The list a ``[i]`` path indexes when the base file leaves it out: its resolved value."""
    owner = base if path.section is None else getattr(base, path.section, None)
    value = getattr(owner, path.key, None)
    return list(value) if isinstance(value, (tuple, list)) else None


def _write(data: dict[str, Any], path: _Path, value: Any, base: Scenario,
           reader: TableReader, where: str) -> None:
    """Write ``value`` at ``path`` into the scenario table ``data`` (in place)."""
    table = data
    if path.section is not None:
        table = data.setdefault(path.section, {})
        if not isinstance(table, dict):
            raise reader.fail(f"{where}.{path.text}", f"{path.section} is not a table in the "
                              f"base scenario; allowed: {_PATH_RULE}")
    if path.index is None:
        table[path.key] = value
        return
    items = table.get(path.key)
    items = list(items) if isinstance(items, list) else _base_list(base, path)
    if items is None or path.index >= len(items):
        size = "not a list" if items is None else f"a list of {len(items)}"
        raise reader.fail(f"{where}.{path.text}", f"indexes a value that is {size} in the "
                          f"base scenario; allowed: an index into a list-valued key")
    items[path.index] = value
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


def _read_grid(reader: TableReader) -> dict[str, tuple[_Path, list[Any]]]:
    """``[grid]``: each key path with its non-empty list of distinct values."""
    grid = {}
    for text, values in reader.section("grid").items():
        parsed = _parse_path(reader, "grid", text)
        if not isinstance(values, list) or not values:
            raise reader.fail(f"grid.{text}", f"{values!r} is not allowed; allowed: a "
                              "non-empty list of values")
        if len({_json(v) for v in values}) != len(values):
            raise reader.fail(f"grid.{text}", f"{values!r} repeats a value; allowed: distinct "
                              "values (a repeated one would be the same flight)")
        grid[text] = (parsed, values)
    return grid


def _read_random(reader: TableReader
                 ) -> tuple[int, int, dict[str, tuple[_Path, tuple[str, Any]]]]:
    """``[random]``: the draw count, the seed and each key path with its distribution."""
    table = reader.section("random")
    if not table:
        return 0, 0, {}
    count = _integer(reader, table, "count", "random.", _COUNT)
    seed = _integer(reader, table, "seed", "random.", _SEED, 0)
    draws = {text: (_parse_path(reader, "random", text),
                    _distribution(reader, f"random.{text}", spec))
             for text, spec in table.items() if text not in ("count", "seed")}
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
    if isinstance(base, TeamScenario):
        raise reader.fail("scenario", f"{base.name} is a team; allowed: a single-vehicle "
                          "scenario (teams are not swept yet)")

    controllers = data.get("controllers", list(base.controllers))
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

    fixed = {text: (_parse_path(reader, "set", text), value)
             for text, value in reader.section("set").items()}
    grid = _read_grid(reader)
    count, seed, draws = _read_random(reader)
    if not grid and not draws:
        raise reader.fail("grid", "missing; required: a [grid] and/or a [random] table of "
                          "key paths to vary")
    paths = {text: parsed for text, (parsed, _) in {**grid, **draws}.items()}
    _check_overlaps(reader, [p for p, _ in fixed.values()] + [p for p, _ in grid.values()]
                    + [p for p, _ in draws.values()])

    fixed_data = copy.deepcopy(base_data)
    for parsed, value in fixed.values():
        _write(fixed_data, parsed, value, base, reader, "set")
    if duration is not None:
        fixed_data["duration"] = duration
    points = itertools.product(*(values for _, values in grid.values()))
    samples = [{text: _draw(np.random.default_rng([seed, j]), *dist)
                for text, (_, dist) in draws.items()} for j in range(count)] or [{}]
    variants = []
    for point, sample in itertools.product(points, samples):
        values = {**dict(zip(grid, point)), **sample}
        variant_data = copy.deepcopy(fixed_data)
        for text, value in values.items():
            _write(variant_data, paths[text], value, base, reader,
                   "grid" if text in grid else "random")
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
                 path=path, base=base_file, controllers=tuple(controllers), keys=tuple(paths),
                 variants=tuple(variants), flight_timeout=timeout, signals=signals)


def _check_overlaps(reader: TableReader, paths: list[_Path]) -> None:
    """No scenario key may be set twice: by two tables, or as a whole and by an element."""
    seen: dict[tuple[str | None, str], list[_Path]] = {}
    for parsed in paths:
        seen.setdefault((parsed.section, parsed.key), []).append(parsed)
    for group in seen.values():
        indices = [p.index for p in group]
        if len(group) > 1 and (None in indices or len(set(indices)) != len(indices)):
            raise reader.fail(group[1].text, f"overlaps {group[0].text}; allowed: each scenario "
                              "key (or list element) in one of [set], [grid], [random] once")


def bundled_sweeps() -> dict[str, Path]:
    """Bundled sweep names and their files (``sweeps/*.toml``, in the installed package)."""
    return bundled_files(SWEEP_PACKAGE)


def resolve_sweep(name_or_path: str) -> Path:
    """A bundled sweep name or a path to a sweep file."""
    return resolve_bundled(name_or_path, bundled_sweeps(), "sweep")
