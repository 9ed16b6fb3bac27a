"""Property-based fuzzing of the scenario and sweep validators (hypothesis).

Each example is a file handed to the validator as a user would hand it: a bundled scenario or
sweep, changed by a few mutations drawn from the parameter schema (every ``ParamSet`` field's
range, choices, flag, integer and subset metadata): values in range, out of range, non-finite,
of the wrong type, keys deleted, unknown keys added, sections that are not tables — written as
TOML (tomli-w); or the bytes of a bundled file mutated (bytes flipped, inserted, deleted,
bytes that are not UTF-8). The property: the validator returns a checked object, or raises
:class:`~slung_drake.scenario.ScenarioError` whose message is ONE printable line
``<file>: <key>: <problem>`` naming what is allowed or required — never another exception.
A refusal of a single wrong-typed or unknown key names that key. A sample of the accepted
scenarios builds its closed-loop diagram.

Derandomized (a fixed sequence of examples, the same in CI and here), no deadline (a diagram
or Riccati design takes tens of ms on a loaded machine).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from slung_drake.params import (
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
    ParamSet,
    PayloadParams,
    Range,
    SensorParams,
    TeamParams,
    VehicleParams,
)
from slung_drake.scenario import (
    FigureEightSpec,
    HoverSpec,
    LoadCircleSpec,
    Scenario,
    ScenarioError,
    TeamScenario,
    bundled_scenarios,
    load_scenario,
    printable,
    read_toml,
    team_start,
)
from slung_drake.simulation.flight import scenario_closed_loop
from slung_drake.simulation.team_flight import team_closed_loop
from slung_drake.sweep.spec import Sweep, bundled_sweeps, load_sweep

#: Examples per validator and input kind: 1200 per validator (tables + bytes).
TABLE_EXAMPLES = 800
BYTE_EXAMPLES = 400
FUZZ = settings(deadline=None, derandomize=True, database=None, print_blob=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
#: Accepted scenarios whose diagram is built (one build costs 30-90 ms).
DIAGRAM_SAMPLE = 6

SECTIONS: dict[str, type[ParamSet]] = {
    "vehicle": VehicleParams, "load": LoadParams, "environment": EnvironmentParams,
    "constraints": ControlConstraints, "weights": CostWeights, "initial": InitialCondition,
    "gust": GustParams, "nmpc": NmpcSettings, "low_level": LowLevelSettings,
    "sensors": SensorParams, "estimator": EstimatorParams, "model": ModelBelief,
    "payload": PayloadParams, "team": TeamParams,
}
REFERENCES: dict[str, type[ParamSet]] = {"hover": HoverSpec, "load_circle": LoadCircleSpec,
                                         "figure_eight": FigureEightSpec}
#: TOML values of every type (wrong types for most keys); datetimes included.
SCALARS = st.one_of(st.booleans(), st.integers(-2**63, 2**63 - 1), st.floats(),
                    st.text(max_size=8), st.datetimes(), st.dates(), st.times())
ANY_VALUE = st.recursive(SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=6)
KEYS = st.text(min_size=1, max_size=12)  # any text: quoted TOML keys, control characters too

SCENARIOS = {name: read_toml(path) for name, path in bundled_scenarios().items()}


def _finite_bounds(allowed: Range) -> tuple[float, float]:
    lo = allowed.lo if math.isfinite(allowed.lo) else min(-1e3, allowed.hi - 1e3)
    hi = allowed.hi if math.isfinite(allowed.hi) else max(1e3, allowed.lo + 1e3)
    return lo, hi


def _numbers(allowed: Range, integer: bool, inside: bool) -> st.SearchStrategy[Any]:
    """Numbers inside ``allowed`` (in a finite window), or outside it and non-finite."""
    lo, hi = _finite_bounds(allowed)
    if inside:
        if integer:
            return st.integers(math.ceil(lo + allowed.lo_open * 1e-9),
                               math.floor(hi - allowed.hi_open * 1e-9))
        return st.floats(lo, hi, exclude_min=allowed.lo_open and math.isfinite(allowed.lo),
                         exclude_max=allowed.hi_open and math.isfinite(allowed.hi))
    outside = [st.sampled_from([math.nan, math.inf, -math.inf])]
    if math.isfinite(allowed.lo):
        outside.append(st.floats(max_value=allowed.lo, exclude_max=not allowed.lo_open,
                                 allow_nan=False))
    if math.isfinite(allowed.hi):
        outside.append(st.floats(min_value=allowed.hi, exclude_min=not allowed.hi_open,
                                 allow_nan=False))
    if integer:
        outside.append(st.floats(lo, hi).filter(lambda v: not v.is_integer()))
    return st.one_of(outside)


def field_values(field: dataclasses.Field, inside: bool) -> st.SearchStrategy[Any]:
    """Values of one parameter field from its metadata: allowed ones, or refused ones."""
    meta = field.metadata
    if "choices" in meta:
        choices = meta["choices"]
        return (st.sampled_from(choices) if inside
                else st.text(max_size=10).filter(lambda v: v not in choices))
    if meta.get("flag"):
        return st.booleans() if inside else st.sampled_from([0, 1, "true", 1.0])
    if "subset" in meta:
        names = meta["subset"]
        if inside:
            return st.lists(st.sampled_from(names), min_size=1, unique=True)
        return st.one_of(st.just([]), st.just([names[0], names[0]]),
                         st.lists(st.text(max_size=6).filter(lambda v: v not in names),
                                  min_size=1, max_size=2))
    if "range" not in meta:
        return ANY_VALUE
    number = _numbers(meta["range"], bool(meta.get("integer")), inside)
    default = field.default
    if isinstance(default, tuple):
        n = len(default)
        if inside:
            return st.lists(number, min_size=n, max_size=n)
        good = _numbers(meta["range"], bool(meta.get("integer")), True)
        return st.one_of(st.lists(good, min_size=n + 1, max_size=n + 2),
                         st.lists(good, max_size=max(n - 1, 0)),
                         st.tuples(st.lists(good, min_size=n - 1, max_size=n - 1), number)
                         .map(lambda pair: [*pair[0], pair[1]]))
    return number


@dataclasses.dataclass(frozen=True)
class Mutation:
    """One change to a file's table; ``path`` is (section, key) or (key,) at the top."""

    kind: str  # "valid", "invalid", "wrong_type", "delete", "unknown", "not_table"
    path: tuple[str, ...]
    value: Any = None

    def apply(self, data: dict[str, Any]) -> None:
        table = data
        for part in self.path[:-1]:
            if not isinstance(table.get(part), dict):
                table[part] = {}
            table = table[part]
        if self.kind == "delete":
            table.pop(self.path[-1], None)
        else:
            table[self.path[-1]] = self.value

    def names_its_key(self) -> bool:
        """A refusal of this mutation alone must name this key."""
        return self.kind in ("wrong_type", "unknown", "not_table")


def _section_field(section: str, table: dict[str, Any]
                   ) -> tuple[type[ParamSet] | None, list[dataclasses.Field]]:
    if section == "reference":
        cls = REFERENCES.get(table.get("reference", {}).get("kind"))
    else:
        cls = SECTIONS[section]
    return cls, list(dataclasses.fields(cls)) if cls else []


@st.composite
def mutations(draw: st.DrawFn, data: dict[str, Any]) -> Mutation:
    """One mutation of a scenario table, drawn from the parameter schema."""
    section = draw(st.sampled_from(["", "reference", *SECTIONS]))
    if section == "":
        key = draw(st.sampled_from(["name", "description", "duration", "controllers"]))
        kind = draw(st.sampled_from(["valid", "wrong_type", "delete", "unknown"]))
        if kind == "unknown":
            return Mutation(kind, (draw(KEYS.filter(lambda k: k not in data)),),
                            draw(ANY_VALUE))
        values = {"name": st.from_regex(r"[A-Za-z0-9_-][A-Za-z0-9_.-]{0,10}", fullmatch=True),
                  "description": st.text(max_size=20), "duration": st.floats(0.1, 5.0),
                  "controllers": st.sampled_from([["nmpc"], ["lqr"], ["lqr", "nmpc"]])}
        wrong = {"name": st.integers(), "description": st.integers(),
                 "duration": st.text(max_size=4), "controllers": st.text(max_size=4)}
        value = draw(values[key] if kind == "valid" else wrong[key])
        return Mutation(kind, (key,), value)
    cls, fields = _section_field(section, data)
    kind = draw(st.sampled_from(["valid", "invalid", "wrong_type", "delete", "unknown",
                                 "not_table"] if fields else ["delete", "unknown", "not_table"]))
    if kind == "not_table":
        return Mutation(kind, (section,), draw(SCALARS))
    if kind == "unknown":
        known = {f.name for f in fields} | {"kind", "preset", "waypoints", "segment_time",
                                           "start_time", "profile"}
        return Mutation(kind, (section, draw(KEYS.filter(lambda k: k not in known))),
                        draw(ANY_VALUE))
    if kind == "delete":
        present = list(data.get(section, {})) if isinstance(data.get(section), dict) else []
        return Mutation(kind, (section, draw(st.sampled_from(present))) if present
                        else (section,))
    field = draw(st.sampled_from(fields))
    if kind == "wrong_type":
        value = draw(st.one_of(st.text(max_size=6), st.datetimes(),
                               st.dictionaries(st.text(max_size=4), st.integers(), min_size=1,
                                               max_size=2)))
    else:
        value = draw(field_values(field, kind == "valid"))
    return Mutation(kind, (section, field.name), value)


def _write_toml(folder: Path, data: dict[str, Any], name: str) -> Path | None:
    """``data`` as a TOML file, or None when TOML cannot hold it (tomli-w refuses)."""
    try:
        text = tomli_w.dumps(data)
    except (TypeError, ValueError):
        return None
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def assert_one_line_refusal(error: ScenarioError, path: Path) -> None:
    """The property every refusal holds (module docstring)."""
    text = str(error)
    assert text.isprintable() and "\n" not in text, repr(text)
    assert error.key, text
    assert text.startswith(f"{path}: {error.key}: "), text
    assert "allowed" in error.problem or "required" in error.problem, text


def _byte_mutations() -> st.SearchStrategy[list[tuple[str, int, bytes]]]:
    """Edits of a file's bytes: (flip | insert | delete, position fraction in 1e-6, bytes)."""
    edit = st.tuples(st.sampled_from(["flip", "insert", "delete"]),
                     st.integers(0, 999_999),
                     st.one_of(st.binary(min_size=1, max_size=3),
                               st.sampled_from([b"\xff", b"\xc3", b"\x00", b"\"", b"[", b"=",
                                                b"\n", b"-", b"e9", b"nan"])))
    return st.lists(edit, min_size=1, max_size=3)


def _edit(text: bytes, edits: list[tuple[str, int, bytes]]) -> bytes:
    for kind, where, chunk in edits:
        at = where * len(text) // 1_000_000
        if kind == "flip":
            text = text[:at] + chunk + text[at + len(chunk):]
        elif kind == "insert":
            text = text[:at] + chunk + text[at:]
        else:
            text = text[:at] + text[at + len(chunk):]
    return text


# --- Scenario files --------------------------------------------------------------------------
def test_scenario_tables_from_the_schema_are_accepted_or_refused_in_one_line(
        tmp_path: Path) -> None:
    accepted: list[Scenario | TeamScenario] = []
    counts = {"examples": 0, "accepted": 0}

    @settings(FUZZ, max_examples=TABLE_EXAMPLES)
    @given(st.data())
    def fuzz(data: st.DataObject) -> None:
        base = data.draw(st.sampled_from(sorted(SCENARIOS)))
        table = copy.deepcopy(SCENARIOS[base])
        changes = data.draw(st.lists(mutations(table), min_size=1, max_size=3))
        for change in changes:
            change.apply(table)
        path = _write_toml(tmp_path, table, f"{base}.toml")
        if path is None:
            return
        counts["examples"] += 1
        try:
            scenario = load_scenario(path)
        except ScenarioError as error:
            assert_one_line_refusal(error, path)
            if len(changes) == 1 and changes[0].names_its_key():
                named = printable(".".join(changes[0].path))
                assert error.key.startswith(named) or named.startswith(error.key), (
                    changes, str(error))
            return
        counts["accepted"] += 1
        accepted.append(scenario)

    fuzz()
    assert counts["examples"] >= 0.9 * TABLE_EXAMPLES, counts
    assert 0 < counts["accepted"] < counts["examples"], counts  # both outcomes explored
    step = max(1, len(accepted) // DIAGRAM_SAMPLE)
    for k, scenario in enumerate(accepted[::step][:DIAGRAM_SAMPLE]):
        controller = scenario.controllers[k % len(scenario.controllers)]
        if isinstance(scenario, TeamScenario):
            loop = team_closed_loop(scenario, controller)
            loop.create_context()
            np.testing.assert_array_equal(loop.vehicle_positions, team_start(scenario)[1])
            continue
        loop = scenario_closed_loop(scenario, controller)
        loop.create_context()
        np.testing.assert_array_equal(loop.initial_state, scenario.initial_state())
        assert loop.cable_length == scenario.load.cable_length


@pytest.mark.parametrize("kind", ["scenario", "sweep"])
def test_mutated_bytes_of_bundled_files_are_accepted_or_refused_in_one_line(
        kind: str, tmp_path: Path) -> None:
    files = bundled_scenarios() if kind == "scenario" else _small_bundled_sweeps(tmp_path)
    originals = {name: path.read_bytes() for name, path in files.items()}
    validate = load_scenario if kind == "scenario" else load_sweep
    seen = {"refused": 0, "accepted": 0}

    @settings(FUZZ, max_examples=BYTE_EXAMPLES)
    @given(st.sampled_from(sorted(originals)), _byte_mutations())
    def fuzz(name: str, edits: list[tuple[str, int, bytes]]) -> None:
        path = tmp_path / f"fuzzed_{name}.toml"
        path.write_bytes(_edit(originals[name], edits))
        try:
            validate(path)
        except ScenarioError as error:
            assert_one_line_refusal(error, path)
            seen["refused"] += 1
            return
        seen["accepted"] += 1

    fuzz()
    assert seen["refused"] > 0 and sum(seen.values()) >= BYTE_EXAMPLES, seen


# --- Sweep files ------------------------------------------------------------------------------
def _small_bundled_sweeps(folder: Path) -> dict[str, Path]:
    """The bundled sweeps with each grid cut to its first two values (or scale factors) and at
    most 3 draws (a 40-variant sweep takes 0.4 s to validate), next to copies of the scenarios
    they name."""
    small = {}
    for name, path in bundled_sweeps().items():
        data = read_toml(path)
        data["grid"] = {k: {"scale": v["scale"][:2]} if isinstance(v, dict) else v[:2]
                        for k, v in data.get("grid", {}).items()}
        if "random" in data:
            data["random"]["count"] = min(data["random"]["count"], 3)
        small[name] = _write_toml(folder, data, f"{name}.toml")
    return small


SWEEP_BASE = {"name": "fuzz", "scenario": "load_displacement", "controllers": ["lqr"],
              "duration": 0.5, "grid": {"load.mass": [1.0, 1.5]}}
#: Scenario key paths a sweep may vary, from the schema: every field of every section.
SWEEP_PATHS = [f"{section}.{f.name}" for section, cls in SECTIONS.items()
               for f in dataclasses.fields(cls)]
_FIELDS = {f"{section}.{f.name}": f for section, cls in SECTIONS.items()
           for f in dataclasses.fields(cls)}


@st.composite
def sweep_tables(draw: st.DrawFn) -> dict[str, Any]:
    """A sweep table: the base above with top-level keys, [set], [grid] and [random] entries
    drawn from the schema, valid or not."""
    table = copy.deepcopy(SWEEP_BASE)
    for _ in range(draw(st.integers(1, 3))):
        what = draw(st.sampled_from(["top", "set", "grid", "random", "delete", "unknown",
                                     "index"]))
        path = draw(st.sampled_from(SWEEP_PATHS))
        field = _FIELDS[path]
        value = draw(field_values(field, draw(st.booleans())))
        if what == "top":
            key = draw(st.sampled_from(["name", "description", "scenario", "controllers",
                                        "duration", "flight_timeout", "signals"]))
            table[key] = draw(st.one_of(SCALARS, st.lists(st.sampled_from(["nmpc", "lqr",
                                                                           "pid"]))))
        elif what == "set":
            table.setdefault("set", {})[path] = value
        elif what == "grid":
            values = st.lists(field_values(field, True), min_size=1, max_size=2,
                              unique_by=repr)
            table.setdefault("grid", {})[path] = draw(values | st.just(value))
        elif what == "random":
            spec = draw(st.sampled_from([
                {"uniform": draw(st.lists(st.floats(), min_size=2, max_size=2))},
                {"normal": draw(st.lists(st.floats(), min_size=2, max_size=2))},
                {"choice": draw(st.lists(field_values(field, True), max_size=2))},
                {"beta": [1.0, 2.0]}, draw(ANY_VALUE)]))
            random = table.setdefault("random", {"count": draw(st.integers(-1, 3)),
                                                 "seed": draw(st.integers(-1, 2**64))})
            random[path] = spec
        elif what == "delete":
            table.pop(draw(st.sampled_from(sorted(table))))
        elif what == "unknown":
            table[draw(KEYS.filter(lambda k: k not in SWEEP_BASE))] = draw(ANY_VALUE)
        else:  # an element of a list-valued key, in or beyond the list
            element = f"{path}[{draw(st.integers(0, 12))}]"
            table.setdefault("grid", {})[element] = [draw(SCALARS)]
    return table


def test_sweep_tables_from_the_schema_are_accepted_or_refused_in_one_line(
        tmp_path: Path) -> None:
    counts = {"examples": 0, "accepted": 0}

    @settings(FUZZ, max_examples=TABLE_EXAMPLES)
    @given(sweep_tables())
    def fuzz(table: dict[str, Any]) -> None:
        path = _write_toml(tmp_path, table, "fuzz.toml")
        if path is None:
            return
        counts["examples"] += 1
        try:
            sweep = load_sweep(path)
        except ScenarioError as error:
            assert_one_line_refusal(error, path)
            return
        assert isinstance(sweep, Sweep) and sweep.variants
        counts["accepted"] += 1

    fuzz()
    assert counts["examples"] >= 0.9 * TABLE_EXAMPLES, counts
    assert 0 < counts["accepted"] < counts["examples"], counts
