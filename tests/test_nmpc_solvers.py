"""The four NMPC solvers on one fixed problem: the paper's scenario 1 at N = 30.

Hover at altitude 2 m with the load displaced r = 1 m; reference = hover with the load at rest.
"""

from __future__ import annotations

import numpy as np
import pytest

from slung_drake.control.nmpc import SlungLoadOcp, make_solver
from slung_drake.control.nmpc.result import STATUS_OK
from slung_drake.layouts import Input, PredictionState
from slung_drake.params import (
    ControlConstraints,
    CostWeights,
    EnvironmentParams,
    LoadParams,
    NmpcSettings,
    VehicleParams,
)
from slung_drake.physics.dynamics import PredictionModel

VEHICLE, LOAD, ENV = VehicleParams(), LoadParams(), EnvironmentParams()
MODEL = PredictionModel.from_params(VEHICLE, LOAD, ENV)
# Table 1 with the pitch rate limited to 0.8 rad/s, so that an input bound is active in the
# optimum whatever reading of the garbled Table 4 weights CostWeights() uses.
CONSTRAINTS = ControlConstraints.for_vehicle(VEHICLE, ENV, pitch_rate_max=0.8)
#: The input applied before the plan starts (hover), so every solver sees the change penalty
#: on u_0 as well as between consecutive inputs.
U_PREV = MODEL.hover_input()
# Tight tolerances so that four different algorithms can be compared on the optimum.
TIGHT = dict(horizon=30, step=0.1, time_budget=60.0, max_iterations=400,
             tolerance=1e-7, constraint_tolerance=1e-9)


def _problem(**overrides):
    settings = NmpcSettings(**{**TIGHT, **overrides})
    ocp = SlungLoadOcp.from_settings(MODEL, CostWeights(), CONSTRAINTS, settings)
    x0 = MODEL.hover_state((0.0, 0.0, -2.0))
    x0[PredictionState.R] = 1.0
    Xref = np.tile(MODEL.hover_state((0.0, 0.0, -2.0)), (ocp.N + 1, 1))
    return settings, ocp, x0, Xref


@pytest.fixture(scope="module")
def solutions():
    out = {}
    for solver in ("sqp", "snopt", "ipopt"):
        # SNOPT at 1e-7 ends with info 3 ("requested accuracy could not be achieved") once the
        # Riccati terminal weight (up to 6.4e3) is in the cost, at a point whose cost equals
        # the SQP's to 1e-12 (relative, measured); 1e-6 is its attainable tolerance here.
        tolerance = {"snopt": 1e-6}.get(solver, TIGHT["tolerance"])
        settings, ocp, x0, Xref = _problem(solver=solver, tolerance=tolerance)
        result = make_solver(ocp, settings).solve(x0, Xref, *ocp.initial_guess(x0), U_PREV)
        out[solver] = (result, ocp.cost(result.X, result.U, Xref, U_PREV))
    return out


def test_solution_satisfies_every_constraint(solutions):
    _, ocp, x0, _ = _problem()
    for solver, (result, _) in solutions.items():
        assert result.status == STATUS_OK, (solver, result.message)
        v = ocp.violations(result.X, result.U, x0)
        # Defects: below the constraint tolerance 1e-9 asked for, with margin for solver
        # scaling (Ipopt/SNOPT check scaled residuals); bounds: Ipopt may sit a bound_push
        # (1e-8 relative) outside an active bound.
        assert v["defects"] < 1e-7, (solver, v)
        assert v["initial"] < 1e-9 and v["swing"] < 1e-8, (solver, v)
        assert v["state_bounds"] < 1e-7 and v["input_bounds"] < 1e-6, (solver, v)
        # The problem is constraint-active: the pitch-rate bound is reached.
        pitch_rate = Input.THETA_DOT
        assert np.max(np.abs(result.U[:, pitch_rate])) > ocp.u_ub[pitch_rate] - 1e-6


def test_solvers_agree_on_the_optimum(solutions):
    costs = {name: cost for name, (_, cost) in solutions.items()}
    reference = costs["sqp"]
    for cost in costs.values():
        # Relative 1e-6: each solver's tolerance (1e-7 on steps / scaled KKT residuals)
        # bounds the suboptimality far below that; measured spread ~1e-8.
        assert abs(cost - reference) / reference < 1e-6, costs
    U = {name: r.U for name, (r, _) in solutions.items()}
    # Same minimiser, not only the same value: first inputs to 1e-3 (rad/s, N).
    np.testing.assert_allclose(U["ipopt"][0], U["sqp"][0], atol=1e-3)
    np.testing.assert_allclose(U["snopt"][0], U["sqp"][0], atol=1e-3)


def test_rti_iterated_from_a_warm_start_converges_to_the_optimum(solutions):
    settings, ocp, x0, Xref = _problem(solver="rti")
    rti = make_solver(ocp, settings)
    X, U = ocp.initial_guess(x0)
    # A warm start: 20 RTI steps from the cold guess, then keep iterating.
    steps = []
    for _ in range(150):
        result = rti.solve(x0, Xref, X, U, U_PREV)
        assert result.status == STATUS_OK
        steps.append(max(np.max(np.abs(result.X - X)), np.max(np.abs(result.U - U))))
        X, U = result.X, result.U
    # Gauss-Newton contracts linearly (measured factor ~0.85 per step) to the NLP's KKT point.
    assert steps[-1] < 1e-7 and steps[-1] < 1e-3 * steps[20]
    best = solutions["sqp"][1]
    assert abs(ocp.cost(X, U, Xref, U_PREV) - best) / best < 1e-8


def test_gauss_legendre_discretisation_solves_and_matches_rk4():
    """Paper's integrator (Gauss-Legendre, 4 steps per interval), short horizon for speed."""
    costs = {}
    for integrator, substeps in (("gl", 4), ("rk4", 4)):
        settings, ocp, x0, Xref = _problem(solver="sqp", horizon=10, integrator=integrator,
                                           substeps=substeps)
        result = make_solver(ocp, settings).solve(x0, Xref, *ocp.initial_guess(x0))
        assert result.status == STATUS_OK
        assert ocp.violations(result.X, result.U, x0)["defects"] < 1e-9
        costs[integrator] = ocp.cost(result.X, result.U, Xref)
    # Two fourth-order schemes at h = 0.025 s: state error ~1e-8, so the optima agree closely.
    assert abs(costs["gl"] - costs["rk4"]) / costs["rk4"] < 1e-5


def test_nlp_constraint_gradients_match_finite_differences():
    """The Drake callbacks' AutoDiff gradients (batched Jacobians scattered into the sparse
    pattern) against central differences of their own values, on a short horizon."""
    from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
    settings, ocp, x0, Xref = _problem(solver="snopt", horizon=5, nlp_chunk=3)
    nlp = make_solver(ocp, settings)
    X, U = ocp.initial_guess(x0)
    rng = np.random.default_rng(0)
    X, U = X + 0.01 * rng.normal(size=X.shape), U + 0.1 * rng.normal(size=U.shape)
    first, second = nlp._chunks  # intervals 0..2 and 3..4
    checks = ((first, np.concatenate([X[0:4].flatten(), U[0:3].flatten()])),
              (second, np.concatenate([X[3:6].flatten(), U[3:5].flatten()])),
              (nlp._swing, np.concatenate([X[1:, PredictionState.R], X[1:, PredictionState.S]])))
    for func, z in checks:
        G = ExtractGradient(func(InitializeAutoDiff(z)[:, 0]))
        fd = np.zeros_like(G)
        for j in range(z.size):
            dz = np.zeros(z.size)
            dz[j] = 1e-6
            fd[:, j] = (func(z + dz) - func(z - dz)) / 2e-6
        # Central differences with h = 1e-6 on O(1-100) values: error ~1e-9.
        np.testing.assert_allclose(G, fd, rtol=0, atol=1e-7)
