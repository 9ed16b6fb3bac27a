"""Cooperative geometric control of a payload on N cables (docs/controllers.md#teams): the payload
wrench, the tension QP (known answers, wrench reproduction, active bounds, failures), the
block's outputs at an exact hover equilibrium, and a closed loop on the simplest team model
(point-mass vehicles with first-order attitude and thrust, rigid rods), integrated here."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator

import slung_drake.control.team as tc
from slung_drake.control.reference import team_flat_reference
from slung_drake.control.team import (
    PayloadDemand,
    TeamGains,
    TeamModel,
    closed_form_distribution,
    distribute_tensions,
    payload_wrench,
    program_distribution,
    spread_directions,
    tension_problem,
    wrench_matrix,
)
from slung_drake.params import TENSION_SOLVERS, ControlConstraints, ParameterError
from slung_drake.physics.frames import rotation_matrix
from slung_drake.systems.team_geometric import TeamGeometricController, vehicle_port

G = 9.81
E3 = np.array([0.0, 0.0, 1.0])
HOVER_REFERENCE = team_flat_reference(np.zeros((6, 3)))
#: The polished QP answer is a KKT solve on O(10 N) numbers: round-off ~1e-14. 1e-9 leaves
#: room without hiding a wrong term (an O(1) error); Clarabel's own, unpolished answer is off
#: by up to its tolerance, ~1e-8 relative, on 10-40 N forces.
EXACT = 1e-9


def _triangle() -> TeamModel:
    """A rigid triangular plate, 3 kg, cables at its corners 0.5 m out, 0.05 m above its
    CoM (z down: -0.05)."""
    corners = [(0.5 * math.cos(a), 0.5 * math.sin(a), -0.05)
               for a in (0.0, 2 * math.pi / 3, 4 * math.pi / 3)]
    return TeamModel((4.0,) * 3, (1.5,) * 3, 3.0, np.array(corners),
                     np.diag([0.19, 0.19, 0.38]))


def _box() -> TeamModel:
    """A rigid box 0.8 x 0.6 x 0.4 m, 4 kg, cables at its four top corners."""
    mass, (a, b, c) = 4.0, (0.8, 0.6, 0.4)
    corners = [(sx * a / 2, sy * b / 2, -c / 2) for sx, sy in ((1, 1), (-1, 1), (-1, -1),
                                                               (1, -1))]
    inertia = mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    return TeamModel((4.0,) * 4, (2.0,) * 4, mass, np.array(corners), inertia)


def _demand(force, moment=(0.0, 0.0, 0.0), rotation=None) -> PayloadDemand:
    rotation = np.eye(3) if rotation is None else rotation
    return PayloadDemand(np.asarray(force, float), np.asarray(moment, float), np.zeros(3),
                         np.asarray(rotation, float), np.zeros(3), np.zeros(3))


# ---------------------------------------------------------------- the payload wrench


def test_payload_wrench_position_pd_and_gravity() -> None:
    """``F = m (x_d'' - w^2 e_x - 2 zeta w e_v - g e3)``, by hand for one state."""
    model, gains = TeamModel.point(3, 4.0, 1.5, 3.0), TeamGains()
    flat = np.zeros((6, 3))
    flat[0], flat[1], flat[2] = (1.0, -2.0, -3.0), (0.5, 0.0, 0.0), (0.0, 0.2, -0.1)
    state = np.zeros(12)
    state[0:3], state[6:9] = (1.3, -2.0, -3.0), (0.5, 0.1, 0.0)
    demand = payload_wrench(model, gains, state, team_flat_reference(flat))
    # w = 1, zeta = 1: a_c = (0, 0.2, -0.1) - (0.3, 0, 0) - 2 (0, 0.1, 0)
    np.testing.assert_allclose(demand.force, 3.0 * np.array([-0.3, 0.0, -0.1 - G]),
                               rtol=0.0, atol=1e-12)
    np.testing.assert_array_equal(demand.moment, np.zeros(3))


def test_payload_attitude_pd_opposes_a_roll_error() -> None:
    """Lee's ``e_R = vee(R_d' R - R' R_d) / 2`` for ``R = Rx(phi)``, ``R_d = I`` is ``(sin
    phi, 0, 0)``; at rest ``M = -w_R^2 J e_R``: a roll to the right gives a moment to the
    left, ``-w^2 J_xx sin phi`` about x (in I, ``R M``)."""
    model, gains = _triangle(), TeamGains(attitude_frequency=1.5)
    state = np.zeros(12)
    state[3] = 0.2
    demand = payload_wrench(model, gains, state, HOVER_REFERENCE)
    expected_body = np.array([-1.5**2 * 0.19 * math.sin(0.2), 0.0, 0.0])
    np.testing.assert_allclose(demand.moment, rotation_matrix(0.2, 0.0, 0.0) @ expected_body,
                               rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(demand.attitude_error, [math.sin(0.2), 0.0, 0.0], atol=1e-15)


def test_payload_attitude_feed_forward_on_a_yaw_turn() -> None:
    """Tracking a yaw turn exactly (``R = Rz(psi_d)``, ``W = psi_d' e3``): no error, and the
    moment is the feed-forward ``J psi_d'' e3`` (``W x J W = 0`` about a principal axis)."""
    model, gains = _triangle(), TeamGains()
    state = np.zeros(12)
    state[5], state[11] = 0.7, 0.4
    reference = team_flat_reference(np.zeros((6, 3)), (0.7, 0.4, -0.3))
    demand = payload_wrench(model, gains, state, reference)
    np.testing.assert_allclose(demand.moment, [0.0, 0.0, 0.38 * -0.3], rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(demand.force, [0.0, 0.0, -3.0 * G], rtol=0.0, atol=1e-12)


# ---------------------------------------------------------------- the tension QP


@pytest.mark.parametrize("count", [2, 3, 4])
@pytest.mark.parametrize("spread_deg", [15.0, 30.0, 45.0])
def test_symmetric_hover_shares_the_weight_at_the_spread(count: int, spread_deg: float) -> None:
    """A point payload hovering: each tension ``m g / (N cos a)``, each cable along its
    nominal direction (for N = 4 the internal force the spread term leaves free is fixed by
    the equal-sharing term). Measured: ~1e-14."""
    model = TeamModel.point(count, 4.0, 1.5, 3.0)
    gains = TeamGains(spread_angle=math.radians(spread_deg))
    dist = distribute_tensions(model, gains, payload_wrench(model, gains, np.zeros(12),
                                                            HOVER_REFERENCE))
    assert dist.method == "qp" and not dist.failed
    np.testing.assert_allclose(dist.tensions, 3.0 * G / (count * math.cos(math.radians(
        spread_deg))), rtol=0.0, atol=1e-6)
    np.testing.assert_allclose(dist.directions, spread_directions(model, gains), rtol=0.0,
                               atol=1e-9)
    # the directions really are at the spread angle, evenly around the vertical
    np.testing.assert_allclose(-dist.directions[:, 2], math.cos(math.radians(spread_deg)),
                               atol=1e-9)
    np.testing.assert_allclose(dist.directions[:, :2].sum(axis=0), 0.0, atol=1e-9)


def test_rigid_symmetric_hover_shares_the_weight() -> None:
    """The triangle level at hover, cables radial: no moment needed, ``m g / (3 cos a)``."""
    model, gains = _triangle(), TeamGains()
    dist = distribute_tensions(model, gains, payload_wrench(model, gains, np.zeros(12),
                                                            HOVER_REFERENCE))
    np.testing.assert_allclose(dist.tensions, 3.0 * G / (3 * math.cos(gains.spread_angle)),
                               rtol=0.0, atol=1e-6)


def _inside(problem, forces: np.ndarray, scale: float) -> bool:
    return bool(np.all(problem.inequality @ forces.reshape(-1) <= problem.bound + EXACT * scale))


@st.composite
def _feasible_case(draw, model_factory):
    """A wrench made from cable forces strictly inside every cone and bound, at a random
    payload attitude (yaw anywhere, tilt up to 0.3 rad): the QP is feasible by
    construction."""
    model, gains = model_factory(), TeamGains()
    floats = st.floats(-1.0, 1.0, allow_nan=False)
    euler = (draw(st.floats(-0.3, 0.3)), draw(st.floats(-0.3, 0.3)),
             draw(st.floats(-math.pi, math.pi)))
    rotation = rotation_matrix(*euler)
    dirs = spread_directions(model, gains, euler[2])
    limit = math.tan(gains.cone_half_angle) * math.cos(math.pi / 8)
    forces = []
    for n in dirs:
        along = draw(st.floats(gains.tension_min + 0.5,
                               gains.tension_max * math.cos(gains.cone_half_angle) - 0.5))
        across = np.array([draw(floats), draw(floats), draw(floats)])
        across -= (across @ n) * n
        size = np.linalg.norm(across)
        share = draw(st.floats(0.0, 0.95))
        across = across / size * share * limit * along if size > 1e-6 else np.zeros(3)
        forces.append(along * n + across)
    wrench = wrench_matrix(model, rotation) @ np.concatenate(forces)
    return model, gains, euler[2], _demand(wrench[:3], wrench[3:], rotation)


@pytest.mark.parametrize("factory", [_triangle, _box], ids=["triangle", "box"])
@settings(max_examples=30, deadline=None, derandomize=True, database=None)  # repeatable
@given(data=st.data())
def test_distributed_forces_reproduce_the_wrench(factory, data) -> None:
    """Random feasible wrenches on a rigid triangle and box: ``sum f_i = F`` and ``sum (R
    a_i) x f_i = R M`` to 1e-9 (measured ~1e-14), every bound and cone face respected to
    1e-9, and the answer agrees with Drake's own (unpolished) solution to its tolerance."""
    model, gains, yaw, demand = data.draw(_feasible_case(factory))
    dist = distribute_tensions(model, gains, demand, yaw)
    # "qp" (polished) in all but ~1 in 2000 such cases, "qp-raw" (Clarabel's own answer, when
    # the polish meets an ambiguous active set) in those: both must meet the bounds below
    assert not dist.failed and dist.method in ("qp", "qp-raw")
    target = np.concatenate([demand.force, demand.moment])
    np.testing.assert_allclose(wrench_matrix(model, demand.rotation) @ dist.forces.reshape(-1),
                               target, rtol=0.0, atol=EXACT)
    problem = tension_problem(model, gains, demand, yaw)
    assert _inside(problem, dist.forces, 1.0)
    assert np.all(dist.tensions >= gains.tension_min - EXACT)
    assert np.all(dist.tensions <= gains.tension_max + EXACT)
    raw, ok = program_distribution(problem)
    assert ok
    # Clarabel stops at its gap tolerance (1e-8): on forces of up to 25 N its primal answer
    # beside a nearly active cone face was measured 1.3e-5 N from the polished one
    np.testing.assert_allclose(dist.forces, raw, rtol=0.0, atol=1e-4)


def test_program_agrees_with_the_closed_form_when_nothing_is_active() -> None:
    """Near hover no bound or face is active, so Drake's QP answer (both solvers) is the
    equality-constrained minimiser, which the KKT system gives in closed form."""
    model, gains = _box(), TeamGains()
    demand = _demand([0.4, -0.3, -4.0 * G], [0.2, -0.1, 0.05])
    problem = tension_problem(model, gains, demand)
    closed = closed_form_distribution(problem)
    assert _inside(problem, closed, 1.0)
    clarabel, ok = program_distribution(problem, "clarabel")
    assert ok
    np.testing.assert_allclose(clarabel, closed, rtol=0.0, atol=1e-6)
    osqp, ok = program_distribution(problem, "osqp")
    assert ok
    # ADMM to eps 1e-3 on ~40 N unless OSQP's own polish succeeds (measured: 6e-14)
    np.testing.assert_allclose(osqp, closed, rtol=0.0, atol=0.05)
    np.testing.assert_allclose(distribute_tensions(model, gains, demand).forces, closed,
                               rtol=0.0, atol=EXACT)


@pytest.mark.parametrize("solver", TENSION_SOLVERS)
def test_tension_floor_is_held_when_the_closed_form_breaks_it(solver: str) -> None:
    """A point payload pushed hard towards -x with a high floor (t_min = 9 N, hover share
    11.3 N): the unconstrained answer drops cable 1 (azimuth 0, +x) below the floor; the QP
    holds it at the floor exactly, still gives the wrench, and the others carry the rest
    (with either solver: the polish makes both exact)."""
    model = TeamModel.point(3, 4.0, 1.5, 3.0)
    gains = TeamGains(tension_min=9.0, solver=solver)
    demand = _demand([-2.5, 0.0, -3.0 * G])
    problem = tension_problem(model, gains, demand)
    closed = closed_form_distribution(problem)
    along_closed = np.einsum("ij,ij->i", closed, problem.directions)
    assert along_closed[0] < gains.tension_min - 0.5  # the floor really is violated
    dist = distribute_tensions(model, gains, demand)
    along = np.einsum("ij,ij->i", dist.forces, problem.directions)
    assert not dist.failed and dist.method == "qp"
    assert along[0] == pytest.approx(gains.tension_min, abs=EXACT)
    assert np.all(along >= gains.tension_min - EXACT) and np.all(dist.tensions >= 9.0 - EXACT)
    np.testing.assert_allclose(dist.forces.sum(axis=0), demand.force, rtol=0.0, atol=EXACT)
    assert _inside(problem, dist.forces, 1.0)
    raw, _ = program_distribution(problem)
    np.testing.assert_allclose(dist.forces, raw, rtol=0.0, atol=1e-5)


def test_tension_ceiling_is_held_when_the_closed_form_breaks_it() -> None:
    """The same payload pushed towards +x with a low ceiling (t_max = 12.5 N): cable 1 is
    held at ``t_max cos c`` along its direction, so ``|f_1| <= t_max``."""
    model = TeamModel.point(3, 4.0, 1.5, 3.0)
    gains = TeamGains(tension_max=12.5)
    demand = _demand([2.0, 0.0, -3.0 * G])
    problem = tension_problem(model, gains, demand)
    closed = closed_form_distribution(problem)
    assert closed[0] @ problem.directions[0] > 12.5 * math.cos(gains.cone_half_angle) + 0.2
    dist = distribute_tensions(model, gains, demand)
    assert not dist.failed
    assert dist.forces[0] @ problem.directions[0] == pytest.approx(
        12.5 * math.cos(gains.cone_half_angle), abs=EXACT)
    assert np.all(dist.tensions <= 12.5 + EXACT)
    np.testing.assert_allclose(dist.forces.sum(axis=0), demand.force, rtol=0.0, atol=EXACT)


def test_infeasible_wrench_is_counted_not_raised() -> None:
    """A ceiling of 5 N cannot hold 3 kg on three cables (29.4 N): the QP is infeasible, and
    the answer is the fallback (the closed form clamped into the bounds and cones: every
    cable still pulls up its cone) with ``failed`` set."""
    model = TeamModel.point(3, 4.0, 1.5, 3.0)
    gains = TeamGains(tension_max=5.0, tension_min=0.5)
    dist = distribute_tensions(model, gains, _demand([0.0, 0.0, -3.0 * G]))
    assert dist.failed and dist.method == "fallback"
    problem = tension_problem(model, gains, _demand([0.0, 0.0, -3.0 * G]))
    assert _inside(problem, dist.forces, 1.0)
    assert np.all(dist.tensions <= 5.0 + EXACT) and np.all(dist.tensions >= 0.5 - EXACT)


def test_solver_exception_and_nan_input_are_counted_not_raised(monkeypatch) -> None:
    """A solver that raises, and a non-finite wrench, give the fallback, never an
    exception."""
    model, gains = TeamModel.point(3, 4.0, 1.5, 3.0), TeamGains()

    class Broken:
        def Solve(self, *args):  # noqa: N802 -- Drake's name
            raise RuntimeError("solver crashed")

    monkeypatch.setattr(tc, "ClarabelSolver", Broken)
    dist = distribute_tensions(model, gains, _demand([0.0, 0.0, -3.0 * G]))
    assert dist.failed and dist.method == "fallback"
    # the fallback's closed form is the QP's answer here (nothing active): the hover share
    np.testing.assert_allclose(dist.tensions, 3.0 * G / (3 * math.cos(gains.spread_angle)),
                               atol=1e-9)
    monkeypatch.undo()
    dist = distribute_tensions(model, gains, _demand([np.nan, 0.0, -3.0 * G]))
    assert dist.failed and np.all(np.isfinite(dist.forces))


def test_tension_qp_solve_time() -> None:
    """The whole distribution (building the program, Drake's Solve with Clarabel, the
    polish) per control update. Measured 0.4-0.6 ms for N = 3..4 on one core of the
    project's machine; the bound only catches a gross regression (a 100 Hz loop has 10 ms)."""
    model, gains = _box(), TeamGains()
    demand = _demand([0.4, -0.3, -4.0 * G], [0.2, -0.1, 0.05])
    distribute_tensions(model, gains, demand)
    times = []
    for _ in range(50):
        start = time.perf_counter()
        distribute_tensions(model, gains, demand)
        times.append(time.perf_counter() - start)
    assert float(np.median(times)) < 5e-3


def test_gains_refuse_a_cone_that_reaches_the_payload_plane() -> None:
    with pytest.raises(ParameterError, match="cone_half_angle"):
        TeamGains(spread_angle=1.2, cone_half_angle=0.5)


# ---------------------------------------------------------------- the block at hover


def _hover(model: TeamModel, gains: TeamGains, offset=(0.0, 0.0, 0.0)):
    """The exact hover equilibrium, derived by hand: each cable at its spread carries ``t =
    m g / sum_i cos a``; vehicle i at ``q_i + l n_i`` holds ``F_i = -M g e3 + t n_i`` (its
    weight and the cable's pull ``-t n_i``), tilted along it: ``phi = asin(F_y / |F|)``,
    ``theta = atan2(-F_x, -F_z)`` (docs/model.md: ``F = T (cos phi sin theta, -sin phi,
    cos phi cos theta)``), ``T = -|F| = -sqrt((M g + t cos a)^2 + (t sin a)^2)``."""
    dirs = spread_directions(model, gains)
    t = model.payload_mass * G / float(-dirs[:, 2].sum())
    vehicles, thrusts = [], []
    for i, n in enumerate(dirs):
        force = -model.vehicle_masses[i] * G * E3 + t * n
        phi = math.asin(force[1] / np.linalg.norm(force))
        theta = math.atan2(-force[0], -force[2])
        state = np.zeros(12)
        state[0:3] = np.asarray(offset) + model.attachments[i] + model.cable_lengths[i] * n
        state[3:5] = phi, theta
        vehicles.append(state)
        thrusts.append(-np.linalg.norm(force))
    payload = np.zeros(12)
    payload[0:3] = offset
    return payload, vehicles, np.array(thrusts), t


@pytest.mark.parametrize("factory", [lambda: TeamModel.point(3, 4.0, 1.5, 3.0), _triangle,
                                     _box], ids=["point3", "triangle", "box"])
def test_block_at_an_exact_hover_equilibrium(factory) -> None:
    """At the equilibrium each vehicle gets the thrust that holds it and zero rates, the
    tension set points are the shares, no QP failed; and the ports are named and sized as
    documented."""
    model, gains = factory(), TeamGains()
    block = TeamGeometricController(model, ControlConstraints(), gains)
    n = model.count
    assert [block.get_input_port(k).get_name() for k in range(block.num_input_ports())] == (
        ["payload_state"] + [f"vehicle{i}_plant_state" for i in range(1, n + 1)]
        + ["flat_reference"])
    assert [block.get_input_port(k).size() for k in range(block.num_input_ports())] == (
        [12] * (n + 1) + [21])
    assert [block.get_output_port(k).get_name() for k in range(block.num_output_ports())] == (
        [f"vehicle{i}_u" for i in range(1, n + 1)]
        + ["tension_setpoints", "failures", "solve_time"])
    assert [block.get_output_port(k).size() for k in range(block.num_output_ports())] == (
        [3] * n + [n, 1, 1])
    payload, vehicles, thrusts, t = _hover(model, gains, np.array([1.0, -2.0, -5.0]))
    reference = np.zeros((6, 3))
    reference[0] = (1.0, -2.0, -5.0)
    context = block.CreateDefaultContext()
    block.GetInputPort("payload_state").FixValue(context, payload)
    block.GetInputPort("flat_reference").FixValue(context, team_flat_reference(reference))
    for i, state in enumerate(vehicles):
        block.GetInputPort(vehicle_port(i + 1, "plant_state")).FixValue(context, state)
    simulator = Simulator(block, context)
    simulator.AdvanceTo(2.5 * gains.control_period)  # three updates
    for i in range(n):
        u = block.GetOutputPort(vehicle_port(i + 1, "u")).Eval(context)
        np.testing.assert_allclose(u[:2], 0.0, rtol=0.0, atol=1e-9)
        assert u[2] == pytest.approx(thrusts[i], abs=1e-9)
    np.testing.assert_allclose(block.GetOutputPort("tension_setpoints").Eval(context), t,
                               rtol=0.0, atol=1e-9)
    assert block.GetOutputPort("failures").Eval(context)[0] == 0.0


def test_block_docstring_lists_the_ports_for_three_vehicles() -> None:
    """The class docstring's ``.. pydrake_system::`` block (read as tests/test_block_docs.py
    reads every block's) is the N = 3 block's port list."""
    from test_block_docs import documented_ports

    block = TeamGeometricController(TeamModel.point(3, 4.0, 1.5, 3.0), ControlConstraints())
    documented = documented_ports(TeamGeometricController.__doc__)
    assert documented["name"] == "TeamGeometricController"
    assert documented["input_ports"] == [block.get_input_port(k).get_name()
                                         for k in range(block.num_input_ports())]
    assert documented["output_ports"] == [block.get_output_port(k).get_name()
                                          for k in range(block.num_output_ports())]


def test_block_counts_failed_updates() -> None:
    """Every update of an infeasible team (ceiling below the share) adds one failure."""
    model = TeamModel.point(3, 4.0, 1.5, 3.0)
    gains = TeamGains(tension_max=5.0, tension_min=0.5)
    block = TeamGeometricController(model, ControlConstraints(), gains)
    payload, vehicles, _, _ = _hover(model, TeamGains())
    context = block.CreateDefaultContext()
    block.GetInputPort("payload_state").FixValue(context, payload)
    block.GetInputPort("flat_reference").FixValue(context, HOVER_REFERENCE)
    for i, state in enumerate(vehicles):
        block.GetInputPort(vehicle_port(i + 1, "plant_state")).FixValue(context, state)
    Simulator(block, context).AdvanceTo(4.5 * gains.control_period)  # t = 0, .01, .., .04
    assert block.GetOutputPort("failures").Eval(context)[0] == 5.0
    assert np.all(block.GetOutputPort("tension_setpoints").Eval(context) <= 5.0 + EXACT)


# ---------------------------------------------------------------- closed loop


#: The simplest team model's attitude loop (docs/attitude_loop.md: w_n = 20 rad/s, damping
#: 0.8) and thrust lag [s]; the rods' constraint stabilisation rate [1/s].
ATTITUDE_FREQUENCY, ATTITUDE_DAMPING, THRUST_LAG, ROD_STIFFNESS = 20.0, 0.8, 0.05, 20.0


class _Team:
    """The simplest team model, written here: point-mass vehicles whose roll and pitch follow
    the attitude loop's law (``phi'' = w^2 (phi_s - phi) + 2 zeta w (phi_dot_c - phi')``,
    the set point ``phi_s`` integrating the rate command, as AttitudeController does per
    axis) and whose thrust follows its command through a first-order lag; the force ``T (cos
    phi sin theta, -sin phi, cos phi cos theta)`` (docs/model.md); a point payload on rigid
    rods, the rod tensions from the constraint accelerations (Baumgarte-stabilised at
    ROD_STIFFNESS). The state is a flat vector: payload position, velocity (3 + 3), vehicle
    positions, velocities (3N + 3N), set points, angles, angle rates (2N each), thrusts (N)."""

    def __init__(self, model: TeamModel) -> None:
        self.model, n = model, model.count
        self.sizes = [3, 3, 3 * n, 3 * n, 2 * n, 2 * n, 2 * n, n]
        self.edges = np.cumsum([0] + self.sizes)

    def split(self, z: np.ndarray) -> list[np.ndarray]:
        n = self.model.count
        parts = [z[a:b] for a, b in zip(self.edges[:-1], self.edges[1:])]
        return [parts[0], parts[1], parts[2].reshape(n, 3), parts[3].reshape(n, 3),
                parts[4].reshape(n, 2), parts[5].reshape(n, 2), parts[6].reshape(n, 2),
                parts[7]]

    def rates(self, z: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The state's derivative and the rod tensions for the commands ``u`` (N, 3)."""
        model = self.model
        m, g = model.payload_mass, model.gravity
        masses, lengths = np.array(model.vehicle_masses), np.array(model.cable_lengths)
        x, v, p, pv, setpoint, angles, angle_rates, thrust = self.split(z)
        force = thrust[:, None] * np.array([
            (math.cos(a) * math.sin(b), -math.sin(a), math.cos(a) * math.cos(b))
            for a, b in angles])
        d, dv = p - x, pv - v
        unit = d / np.linalg.norm(d, axis=1)[:, None]
        gap = 0.5 * (np.einsum("ij,ij->i", d, d) - lengths**2)
        gap_rate = np.einsum("ij,ij->i", d, dv)
        # d_i . (p_i'' - x'') + |d_i'|^2 = -2 b gap' - b^2 gap, p_i'' and x'' linear in t
        b = ROD_STIFFNESS
        matrix = d @ unit.T / m + np.diag(np.einsum("ij,ij->i", d, unit) / masses)
        rhs = (np.einsum("ij,ij->i", d, force) / masses + np.einsum("ij,ij->i", dv, dv)
               + 2.0 * b * gap_rate + b * b * gap)
        tension = np.linalg.solve(matrix, rhs)
        accel = g * E3 + (tension[:, None] * unit).sum(axis=0) / m
        vehicle_accel = g * E3 + (force - tension[:, None] * unit) / masses[:, None]
        command = u[:, :2]
        w, zeta = ATTITUDE_FREQUENCY, ATTITUDE_DAMPING
        angle_accel = w * w * (setpoint - angles) + 2.0 * zeta * w * (command - angle_rates)
        return np.concatenate([v, accel, pv.ravel(), vehicle_accel.ravel(), command.ravel(),
                               angle_rates.ravel(), angle_accel.ravel(),
                               (u[:, 2] - thrust) / THRUST_LAG]), tension

    def advance(self, z: np.ndarray, u: np.ndarray, duration: float, steps: int
                ) -> tuple[np.ndarray, np.ndarray]:
        """RK4 over ``duration`` in ``steps`` with ``u`` held; the last rod tensions."""
        h = duration / steps
        for _ in range(steps):
            k1, tension = self.rates(z, u)
            k2, _ = self.rates(z + 0.5 * h * k1, u)
            k3, _ = self.rates(z + 0.5 * h * k2, u)
            k4, _ = self.rates(z + h * k3, u)
            z = z + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return z, tension

    def hover(self, gains: TeamGains, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
        """The exact hover equilibrium (:func:`_hover`) as this model's state."""
        payload, vehicles, thrusts, _ = _hover(self.model, gains, offset)
        n = self.model.count
        angles = np.array([s[3:5] for s in vehicles]).ravel()
        return np.concatenate([payload[0:3], np.zeros(3),
                               np.array([s[0:3] for s in vehicles]).ravel(),
                               np.zeros(3 * n), angles, angles, np.zeros(2 * n), thrusts])

    def measured(self, z: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """The payload state (12) and each vehicle's PlantState (12) the controller reads."""
        x, v, p, pv, _, angles, _, _ = self.split(z)
        payload = np.concatenate([x, np.zeros(3), v, np.zeros(3)])
        return payload, [np.concatenate([p[i], angles[i], [0.0], pv[i], np.zeros(3)])
                         for i in range(self.model.count)]


class _RigidTeam(_Team):
    """:class:`_Team` with a rigid payload (``model.payload_inertia``): the rods join the
    vehicles to ``q_i = x + R a_i``; the payload turns by ``J W' + W x J W = sum a_i x R'
    (t_i u_i)``, ``R' = R hat(W)``. The rods' constraint accelerations are affine in the
    tensions; the matrix is built column by column from that affine map (no hand-expanded
    terms to get wrong). State: payload position, velocity, R (9, row-major), W (body), then
    the vehicles as in :class:`_Team`."""

    def __init__(self, model: TeamModel) -> None:
        super().__init__(model)
        n = model.count
        self.sizes = [3, 3, 9, 3, 3 * n, 3 * n, 2 * n, 2 * n, 2 * n, n]
        self.edges = np.cumsum([0] + self.sizes)
        self.inverse = np.linalg.inv(model.payload_inertia)

    def split(self, z: np.ndarray) -> list[np.ndarray]:
        n = self.model.count
        parts = [z[a:b] for a, b in zip(self.edges[:-1], self.edges[1:])]
        return [parts[0], parts[1], parts[2].reshape(3, 3), parts[3],
                parts[4].reshape(n, 3), parts[5].reshape(n, 3), parts[6].reshape(n, 2),
                parts[7].reshape(n, 2), parts[8].reshape(n, 2), parts[9]]

    def rates(self, z: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        model, count = self.model, self.model.count
        m, g, inertia = model.payload_mass, model.gravity, model.payload_inertia
        masses, lengths = np.array(model.vehicle_masses), np.array(model.cable_lengths)
        attach = model.attachments
        x, v, rot, omega, p, pv, setpoint, angles, angle_rates, thrust = self.split(z)
        force = thrust[:, None] * np.array([
            (math.cos(a) * math.sin(b), -math.sin(a), math.cos(a) * math.cos(b))
            for a, b in angles])
        q = x + attach @ rot.T
        q_dot = v + np.cross(omega, attach) @ rot.T
        d, dv = p - q, pv - q_dot
        unit = d / np.linalg.norm(d, axis=1)[:, None]

        def accelerations(tension: np.ndarray):
            accel = g * E3 + (tension[:, None] * unit).sum(axis=0) / m
            torque = np.cross(attach, (tension[:, None] * unit) @ rot).sum(axis=0)
            omega_dot = self.inverse @ (torque - np.cross(omega, inertia @ omega))
            q_ddot = accel + (np.cross(omega_dot, attach)
                              + np.cross(omega, np.cross(omega, attach))) @ rot.T
            vehicle = g * E3 + (force - tension[:, None] * unit) / masses[:, None]
            return accel, omega_dot, vehicle, q_ddot

        b = ROD_STIFFNESS
        gap = 0.5 * (np.einsum("ij,ij->i", d, d) - lengths**2)
        stabilise = np.einsum("ij,ij->i", dv, dv) + 2.0 * b * np.einsum("ij,ij->i", d, dv) + (
            b * b * gap)

        def residual(tension: np.ndarray) -> np.ndarray:
            _, _, vehicle, q_ddot = accelerations(tension)
            return np.einsum("ij,ij->i", d, vehicle - q_ddot) + stabilise

        base = residual(np.zeros(count))
        matrix = np.column_stack([residual(e) - base for e in np.eye(count)])  # affine map
        tension = np.linalg.solve(matrix, -base)
        accel, omega_dot, vehicle_accel, _ = accelerations(tension)
        command = u[:, :2]
        w, zeta = ATTITUDE_FREQUENCY, ATTITUDE_DAMPING
        angle_accel = w * w * (setpoint - angles) + 2.0 * zeta * w * (command - angle_rates)
        skew = np.array([[0.0, -omega[2], omega[1]], [omega[2], 0.0, -omega[0]],
                         [-omega[1], omega[0], 0.0]])
        return np.concatenate([v, accel, (rot @ skew).ravel(), omega_dot, pv.ravel(),
                               vehicle_accel.ravel(), command.ravel(), angle_rates.ravel(),
                               angle_accel.ravel(), (u[:, 2] - thrust) / THRUST_LAG]), tension

    def start(self, gains: TeamGains, offset, euler) -> np.ndarray:
        """The payload at ``offset`` turned by ``euler`` (ZYX), at rest, each vehicle on its
        rod at the spread (turned by the yaw) holding the hover share."""
        rot = rotation_matrix(*euler)
        _, vehicles, thrusts, _ = _hover(self.model, gains)
        n, lengths = self.model.count, np.array(self.model.cable_lengths)
        dirs = spread_directions(self.model, gains, euler[2])
        p = np.asarray(offset) + self.model.attachments @ rot.T + lengths[:, None] * dirs
        angles = np.array([s[3:5] for s in vehicles]).ravel()
        return np.concatenate([offset, np.zeros(3), rot.ravel(), np.zeros(3), p.ravel(),
                               np.zeros(3 * n), angles, angles, np.zeros(2 * n), thrusts])

    def measured(self, z: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        x, v, rot, omega, p, pv, _, angles, _, _ = self.split(z)
        euler = (math.atan2(rot[2, 1], rot[2, 2]), -math.asin(rot[2, 0]),
                 math.atan2(rot[1, 0], rot[0, 0]))
        payload = np.concatenate([x, euler, v, omega])
        return payload, [np.concatenate([p[i], angles[i], [0.0], pv[i], np.zeros(3)])
                         for i in range(self.model.count)]


def _fly(model: TeamModel, gains: TeamGains, offset: np.ndarray, duration: float,
         substeps: int = 5, euler=None, reference=HOVER_REFERENCE):
    """The block in the loop with :class:`_Team` (:class:`_RigidTeam` for a rigid payload,
    started turned by ``euler``), at its period, its outputs held (RK4, ``substeps`` per
    period), from the hover equilibrium around the reference shifted by ``offset``: per
    update (time, payload state (12), vehicle positions, rod tensions, commands), and the
    block's failure count."""
    if model.rigid:
        team = _RigidTeam(model)
        z = team.start(gains, np.asarray(offset, float), (0.0, 0.0, 0.0) if euler is None
                       else euler)
    else:
        team = _Team(model)
        z = team.hover(gains, offset)
    block = TeamGeometricController(model, ControlConstraints(), gains)
    context = block.CreateDefaultContext()
    block.GetInputPort("flat_reference").FixValue(context, reference)
    simulator = Simulator(block, context)
    history = []
    for k in range(int(round(duration / gains.control_period))):
        payload, vehicles = team.measured(z)
        block.GetInputPort("payload_state").FixValue(context, payload)
        for i, state in enumerate(vehicles):
            block.GetInputPort(vehicle_port(i + 1, "plant_state")).FixValue(context, state)
        simulator.AdvanceTo((k + 1) * gains.control_period)  # the update at k T, held
        u = np.array([block.GetOutputPort(vehicle_port(i + 1, "u")).Eval(context)
                      for i in range(model.count)])
        z, tension = team.advance(z, u, gains.control_period, substeps)
        payload, vehicles = team.measured(z)
        history.append(((k + 1) * gains.control_period, payload,
                        np.array([s[0:3] for s in vehicles]), tension, u))
    return history, block.GetOutputPort("failures").Eval(context)[0]


def _sampled_poles(model: TeamModel, gains: TeamGains) -> np.ndarray:
    """The poles [1/s] of the sampled closed loop (the law of the block, :mod:`team_control`,
    at its period with :class:`_Team`, or :class:`_RigidTeam` for a rigid payload)
    linearised at hover: the eigenvalues ``z`` of the one-period map's Jacobian (central
    differences, step 1e-6), as ``log(z) / T``. The map's state is the model's and the
    desired angles of the last update (the rate feed-forward's memory). Dropped: exactly
    dead-beat directions (``z = 0``) and, for a rigid payload, the six neutral directions
    (``s = 0``) of the nine entries of R that leave SO(3)."""
    n, constraints, reference = model.count, ControlConstraints(), HOVER_REFERENCE
    if model.rigid:
        team = _RigidTeam(model)
        z0 = team.start(gains, np.zeros(3), (0.0, 0.0, 0.0))
        angles0 = team.split(z0)[7]
    else:
        team = _Team(model)
        z0 = team.hover(gains)
        angles0 = team.split(z0)[5]

    def one_period(y: np.ndarray) -> np.ndarray:
        z, last = y[:-2 * n], y[-2 * n:].reshape(n, 2)
        payload, vehicles = team.measured(z)
        demand = payload_wrench(model, gains, payload, reference)
        dist = distribute_tensions(model, gains, demand, payload[5] if model.rigid else 0.0)
        u, angles = np.empty((n, 3)), np.empty((n, 2))
        for i in range(n):
            force, _ = tc.vehicle_force(model, gains, i, payload, vehicles[i], dist.forces[i],
                                        demand)
            u[i], angles[i] = tc.vehicle_command(gains, constraints, vehicles[i], force,
                                                 last[i])
        z, _ = team.advance(z, u, gains.control_period, 5)
        return np.concatenate([z, angles.ravel()])

    y0 = np.concatenate([z0, angles0.ravel()])
    assert np.abs(one_period(y0) - y0).max() < 1e-9  # an equilibrium of the sampled loop
    h = 1e-6
    jacobian = np.column_stack([(one_period(y0 + h * e) - one_period(y0 - h * e)) / (2 * h)
                                for e in np.eye(y0.size)])
    eig = np.linalg.eigvals(jacobian)
    poles = np.log(eig[np.abs(eig) > 1e-9].astype(complex)) / gains.control_period
    return poles[np.abs(poles) > 1e-3] if model.rigid else poles


@pytest.mark.parametrize(("factory", "slowest", "outer", "attitude"), [
    (lambda: TeamModel.point(3, 4.0, 1.5, 3.0), 0.825, 0.785, 0.457),
    (_triangle, 0.617, 0.334, 0.447),
], ids=["point3", "triangle"])
def test_gains_analysis_of_the_sampled_closed_loop(factory, slowest, outer, attitude) -> None:
    """The gains' analysis (docs/controllers.md#team-gains) on the simplest team model: every
    pole stable; for the point payload the slowest decay is the payload loop's (critically
    damped 1 rad/s, split by the vehicles' lag to 0.82 /s), the least damping of the outer
    loops (|s| < 10 rad/s) 0.79 and of the attitude-coupled modes (10..40 rad/s) 0.46; the
    rigid triangle's slowest is its roll/pitch mode (0.62 /s), least dampings 0.33 / 0.45
    (docs/controllers.md#team-gains). Measured numbers to 0.01: a change of the law or of a gain
    by ~10 % moves them more."""
    model, gains = factory(), TeamGains()
    poles = _sampled_poles(model, gains)
    assert poles.real.max() < 0.0
    outer_poles = poles[np.abs(poles) < 10.0]
    inner_poles = poles[(np.abs(poles) >= 10.0) & (np.abs(poles) < 40.0)]
    assert -poles.real.max() == pytest.approx(slowest, abs=0.01)
    assert (-outer_poles.real / np.abs(outer_poles)).min() == pytest.approx(outer, abs=0.01)
    assert (-inner_poles.real / np.abs(inner_poles)).min() == pytest.approx(attitude, abs=0.01)


def _convergence_misses(model: TeamModel, gains: TeamGains, history, failures,
                        offset: np.ndarray) -> list[str]:
    """Which of the closed-loop bounds (test_closed_loop_payload_offset_converges) a flight
    misses."""
    times = np.array([h[0] for h in history])
    error = np.array([np.linalg.norm(h[1][0:3]) for h in history])
    along = np.array([h[1][0:3] @ offset / np.linalg.norm(offset) for h in history])
    rods = np.array([h[3] for h in history])
    final = history[-1]
    spread = final[1][0:3] + np.array(model.cable_lengths)[:, None] * spread_directions(
        model, gains)
    checks = {
        "no QP failure": failures == 0,
        "error < 0.03 m at 5 s": error[np.searchsorted(times, 5.0)] < 0.03,
        "error < 0.012 m at 7 s": error[-1] < 0.012,
        "overshoot < 5 %": along.min() > -0.05 * np.linalg.norm(offset),
        "rods taut inside the bounds": (rods.min() > gains.tension_min
                                        and rods.max() < gains.tension_max),
        "vehicles back at the spread": np.abs(final[2] - spread).max() < 0.02,
        "thrust lifts": max(h[4][:, 2].max() for h in history) < 0.0,
    }
    return [name for name, ok in checks.items() if not ok]


@pytest.mark.parametrize("offset", [(0.3, 0.0, 0.0), (0.0, -0.3, 0.0), (0.0, 0.0, 0.3)],
                         ids=["x", "y", "z-down"])
def test_closed_loop_payload_offset_converges(offset) -> None:
    """Three vehicles, 3 kg point payload, 1.5 m rods, the payload 0.3 m off its reference:
    it converges like the payload loop's critically damped 1 rad/s (``e(t) = e0 (1 + t)
    e^-t``: 0.027 m at 4 s, 0.012 m at 5 s) slowed horizontally by the vehicles' lag;
    measured along x and y: 0.035 m at 4 s, 0.016 m at 5 s, 0.007 m at 6 s, vertically the
    ideal 0.027 / 0.012 m (through the thrust alone), no overshoot. Bounds: below 0.03 m at
    5 s and 0.012 m at 7 s, never more than 5 % past the reference, rods taut within the
    tension bounds, no QP failure, the vehicles back at their spread within 2 cm, thrust
    always lifting. test_closed_loop_bounds_can_fail shows the bounds catch a sign error
    and a payload loop half as fast."""
    model, gains = TeamModel.point(3, 4.0, 1.5, 3.0), TeamGains()
    offset = np.array(offset)
    history, failures = _fly(model, gains, offset, 7.0)
    assert _convergence_misses(model, gains, history, failures, offset) == []


@pytest.mark.parametrize("fault", ["flipped payload feedback", "half-speed payload loop"])
def test_closed_loop_bounds_can_fail(monkeypatch, fault: str) -> None:
    """The closed-loop check can fail: the payload PD's error sign flipped inside the block
    (the state mirrored about the reference before the wrench), or the payload loop at
    0.5 rad/s (``e(5 s) = 0.3 (3.5) e^-2.5 = 0.086 m``), miss its bounds."""
    import slung_drake.systems.team_geometric as block_module

    model, gains = TeamModel.point(3, 4.0, 1.5, 3.0), TeamGains()
    if fault == "flipped payload feedback":
        def flipped(model, gains, payload, reference):
            mirrored = np.array(payload, dtype=float)
            mirrored[0:3] = 2.0 * reference[0:3] - mirrored[0:3]
            mirrored[6:9] = 2.0 * reference[3:6] - mirrored[6:9]
            return payload_wrench(model, gains, mirrored, reference)

        monkeypatch.setattr(block_module, "payload_wrench", flipped)
    else:
        gains = TeamGains(payload_frequency=0.5)
    offset = np.array([0.3, 0.0, 0.0])
    history, failures = _fly(model, gains, offset, 7.0)
    assert _convergence_misses(model, gains, history, failures, offset) != []


def _rigid_misses(gains: TeamGains, history, failures) -> list[str]:
    """Which of the rigid closed-loop bounds (test_closed_loop_rigid_payload_converges) a
    flight misses."""
    final = history[-1][1]
    rods = np.array([h[3] for h in history])
    checks = {
        "no QP failure": failures == 0,
        "position error < 0.02 m": np.linalg.norm(final[0:3]) < 0.02,
        "roll and pitch < 0.03 rad": np.abs(final[3:5]).max() < 0.03,
        "yaw < 0.015 rad": abs(final[5]) < 0.015,
        "rods taut inside the bounds": (rods.min() > gains.tension_min
                                        and rods.max() < gains.tension_max),
    }
    return [name for name, ok in checks.items() if not ok]


def test_closed_loop_rigid_payload_converges() -> None:
    """The rigid triangle (cables at its corners, 1.5 m rigid rods, the vehicles of _Team)
    started 0.24 m off its reference and turned by roll 0.15, pitch -0.1, yaw 0.3 rad: after
    6 s it is back within 0.02 m, 0.03 rad in roll and pitch, 0.015 rad in yaw. Measured:
    0.009 m, roll 0.009, pitch 0.008, yaw 0.007 rad (ideal critically damped yaw at 1 rad/s:
    0.005); roll and pitch are the slow ones (the 0.39 /s mode of docs/controllers.md#team-gains's
    rigid-payload analysis), rods 10.5-12.9 N."""
    model, gains = _triangle(), TeamGains()
    history, failures = _fly(model, gains, np.array([0.2, -0.1, 0.1]), 6.0,
                             euler=(0.15, -0.1, 0.3))
    assert _rigid_misses(gains, history, failures) == []


def test_closed_loop_rigid_bounds_can_fail(monkeypatch) -> None:
    """With the payload's attitude feedback sign flipped inside the block (the moment and
    the commanded angular acceleration negated) the same start turns away: after 3 s the
    attitude is further out than it started (measured: roll -0.32, yaw -2.08 rad), where the
    right law has more than halved it (roll 0.034, yaw 0.062 rad)."""
    import slung_drake.systems.team_geometric as block_module

    def flipped(*args):
        demand = payload_wrench(*args)
        return dataclasses.replace(demand, moment=-demand.moment,
                                   angular_acceleration=-demand.angular_acceleration)

    monkeypatch.setattr(block_module, "payload_wrench", flipped)
    model, gains = _triangle(), TeamGains()
    history, _ = _fly(model, gains, np.array([0.2, -0.1, 0.1]), 3.0, euler=(0.15, -0.1, 0.3))
    roll, _, yaw = history[-1][1][3:6]
    assert abs(roll) > 0.15 or abs(yaw) > 0.3


def test_a_bar_drops_the_twist_its_two_cables_cannot_give() -> None:
    """Two attachments on a line through the centre (a bar along x) cannot twist it about
    that line: the moment's x part is unreachable. The QP meets the reachable part of the
    wrench (the force, the y and z moments) to 1e-9 and does not fail, instead of being
    infeasible at every update."""
    bar = TeamModel((4.0,) * 2, (1.0, 1.2), 1.0, np.array([[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]]),
                    np.diag([0.01, 0.1, 0.1]))
    gains = TeamGains()
    moment = np.array([0.3, 0.2, -0.1])
    dist = distribute_tensions(bar, gains, _demand([0.2, 0.0, -1.0 * G], moment))
    assert not dist.failed
    wrench = wrench_matrix(bar, np.eye(3)) @ dist.forces.reshape(-1)
    np.testing.assert_allclose(wrench[:3], [0.2, 0.0, -1.0 * G], atol=EXACT)
    np.testing.assert_allclose(wrench[4:], moment[1:], atol=EXACT)
    assert abs(wrench[3]) < EXACT  # the twist about the bar: none, whatever was asked
