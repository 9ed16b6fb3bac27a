"""Parameter sets: defaults match the paper, every field validates, dict round trip is strict."""

from __future__ import annotations

import dataclasses
import math

import pytest

from slung_drake.params import (
    ControlConstraints,
    CostWeights,
    EnvironmentParams,
    FlappingLimits,
    InitialCondition,
    LoadParams,
    LowLevelSettings,
    NmpcSettings,
    ParameterError,
    ParamSet,
    SceneStyle,
    VehicleParams,
)

# GustParams is left out: its optional rise fields allow None (tests/test_wind_gust.py).
PARAM_CLASSES: list[type[ParamSet]] = [
    EnvironmentParams, VehicleParams, LoadParams, ControlConstraints, CostWeights,
    FlappingLimits, InitialCondition, LowLevelSettings, NmpcSettings, SceneStyle,
]


def _bad_values(cls: type[ParamSet], name: str) -> list[object]:
    """Values outside the declared range of ``cls.name``: non-finite and just past each end."""
    allowed = cls.field_ranges()[name]
    bad: list[float] = [math.nan, math.inf, -math.inf]
    if math.isfinite(allowed.lo):
        bad.append(allowed.lo if allowed.lo_open else allowed.lo - 1.0)
    if math.isfinite(allowed.hi):
        bad.append(allowed.hi if allowed.hi_open else allowed.hi + 1.0)
    default = getattr(cls(), name)
    if isinstance(default, tuple):  # spoil one element of a vector field
        return [(value,) + default[1:] for value in bad]
    return bad + ["1.0", None]


CASES = [(cls, f.name, value)
         for cls in PARAM_CLASSES
         for f in dataclasses.fields(cls) if "range" in f.metadata
         for value in _bad_values(cls, f.name)]


def _case_id(case: tuple) -> str:
    cls, name, value = case
    return f"{cls.__name__}.{name}={value!r}"


@pytest.mark.parametrize("case", CASES, ids=_case_id)
def test_every_invalid_field_raises_a_named_error(case: tuple) -> None:
    cls, name, value = case
    with pytest.raises(ParameterError) as info:
        cls(**{name: value})
    message = str(info.value)
    assert f"{cls.__name__}.{name}" in message
    assert "allowed" in message


def test_every_field_has_a_declared_range() -> None:
    # A field without a range, choices or the flag rule would escape validation silently.
    for cls in PARAM_CLASSES:
        for f in dataclasses.fields(cls):
            assert {"range", "choices", "flag"} & set(f.metadata), (cls, f.name)


def test_paper_defaults() -> None:
    vehicle, env = VehicleParams(), EnvironmentParams()
    # Table 3: b = 1.32e-5 N s^2 (Ct rho A r^2 with the rotor of docs/model.md#parameters),
    # max speed 1090 rad/s.
    assert vehicle.thrust_constant(env) == pytest.approx(1.32e-5, rel=5e-3)
    assert vehicle.max_rotor_speed == 1090.0
    assert LoadParams().mass == 1.5 and LoadParams().cable_length == 1.5
    # Table 3's motivation: four rotors at 1090 rad/s give about 1.6 M g.
    full = 4 * vehicle.thrust_constant(env) * vehicle.max_rotor_speed**2
    assert full == pytest.approx(1.6 * vehicle.mass * env.gravity, rel=0.01)
    limits = ControlConstraints()
    assert limits.thrust_min == pytest.approx(-1.6 * vehicle.mass * env.gravity)
    assert limits.thrust_max == pytest.approx(-0.4 * vehicle.mass * env.gravity)


def test_cross_field_rules() -> None:
    with pytest.raises(ParameterError, match="ControlConstraints.thrust_min"):
        ControlConstraints(thrust_min=-10.0, thrust_max=-20.0)
    with pytest.raises(ParameterError, match="VehicleParams.min_rotor_speed"):
        VehicleParams(min_rotor_speed=1200.0)
    with pytest.raises(ParameterError, match="CostWeights.input_diag"):
        CostWeights(input_diag=(1.0, 1.0))


def test_constraints_scale_with_the_vehicle() -> None:
    heavy = VehicleParams(mass=6.0)
    env = EnvironmentParams()
    limits = ControlConstraints.for_vehicle(heavy, env)
    assert limits.thrust_min == pytest.approx(-1.6 * 6.0 * env.gravity)
    assert limits.thrust_max == pytest.approx(-0.4 * 6.0 * env.gravity)


@pytest.mark.parametrize("cls", PARAM_CLASSES, ids=lambda c: c.__name__)
def test_dict_round_trip(cls: type[ParamSet]) -> None:
    original = cls()
    data = original.to_dict()
    assert cls.from_dict(data) == original
    assert all(not isinstance(v, tuple) for v in data.values())  # plain TOML/JSON data


def test_from_dict_rejects_unknown_keys_and_bad_vectors() -> None:
    with pytest.raises(ParameterError, match="unknown key.*'masss'"):
        LoadParams.from_dict({"masss": 2.0})
    with pytest.raises(ParameterError, match="CostWeights.state_diag"):
        CostWeights.from_dict({"state_diag": [1.0, 2.0]})
    assert LoadParams.from_dict({"mass": 2.0}).mass == 2.0  # missing keys take defaults


def test_parameter_error_is_a_value_error() -> None:
    assert issubclass(ParameterError, ValueError)


def _all_subclasses(cls: type) -> set[type]:
    found = set(cls.__subclasses__())
    for sub in list(found):
        found |= _all_subclasses(sub)
    return found


def test_every_parameter_set_lives_in_slung_drake_params():
    """One place for parameters: importing the whole library finds no ParamSet elsewhere, and
    every set is exported by slung_drake.params itself, but the scenario's [reference] specs
    and a team file's [metrics] (how flights are scored, no block's), exported by
    slung_drake.params.scenario (which the blocks' layers may not import)."""
    import importlib
    import pkgutil

    import slung_drake
    import slung_drake.params as params
    import slung_drake.params.scenario as scenario

    for module in pkgutil.walk_packages(slung_drake.__path__, "slung_drake."):
        importlib.import_module(module.name)
    outside = {cls.__qualname__ for cls in _all_subclasses(ParamSet)
               if not cls.__module__.startswith("slung_drake.params")
               and cls.__module__.startswith("slung_drake")}
    assert outside == set()
    inside = {cls for cls in _all_subclasses(ParamSet)
              if cls.__module__.startswith("slung_drake.params.")}
    specs = {cls for cls in inside if cls.__module__ == scenario.__name__}
    assert {cls.__name__ for cls in specs} == {"HoverSpec", "LoadCircleSpec", "FigureEightSpec",
                                               "MetricsSettings"}
    assert all(getattr(scenario, cls.__name__) is cls and cls.__name__ in scenario.__all__
               for cls in specs)
    assert inside - specs and all(getattr(params, cls.__name__) is cls for cls in inside - specs)
    assert all(cls.__name__ in params.__all__ for cls in inside - specs)
