"""NMPC building blocks: complex-step Jacobians, integrators, settings validation."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

from slung_drake.control.nmpc import SlungLoadOcp, condensing
from slung_drake.control.nmpc.integrators import GaussLegendreIntegrator, Rk4Integrator
from slung_drake.estimation import kalman
from slung_drake.layouts import NUM_INPUTS as NU
from slung_drake.layouts import NUM_PREDICTION_STATES as NX
from slung_drake.layouts import Input
from slung_drake.params import (
    ControlConstraints,
    CostWeights,
    EnvironmentParams,
    LoadParams,
    NmpcSettings,
    ParameterError,
    VehicleParams,
)
from slung_drake.physics import jacobians
from slung_drake.physics.dynamics import PredictionModel
from slung_drake.physics.jacobians import model_jacobians
from slung_drake.scenario import load_scenario, resolve_scenario
from slung_drake.simulation.flight import fly

MODEL = PredictionModel.from_params(VehicleParams(), LoadParams(), EnvironmentParams())


def _samples(count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Random states with the load well below the quad, rates and thrusts near hover."""
    rng = np.random.default_rng(seed)
    X = rng.normal(scale=0.3, size=(count, NX))
    U = rng.normal(scale=0.5, size=(count, NU))
    U[:, Input.THRUST] = MODEL.hover_thrust + 5.0 * U[:, Input.THRUST]
    return X, U


def test_jacobians_match_model_and_autodiff():
    X, U = _samples(8)
    F, A, B = model_jacobians(MODEL, X, U)
    # Same floating-point expressions up to reordering: agreement to a few ulps of |f| ~ 10.
    np.testing.assert_allclose(F, MODEL.derivatives_batch(X, U)[0], rtol=0, atol=1e-12)
    for k in range(X.shape[0]):
        z = InitializeAutoDiff(np.concatenate([X[k], U[k]]))[:, 0]
        G = ExtractGradient(MODEL.derivatives(z[:NX], z[NX:]))
        # Both are exact derivatives; only rounding differs (entries are O(10)).
        np.testing.assert_allclose(A[k], G[:, :NX], rtol=0, atol=1e-12)
        np.testing.assert_allclose(B[k], G[:, NX:], rtol=0, atol=1e-12)


@pytest.mark.parametrize("substeps", [1, 3])
def test_rk4_sensitivities_equal_autodiff_through_the_scheme(substeps):
    """The complex step through whole RK4 intervals against Drake's AutoDiffXd pushed through
    the same RK4 steps of ``PredictionModel.derivatives``: both exact derivatives of the
    discrete map, so they agree to rounding (entries O(1); measured ~1e-15)."""
    X, U = _samples(5, seed=4)
    integrator = Rk4Integrator(MODEL, 0.1, substeps)
    Xn, A, B = integrator.integrate_with_sensitivities(X, U)
    # The value-only path runs in real arithmetic: equal up to an ulp of the O(1) states.
    np.testing.assert_allclose(Xn, integrator.integrate(X, U), rtol=0, atol=1e-14)
    h = integrator.h
    for k in range(X.shape[0]):
        z = InitializeAutoDiff(np.concatenate([X[k], U[k]]))[:, 0]
        x, u = z[:NX], z[NX:]
        for _ in range(substeps):
            k1 = MODEL.derivatives(x, u)
            k2 = MODEL.derivatives(x + 0.5 * h * k1, u)
            k3 = MODEL.derivatives(x + 0.5 * h * k2, u)
            k4 = MODEL.derivatives(x + h * k3, u)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        np.testing.assert_allclose(Xn[k], [v.value() for v in x], rtol=0, atol=1e-13)
        gradient = ExtractGradient(x)
        np.testing.assert_allclose(A[k], gradient[:, :NX], rtol=0, atol=1e-12)
        np.testing.assert_allclose(B[k], gradient[:, NX:], rtol=0, atol=1e-12)


@pytest.mark.parametrize("integrator", [
    Rk4Integrator(MODEL, 0.1, 1), Rk4Integrator(MODEL, 0.1, 4),
    GaussLegendreIntegrator(MODEL, 0.1, 4, stages=2), GaussLegendreIntegrator(MODEL, 0.1, 1, 3)])
def test_integrator_sensitivities_match_finite_differences(integrator):
    X, U = _samples(6, seed=1)
    _, A, B = integrator.integrate_with_sensitivities(X, U)
    z = np.concatenate([X, U], axis=1)
    for j in range(NX + NU):
        eps = 1e-6 if j < NX else 1e-4  # thrust is O(50 N): scale its step
        dz = np.zeros(NX + NU)
        dz[j] = eps
        plus = integrator.integrate((z + dz)[:, :NX], (z + dz)[:, NX:])
        minus = integrator.integrate((z - dz)[:, :NX], (z - dz)[:, NX:])
        fd = (plus - minus) / (2 * eps)
        exact = A[:, :, j] if j < NX else B[:, :, j - NX]
        # Central differences: truncation O(eps^2 f''') and rounding O(1e-16 / eps) ~ 1e-9.
        np.testing.assert_allclose(exact, fd, rtol=0, atol=1e-7)


def test_integrators_converge_at_their_order():
    """RK4 error falls ~16x per halving of h, 2-stage Gauss-Legendre ~16x too (order 4)."""
    X, U = _samples(4, seed=2)
    truth = GaussLegendreIntegrator(MODEL, 0.2, 64, stages=3).integrate(X, U)
    for make in (lambda n: Rk4Integrator(MODEL, 0.2, n),
                 lambda n: GaussLegendreIntegrator(MODEL, 0.2, n, stages=2)):
        e1 = np.max(np.abs(make(2).integrate(X, U) - truth))
        e2 = np.max(np.abs(make(4).integrate(X, U) - truth))
        # Order 4 gives a ratio of 16; allow 11..22 for the pre-asymptotic regime.
        assert 11.0 < e1 / e2 < 22.0, (e1, e2)


def test_hover_is_an_equilibrium_of_both_integrators():
    x = MODEL.hover_state((1.0, -2.0, -3.0))[None, :]
    u = MODEL.hover_input()[None, :]
    for integ in (Rk4Integrator(MODEL, 0.1, 1), GaussLegendreIntegrator(MODEL, 0.1, 4)):
        np.testing.assert_allclose(integ.integrate(x, u), x, rtol=0, atol=1e-12)


@pytest.mark.parametrize("field, value, allowed", [
    ("solver", "acados", "'ipopt', 'snopt', 'rti', 'sqp'"),
    ("integrator", "euler", "'rk4', 'gl'"),
    ("qp_solver", "gurobi", "'osqp', 'clarabel'"),
    ("horizon", 2.5, "an integer in [1, 500]"),
    ("horizon", 0, "[1, 500]"),
    ("step", 0.0, "[0.001, 2]"),
    ("gl_stages", 4, "[1, 3]"),
    ("time_budget", -1.0, "(0, inf)"),
    ("control_period", float("nan"), "[0.0001, 10]"),
    ("nlp_cost_scale", 0.0, "(1e-09, 1e+09]"),
])
def test_settings_reject_bad_values_naming_field_and_range(field, value, allowed):
    with pytest.raises(ParameterError) as info:
        NmpcSettings(**{field: value})
    message = str(info.value)
    assert f"NmpcSettings.{field}" in message and allowed in message


def test_linearised_swing_rows_are_the_swing_constraint_plus_its_gradient():
    """``SlungLoadOcp.swing_linearised`` (the RTI's quick feasibility check) equals
    ``swing`` plus its gradient times the step: the same polynomial, to rounding."""
    settings = NmpcSettings(horizon=5)
    ocp = SlungLoadOcp.from_settings(MODEL, CostWeights(), ControlConstraints.for_vehicle(
        VehicleParams(), EnvironmentParams()), settings)
    rng = np.random.default_rng(6)
    R, S, dR, dS = rng.normal(scale=0.5, size=(4, 20))
    g, G = ocp.swing(R, S)
    expected = g + np.einsum("kij,kj->ki", G, np.stack([dR, dS], axis=1))
    np.testing.assert_allclose(ocp.swing_linearised(R, S, dR, dS), expected, rtol=0, atol=1e-14)


def test_a_flight_calls_only_the_kernel_specialisations_compiled_up_front() -> None:
    """Integrators, the condensed QP and the EKF compile the numba kernels when they are built; a
    flight (NMPC with the EKF and offset-free control) must call no other specialisation,
    which would be compiled inside a timed solve and could push it past its time budget."""
    declared = {**jacobians.KERNEL_SIGNATURES, **kalman.KERNEL_SIGNATURES,
                condensing._condense_passes: [condensing.CONDENSE_SIGNATURE]}
    # Other tests in this process may have called a kernel directly with other argument
    # types (a literal int, say): only what the flight adds counts.
    before = {kernel: set(kernel.signatures) for kernel in declared}
    fly(load_scenario(resolve_scenario("wind_gust_estimated")), "nmpc", duration=0.2,
        progress=False)
    for kernel, signatures in declared.items():
        assert kernel.signatures, kernel
        assert set(kernel.signatures) - before[kernel] <= set(signatures), kernel
