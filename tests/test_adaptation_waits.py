"""Adaptation that waits and the MHE in flight (issue 31, docs/estimation.md#adaptation-that-
waits): the estimator's confident_parameters pass a parameter only once its sigma is within
adaptation_sigma of it; the MHE's fit measure; and issue 31's two wrong-model hovers flown with
the MHE, identified to its targets with sigmas that hold the truth."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_mhe import _window

from slung_drake.estimation import mhe
from slung_drake.params import EnvironmentParams, EstimatorParams, LoadParams, SensorParams
from slung_drake.params import VehicleParams as Vehicle
from slung_drake.scenario import load_scenario, resolve_scenario
from slung_drake.simulation.flight import fly
from slung_drake.systems.estimator import NUM_ESTIMATED, SlungLoadEstimator

BELIEF = np.array([1.5, 1.5])  # kg, m: LoadParams()'s


def _confident(estimate: np.ndarray, sigma: np.ndarray, threshold: float) -> np.ndarray:
    """confident_parameters after one parameter store of ``estimate`` (m, l) with standard
    deviations ``sigma``, from the belief, under ``adaptation_sigma = threshold``."""
    params = EstimatorParams(identify=("load_mass", "cable_length"), adaptive=True,
                             adaptation_sigma=threshold)
    estimator = SlungLoadEstimator(Vehicle(), LoadParams(), EnvironmentParams(), SensorParams(),
                                   params)
    context = estimator.CreateDefaultContext()
    z = np.concatenate([np.zeros(NUM_ESTIMATED), estimate])
    P = np.diag(np.concatenate([np.ones(NUM_ESTIMATED), np.square(sigma)]))
    estimator._store_parameters(z, P, context.get_mutable_discrete_state())
    return estimator.GetOutputPort("confident_parameters").Eval(context)


@pytest.mark.parametrize("sigma, passed", [
    ((0.19, 0.119), (True, True)),     # 9.5 % and 9.9 % of 2.0 kg, 1.2 m: both within 10 %
    ((0.21, 0.119), (False, True)),    # the mass's 10.5 %: only the cable
    ((0.19, 0.121), (True, False)),    # the cable's 10.1 %: only the mass
    ((0.2, 0.12), (True, True)),       # exactly 10 %: at the threshold is within it
])
def test_a_parameter_is_passed_once_its_sigma_is_within_the_threshold(sigma, passed) -> None:
    """Each parameter on its own: the estimate where its relative sigma is at most 10 %,
    the belief elsewhere (the issue's 'fly the prior until then')."""
    estimate = np.array([2.0, 1.2])
    got = _confident(estimate, np.array(sigma), 0.1)
    np.testing.assert_array_equal(got, np.where(passed, estimate, BELIEF))


def test_a_passed_parameter_stays_until_a_newer_confident_one() -> None:
    """The last confident estimate is kept when a later one is unsure again (its sigma grew
    past the threshold): the controllers do not fall back to the prior."""
    params = EstimatorParams(identify=("load_mass", "cable_length"), adaptive=True)
    estimator = SlungLoadEstimator(Vehicle(), LoadParams(), EnvironmentParams(), SensorParams(),
                                   params)
    context = estimator.CreateDefaultContext()
    state = context.get_mutable_discrete_state()
    for estimate, sigma in (([2.0, 1.2], [0.1, 0.05]), ([2.2, 1.0], [0.5, 0.5])):
        z = np.concatenate([np.zeros(NUM_ESTIMATED), estimate])
        P = np.diag(np.concatenate([np.ones(NUM_ESTIMATED), np.square(sigma)]))
        estimator._store_parameters(z, P, state)
    np.testing.assert_array_equal(
        estimator.GetOutputPort("confident_parameters").Eval(context), [2.0, 1.2])


def test_the_fit_is_the_cost_per_residual() -> None:
    """MheResult.fit: chi^2 over the residuals, counted by hand for the synthetic window
    (100 steps, position every 5th: 21 x 3, attitude and accelerometer at each of 101: 404,
    20 defects of 12, 16 arrival terms with a variance: 723); every weight 100 times larger
    moves no optimum and multiplies the fit by 100 exactly (to the solver's 1e-9)."""
    window, _ = _window()
    result = mhe.solve(window, iterations=20, tolerance=1e-12, settled=0.0)
    assert result.residuals == 21 * 3 + 101 * 4 + 20 * 12 + 16
    assert result.fit == pytest.approx(result.cost / 723, rel=1e-15)
    heavier = dataclasses.replace(window, variance=window.variance / 100,
                                  defect_weight=window.defect_weight * 100,
                                  prior_covariance=window.prior_covariance / 100)
    again = mhe.solve(heavier, iterations=20, tolerance=1e-12, settled=0.0)
    assert again.fit == pytest.approx(100 * result.fit, rel=1e-6)
    np.testing.assert_allclose(again.c, result.c, rtol=0, atol=1e-6)


#: issue 31's flights: (truth m, l, release offset, altitude), believed 1.5 kg on 1.5 m
FLIGHTS = {"long": (1.0, 1.8, (0.6, 0.2), -3.0), "heavy": (1.9, 1.1, (0.5, -0.2), -2.5)}


def _flown(name: str, controller: str):
    """The flight, 10 s on estimated feedback, the MHE identifying, the controller adapting:
    the run and the truth (m, l)."""
    mass, length, offset, altitude = FLIGHTS[name]
    base = load_scenario(resolve_scenario("model_mismatch"))
    position = (0.0, 0.0, altitude)
    scenario = dataclasses.replace(
        base, duration=10.0, load=dataclasses.replace(base.load, mass=mass, cable_length=length),
        initial=dataclasses.replace(base.initial, position=position, load_offset=offset),
        reference=dataclasses.replace(base.reference, position=position))
    return fly(scenario, controller, progress=False), np.array([mass, length])


def _consistency(run, truth: np.ndarray, k: float) -> np.ndarray:
    """The share of samples after 3 s with the truth inside k sigma, (m, l)."""
    value, sigma = run.result["load_parameters"], run.result["load_parameter_sigma"]
    late = run.result.time >= 3.0
    return np.mean(np.abs(value[late] - truth) <= k * sigma[late], axis=0)


@pytest.mark.parametrize("name, controller", [("long", "nmpc"), ("long", "lqr"),
                                              ("heavy", "nmpc")])
def test_the_mhe_identifies_issue_31_s_flights_with_honest_sigmas(name, controller) -> None:
    """1.0 kg on 1.8 m (the EKF ends 23 cm short) and 1.9 kg on 1.1 m under the NMPC (which
    fell flying the prior at its thrust limit before the accelerometer's body z was in the
    window): the mass within 3 % and the cable within 3 cm at the end (measured 0.0 %; +0.0,
    +0.3 and -0.3 cm with sigmas of 3.7, 3.8 and 1.3 cm), the truth inside 3 sigma on 95 % and
    inside 1 sigma on half of the samples after 3 s (measured 100 % both), no stop."""
    run, truth = _flown(name, controller)
    assert run.stopped is None
    value = run.result["load_parameters"][-1]
    assert abs(value[0] - truth[0]) <= 0.03 * truth[0]
    assert abs(value[1] - truth[1]) <= 0.03
    assert np.all(_consistency(run, truth, 3.0) >= 0.95)
    assert np.all(_consistency(run, truth, 1.0) >= 0.5)


def test_the_heavy_load_under_the_lqr_is_identified_inside_three_sigma() -> None:
    """1.9 kg on 1.1 m under the LQR, whose first second saturates the motors: the mass
    within 3 %, the cable within 3 cm (measured +0.0 %, +1.6 cm), the truth inside 3 sigma
    after 3 s (measured 100 %); not inside 1 sigma (the cable's sigma, 1.2 cm, is below its
    error: docs/estimation.md#measured-across-the-class)."""
    run, truth = _flown("heavy", "lqr")
    assert run.stopped is None
    value = run.result["load_parameters"][-1]
    assert abs(value[0] - truth[0]) <= 0.03 * truth[0]
    assert abs(value[1] - truth[1]) <= 0.03
    assert np.all(_consistency(run, truth, 3.0) >= 0.95)


def test_the_adaptation_rule_s_period_tolerance_and_refusals() -> None:
    """AdaptationRule.should_adopt at its edges: not before ``period`` (0.5 s) has passed, at it
    (to 1e-9 s) yes; a change of exactly ``tolerance`` (1 %) of the adopted value is not
    taken, 1.01 % is (relative to the adopted, not the estimate); an estimate that is not
    finite and positive never is, a small positive one (0.5 kg) is."""
    from slung_drake.control.adaptation import AdaptationRule

    rule = AdaptationRule(period=0.5, tolerance=0.01)
    adopted = np.array([2.0, 1.0])
    moved = np.array([2.0, 1.0101])
    assert not rule.should_adopt(adopted, moved, 0.5 - 1e-6)
    assert rule.should_adopt(adopted, moved, 0.5 - 1e-10)
    assert not rule.should_adopt(adopted, np.array([2.02, 1.01]) - 1e-12, 1.0)
    assert rule.should_adopt(adopted, np.array([2.0203, 1.0]), 1.0)
    assert not rule.should_adopt(adopted, np.array([0.0, 1.5]), 1.0)
    assert not rule.should_adopt(adopted, np.array([np.nan, 1.5]), 1.0)
    assert rule.should_adopt(np.array([1.0, 1.0]), np.array([0.5, 1.0]), 1.0)
    quarter = AdaptationRule(period=0.5, tolerance=0.25)  # exact in binary: 1 = 0.25 * 4
    assert not quarter.should_adopt(np.array([4.0, 2.0]), np.array([5.0, 2.0]), 1.0)
    assert quarter.should_adopt(np.array([4.0, 2.0]), np.array([5.0 + 1e-12, 2.0]), 1.0)
