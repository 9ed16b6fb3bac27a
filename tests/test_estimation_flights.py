"""Estimated feedback and offset-free control on the detailed plant: the targets of issue 12.

* Scenario 1 (load released 1 m out), LQR on the EKF's estimate with the default sensors and
  no cable encoder: the 12-state error is inside its own 3-sigma ellipsoid (NEES below the
  chi-square quantile of 3 sigma, 99.73 %, 12 degrees of freedom) at >= 99 % of the samples,
  and the swing is estimated within 2 cm RMSE after 2 s.
* Scenario 2 (the gust) with offset-free control: the steady position offset is gone, with the
  true state (and a disturbance observer) and with the estimate.

The LQR flies these: the NMPC's flights take several times longer. The NMPC's numbers (it
returns more slowly after the gust and misses the 2 cm at 8 s) are measured in
docs/estimation.md#measured-issue-12s-targets, as is the design.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from slung_drake.layouts import PredictionState
from slung_drake.params import EstimatorParams
from slung_drake.scenario import load_scenario, resolve_scenario
from slung_drake.simulation.flight import ControllerRun, fly
from slung_drake.simulation.metrics import chi2_quantile
from slung_drake.systems.estimator import NUM_ESTIMATED

AT = PredictionState


@pytest.fixture(scope="module")
def released_load() -> ControllerRun:
    scenario = load_scenario(resolve_scenario("load_displacement"))
    scenario = dataclasses.replace(scenario, estimator=EstimatorParams())
    return fly(scenario, "lqr", duration=6.0, progress=False)


def test_estimate_is_consistent_with_its_covariance(released_load) -> None:
    result = released_load.result
    error = result["estimate"] - result["state"]
    P = result["covariance"].reshape(-1, NUM_ESTIMATED, NUM_ESTIMATED)[:, :AT.SIZE, :AT.SIZE]
    nees = np.einsum("ki,kij,kj->k", error, np.linalg.inv(P), error)
    inside = np.mean(nees <= chi2_quantile(0.9973, AT.SIZE))
    assert inside >= 0.99, f"only {inside:.1%} of samples inside the 3-sigma ellipsoid"


def test_swing_is_estimated_from_the_vehicle_alone(released_load) -> None:
    result = released_load.result
    after = result.time >= 2.0
    error = (result["estimate"] - result["state"])[after][:, AT.LOAD_OFFSET]
    rmse = float(np.sqrt(np.mean(np.sum(error**2, axis=1))))
    # The swing itself is larger than the bound then, so an estimate of zero would fail.
    swing = float(np.sqrt(np.mean(np.sum(result["state"][after][:, AT.LOAD_OFFSET] ** 2, axis=1))))
    assert swing > 0.02
    assert rmse < 0.02, f"swing RMSE after 2 s {rmse * 100:.1f} cm"
    assert released_load.metrics["estimation_rmse_swing_m"] is not None


def test_the_filter_predicts_with_the_thrust_the_rotors_deliver(released_load) -> None:
    """The LQR asks for more lift than the motors give for ~1.4 s here. The filter predicts with
    the mixer's applied thrust, not the command: its vertical-speed error stays below 0.25 m/s
    (measured 0.20 m/s; predicting with the command it was 0.30 m/s, and on the waypoint circuit
    the missing lift read as a disturbance and ran the estimate away)."""
    result = released_load.result
    error = (result["estimate"] - result["state"])[:, AT.VZ]
    assert np.max(np.abs(error)) < 0.25


@pytest.fixture(scope="module")
def gust_runs() -> dict[tuple[str, str], ControllerRun]:
    scenario = load_scenario(resolve_scenario("wind_gust_estimated"))
    runs = {}
    for feedback in ("perfect", "estimated"):
        flown = dataclasses.replace(
            scenario, estimator=dataclasses.replace(scenario.estimator, feedback=feedback))
        for controller in ("lqr", "nmpc"):
            runs[controller, feedback] = fly(flown, controller, progress=False)
    return runs


@pytest.mark.parametrize("controller", ["lqr", "nmpc"])
@pytest.mark.parametrize("feedback", ["perfect", "estimated"])
def test_offset_free_control_leaves_no_steady_offset(gust_runs, controller, feedback) -> None:
    """Issue 12's target on the bundled scenario (sensor seed 0): < 2 cm 4 s after the gust
    has risen, both controllers, true state or estimate (measured 0.14 / 0.19 cm perfect and
    1.60 / 1.84 cm estimated, LQR / NMPC; over sensor seeds 0-19 the estimate's GNSS noise
    leaves up to 2.5 cm on one seed of twenty: docs/estimation.md); the NMPC within Table 1."""
    run = gust_runs[controller, feedback]
    assert run.stopped is None
    if controller == "nmpc":
        assert run.metrics["constraint_violations"] == 0
    offset = run.metrics["steady_offset_m"]  # 4 s after the gust has fully risen
    assert offset < 0.02, f"steady offset {offset * 100:.1f} cm"
