"""Feasibility before flight: does a scenario ask for more thrust than the vehicle can give?

Each check compares a steady thrust the scenario needs with two limits:

* the **motors**: all four rotors at full speed, ``4 b w_max^2`` [N] (the most any controller
  can have, with no torque left for attitude);
* the **NMPC's plan**: the thrust it allows itself, which keeps a roll/pitch torque reserve
  (:func:`slung_drake.systems.nmpc.reserved_thrust_bound`) inside Table 1's band.

Steady thrusts (frames: inertial z down; thrust magnitudes in N):

* hover with the load: ``(M + m) g``, plus the drag of a held gust, ``sqrt(((M + m) g)^2 +
  |D_quad + D_load|^2)`` with each drag ``0.5 rho Cd A V^2`` at the gust's full amplitude;
* a load circle of radius ``rho`` and angular rate ``w`` (the quad flies its own circle in phase,
  the load's cable at the conical-pendulum angle ``alpha`` with ``sin alpha = rho / l``): the
  load's absolute radius is ``R_L = g tan(alpha) / w^2``, the quad's ``R_q = R_L - rho``, and the
  thrust is ``sqrt(((M + m) g)^2 + (w^2 (M R_q + m R_L))^2)``.

:func:`feasibility_warnings` returns one line per shortfall; the runner prints them before it
flies. With a wrong model (``[model]``) the needs are the truth's (the plant carries the true
load) but the NMPC's planned bound is computed, as the NMPC computes it, on the believed load;
and one more line says when belief and truth disagree on whether the motors can hold the load
in a hover (the controllers then plan for a vehicle that is not there). ``docs/model.md`` has
the equations' derivation context.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slung_drake.control.allocation import MotorEnvelope
from slung_drake.layouts import Input
from slung_drake.params.scenario import TeamScenario
from slung_drake.physics.aero import drag_force
from slung_drake.physics.rotor import RotorModel
from slung_drake.scenario import LoadCircleSpec, Scenario, team_start_hover
from slung_drake.systems.nmpc import reserved_thrust_bound

__all__ = ["ThrustNeed", "thrust_needs", "feasibility_warnings", "belief_disagreement",
           "load_circle_thrust", "team_hover_statics"]


@dataclass(frozen=True)
class ThrustNeed:
    """A steady thrust a scenario needs, against what the motors and the NMPC's plan allow."""

    what: str        #: e.g. "hover with the load"
    needed: float    #: [N], magnitude
    motors: float    #: [N], all rotors at full speed
    planned: float   #: [N], the NMPC's strongest planned thrust (torque reserve kept)

    @property
    def share_of_motors(self) -> float:
        return self.needed / self.motors


def load_circle_thrust(quad_mass: float, load_mass: float, cable_length: float,
                       gravity: float, radius: float, period: float) -> float:
    """Steady thrust magnitude [N] for the load circling at ``radius`` [m] (relative to the
    quad) with ``period`` [s], the quad circling in phase (module docstring)."""
    w = 2.0 * math.pi / period
    tan_alpha = radius / math.sqrt(cable_length**2 - radius**2)
    load_radius = gravity * tan_alpha / w**2
    quad_radius = load_radius - radius
    horizontal = w**2 * (quad_mass * quad_radius + load_mass * load_radius)
    return math.hypot((quad_mass + load_mass) * gravity, horizontal)


def _motor_thrust(scenario: Scenario | TeamScenario) -> float:
    """All four rotors at full speed [N], the most any controller can have."""
    vehicle, env = scenario.vehicle, scenario.environment
    envelope = MotorEnvelope(RotorModel.from_params(vehicle, env), vehicle.min_rotor_speed,
                             vehicle.max_rotor_speed)
    return -envelope.thrust_range[0]


def thrust_needs(scenario: Scenario) -> list[ThrustNeed]:
    """The steady thrusts ``scenario`` needs (hover, gust, load circle)."""
    vehicle, load, env = scenario.vehicle, scenario.load, scenario.environment
    motors = _motor_thrust(scenario)
    planned = -max(scenario.constraints.thrust_min,
                   reserved_thrust_bound(vehicle, env, scenario.nmpc,
                                         -(vehicle.mass + scenario.believed_load.mass)
                                         * env.gravity))
    weight = (vehicle.mass + load.mass) * env.gravity

    def need(what: str, thrust: float) -> ThrustNeed:
        return ThrustNeed(what, thrust, motors, planned)

    needs = [need("hover with the load", weight)]
    if scenario.gust is not None:
        wind = np.asarray(scenario.gust.amplitude, dtype=float)
        still = np.zeros(3)
        drag = (drag_force(still, wind, vehicle.drag_coeff, vehicle.drag_area, env.air_density)
                + drag_force(still, wind, load.drag_coeff, load.drag_area, env.air_density))
        needs.append(need(f"holding station in the {np.linalg.norm(wind):g} m/s gust",
                          math.hypot(weight, float(np.linalg.norm(drag)))))
    if isinstance(scenario.reference, LoadCircleSpec):
        spec = scenario.reference
        needs.append(need(f"the {spec.radius:g} m, {spec.period:g} s load circle",
                          load_circle_thrust(vehicle.mass, load.mass, load.cable_length,
                                             env.gravity, spec.radius, spec.period)))
    return needs


def belief_disagreement(scenario: Scenario) -> str | None:
    """A line when the believed load and the true one disagree on whether the motors can
    hold them in a hover, else None."""
    vehicle, env = scenario.vehicle, scenario.environment
    motors = _motor_thrust(scenario)
    true_need = (vehicle.mass + scenario.load.mass) * env.gravity
    believed_need = (vehicle.mass + scenario.believed_load.mass) * env.gravity
    if (true_need > motors) == (believed_need > motors):
        return None
    can = "cannot" if true_need > motors else "can"
    thinks = "can" if believed_need <= motors else "cannot"
    return (f"{scenario.name}: the motors' {motors:.1f} N {can} hold the true "
            f"{scenario.load.mass:g} kg load in a hover ({true_need:.1f} N), but the "
            f"controllers believe they {thinks} (their {scenario.believed_load.mass:g} kg "
            f"needs {believed_need:.1f} N)")


def feasibility_warnings(scenario: Scenario | TeamScenario) -> list[str]:
    """One line per steady thrust beyond the NMPC's planned bound or the motors, and one
    where belief and truth disagree on holding the load (:func:`belief_disagreement`); for a
    team, :func:`team_warnings`."""
    if isinstance(scenario, TeamScenario):
        return team_warnings(scenario)
    disagreement = belief_disagreement(scenario)
    lines = [] if disagreement is None else [disagreement]
    for n in thrust_needs(scenario):
        if n.needed > n.motors:
            lines.append(f"{scenario.name}: {n.what} needs {n.needed:.1f} N of thrust, more "
                         f"than the motors' {n.motors:.1f} N: no controller can fly it")
        elif n.needed > n.planned:
            lines.append(f"{scenario.name}: {n.what} needs {n.needed:.1f} N of thrust "
                         f"({100 * n.share_of_motors:.0f} % of the motors' {n.motors:.1f} N), "
                         f"beyond the NMPC's {n.planned:.1f} N that keeps the attitude "
                         "torque reserve: expect it to fall short")
    return lines


def team_hover_statics(scenario: TeamScenario) -> tuple[np.ndarray, np.ndarray]:
    """A team's hover at the start's spread: each cable's tension [N] and each vehicle's
    thrust magnitude [N], the payload at rest at its start attitude. The tensions are the
    least-norm balance of the payload's weight without a moment (``m g / (N cos a)`` each for
    a symmetric point payload); a negative one means this spread cannot hold the payload
    still with taut cables. The vehicle's thrust holds its weight and its cable,
    ``|M g e3 - t_i u_i|`` (``u_i`` up the cable)."""
    _, u, t = team_start_hover(scenario)
    return t, -u[Input.THRUST::Input.SIZE]


def team_warnings(scenario: TeamScenario) -> list[str]:
    """A team's lines: a vehicle whose hover thrust at the spread exceeds the motors or
    Table 1's thrust bound, a cable beyond the tension bounds, a spread that cannot hold the
    payload with every cable taut (:func:`team_hover_statics`)."""
    tensions, thrusts = team_hover_statics(scenario)
    motors, bound = _motor_thrust(scenario), -scenario.constraints.thrust_min
    name, lines = scenario.name, []
    worst = int(np.argmax(thrusts))
    if thrusts[worst] > motors:
        lines.append(f"{name}: vehicle {worst + 1}'s hover at the {scenario.team.cable_angle_deg:g}"
                     f" deg spread needs {thrusts[worst]:.1f} N of thrust, more than the "
                     f"motors' {motors:.1f} N: no controller can fly it")
    elif thrusts[worst] > bound:
        lines.append(f"{name}: vehicle {worst + 1}'s hover needs {thrusts[worst]:.1f} N of "
                     f"thrust, beyond Table 1's {bound:.1f} N: expect it to fall short")
    if np.min(tensions) < scenario.team.min_tension:
        lines.append(f"{name}: cable {int(np.argmin(tensions)) + 1} holds {np.min(tensions):.2f}"
                     f" N at the spread, below min_tension = {scenario.team.min_tension:g} N: "
                     "the spread cannot hold the payload with every cable taut")
    if np.max(tensions) > scenario.max_tension:
        lines.append(f"{name}: cable {int(np.argmax(tensions)) + 1} holds {np.max(tensions):.1f}"
                     f" N at the spread, above the {scenario.max_tension:.1f} N ceiling")
    return lines
