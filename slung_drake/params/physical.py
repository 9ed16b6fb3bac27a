"""The physical world: air, vehicle, load, the rotors' flapping limits, the gust, the start.

Units are SI (m, kg, s, N, rad). The inertial frame has z pointing down
(docs/model.md#frames-units-and-signs), so an altitude of 2 m is ``z = -2``.

Sources: vehicle = X-4 Flyer Mk II as published in Corke's Robotics Toolbox with the paper's
Table 3 changes, load = Table 3 (docs/model.md#parameters); the gust = MIL-F-8785C's discrete
gust (docs/model.md#wind-gust, the profile itself is :mod:`slung_drake.systems.wind_gust`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from slung_drake.layouts import NUM_PREDICTION_STATES, PredictionState
from slung_drake.params.base import NON_NEGATIVE, POSITIVE, ParamSet, Range, ranged

__all__ = [
    "EnvironmentParams",
    "VehicleParams",
    "LoadParams",
    "FlappingLimits",
    "GustParams",
    "DEFAULT_RISE_LENGTH",
    "DEFAULT_NOMINAL_AIRSPEED",
    "InitialCondition",
    "COORDINATE",
]

#: Allowed position coordinate in a scenario (initial state, reference) [m].
COORDINATE = Range(-1e4, 1e4)
_SPEED = Range(-100.0, 100.0)
_ANGLE = Range(-math.pi / 2, math.pi / 2, lo_open=True, hi_open=True)


@dataclass(frozen=True)
class EnvironmentParams(ParamSet):
    """Gravity and air. Gravity acts along +z of the (z-down) inertial frame."""

    gravity: float = ranged(9.81, POSITIVE, "gravitational acceleration [m/s^2]")
    air_density: float = ranged(1.184, POSITIVE, "air density [kg/m^3]")


@dataclass(frozen=True)
class VehicleParams(ParamSet):
    """The X-4 Flyer Mk II (docs/model.md#parameters), body frame x forward, y right, z down.

    Rotors in "+" layout at (d, 0, h), (0, d, h), (-d, 0, h), (0, -d, h); rotors 1 and 3 spin
    one way, 2 and 4 the other. ``rotor_height`` h is negative: the rotor plane is above the CoG.
    Derived aerodynamic coefficients (thrust b, torque k, Lock number) depend on air density and
    are methods taking :class:`EnvironmentParams`.
    """

    mass: float = ranged(4.0, POSITIVE, "vehicle mass M [kg]")
    inertia: tuple[float, float, float] = ranged(
        (0.082, 0.082, 0.149), POSITIVE, "principal moments of inertia Jxx, Jyy, Jzz [kg m^2]")
    rotor_height: float = ranged(-0.007, Range(-0.5, 0.5), "rotor plane z offset h [m] (z down)")
    arm_length: float = ranged(0.315, POSITIVE, "rotor arm length d [m]")
    blades_per_rotor: int = ranged(2, Range(1, 8), "number of blades per rotor")
    rotor_radius: float = ranged(0.165, POSITIVE, "rotor radius [m]")
    blade_chord: float = ranged(0.018, POSITIVE, "blade chord c [m]")
    hinge_offset: float = ranged(0.0, NON_NEGATIVE, "flapping hinge offset e [m]")
    blade_mass: float = ranged(0.005, POSITIVE, "blade mass Mb [kg]")
    clamp_mass: float = ranged(0.010, NON_NEGATIVE, "hub clamp mass Mc [kg]")
    clamp_offset: float = ranged(0.004, NON_NEGATIVE, "hub clamp displacement ec [m]")
    thrust_coeff: float = ranged(0.0048, POSITIVE, "rotor thrust coefficient Ct [-]")
    tip_angle: float = ranged(math.radians(6.8), Range(-0.5, 0.5), "blade tip angle [rad]")
    root_angle: float = ranged(math.radians(14.6), Range(-0.5, 0.5), "blade root angle [rad]")
    lift_slope: float = ranged(5.5, POSITIVE, "blade lift slope a [1/rad]")
    max_rotor_speed: float = ranged(1090.0, POSITIVE, "motor speed limit [rad/s] (Table 3)")
    min_rotor_speed: float = ranged(
        0.0, NON_NEGATIVE, "lowest motor speed the mixer commands [rad/s]")
    drag_coeff: float = ranged(1.0, NON_NEGATIVE, "body drag coefficient Cd [-] (estimate)")
    drag_area: float = ranged(0.1, NON_NEGATIVE, "body reference area for drag [m^2] (estimate)")

    def _check_relations(self) -> None:
        if self.min_rotor_speed >= self.max_rotor_speed:
            self._fail("min_rotor_speed", self.min_rotor_speed,
                       f"less than max_rotor_speed = {self.max_rotor_speed:g}")
        if self.clamp_offset >= self.rotor_radius:
            self._fail("clamp_offset", self.clamp_offset,
                       f"less than rotor_radius = {self.rotor_radius:g}")

    # Derived rotor quantities (docs/model.md#parameters) ----------------------------------
    @property
    def disc_area(self) -> float:
        """Rotor disc area A = pi r^2 [m^2]."""
        return math.pi * self.rotor_radius**2

    @property
    def torque_coeff(self) -> float:
        """Rotor torque coefficient Cq = Ct sqrt(Ct / 2) [-]."""
        return self.thrust_coeff * math.sqrt(self.thrust_coeff / 2.0)

    def thrust_constant(self, env: EnvironmentParams) -> float:
        """b in thrust = b w^2 [N s^2]: Ct rho A r^2 (1.32e-5 for the defaults)."""
        return self.thrust_coeff * env.air_density * self.disc_area * self.rotor_radius**2

    def torque_constant(self, env: EnvironmentParams) -> float:
        """k in reaction torque = k w^2 [N m s^2]: Cq rho A r^3."""
        return self.torque_coeff * env.air_density * self.disc_area * self.rotor_radius**3

    @property
    def blade_inertia(self) -> float:
        """Flapping inertia Ib + Ic = Mb (r - ec)^2 / 4 + Mc ec^2 / 4 [kg m^2]."""
        ib = self.blade_mass * (self.rotor_radius - self.clamp_offset) ** 2 / 4.0
        ic = self.clamp_mass * self.clamp_offset**2 / 4.0
        return ib + ic

    def lock_number(self, env: EnvironmentParams) -> float:
        """Lock number gamma = rho a c r^4 / (Ib + Ic) [-]."""
        return (env.air_density * self.lift_slope * self.blade_chord * self.rotor_radius**4
                / self.blade_inertia)


@dataclass(frozen=True)
class LoadParams(ParamSet):
    """The slung load: a point mass on a massless, inextensible cable pivoting at the quad's CoG.

    ``drag_coeff``/``drag_area`` are estimates (the paper gives none) used only by the detailed
    simulation's drag; the prediction model has no aerodynamics on the load.
    """

    mass: float = ranged(1.5, POSITIVE, "load mass m [kg] (Table 3)")
    cable_length: float = ranged(1.5, POSITIVE, "cable length l [m] (Table 3)")
    drag_coeff: float = ranged(1.0, NON_NEGATIVE, "load drag coefficient Cd [-] (estimate)")
    drag_area: float = ranged(0.05, NON_NEGATIVE, "load reference area for drag [m^2] (estimate)")
    restitution: float = ranged(
        0.0, Range(0.0, 1.0),
        "coefficient of restitution e [-] of the cable snapping taut: the outward relative "
        "speed v_r becomes -e v_r (0: an inextensible rope; docs/slung_load.md)")


@dataclass(frozen=True)
class ModelBelief(ParamSet):
    """What the controllers and the estimator believe about the load (a scenario's ``[model]``).

    The plant, the load block and the sensors carry the true :class:`LoadParams`; the LQR
    design, the NMPC's OCP, the EKF's prediction model and the feasibility check's planned
    thrust use this belief (docs/estimation.md#wrong-models). A scenario without ``[model]``
    believes the truth: each field defaults to its ``[load]`` value there.
    """

    load_mass: float = ranged(1.5, POSITIVE, "believed load mass m [kg]")
    cable_length: float = ranged(1.5, POSITIVE, "believed cable length l [m]")

    @classmethod
    def of(cls, load: LoadParams) -> ModelBelief:
        """The belief that is the truth ``load``."""
        return cls(load_mass=load.mass, cable_length=load.cable_length)

    def believed_load(self, load: LoadParams) -> LoadParams:
        """``load`` with the believed mass and cable length (drag kept: no controller uses it)."""
        return dataclasses.replace(load, mass=self.load_mass, cable_length=self.cable_length)


@dataclass(frozen=True)
class FlappingLimits(ParamSet):
    """Caps that keep the small-angle flapping model finite at low rotor speed.

    Neither value is in the paper or in Corke's model; both are inactive in normal flight
    (why and where they act: :mod:`slung_drake.physics.rotor`, "Where the theory stops").
    """

    max_advance_ratio: float = ranged(
        0.5, Range(0.0, math.sqrt(2.0), lo_open=True, hi_open=True),
        "cap on the advance ratio mu used by the flapping formula [-] (singular at sqrt(2))")
    max_flapping_angle: float = ranged(
        0.35, Range(0.0, math.pi / 2, lo_open=True, hi_open=True),
        "hinge stop: cap on |a1s| and |b1s| [rad]")


#: Gust length d_m used when neither rise form is given [m] (MIL-F-8785C common default).
DEFAULT_RISE_LENGTH = 120.0
#: Nominal airspeed used with ``rise_length`` when none is given [m/s] (chosen: 3 s rise).
DEFAULT_NOMINAL_AIRSPEED = 40.0

_RISE_FORM = ("exactly one rise form: rise_time alone, or rise_length and/or "
              "nominal_airspeed (defaults 120 m, 40 m/s), not both")


@dataclass(frozen=True)
class GustParams(ParamSet):
    """The discrete gust: start time, per-axis amplitude and the rise (in time or in distance).

    Give either ``rise_time`` alone, or ``rise_length`` and/or ``nominal_airspeed``; a form
    left unset takes its defaults (120 m at 40 m/s, i.e. a 3 s rise). Mixing the two forms is
    an error. ``to_dict`` omits the unused form, so the round trip through plain data is exact.
    The profile these describe: :mod:`slung_drake.systems.wind_gust`.
    """

    start_time: float = ranged(5.0, NON_NEGATIVE, "time t0 the gust starts [s]")
    amplitude: tuple[float, float, float] = ranged(
        (3.5, 0.0, 0.0), Range(), "per-axis amplitude V_m in I (x, y, z down) [m/s]")
    rise_length: float | None = ranged(
        None, POSITIVE, "gust length d_m over which the gust rises [m]")
    nominal_airspeed: float | None = ranged(
        None, POSITIVE, "airspeed V_a converting d_m to time, x = V_a (t - t0) [m/s]")
    rise_time: float | None = ranged(None, POSITIVE, "duration of the 1-cosine rise [s]")

    _OPTIONAL = ("rise_length", "nominal_airspeed", "rise_time")

    def __post_init__(self) -> None:
        if isinstance(self.amplitude, (list, np.ndarray)):
            object.__setattr__(self, "amplitude", tuple(self.amplitude))
        distance_form = self.rise_length is not None or self.nominal_airspeed is not None
        if self.rise_time is not None and distance_form:
            given = {name: getattr(self, name) for name in self._OPTIONAL
                     if getattr(self, name) is not None}
            self._fail("rise_time", given, _RISE_FORM)
        if self.rise_time is None:
            if self.rise_length is None:
                object.__setattr__(self, "rise_length", DEFAULT_RISE_LENGTH)
            if self.nominal_airspeed is None:
                object.__setattr__(self, "nominal_airspeed", DEFAULT_NOMINAL_AIRSPEED)
        super().__post_init__()

    def _check_relations(self) -> None:
        if len(self.amplitude) != 3:
            self._fail("amplitude", self.amplitude, "exactly 3 finite numbers (x, y, z) [m/s]")

    @property
    def rise_duration(self) -> float:
        """Duration of the 1-cosine rise ``T_r`` [s]: ``rise_time`` or ``d_m / V_a``."""
        if self.rise_time is not None:
            return self.rise_time
        return self.rise_length / self.nominal_airspeed

    @property
    def end_time(self) -> float:
        """Time the gust reaches its amplitude, ``t0 + T_r`` [s]."""
        return self.start_time + self.rise_duration


@dataclass(frozen=True)
class InitialCondition(ParamSet):
    """Initial state in the paper's frame (z down); the load starts at (r, s) from the CoG."""

    position: tuple[float, float, float] = ranged((0.0, 0.0, -2.0), COORDINATE,
                                                  "quad position [m] (z down)")
    velocity: tuple[float, float, float] = ranged((0.0, 0.0, 0.0), _SPEED,
                                                  "quad inertial velocity [m/s]")
    attitude: tuple[float, float] = ranged((0.0, 0.0), _ANGLE, "roll, pitch [rad]")
    load_offset: tuple[float, float] = ranged((0.0, 0.0), COORDINATE, "load r, s [m]")
    load_rate: tuple[float, float] = ranged((0.0, 0.0), _SPEED, "load r_dot, s_dot [m/s]")

    def state(self) -> np.ndarray:
        """The prediction-model state (12,) (:class:`slung_drake.layouts.PredictionState`)."""
        x = np.zeros(NUM_PREDICTION_STATES)
        x[PredictionState.POSITION] = self.position
        x[PredictionState.VELOCITY] = self.velocity
        x[PredictionState.ANGLES] = self.attitude
        x[PredictionState.LOAD_OFFSET] = self.load_offset
        x[PredictionState.LOAD_RATE] = self.load_rate
        return x
