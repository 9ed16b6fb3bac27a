"""The team NMPC: its OCP (cost, linearised rows), its solvers (RTI / SQP on the Riccati QP,
Ipopt on the MathematicalProgram) agreeing on one optimum, its block's failure handling, and
the registry and file plumbing (docs/nmpc.md#team-nmpc)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from team_plant import team_block_context

from slung_drake import controllers
from slung_drake.control.nmpc.result import STATUS_OK
from slung_drake.control.nmpc.team_nlp import TeamDrakeNlp
from slung_drake.control.nmpc.team_ocp import TeamOcp, TeamOcpBounds
from slung_drake.control.nmpc.team_sqp import TeamGaussNewton
from slung_drake.control.reference import team_flat_reference
from slung_drake.params import (
    ControlConstraints,
    EnvironmentParams,
    NmpcSettings,
    PayloadParams,
    TeamMember,
    VehicleParams,
)
from slung_drake.params.team import TEAM_NMPC_DEFAULTS, TeamWeights
from slung_drake.physics.team_kernels import TeamKernels
from slung_drake.physics.team_model import TeamPredictionModel
from slung_drake.scenario import ScenarioError, read_toml, resolve_scenario, scenario_from_data
from slung_drake.systems.team_nmpc import TeamNmpcController

SPREAD = math.radians(30.0)
TRIANGLE = ((0.4, 0.0, 0.0), (-0.2, 0.34641, 0.0), (-0.2, -0.34641, 0.0))
BOUNDS = TeamOcpBounds(tension_min=1.0, tension_max=25.0, min_distance=1.2,
                       payload_tilt_max=math.radians(30.0))
SETTINGS = NmpcSettings(**{**TEAM_NMPC_DEFAULTS, "horizon": 10})


def _model(n: int, rigid: bool, lengths: tuple[float, ...] | None = None
           ) -> TeamPredictionModel:
    payload = PayloadParams(kind="rigid", mass=1.4, inertia=(0.03, 0.03, 0.06),
                            shape="triangle", size=(0.6, 0.7, 0.03)) if rigid else PayloadParams(
        mass=1.4)
    # a point team on 1.5 m cables: at 30 deg the vehicles sit 0.75 m out, 1.3 m apart for
    # three (1 m cables would put them 0.87 m apart, inside the 1.2 m spacing)
    lengths = lengths or ((1.0 if rigid else 1.5),) * n
    members = [TeamMember(attachment=TRIANGLE[i] if rigid else (0.0, 0.0, 0.0),
                          cable_length=lengths[i]) for i in range(n)]
    return TeamPredictionModel.from_params(VehicleParams(), payload, members,
                                           EnvironmentParams())


def _ocp(model: TeamPredictionModel, settings: NmpcSettings = SETTINGS,
         bounds: TeamOcpBounds = BOUNDS, weights: TeamWeights | None = None) -> TeamOcp:
    constraints = ControlConstraints.for_vehicle(VehicleParams(), EnvironmentParams())
    return TeamOcp(model, TeamKernels(model), weights or TeamWeights(), constraints, bounds,
                   settings.horizon, settings.step, settings.substeps, SPREAD,
                   settings.rate_change_weight)


def _flats(ocp: TeamOcp, position=(0.0, 0.0, -2.0), velocity=(0.0, 0.0, 0.0), yaw=0.0):
    """K+1 flat references of a steady motion (position + velocity t, constant yaw)."""
    out = []
    for k in range(ocp.K + 1):
        flat = np.zeros((6, 3))
        flat[0] = np.asarray(position) + np.asarray(velocity) * k * ocp.step
        flat[1] = velocity
        out.append(team_flat_reference(flat, (yaw, 0.0, 0.0)))
    return np.array(out)


TEAMS = [(2, False), (3, True)]


@pytest.mark.parametrize("n, rigid", TEAMS)
def test_hover_on_the_reference_is_the_rti_fixed_point(n: int, rigid: bool) -> None:
    """Started at the hover with the reference there, one RTI step moves nothing (largest
    step below 1e-5 SI) and plans the hover input (1e-5 N): the hover is an equilibrium of
    the shooting intervals and the optimum of the cost. (The QP solved to 1e-10: at its
    default 1e-8, relative to data of ~100 SI, weakly determined directions move ~1e-6; the
    plate's rounded attachments leave its hover unbalanced by 4e-8 of the weight, which moves
    the optimum by ~3e-6.)"""
    ocp = _ocp(_model(n, rigid))
    Xref, Uref = ocp.reference(_flats(ocp))
    solver = TeamGaussNewton(ocp, SETTINGS, qp_tolerance=1e-10)
    result = solver.solve(Xref[0], Xref, Uref, Xref.copy(), Uref.copy(), Uref[0])
    assert result.status == STATUS_OK, result.message
    assert result.step < 1e-5
    assert np.abs(result.U - Uref).max() < 1e-5


@pytest.mark.parametrize("n, rigid", TEAMS)
def test_qp_cost_is_the_ocp_cost_and_its_rows_the_linearised_constraints(n: int,
                                                                          rigid: bool) -> None:
    """About a perturbed guess: the QP's objective at a step equals the OCP's cost at the
    stepped plan minus its cost at the guess (to 1e-9 relative without the tension-sharing
    term, whose Gauss-Newton model drops the tensions' curvature: to 1e-4 with it); its
    tension and distance rows predict the stepped plan's values to second order (steps of
    1e-5 leave residuals ~1e-8 N and m^2; 1e-4 left 1e-6)."""
    model = _model(n, rigid)
    ocp = _ocp(model)
    quadratic = _ocp(model, weights=TeamWeights(tension_share=0.0))
    rng = np.random.default_rng(4)
    Xref, Uref = ocp.reference(_flats(ocp, velocity=(0.5, 0.2, 0.0)))
    Xbar = Xref + 0.02 * rng.standard_normal(Xref.shape)
    Ubar = Uref + 0.2 * rng.standard_normal(Uref.shape)
    u_prev = Uref[0] + 0.1
    dX = 1e-5 * rng.standard_normal(Xbar.shape)
    dU = 1e-5 * rng.standard_normal(Ubar.shape)
    for problem, tolerance in ((quadratic, 1e-9), (ocp, 1e-4)):
        qp = problem.linearise(Xbar[0], Xbar, Ubar, Xref, Uref, u_prev)
        change = (problem.cost(Xbar + dX, Ubar + dU, Xref, Uref, u_prev)
                  - problem.cost(Xbar, Ubar, Xref, Uref, u_prev))
        assert qp.cost(dX, dU) == pytest.approx(change, rel=tolerance, abs=1e-12)
    t_new = ocp.dynamics.tensions(Xbar[:-1] + dX[:-1], Ubar + dU)
    rows = (np.einsum("kij,kj->ki", qp.Cx[:-1], dX[:-1])
            + np.einsum("kij,kj->ki", qp.Cu, dU))
    t_bar = ocp.bounds.tension_max - qp.d[:-1, :n]
    assert np.abs(t_bar + rows[:, :n] - t_new).max() < 1e-7
    d2_new = ocp.distances_squared(Xbar[1:] + dX[1:])
    d2_lin = (qp.d[1:, 2 * n:] + ocp.bounds.min_distance ** 2
              - np.einsum("kij,kj->ki", qp.Cx[1:, 2 * n:], dX[1:]))
    assert np.abs(d2_lin - d2_new).max() < 1e-7


def test_sqp_and_snopt_reach_the_same_optimum_with_active_tension_bounds() -> None:
    """From a swinging start (payload 0.3 m off and moving) with a tension ceiling the plan
    must lean on (6 N, planned at 5.88 N with the 2 % margin; the hover needs 5.3 N each),
    converged SQP on the Riccati QP meets every constraint to 1e-6 with a cable at its
    ceiling, and SNOPT on the
    MathematicalProgram, from the same guess, finds the same optimum: costs within 1e-6
    relative (measured 1.1e-8), first inputs within 1e-3 N (measured 9e-5). (Ipopt gets there
    too, but Drake runs it with a limited-memory Hessian: ~500 iterations, 11 s, to 2e-7.)"""
    model = _model(3, True)
    bounds = dataclasses.replace(BOUNDS, tension_max=6.0)
    sqp = dataclasses.replace(SETTINGS, solver="sqp", tolerance=1e-8, max_iterations=60)
    snopt = dataclasses.replace(SETTINGS, solver="snopt", tolerance=1e-6,
                                constraint_tolerance=1e-7, max_iterations=500,
                                time_budget=60.0)
    ocp = _ocp(model, sqp, bounds)
    Xref, Uref = ocp.reference(_flats(ocp))
    x0 = Xref[0].copy()
    x0[model.layout.payload_position] += (0.3, -0.1, 0.0)
    x0[model.layout.payload_velocity] += (0.0, 0.4, 0.0)
    X0, U0 = ocp.cold_guess(x0, Xref, Uref)
    ours = TeamGaussNewton(ocp, sqp).solve(x0, Xref, Uref, X0, U0, Uref[0])
    assert ours.status == STATUS_OK, ours.message
    assert max(ocp.violations(ours.X, ours.U, x0).values()) < 1e-6
    assert ocp.dynamics.tensions(ours.X[:-1], ours.U).max() > 6.0 * (1 - 0.02) - 1e-6
    theirs = TeamDrakeNlp(_ocp(model, snopt, bounds), snopt).solve(x0, Xref, Uref, X0, U0,
                                                                  Uref[0])
    assert theirs.status == STATUS_OK, theirs.message
    assert max(ocp.violations(theirs.X, theirs.U, x0).values()) < 1e-5
    a = ocp.cost(ours.X, ours.U, Xref, Uref, Uref[0])
    b = ocp.cost(theirs.X, theirs.U, Xref, Uref, Uref[0])
    assert b == pytest.approx(a, rel=1e-6)
    assert np.abs(ours.U[0] - theirs.U[0]).max() < 1e-3


def _context(block: TeamNmpcController, x: np.ndarray, flats: np.ndarray):
    return team_block_context(block, x, flats[0], preview=flats)


def _outputs(block: TeamNmpcController, context) -> dict[str, np.ndarray]:
    values = block.EvalUniquePeriodicDiscreteUpdate(context)
    context.SetDiscreteState(values)
    names = [f"vehicle{i + 1}_u" for i in range(block.model.num_vehicles)]
    out = {name: block.GetOutputPort(name).Eval(context) for name in
           ("solve_time", "status", "iterations", "failures")}
    out["u"] = np.concatenate([block.GetOutputPort(name).Eval(context) for name in names])
    return out


def test_an_infeasible_problem_is_counted_and_the_backup_law_flies() -> None:
    """Vehicles planned 3 m apart at a spread that holds them 1.73 m apart: every QP is
    infeasible. The update does not raise: it counts a failure per update, reports a
    non-ok status and commands the team LQR's input (clipped to Table 1)."""
    model = _model(3, False)
    block = TeamNmpcController(model, SPREAD, SETTINGS,
                               dataclasses.replace(BOUNDS, min_distance=3.0))
    Xref, _ = block.ocp.reference(_flats(block.ocp))
    flats = _flats(block.ocp)
    context = _context(block, Xref[0], flats)
    for count in (1, 2):
        out = _outputs(block, context)
        assert out["failures"][0] == count and out["status"][0] != STATUS_OK
    expected = block.backup_input(Xref[0], flats[0])
    assert np.abs(out["u"] - expected).max() < 1e-9


def test_block_plans_the_hover_on_the_reference() -> None:
    """At the hover on a moving reference (0.5 m/s along x) the first update's command is
    within 0.05 rad/s and 0.5 N of the hover input and is reported ok with its solve time."""
    model = _model(3, True)
    block = TeamNmpcController(model, SPREAD, SETTINGS, BOUNDS)
    flats = _flats(block.ocp, velocity=(0.5, 0.0, 0.0))
    Xref, Uref = block.ocp.reference(flats)
    out = _outputs(block, _context(block, Xref[0], flats))
    assert out["status"][0] == STATUS_OK and out["failures"][0] == 0
    assert out["solve_time"][0] > 0.0
    rates = np.r_[0:9:3, 1:9:3]
    assert np.abs(out["u"][rates] - Uref[0][rates]).max() < 0.05
    assert np.abs(out["u"][2::3] - Uref[0][2::3]).max() < 0.5


def test_registry_flies_teams_with_nmpc_and_files_name_their_team_nmpc_keys() -> None:
    """nmpc has the team capability; a team file's [nmpc] takes the team keys (horizon set,
    the rest the team defaults) and refuses a single-vehicle-only key in one line."""
    assert "nmpc" in controllers.team_names()
    path = resolve_scenario("team_plate")
    data = read_toml(path)
    data["nmpc"] = {"horizon": 12, "solver": "sqp"}
    scenario = scenario_from_data(data, path)
    assert scenario.nmpc.horizon == 12 and scenario.nmpc.solver == "sqp"
    assert scenario.nmpc.step == TEAM_NMPC_DEFAULTS["step"]
    data["nmpc"] = {"qp_solver": "dense"}
    with pytest.raises(ScenarioError, match=r"nmpc\.qp_solver.*allowed") as error:
        scenario_from_data(data, path)
    assert "\n" not in str(error.value)


def test_on_rated_cables_the_nmpc_keeps_the_ceiling_the_others_break() -> None:
    """team_rated_cables' first 7 s (the figure-eight's smooth start to 2 m/s): the LQR and
    the geometric controller pull a cable past the 6 N rating (measured 6.64 and 6.68 N, from
    ~4 s); the NMPC, planning 2 % inside it, keeps every tension within [1, 6] N and every
    pair 1.2 m apart, with no failed solve, on the detailed plant."""
    from slung_drake.scenario import bundled_scenarios, load_scenario
    from slung_drake.simulation.team_flight import fly_team

    scenario = load_scenario(bundled_scenarios()["team_rated_cables"])
    runs = {c: fly_team(scenario, c, duration=7.0, progress=False).metrics
            for c in ("nmpc", "lqr", "geometric")}
    nmpc = runs["nmpc"]
    assert nmpc["tension_excess_n"] == 0.0 and nmpc["spacing_shortfall_m"] == 0.0
    assert nmpc["max_cable_tension_n"] <= 6.0 and nmpc["solver_failures"] == 0
    for other in ("lqr", "geometric"):
        assert runs[other]["tension_excess_n"] > 0.3, other
