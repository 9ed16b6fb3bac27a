"""The machinery every parameter set shares: validated frozen dataclasses.

A parameter set subclasses :class:`ParamSet` and declares each field with one of the field
helpers: :func:`ranged` (a number, or a tuple of numbers, inside a :class:`Range`; one whose
default is None is optional and may stay None),
:func:`integer_field`, :func:`choice_field` (one of a few strings) or :func:`flag_field`
(true or false). Each helper also takes a one-line description with the unit. Construction
checks every field, then the cross-field rules of ``_check_relations``; a value that is not
allowed raises :class:`ParameterError`, whose message names the class, the field, the value
given and what is allowed. ``to_dict`` / ``from_dict`` round-trip a set through plain data
(TOML, JSON) with unknown keys rejected.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

__all__ = [
    "ParameterError",
    "Range",
    "POSITIVE",
    "NON_NEGATIVE",
    "NEGATIVE",
    "ParamSet",
    "ranged",
    "choice_field",
    "integer_field",
    "flag_field",
    "subset_field",
    "checked_array",
    "checked_times",
]


class ParameterError(ValueError):
    """A parameter value is missing, unknown, non-finite or outside its allowed range.

    ``field`` names the offending field (None for errors about the key set as a whole), so a
    scenario loader can point at the key in its file.
    """

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


def checked_array(owner: str, name: str, value: Any, shape: tuple[int | None, ...]
                  ) -> np.ndarray:
    """``value`` as a finite float array of ``shape`` (None = any length), else ParameterError.

    The error names ``owner.name``, the shape given and the shape allowed ("any" for None).
    """
    array = np.asarray(value, dtype=float)
    matches = array.ndim == len(shape) and all(
        want is None or want == got for want, got in zip(shape, array.shape))
    if not matches:
        expected = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
        raise ParameterError(f"{owner}.{name} has shape {array.shape}; allowed: shape {expected}",
                             name)
    if not np.all(np.isfinite(array)):
        raise ParameterError(f"{owner}.{name} contains non-finite values; allowed: finite numbers",
                             name)
    return array


def checked_times(owner: str, value: Any, min_samples: int) -> np.ndarray:
    """Sample times [s]: a finite 1-D array of at least ``min_samples``, strictly increasing."""
    t = checked_array(owner, "t", value, (None,))
    if t.size < min_samples or np.any(np.diff(t) <= 0.0):
        count = "one sample" if min_samples == 1 else f"{min_samples} samples"
        raise ParameterError(
            f"{owner}.t is invalid; allowed: at least {count}, strictly increasing", "t")
    return t


@dataclass(frozen=True)
class Range:
    """An interval of allowed values; ``lo_open``/``hi_open`` exclude the end points."""

    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False

    def contains(self, value: float) -> bool:
        above = value > self.lo if self.lo_open else value >= self.lo
        below = value < self.hi if self.hi_open else value <= self.hi
        return above and below

    def __str__(self) -> str:
        left = "(" if self.lo_open or math.isinf(self.lo) else "["
        right = ")" if self.hi_open or math.isinf(self.hi) else "]"
        return f"{left}{self.lo:g}, {self.hi:g}{right}"


#: The ranges most fields use: (0, inf), [0, inf) and (-inf, 0).
POSITIVE = Range(0.0, math.inf, lo_open=True)
NON_NEGATIVE = Range(0.0, math.inf)
NEGATIVE = Range(-math.inf, 0.0, hi_open=True)


def ranged(default: Any, allowed: Range, doc: str) -> Any:
    """A number field (or a tuple of numbers, each checked) inside ``allowed``.

    ``doc`` is a one-line description with the unit in brackets, e.g. "vehicle mass M [kg]".
    """
    return field(default=default, metadata={"range": allowed, "doc": doc})


def choice_field(default: str, choices: tuple[str, ...], doc: str) -> Any:
    """A string field restricted to ``choices``."""
    return field(default=default, metadata={"choices": choices, "doc": doc})


def integer_field(default: int, allowed: Range, doc: str) -> Any:
    """A :func:`ranged` field that must also be an integer."""
    return field(default=default, metadata={"range": allowed, "doc": doc, "integer": True})


def flag_field(default: bool, doc: str) -> Any:
    """A field that must be ``True`` or ``False``."""
    return field(default=default, metadata={"flag": True, "doc": doc})


def subset_field(choices: tuple[str, ...], doc: str) -> Any:
    """A tuple of distinct names from ``choices``; empty (the default) means none. In a file
    the key, when given, must be a non-empty list (an empty one says nothing and is refused)."""
    return field(default=(), metadata={"subset": choices, "doc": doc})


P = TypeVar("P", bound="ParamSet")


@dataclass(frozen=True)
class ParamSet:
    """Base class: range validation on construction and strict round trip to plain dicts."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            choices = f.metadata.get("choices")
            if choices is not None and value not in choices:
                self._fail(f.name, value, "one of " + ", ".join(map(repr, choices)))
            if f.metadata.get("flag") and not isinstance(value, bool):
                self._fail(f.name, value, "true or false")
            subset = f.metadata.get("subset")
            if subset is not None and (
                    not isinstance(value, tuple) or any(not isinstance(v, str) for v in value)
                    or len(set(value)) != len(value) or any(v not in subset for v in value)):
                self._fail(f.name, list(value) if isinstance(value, tuple) else value,
                           "a list of distinct names from " + ", ".join(map(repr, subset)))
            allowed: Range | None = f.metadata.get("range")
            if allowed is None or (value is None and f.default is None):
                continue  # not a number, or an optional one (default None) left unset
            values = value if isinstance(value, tuple) else (value,)
            for item in values:
                self._check(f.name, item, allowed, value)
            if f.metadata.get("integer") and (isinstance(value, bool)
                                              or not float(value).is_integer()):
                self._fail(f.name, value, f"an integer in {allowed}")
        self._check_relations()

    def _check(self, name: str, item: Any, allowed: Range, whole: Any) -> None:
        if isinstance(item, bool) or not isinstance(item, (int, float, np.floating, np.integer)):
            self._fail(name, whole, f"a finite number in {allowed}")
        if not math.isfinite(item) or not allowed.contains(float(item)):
            self._fail(name, whole, f"a finite number in {allowed}")

    def _fail(self, name: str, value: Any, allowed: str) -> None:
        raise ParameterError(
            f"{type(self).__name__}.{name} = {value!r} is invalid; allowed: {allowed}", name)

    def _check_relations(self) -> None:
        """Cross-field rules; subclasses override."""

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (floats and lists), suitable for TOML/JSON."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if ("subset" in f.metadata and not value) or (value is None and f.default is None):
                continue  # an empty subset or an unset optional is the default; never written
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    @classmethod
    def from_dict(cls: type[P], data: Mapping[str, Any]) -> P:
        """Build from a plain mapping; unknown keys are errors, missing keys take defaults."""
        known = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ParameterError(
                f"{cls.__name__}: unknown key(s) {', '.join(map(repr, unknown))}; "
                f"allowed keys: {', '.join(known)}", unknown[0])
        kwargs: dict[str, Any] = {}
        for name, value in data.items():
            default = known[name].default
            subset = known[name].metadata.get("subset")
            if subset is not None:
                if not isinstance(value, (list, tuple)) or not value:
                    raise ParameterError(
                        f"{cls.__name__}.{name} = {value!r} is invalid; allowed: a non-empty "
                        f"list of distinct names from {', '.join(map(repr, subset))}", name)
                value = tuple(value)
            elif isinstance(default, tuple):
                if not isinstance(value, (list, tuple)) or len(value) != len(default):
                    raise ParameterError(
                        f"{cls.__name__}.{name} = {value!r} is invalid; "
                        f"allowed: a list of {len(default)} numbers", name)
                value = tuple(value)
            elif default is None and isinstance(value, list):  # an optional tuple of numbers
                value = tuple(value)
            kwargs[name] = value
        return cls(**kwargs)

    @classmethod
    def field_ranges(cls) -> dict[str, Range]:
        """The declared range of every ranged field (used by tests and error messages)."""
        return {f.name: f.metadata["range"] for f in dataclasses.fields(cls)
                if "range" in f.metadata}
