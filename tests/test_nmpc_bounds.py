"""Every bound the single-vehicle NMPC's OCP imposes, against the value its scenario implies.

Two kinds of test per bound (issue 32, item 1):

* **The built OCP's number.** The NMPC is built from a scenario file by the controller registry
  (what ``slung-drake run`` flies) and its OCP's bounds (``SlungLoadOcp.x_lb``, ``x_ub``,
  ``u_lb``, ``u_ub``, ``swing_c2``, ``swing_limit``) are compared with the value computed here,
  independently, from the numbers written in the file and the formulas of the docs:
  docs/model.md#table-1-constraints (roll, pitch, rates, thrust, the sphere surface),
  docs/model.md#parameters (the rotors' thrust ``b w^2``, ``b = Ct rho pi r^4``) and
  docs/nmpc.md#a-torque-reserve-inside-table-1s-thrust-band (the planned thrust bound). The
  expected values never come from the helpers the OCP uses. Tolerance 1e-12 relative: each
  value is a few double-precision operations (the reserve's bisection converges to 2^-60 of
  its 31 N bracket).
* **A short flight that presses against it.** The NMPC flies the prediction plant (the
  model it plans with) from a state or towards a reference that makes the bound active; the
  recorded quantity (the plant's state and the applied command, and every node of every
  plan) stays within the bound, and reaches it, so a looser or a tighter bound fails.
* **The solvers' converged plans.** The same problems solved to convergence by the SQP on
  the condensed dense QP (the RTI's) and on the sparse QP (Clarabel), and by Ipopt: the plan's
  own inputs and states at the bound and inside it. The block clips the command it applies to
  the bounds, so a QP that let its inputs out shows in its plan, not in the flown command.

Three scenarios, so that a bound that ignores its input is caught: the bundled
``load_displacement`` (the paper's vehicle and load; the planned thrust bound is set by the
reserve's share of the margin, "the floor") and two written here, each with other vehicle,
load, environment and Table 1 numbers, distinct roll and pitch values (an index pointing at
the other axis changes the answer) and a different branch of the planned thrust bound active:
the torque reserve itself (``reserve``) and Table 1's ``-1.6 M g`` (``table1``).

The team OCP's bounds (docs/nmpc.md#team-nmpc: Table 1 per vehicle, the payload's tilt, the
tensions and the spacing tightened by 2 %) are pinned the same way, without flights, at the end.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from slung_drake import controllers as registry
from slung_drake.control.adaptation import AdaptationRule
from slung_drake.control.nmpc import DrakeNlpSolver, GaussNewtonSqp, make_solver
from slung_drake.control.nmpc.team_ocp import TeamOcp
from slung_drake.control.reference import ConstantReference
from slung_drake.params.scenario import Scenario, TeamScenario
from slung_drake.scenario import load_scenario, resolve_scenario
from slung_drake.simulation.closed_loop import SimulationResult
from slung_drake.simulation.flight import build_controller
from slung_drake.simulation.prediction_loop import build_prediction_loop
from slung_drake.systems.nmpc import NmpcController

REL = 1e-12

# The prediction model's state and input order, docs/model.md#state-and-input:
# x = (x, y, z, u, v, w, phi, theta, r, s, r_dot, s_dot), u = (phi_dot, theta_dot, T).
Z, PHI, THETA, R, S, R_DOT, S_DOT = 2, 6, 7, 8, 9, 10, 11
PHI_DOT, THETA_DOT, THRUST = 0, 1, 2
NX = 12

# A vehicle that is the X-4 but for its mass and arm; a light load on a short cable; tight,
# unequal attitude and rate bounds; a file value for the weakest thrust; a larger reserve
# and another share (0.5 would hide a share flipped to 1 - share).
RESERVE_TOML = """
name = "bounds_reserve"
description = "the planned thrust bound set by the torque reserve"
duration = 2.0
controllers = ["nmpc"]

[vehicle]
mass = 3.8
arm_length = 0.3

[load]
mass = 0.5
cable_length = 1.1

[constraints]
roll_max = 0.3
pitch_max = 0.25
roll_rate_max = 1.2
pitch_rate_max = 0.9
thrust_max = -12.0
swing_ratio_max = 0.9

[initial]
position = [0.0, 0.0, -2.0]

[reference]
kind = "hover"
position = [0.0, 0.0, -2.0]

[nmpc]
horizon = 15
step = 0.1
control_period = 0.05
torque_reserve = 1.0
reserve_share = 0.7
"""

# Faster motors (full thrust far above Table 1's -1.6 M g), another mass and gravity, a
# 1.25 m cable and a tight sphere-surface ratio, loose but unequal attitude and rate bounds.
TABLE1_TOML = """
name = "bounds_table1"
description = "the planned thrust bound set by Table 1"
duration = 2.0
controllers = ["nmpc"]

[vehicle]
mass = 3.5
max_rotor_speed = 1250.0

[environment]
gravity = 9.7

[load]
mass = 1.5
cable_length = 1.25

[constraints]
roll_max = 1.1
pitch_max = 0.9
roll_rate_max = 2.5
pitch_rate_max = 2.0
swing_ratio_max = 0.4

[initial]
position = [0.0, 0.0, -2.0]

[reference]
kind = "hover"
position = [0.0, 0.0, -2.0]

[nmpc]
horizon = 15
step = 0.1
control_period = 0.05
reserve_share = 0.6
"""


# --- What a scenario implies, computed from its numbers ----------------------------------------
@dataclass(frozen=True)
class Implied:
    """The NMPC bounds a scenario's numbers imply (SI units; thrust negative = up, z down)."""

    roll_max: float          #: Table 1 |phi| [rad]
    pitch_max: float         #: Table 1 |theta| [rad]
    roll_rate_max: float     #: Table 1 |phi_dot| [rad/s]
    pitch_rate_max: float    #: Table 1 |theta_dot| [rad/s]
    thrust_weakest: float    #: Table 1's -0.4 M g, or the file's thrust_max [N]
    thrust_table1: float     #: Table 1's strongest, -1.6 M g or the file's thrust_min [N]
    thrust_reserve: float    #: -(4 b w_max^2 - 2 tau / d): the torque reserve kept [N]
    thrust_floor: float      #: hover + (1 - share) (full - hover): the reserve's cap [N]
    swing_ratio: float       #: c in |r| / sqrt(l^2 - s^2) <= c
    cable_length: float      #: l [m]

    @property
    def thrust_strongest(self) -> float:
        """The planned bound (docs/nmpc.md): the reserve's thrust, but at least the floor's
        strength, and never stronger than Table 1's."""
        return max(self.thrust_table1, min(self.thrust_reserve, self.thrust_floor))

    @property
    def regime(self) -> str:
        """Which of the three sets :attr:`thrust_strongest`."""
        if self.thrust_table1 >= min(self.thrust_reserve, self.thrust_floor):
            return "table1"
        return "reserve" if self.thrust_reserve <= self.thrust_floor else "floor"

    @property
    def swing_limit(self) -> float:
        """``c^2 l^2`` [m^2]: the right side of ``r^2 + c^2 s^2 <= c^2 l^2``."""
        return self.swing_ratio**2 * self.cable_length**2


def full_thrust(ct: float, rho: float, radius: float, w_max: float) -> float:
    """Four rotors at the top speed [N]: ``4 b w_max^2``, ``b = Ct rho A r^2 = Ct rho pi r^4``
    (docs/model.md#parameters)."""
    return 4.0 * ct * rho * math.pi * radius**4 * w_max**2


def implied(*, M: float, m: float, l: float, g: float, w_max: float = 1090.0,
            d: float = 0.315, tau: float = 0.75, share: float = 0.5,
            roll_max: float = math.pi / 2, pitch_max: float = math.pi / 2,
            roll_rate_max: float = math.pi, pitch_rate_max: float = math.pi,
            thrust_max: float | None = None, thrust_min: float | None = None,
            c: float = 1.0) -> Implied:
    """The bounds of a vehicle of mass M [kg] with the X-4's rotors (Ct 0.0048, r 0.165 m, air
    1.184 kg/m^3) turning at most w_max [rad/s] on arms d [m], a load m [kg] on l [m], gravity
    g; the NMPC's torque_reserve tau [N m] and reserve_share; the file's Table 1 numbers
    (defaults: the paper's; the thrust bounds -1.6 M g, -0.4 M g unless given)."""
    full = full_thrust(0.0048, 1.184, 0.165, w_max)
    hover = (M + m) * g
    return Implied(
        roll_max=roll_max, pitch_max=pitch_max, roll_rate_max=roll_rate_max,
        pitch_rate_max=pitch_rate_max,
        thrust_weakest=-0.4 * M * g if thrust_max is None else thrust_max,
        thrust_table1=-1.6 * M * g if thrust_min is None else thrust_min,
        thrust_reserve=-(full - 2.0 * tau / d),
        thrust_floor=-(hover + (1.0 - share) * (full - hover)),
        swing_ratio=c, cable_length=l)


#: Each scenario's implied bounds, from the numbers in its file (load_displacement: Table 3).
IMPLIED: dict[str, Implied] = {
    "default": implied(M=4.0, m=1.5, l=1.5, g=9.81),
    "reserve": implied(M=3.8, m=0.5, l=1.1, g=9.81, d=0.3, tau=1.0, share=0.7, roll_max=0.3,
                       pitch_max=0.25, roll_rate_max=1.2, pitch_rate_max=0.9, thrust_max=-12.0,
                       c=0.9),
    "table1": implied(M=3.5, m=1.5, l=1.25, g=9.7, w_max=1250.0, share=0.6, roll_max=1.1,
                      pitch_max=0.9, roll_rate_max=2.5, pitch_rate_max=2.0, c=0.4),
}
NAMES = tuple(IMPLIED)


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Scenario]:
    """The three scenarios, read from their files as ``slung-drake run`` reads them."""
    folder: Path = tmp_path_factory.mktemp("bounds")
    files = {"reserve": RESERVE_TOML, "table1": TABLE1_TOML}
    for name, text in files.items():
        (folder / f"{name}.toml").write_text(text)
    found = {name: load_scenario(folder / f"{name}.toml") for name in files}
    found["default"] = load_scenario(resolve_scenario("load_displacement"))
    assert all(isinstance(s, Scenario) for s in found.values())
    return found


@pytest.fixture(scope="module")
def nmpcs(scenarios: dict[str, Scenario]) -> dict[str, NmpcController]:
    """The registry's NMPC of each scenario (the file's constraints, settings and load)."""
    return {name: build_controller("nmpc", scenario) for name, scenario in scenarios.items()}


# --- The built OCP's bounds ---------------------------------------------------------------------
def test_each_scenario_exercises_its_own_branch_of_the_thrust_bound() -> None:
    """The premise of the three scenarios: each sets the planned thrust bound by a different
    branch (docs/nmpc.md), each branch at least 0.25 N clear of the others, so a mutation of
    any one of the three formulas changes some scenario's bound."""
    assert {name: implied.regime for name, implied in IMPLIED.items()} == {
        "default": "floor", "reserve": "reserve", "table1": "table1"}
    for bounds in IMPLIED.values():
        values = sorted([bounds.thrust_table1, bounds.thrust_reserve, bounds.thrust_floor])
        assert min(np.diff(values)) > 0.25


def test_the_default_scenario_reproduces_the_documented_numbers() -> None:
    """docs/model.md (Table 1: -62.78 N and -15.70 N; four rotors at 1090 rad/s give 62.9 N)
    and docs/nmpc.md (the plan's strongest thrust 58.4 N, leaving 0.7 N m of roll and pitch
    torque: ``(full - |T|) d / 2``), to the digits printed: the formulas here are the docs'."""
    default = IMPLIED["default"]
    assert default.thrust_table1 == pytest.approx(-62.78, abs=0.005)
    assert default.thrust_weakest == pytest.approx(-15.70, abs=0.005)
    full = full_thrust(0.0048, 1.184, 0.165, 1090.0)
    assert full == pytest.approx(62.9, abs=0.05)
    assert default.thrust_strongest == pytest.approx(-58.4, abs=0.05)
    assert (full + default.thrust_strongest) * 0.315 / 2.0 == pytest.approx(0.7, abs=0.05)


@pytest.mark.parametrize("name", NAMES)
def test_the_ocp_bounds_roll_and_pitch_on_the_predicted_states_and_nothing_else(
        nmpcs: dict[str, NmpcController], name: str) -> None:
    """Table 1: ``|phi| <= roll_max``, ``|theta| <= pitch_max`` (symmetric), the other ten
    states unbounded (the sphere surface is its own row). Exact: the bounds are copies."""
    ocp, expected = nmpcs[name].ocp, IMPLIED[name]
    upper = np.full(NX, np.inf)
    upper[PHI], upper[THETA] = expected.roll_max, expected.pitch_max
    np.testing.assert_allclose(ocp.x_ub, upper, rtol=REL, atol=0.0)
    np.testing.assert_allclose(ocp.x_lb, -upper, rtol=REL, atol=0.0)


@pytest.mark.parametrize("name", NAMES)
def test_the_ocp_bounds_the_rates_and_the_weakest_thrust_as_table_1(
        nmpcs: dict[str, NmpcController], name: str) -> None:
    """Table 1: ``|phi_dot| <= roll_rate_max``, ``|theta_dot| <= pitch_rate_max`` and
    ``T <= -0.4 M g`` (M, g the file's; ``ControlConstraints.for_vehicle`` scales it) or the
    file's ``thrust_max``. Exact to 1e-12: a product of three numbers."""
    ocp, expected = nmpcs[name].ocp, IMPLIED[name]
    np.testing.assert_allclose(
        ocp.u_ub, [expected.roll_rate_max, expected.pitch_rate_max, expected.thrust_weakest],
        rtol=REL, atol=0.0)
    np.testing.assert_allclose(ocp.u_lb[[PHI_DOT, THETA_DOT]],
                               [-expected.roll_rate_max, -expected.pitch_rate_max],
                               rtol=REL, atol=0.0)


@pytest.mark.parametrize("name", NAMES)
def test_the_strongest_planned_thrust_is_the_reserve_bound_within_table_1(
        nmpcs: dict[str, NmpcController], name: str) -> None:
    """docs/nmpc.md: the plan's strongest thrust is ``-(4 b w_max^2 - 2 tau / d)`` (roll and
    pitch keep ``torque_reserve`` tau with the thrust kept, "+" layout), but the reserve may
    take at most ``reserve_share`` of the margin between hover ``-(M + m) g`` and full thrust,
    and Table 1's ``-1.6 M g`` is never exceeded. Tolerance 1e-12 relative: the code finds the
    reserve's thrust by 60 bisections of a 31 N bracket (2.7e-17 N)."""
    assert nmpcs[name].ocp.u_lb[THRUST] == pytest.approx(IMPLIED[name].thrust_strongest,
                                                         rel=REL)


@pytest.mark.parametrize("name", NAMES)
def test_the_sphere_surface_rows_are_table_1s_ratio_on_this_cable(
        nmpcs: dict[str, NmpcController], name: str) -> None:
    """Table 1's ``|r| / sqrt(l^2 - s^2) <= c`` and ``|s| / sqrt(l^2 - r^2) <= c``, written
    without roots as ``r^2 + c^2 s^2 <= c^2 l^2`` and ``s^2 + c^2 r^2 <= c^2 l^2``
    (docs/model.md#table-1-constraints), l the file's cable: the limit, the rows' values
    and gradients at offsets of both signs, and points just inside and outside the paper's
    ratio, which the rows must classify as the ratio does. 1e-12: a few products."""
    ocp, expected = nmpcs[name].ocp, IMPLIED[name]
    c, l = expected.swing_ratio, expected.cable_length
    assert ocp.swing_limit == pytest.approx(c * c * l * l, rel=REL)
    r = np.array([0.31, -0.2, 0.05, -0.47]) * l
    s = np.array([-0.12, 0.4, -0.33, -0.05]) * l
    g, G = ocp.swing(r, s)
    np.testing.assert_allclose(g, np.stack([r * r + c * c * s * s, s * s + c * c * r * r], 1),
                               rtol=REL, atol=0.0)
    np.testing.assert_allclose(G[:, 0], np.stack([2 * r, 2 * c * c * s], 1), rtol=REL, atol=0)
    np.testing.assert_allclose(G[:, 1], np.stack([2 * c * c * r, 2 * s], 1), rtol=REL, atol=0)
    # On the paper's ratio boundary |r| = c sqrt(l^2 - s^2) (and the same for s), 0.1 % in
    # and out: the row is inside its limit exactly when the paper's ratio is below c.
    other = np.array([0.0, 0.2, -0.35]) * l
    for scale in (0.999, 1.001):
        edge = scale * c * np.sqrt(l * l - other**2)
        for row, (rr, ss) in ((0, (edge, other)), (1, (other, edge))):
            values, _ = ocp.swing(rr, ss)
            assert np.all((values[:, row] <= ocp.swing_limit) == (scale < 1.0)), (row, scale)


@pytest.mark.parametrize("name", ["reserve", "table1"])
def test_the_solvers_check_a_plan_against_the_same_bounds(
        nmpcs: dict[str, NmpcController], name: str) -> None:
    """``SlungLoadOcp.violations`` (what decides whether a limited solve is flown) measures
    each bound's excess exactly: a plan at every bound has none; one component pushed past
    one bound by 0.01 (or the sphere row by 0.01 m^2) shows 0.01 in that group only; node 0,
    measured and not chosen, is never a violation. 1e-12: one subtraction. (The two files
    with c < 1: on the default's c = 1 the sphere row's limit is the quad's plane, where the
    defects that ``violations`` also reports are not defined.)"""
    ocp, expected = nmpcs[name].ocp, IMPLIED[name]
    N = ocp.N
    X = np.zeros((N + 1, NX))
    X[1:, PHI], X[1:, THETA] = expected.roll_max, -expected.pitch_max
    X[1:, R] = expected.swing_ratio * expected.cable_length  # row 0 at its limit, s = 0
    U = np.tile([-expected.roll_rate_max, expected.pitch_rate_max, expected.thrust_strongest],
                (N, 1))
    U[::2] = [expected.roll_rate_max, -expected.pitch_rate_max, expected.thrust_weakest]
    x0 = X[0].copy()
    base = ocp.violations(X, U, x0)
    base.pop("defects")  # not a flyable plan: only the bounds are asked about
    assert max(base.values()) < 1e-9
    delta = 0.01
    cases: list[tuple[str, Callable[[np.ndarray, np.ndarray], None]]] = [
        ("state_bounds", lambda X, U: X.__setitem__((3, PHI), expected.roll_max + delta)),
        ("state_bounds", lambda X, U: X.__setitem__((3, PHI), -expected.roll_max - delta)),
        ("state_bounds", lambda X, U: X.__setitem__((N, THETA), expected.pitch_max + delta)),
        ("state_bounds", lambda X, U: X.__setitem__((1, THETA), -expected.pitch_max - delta)),
        ("input_bounds", lambda X, U: U.__setitem__((0, PHI_DOT),
                                                    expected.roll_rate_max + delta)),
        ("input_bounds", lambda X, U: U.__setitem__((1, PHI_DOT),
                                                    -expected.roll_rate_max - delta)),
        ("input_bounds", lambda X, U: U.__setitem__((N - 1, THETA_DOT),
                                                    expected.pitch_rate_max + delta)),
        ("input_bounds", lambda X, U: U.__setitem__((2, THETA_DOT),
                                                    -expected.pitch_rate_max - delta)),
        ("input_bounds", lambda X, U: U.__setitem__((1, THRUST),
                                                    expected.thrust_strongest - delta)),
        ("input_bounds", lambda X, U: U.__setitem__((2, THRUST),
                                                    expected.thrust_weakest + delta)),
        ("swing", lambda X, U: X.__setitem__(
            (2, R), math.sqrt(expected.swing_limit + delta))),
        ("swing", lambda X, U: (X.__setitem__((N, R), 0.0), X.__setitem__(
            (N, S), math.sqrt(expected.swing_limit + delta)))),
    ]
    for group, push in cases:
        Xp, Up = X.copy(), U.copy()
        push(Xp, Up)
        found = ocp.violations(Xp, Up, x0)
        found.pop("defects")
        assert found[group] == pytest.approx(delta, abs=REL), group
        assert all(v < 1e-9 for key, v in found.items() if key != group), (group, found)
    X0 = X.copy()
    X0[0, [PHI, THETA, R]] = 10.0 * expected.roll_max, -10.0, 0.0
    assert ocp.violations(X0, U, X0[0])["state_bounds"] == 0.0


def test_a_plan_with_the_load_at_the_quads_plane_is_outside_the_model(
        nmpcs: dict[str, NmpcController]) -> None:
    """The divergence guard (docs/nmpc.md#the-divergence-guard): a node with
    ``r^2 + s^2 >= l^2`` (the model's ``zeta`` vanishes) is outside the model's domain, the
    equality included; a node just inside is not. On the 1.25 m cable r = 0.75, s = 1 is
    exactly l^2 in binary arithmetic."""
    ocp = nmpcs["table1"].ocp
    X = np.tile(ocp.model.hover_state((0.0, 0.0, -2.0)), (ocp.N + 1, 1))
    U = np.tile(ocp.model.hover_input(), (ocp.N, 1))
    assert ocp.implausibility(X, U) is None
    X[4, R], X[4, S] = 0.75, 1.0
    assert 0.75**2 + 1.0**2 == 1.25**2
    assert "node 4" in ocp.implausibility(X, U)
    X[4, R] = 0.7499
    assert ocp.implausibility(X, U) is None


def test_an_adapted_load_moves_the_sphere_and_the_thrust_bound_with_it(
        scenarios: dict[str, Scenario]) -> None:
    """An adaptive NMPC re-pointed at an identified load (docs/estimation.md#adaptive-control)
    plans the sphere on the new cable and the thrust bound of the new hover; the rest of
    Table 1 is unchanged, and the adopted load's bounds come back with it. The new load is
    docs/nmpc.md's 2 kg example on the X-4: hover 58.9 N, bound 60.9 N (the floor: 0.3 N m
    reserve), on a 1.2 m cable."""
    scenario = scenarios["default"]
    nmpc = NmpcController(scenario.vehicle, scenario.load, scenario.environment, scenario.nmpc,
                          scenario.weights, scenario.constraints,
                          adaptation=AdaptationRule(period=0.0, tolerance=0.0))
    ocp, before = nmpc.ocp, IMPLIED["default"]
    nmpc._use_load(2.0, 1.2)
    after = implied(M=4.0, m=2.0, l=1.2, g=9.81)
    assert after.regime == "floor"
    assert (6.0 * 9.81, after.thrust_strongest) == pytest.approx((58.9, -60.9), abs=0.05)
    full = full_thrust(0.0048, 1.184, 0.165, 1090.0)
    assert (full + after.thrust_strongest) * 0.315 / 2.0 == pytest.approx(0.3, abs=0.05)
    assert ocp.swing_limit == pytest.approx(after.swing_limit, rel=REL)
    np.testing.assert_allclose(ocp.u_lb, [-math.pi, -math.pi, after.thrust_strongest],
                               rtol=REL, atol=0.0)
    np.testing.assert_allclose(ocp.u_ub, [math.pi, math.pi, before.thrust_weakest],
                               rtol=REL, atol=0.0)
    assert ocp.x_ub[PHI] == ocp.x_ub[THETA] == math.pi / 2
    nmpc._use_load(1.5, 1.5)
    assert ocp.swing_limit == pytest.approx(before.swing_limit, rel=REL)
    assert ocp.u_lb[THRUST] == pytest.approx(before.thrust_strongest, rel=REL)


# --- Flights against the bounds -----------------------------------------------------------------
#: Angle and input bounds in flight [rad, rad/s, N]: the QP meets its box and linear rows to
#: its 1e-10 tolerance (the condensed QP's interior point, ``CondensedQp.tol``) and accepts a
#: box step 1e-9 outside a general row (``_rows_satisfied``); the angles are exactly linear in
#: the rates (``phi_dot`` is an input), so neither the RTI's linearisation nor the plant's
#: motion between nodes (a convex combination of two nodes) adds to it.
LINEAR_TOL = 1e-8
#: The sphere rows on the plans' nodes [fraction of c^2 l^2]: one RTI step meets them only
#: linearised, and the rows are convex, so the plan exceeds them by the step's
#: ``dr^2 + c^2 ds^2`` (1 % of the 0.25 m^2 limit is a step of 5 cm; measured 0.6 %).
SWING_PLAN_TOL = 0.01
#: The same on the plant, sampled every 0.01 s between the 0.1 s nodes: a swing peaking
#: between nodes overshoots them by about ``w^2 A h^2 / 8`` (w = 3.3 rad/s, A = 0.5 m,
#: h = 0.1 s: 7 mm, 2.8 % of the limit in ``r^2``); measured 0.4 %.
SWING_PLANT_TOL = 0.02


@dataclass(frozen=True)
class Flight:
    """One recorded flight: plant states (n, 12), applied commands (n, 3), the plans' nodes
    (n, N+1, 12) as the NMPC published them, and its status per sample."""

    X: np.ndarray
    U: np.ndarray
    plans: np.ndarray
    status: np.ndarray


def fly(scenario: Scenario, x0: np.ndarray, target: tuple[float, float, float],
        duration: float) -> Flight:
    """The scenario's NMPC on the prediction plant from ``x0`` to hover at ``target``."""
    nmpc = build_controller("nmpc", scenario)
    reference = ConstantReference(nmpc.model.hover_state(target))
    loop = build_prediction_loop(scenario.vehicle, scenario.load, scenario.environment, nmpc,
                                 reference, x0, log_period=0.01,
                                 controller_logs=("status", "predicted_states"))
    result: SimulationResult = loop.simulate(duration)
    plans = result["predicted_states"].reshape(len(result.time), -1, NX)
    return Flight(result["state"], result["u"], plans, result["status"][:, 0])


def hover_at(scenario: Scenario, altitude: float) -> np.ndarray:
    """At rest at ``altitude`` [m] above the origin, the load straight below."""
    x0 = scenario.initial_state()
    x0[[R, S]] = 0.0
    x0[Z] = -altitude
    return x0


def hover_at_model(nmpc: NmpcController, altitude: float) -> np.ndarray:
    """The same from the NMPC's prediction model."""
    return nmpc.model.hover_state((0.0, 0.0, -altitude))


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_long_diagonal_step_flies_at_the_tilt_and_rate_bounds(
        scenarios: dict[str, Scenario], sign: float) -> None:
    """A 28 m diagonal step (``reserve``: roll 0.3, pitch 0.25 rad, rates 1.2, 0.9 rad/s):
    the plan tilts as far as Table 1 lets it on both axes, at the rate bounds. The plant's
    roll and pitch and every planned node stay within the bounds (LINEAR_TOL) and reach them
    (to 1e-6), the applied rates likewise, and so do the plans' own rates: the angle rows
    of the plan are exactly ``phi_{k+1} = phi_k + h phi_dot_k`` (the block clips the command
    it applies to the bounds, so only the plan shows a QP that let its inputs out); both signs
    of each bound, one per direction."""
    scenario, expected = scenarios["reserve"], IMPLIED["reserve"]
    flight = fly(scenario, hover_at(scenario, 2.0), (20.0 * sign, 20.0 * sign, -2.0), 2.5)
    assert np.all(flight.status == 0)
    for index, bound, direction in ((PHI, expected.roll_max, sign),
                                    (THETA, expected.pitch_max, -sign)):
        for values in (flight.X[:, index], flight.plans[:, :, index].ravel()):
            assert np.max(np.abs(values)) <= bound + LINEAR_TOL
            assert np.max(direction * values) >= bound - 1e-6
    for index, bound, direction in ((PHI_DOT, expected.roll_rate_max, sign),
                                    (THETA_DOT, expected.pitch_rate_max, -sign)):
        angle = PHI if index == PHI_DOT else THETA
        planned = np.diff(flight.plans[:, :, angle], axis=1) / scenario.nmpc.step
        for rates in (flight.U[:, index], planned.ravel()):
            assert np.max(np.abs(rates)) <= bound + LINEAR_TOL
            assert np.max(direction * rates) >= bound - 1e-6


@pytest.mark.parametrize("name", NAMES)
def test_a_10_m_climb_flies_at_the_planned_thrust_bound(
        scenarios: dict[str, Scenario], name: str) -> None:
    """Climbing 10 m, the NMPC commands the strongest thrust its plan may use (each scenario's
    branch: floor, reserve, Table 1) and not a newton more. The thrust is an input, boxed in
    the QP: equal to the bound to LINEAR_TOL."""
    scenario, expected = scenarios[name], IMPLIED[name]
    flight = fly(scenario, hover_at(scenario, 2.0), (0.0, 0.0, -12.0), 1.0)
    assert np.all(flight.status == 0)
    assert np.min(flight.U[:, THRUST]) == pytest.approx(expected.thrust_strongest,
                                                        abs=LINEAR_TOL)


@pytest.mark.parametrize("name", NAMES)
def test_a_10_m_descent_flies_at_the_weakest_thrust_bound(
        scenarios: dict[str, Scenario], name: str) -> None:
    """Descending 10 m, the NMPC commands Table 1's weakest thrust (-0.4 M g, or the file's)
    and no weaker: equal to the bound to LINEAR_TOL."""
    scenario, expected = scenarios[name], IMPLIED[name]
    flight = fly(scenario, hover_at(scenario, 12.0), (0.0, 0.0, -2.0), 1.0)
    assert np.all(flight.status == 0)
    assert np.max(flight.U[:, THRUST]) == pytest.approx(expected.thrust_weakest,
                                                        abs=LINEAR_TOL)


@pytest.mark.parametrize("axis", [R, S])
def test_a_load_swinging_out_is_held_inside_the_sphere_surface(
        scenarios: dict[str, Scenario], axis: int) -> None:
    """``table1``: c = 0.4 on 1.25 m, so |r| (or |s|) <= 0.5 m. The load starts at 0.3 m
    swinging out at 1.5 m/s, an amplitude of 0.54 m left alone: the NMPC holds it at the
    sphere surface. The row of that axis (``r^2 + c^2 s^2`` for r) stays within c^2 l^2 on
    the plans' nodes (SWING_PLAN_TOL) and the plant (SWING_PLANT_TOL) and comes within 1 %."""
    scenario, expected = scenarios["table1"], IMPLIED["table1"]
    other = S if axis == R else R
    x0 = hover_at(scenario, 2.0)
    x0[axis], x0[R_DOT if axis == R else S_DOT], x0[other] = 0.3, 1.5, -0.1
    flight = fly(scenario, x0, (0.0, 0.0, -2.0), 1.5)
    assert np.all(flight.status == 0)
    c2, limit = expected.swing_ratio**2, expected.swing_limit
    plans = flight.plans.reshape(-1, NX)
    for states, tol in ((plans, SWING_PLAN_TOL), (flight.X, SWING_PLANT_TOL)):
        row = (states[:, axis] ** 2 + c2 * states[:, other] ** 2) / limit
        assert np.max(row) <= 1.0 + tol
    assert np.max((plans[:, axis] ** 2 + c2 * plans[:, other] ** 2) / limit) >= 0.99


# --- The team OCP's bounds ----------------------------------------------------------------------
# A rigid plate on three vehicles with other vehicle, Table 1, spread and [team] numbers.
TEAM_TOML = """
name = "bounds_team"
description = "team bounds from the file"
duration = 2.0

[vehicle]
mass = 3.6

[constraints]
roll_max = 0.9
pitch_max = 0.8
roll_rate_max = 2.2
pitch_rate_max = 1.7
thrust_max = -14.0

[payload]
kind = "rigid"
mass = 2.4
inertia = [0.03, 0.03, 0.06]
shape = "triangle"
size = [0.6, 0.7, 0.03]

[[vehicles]]
attachment = [0.4, 0.0, 0.0]
cable_length = 1.0
[[vehicles]]
attachment = [-0.2, 0.34641, 0.0]
cable_length = 1.0
[[vehicles]]
attachment = [-0.2, -0.34641, 0.0]
cable_length = 1.0

[team]
cable_angle_deg = 25.0
min_vehicle_distance = 1.1
min_tension = 2.0
max_tension = 20.0
max_payload_tilt_deg = 20.0

[initial]
payload_position = [0.0, 0.0, -2.0]

[reference]
kind = "hover"
position = [0.0, 0.0, -2.0]
"""


@dataclass(frozen=True)
class TeamImplied:
    """What a team file's numbers imply for the team NMPC's bounds (docs/nmpc.md#team-nmpc)."""

    vehicle: Implied         #: each vehicle's Table 1 and planned thrust (its hover's)
    count: int               #: vehicles
    rigid: bool              #: a rigid payload (its tilt bounded) or a point
    hover: float             #: each vehicle's hover thrust |T| [N]
    tension_min: float       #: the file's t_min [N], before the 2 % margin
    tension_max: float       #: the file's t_max, or the default ceiling [N]
    min_distance: float      #: d_min [m]
    payload_tilt: float      #: [rad]


def team_implied(*, M: float, payload: float, count: int, spread_deg: float, rigid: bool,
                 g: float = 9.81, tension_min: float = 1.0, tension_max: float | None = None,
                 min_distance: float = 1.2, tilt_deg: float = 30.0, **table1: float
                 ) -> TeamImplied:
    """A symmetric team: ``count`` vehicles of mass M [kg] (the X-4's rotors) evenly round a
    payload [kg] (a point, or a plate whose attachments are symmetric about its centre), each
    cable ``spread_deg`` from the vertical. In the hover each cable holds ``m g / (N cos a)``
    and each vehicle's thrust balances its weight and its cable's pull:
    ``|T| = |M g e3 + t (cos a e3 - sin a o)| = sqrt((M g + t cos a)^2 + (t sin a)^2)``, the
    hover thrust of the floor (docs/nmpc.md: the most loaded vehicle's; all are equal here).
    The default ceiling is the tension at which a vehicle at the spread needs Table 1's
    ``1.6 M g``: ``t = -M g cos a + sqrt((1.6 M g)^2 - (M g sin a)^2)``."""
    a = math.radians(spread_deg)
    weight = M * g
    t = payload * g / (count * math.cos(a))
    hover = math.hypot(weight + t * math.cos(a), t * math.sin(a))
    # ``implied`` takes the hover as (M + m) g: pass m so that (M + m) g is this vehicle's.
    vehicle = implied(M=M, m=hover / g - M, l=1.0, g=g, **table1)
    ceiling = (-weight * math.cos(a) + math.sqrt((1.6 * weight) ** 2 - (weight * math.sin(a)) ** 2)
               if tension_max is None else tension_max)
    return TeamImplied(vehicle, count, rigid, hover, tension_min, ceiling, min_distance,
                       math.radians(tilt_deg))


TEAM_IMPLIED: dict[str, TeamImplied] = {
    "team_plate": team_implied(M=4.0, payload=1.5, count=3, spread_deg=30.0, rigid=True),
    "team_lift": team_implied(M=4.0, payload=3.0, count=2, spread_deg=30.0, rigid=False,
                              min_distance=1.0),
    "bounds_team": team_implied(M=3.6, payload=2.4, count=3, spread_deg=25.0, rigid=True,
                                tension_min=2.0, tension_max=20.0, min_distance=1.1,
                                tilt_deg=20.0, roll_max=0.9, pitch_max=0.8, roll_rate_max=2.2,
                                pitch_rate_max=1.7, thrust_max=-14.0),
}


@pytest.fixture(scope="module")
def team_ocps(tmp_path_factory: pytest.TempPathFactory) -> dict[str, TeamOcp]:
    """The registry's team NMPC's OCP for two bundled team files and one written here."""
    path = tmp_path_factory.mktemp("team_bounds") / "bounds_team.toml"
    path.write_text(TEAM_TOML)
    found = {name: load_scenario(resolve_scenario(name)) for name in ("team_plate", "team_lift")}
    found["bounds_team"] = load_scenario(path)
    assert all(isinstance(s, TeamScenario) for s in found.values())
    return {name: registry.entry("nmpc").team(s).ocp for name, s in found.items()}


def test_the_team_files_exercise_each_branch_of_the_thrust_bound() -> None:
    """The premise: team_plate's planned thrust is set by the reserve, team_lift's (54.6 N
    hover, docs) by the floor, the written file's by Table 1."""
    assert {name: implied.vehicle.regime for name, implied in TEAM_IMPLIED.items()} == {
        "team_plate": "reserve", "team_lift": "floor", "bounds_team": "table1"}
    assert TEAM_IMPLIED["team_lift"].hover == pytest.approx(54.6, abs=0.05)
    assert TEAM_IMPLIED["team_plate"].tension_max == pytest.approx(25.7, abs=0.05)


@pytest.mark.parametrize("name", list(TEAM_IMPLIED))
def test_the_team_ocp_bounds_every_vehicle_by_table_1(team_ocps: dict[str, TeamOcp],
                                                        name: str) -> None:
    """Each vehicle's roll and pitch (entries 6, 7 of its block (x, y, z, vx, vy, vz, phi,
    theta), after the payload's 6 or 12, docs/model.md#the-team-prediction-model), a rigid
    payload's roll and pitch (entries 3, 4) within ``max_payload_tilt``, nothing else; each
    vehicle's rates and thrust as one vehicle's, the planned thrust from its hover. 1e-12,
    but 1e-6 on the plate's hover thrusts, which the model solves for attachments that are
    symmetric to the file's 5 digits (0.34641 for 0.2 sqrt 3)."""
    ocp, expected = team_ocps[name], TEAM_IMPLIED[name]
    vehicle = expected.vehicle
    payload_size = 12 if expected.rigid else 6
    upper = np.full(payload_size + 8 * expected.count, np.inf)
    if expected.rigid:
        upper[3] = upper[4] = expected.payload_tilt
    for i in range(expected.count):
        upper[payload_size + 8 * i + 6] = vehicle.roll_max
        upper[payload_size + 8 * i + 7] = vehicle.pitch_max
    np.testing.assert_allclose(ocp.x_ub, upper, rtol=REL, atol=0.0)
    np.testing.assert_allclose(ocp.x_lb, -upper, rtol=REL, atol=0.0)
    np.testing.assert_allclose(ocp.u_ub, np.tile([vehicle.roll_rate_max, vehicle.pitch_rate_max,
                                                  vehicle.thrust_weakest], expected.count),
                               rtol=REL, atol=0.0)
    np.testing.assert_allclose(ocp.u_lb, np.tile([-vehicle.roll_rate_max,
                                                  -vehicle.pitch_rate_max,
                                                  vehicle.thrust_strongest], expected.count),
                               rtol=REL, atol=0.0)
    np.testing.assert_allclose(-ocp.hover_u[THRUST::3], expected.hover,
                               rtol=1e-6 if expected.rigid else REL, atol=0.0)


@pytest.mark.parametrize("name", list(TEAM_IMPLIED))
def test_the_team_ocp_plans_tensions_and_spacing_2_percent_inside_the_files(
        team_ocps: dict[str, TeamOcp], name: str) -> None:
    """docs/nmpc.md#team-nmpc: the tension and spacing bounds are planned 2 % inside the
    file's (``[t_min 1.02, t_max 0.98]``, ``d_min 1.02``), the payload's tilt as given. 1e-12."""
    bounds, expected = team_ocps[name].bounds, TEAM_IMPLIED[name]
    assert (bounds.tension_min, bounds.tension_max, bounds.min_distance,
            bounds.payload_tilt_max) == pytest.approx(
        (1.02 * expected.tension_min, 0.98 * expected.tension_max,
         1.02 * expected.min_distance, expected.payload_tilt), rel=REL)


# --- The solvers' converged plans against the bounds --------------------------------------------
#: Gauss-Newton's QPs (the condensed dense QP the RTI uses; Clarabel on the sparse QP) meet
#: boxes and linear rows to 1e-10 and the SQP stops at steps below ``tolerance`` 1e-4, so the
#: convex sphere rows are met to that step squared; Ipopt to its ``constr_viol_tol``
#: (``constraint_tolerance``, 1e-6 SI). ``(within, reached)``, relative to the bound.
Solver = DrakeNlpSolver | GaussNewtonSqp
SOLVER_TOL: dict[str, tuple[float, float]] = {"dense": (1e-9, 1e-6), "clarabel": (1e-9, 1e-6),
                                              "ipopt": (1e-6, 1e-5)}


@pytest.fixture(scope="module")
def solvers(nmpcs: dict[str, NmpcController]) -> dict[tuple[str, str], Solver]:
    """Each scenario's OCP under a converged SQP on the dense or the Clarabel QP, and Ipopt."""
    found: dict[tuple[str, str], Solver] = {}
    for name in ("reserve", "table1"):
        settings = nmpcs[name].settings
        for method in SOLVER_TOL:
            found[name, method] = make_solver(nmpcs[name].ocp, dataclasses.replace(
                settings, solver="ipopt" if method == "ipopt" else "sqp",
                qp_solver="dense" if method == "ipopt" else method))
    return found


def converged_plan(nmpc: NmpcController, solver: Solver, x0: np.ndarray,
                   target: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """The OCP's solution from x0 to hover at ``target``, from the NMPC's cold start."""
    ocp = nmpc.ocp
    reference = np.tile(nmpc.model.hover_state(target), (ocp.N + 1, 1))
    X, U = ocp.initial_guess(x0)
    result = solver.solve(x0, reference, X, U, ocp.u_ref.copy())
    assert result.status == 0, result.message
    return result.X, result.U


def pressed(values: np.ndarray, bound: float, method: str) -> None:
    """``values <= bound`` holds and is active: the largest value is the bound, to the
    solver's tolerances (SOLVER_TOL) relative to it."""
    within, reached = SOLVER_TOL[method]
    assert np.max(values) <= bound + within * abs(bound)
    assert np.max(values) >= bound - reached * abs(bound)


@pytest.mark.parametrize("method", list(SOLVER_TOL))
def test_every_solver_plans_a_step_at_the_tilt_rate_and_thrust_bounds(
        nmpcs: dict[str, NmpcController], solvers: dict[tuple[str, str], Solver],
        method: str) -> None:
    """The plans the NMPC would fly, converged, without the block's clip of the command: the
    28 m step's plan at roll, pitch and both rate bounds on nodes 1..N and its inputs; a
    10 m climb's at the strongest planned thrust, a 10 m descent's at the weakest."""
    nmpc, expected = nmpcs["reserve"], IMPLIED["reserve"]
    solver = solvers["reserve", method]
    within = SOLVER_TOL[method][0]
    X, U = converged_plan(nmpc, solver, hover_at_model(nmpc, 2.0), (20.0, 20.0, -2.0))
    for values, bound in ((X[1:, PHI], expected.roll_max), (-X[1:, THETA], expected.pitch_max),
                          (U[:, PHI_DOT], expected.roll_rate_max),
                          (-U[:, THETA_DOT], expected.pitch_rate_max)):
        pressed(values, bound, method)
        assert np.min(values) >= -bound * (1.0 + within)  # the other side: inside
    _, U = converged_plan(nmpc, solver, hover_at_model(nmpc, 2.0), (0.0, 0.0, -12.0))
    pressed(-U[:, THRUST], -expected.thrust_strongest, method)
    _, U = converged_plan(nmpc, solver, hover_at_model(nmpc, 12.0), (0.0, 0.0, -2.0))
    pressed(U[:, THRUST], expected.thrust_weakest, method)


@pytest.mark.parametrize("method", list(SOLVER_TOL))
@pytest.mark.parametrize("axis", [R, S])
def test_every_solver_plans_a_swing_on_the_sphere_surface(
        nmpcs: dict[str, NmpcController], solvers: dict[tuple[str, str], Solver],
        method: str, axis: int) -> None:
    """The swing of the flight above (``table1``: the load at 0.3 m going out at 1.5 m/s),
    converged: its row on nodes 1..N at ``c^2 l^2`` and not beyond."""
    nmpc, expected = nmpcs["table1"], IMPLIED["table1"]
    other = S if axis == R else R
    x0 = hover_at_model(nmpc, 2.0)
    x0[axis], x0[R_DOT if axis == R else S_DOT], x0[other] = 0.3, 1.5, -0.1
    X, _ = converged_plan(nmpc, solvers["table1", method], x0, (0.0, 0.0, -2.0))
    row = X[1:, axis] ** 2 + expected.swing_ratio**2 * X[1:, other] ** 2
    pressed(row, expected.swing_limit, method)
