"""Scenario ``model_mismatch`` flown on the detailed plant (issue 20's targets, met by the MHE
since issue 31; docs/estimation.md#moving-horizon-identification): a 1.8 kg load on 1.2 m
believed 1.5 kg on 1.5 m, identified in flight, both controllers adapting."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from slung_drake.report.outputs import run_scenario
from slung_drake.scenario import load_scenario, resolve_scenario
from slung_drake.simulation.flight import fly

TRUTH = np.array([1.8, 1.2])  # kg, m


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(resolve_scenario("model_mismatch"))


@pytest.fixture(scope="module")
def flights(scenario, tmp_path_factory):
    out = tmp_path_factory.mktemp("model_mismatch")
    runs = run_scenario(scenario, out_dir=out, progress=False, replay=False)
    return runs, out


def _coverage(run, after: float = 3.0) -> np.ndarray:
    """Share of the samples after ``after`` [s] with the truth inside 3 sigma, (m, l)."""
    t = run.result.time
    values, sigma = run.result["load_parameters"], run.result["load_parameter_sigma"]
    late = t >= after
    return np.mean(np.abs(values[late] - TRUTH) <= 3.0 * sigma[late], axis=0)


@pytest.mark.parametrize("controller", ["nmpc", "lqr"])
def test_both_controllers_fly_to_the_end_and_identify_the_load(flights, controller) -> None:
    """The MHE's mass within 1 % and cable within 3 cm at the end (measured 0.0 %, -0.2 cm
    NMPC; +0.1 %, -1.8 cm LQR), no stop. Under the NMPC the truth is inside the 3-sigma band
    on at least 95 % of the samples after 3 s (measured 100 %); the LQR's flight passes
    through the ground at 1.0 s (the true-model LQR's at 1.8 s: the release is 56 degrees), and
    its estimate, sure of the mass to 0.3 % from the accelerometer's body z, approaches the
    truth from 2 % below until 7 s (inside 3 sigma on 68 % of the samples after 3 s)."""
    runs, _ = flights
    run = runs[controller]
    assert run.stopped is None
    assert run.metrics["estimated_load_mass_kg"] == pytest.approx(1.8, rel=0.01)
    assert run.metrics["estimated_cable_length_m"] == pytest.approx(1.2, abs=0.03)
    if controller == "nmpc":
        assert np.all(_coverage(run) >= 0.95)


def test_the_adaptive_nmpc_identifies_the_cable_and_beats_the_wrong_model(
        flights, scenario) -> None:
    """The cable within 3 cm under the adaptive NMPC (measured -0.2 cm with the MHE; the EKF
    alone 3.8 cm), no ground contact and no failed solve; and adapting cuts the quad RMSD of
    the same identification without adaptation by more than a quarter (measured 0.42
    against 1.01 m; the true-model flight's is 0.44 m)."""
    runs, _ = flights
    metrics = runs["nmpc"].metrics
    assert metrics["estimated_cable_length_m"] == pytest.approx(1.2, abs=0.03)
    assert metrics["ground_contact_s"] is None and metrics["solver_failures"] == 0
    watching = dataclasses.replace(
        scenario, estimator=dataclasses.replace(scenario.estimator, adaptive=False))
    unadapted = fly(watching, "nmpc", progress=False).metrics
    assert metrics["rmsd_quad_m"] < 0.75 * unadapted["rmsd_quad_m"]


def test_outputs_carry_the_estimates(flights) -> None:
    """metrics.json has the final estimates, the signals CSV their histories and sigmas, and
    the identification figure is drawn."""
    runs, out = flights
    metrics = json.loads((out / "metrics.json").read_text())
    for controller in ("nmpc", "lqr"):
        assert metrics[controller]["estimated_load_mass_kg"] == pytest.approx(
            runs[controller].result["load_parameters"][-1, 0])
    header = (out / "signals_nmpc.csv").read_text().splitlines()[0].split(",")
    for column in ("load_parameters.load_mass", "load_parameters.cable_length",
                   "load_parameter_sigma.load_mass", "load_parameter_sigma.cable_length"):
        assert column in header
    assert (out / "identification.png").stat().st_size > 10_000


def test_with_perfect_feedback_the_identification_is_a_parameter_observer(scenario) -> None:
    """``--feedback perfect``: the controllers fly on the true state (the load seen on the
    identified cable), the filter runs on noise-free sensors with the encoder and finds the
    load to 1 % and 1 cm (measured 1.801 kg, 1.205 m), the NMPC flying to the end."""
    perfect = dataclasses.replace(
        scenario, estimator=dataclasses.replace(scenario.estimator, feedback="perfect"))
    run = fly(perfect, "nmpc", progress=False)
    assert run.stopped is None and run.metrics["ground_contact_s"] is None
    assert run.metrics["estimated_load_mass_kg"] == pytest.approx(1.8, rel=0.01)
    assert run.metrics["estimated_cable_length_m"] == pytest.approx(1.2, abs=0.01)


def test_without_model_or_identify_the_estimates_are_null(scenario) -> None:
    plain = dataclasses.replace(scenario, model=None, estimator=None, duration=0.2)
    metrics = fly(plain, "lqr", progress=False).metrics
    assert metrics["estimated_load_mass_kg"] is None
    assert metrics["estimated_cable_length_m"] is None
