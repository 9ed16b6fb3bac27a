"""The NMPC flying the detailed X-4 plant (not its own prediction model): the paper's scenario 1.

This is the model-mismatch case the paper is about: rotor flapping, drag, the attitude loop's
lag and the mixer's limits are all unknown to the controller.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from slung_drake.layouts import NUM_PREDICTION_STATES, PredictionState
from slung_drake.physics.jacobians import ZETA_FLOOR, model_jacobians
from slung_drake.scenario import bundled_scenarios, load_scenario
from slung_drake.simulation.flight import fly


@pytest.fixture(scope="module")
def scenario_one():
    return load_scenario(bundled_scenarios()["load_displacement"])


def test_rti_damps_a_one_metre_displacement_within_table_1(scenario_one) -> None:
    run = fly(scenario_one, "nmpc", duration=5.0, progress=False)
    m = run.metrics
    assert run.stopped is None and m["solver_failures"] == 0
    # The paper's scenario-1 NMPC findings: constraints respected, no ground contact, the swing
    # damped within about 4 s (measured here: 2.6 s to stay under 5 cm).
    assert m["constraint_violations"] == 0 and m["ground_contact_s"] is None
    assert m["load_settling_s"] is not None and m["load_settling_s"] < 4.0
    assert m["motor_clipping_s"] < 0.2


def test_without_step_damping_and_change_penalty_the_rti_loses_the_vehicle(scenario_one) -> None:
    # Why the defaults carry a Levenberg-Marquardt term (mu = 1) and an input-change penalty
    # (rate_change_weight): plain Gauss-Newton RTI with rates free to jump (mu = 0, S = 0)
    # plans rate reversals the torque-limited vehicle cannot fly, and loses it in the same
    # flight (measured: failed solves from ~1 s, ground contact at 1.7 s).
    plain = dataclasses.replace(scenario_one, nmpc=dataclasses.replace(
        scenario_one.nmpc, levenberg_marquardt=0.0, rate_change_weight=0.0))
    run = fly(plain, "nmpc", duration=3.0, progress=False)
    assert (run.metrics["solver_failures"] > 0 or run.stopped is not None
            or run.metrics["ground_contact_s"] is not None)


def test_the_prediction_floor_is_exact_inside_and_finite_beyond(model) -> None:
    rng = np.random.default_rng(5)
    X = rng.normal(scale=0.3, size=(20, NUM_PREDICTION_STATES))
    U = np.column_stack([rng.normal(size=(20, 2)), np.full(20, model.hover_thrust)])
    f, A, B = model_jacobians(model, X, U)
    np.testing.assert_allclose(f, model.derivatives_batch(X, U)[0], rtol=1e-12, atol=1e-12)
    # Beyond the quad's horizontal plane the exact model is NaN; the NMPC's stays finite.
    X[:, PredictionState.R], X[:, PredictionState.S] = 1.2 * model.cable_length, 0.0
    with np.errstate(invalid="ignore"):
        assert np.all(np.isnan(model.derivatives_batch(X, U)[0][:, PredictionState.LOAD_RATE]))
    f, A, B = model_jacobians(model, X, U)
    assert np.all(np.isfinite(f)) and np.all(np.isfinite(A)) and np.all(np.isfinite(B))
    assert 0 < ZETA_FLOOR < 0.1
