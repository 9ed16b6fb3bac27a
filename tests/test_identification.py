"""Wrong models and in-flight identification (issue 20, docs/estimation.md#wrong-models).

The filter alone on the exact prediction model: the load parameters of a free swing are
identified to 0.1 %, a hover without swing teaches nothing of the cable and, the vertical
force being held while the mass is identified, all of the mass. The kernels' parameter
derivatives against Drake's AutoDiffXd. The cable-belief mapping, the adaptive controllers'
redesigns against the designs on the true load, the scenario checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from filter_harness import run_filter
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

from slung_drake.control.adaptation import AdaptationRule
from slung_drake.estimation import kalman
from slung_drake.layouts import PredictionState
from slung_drake.params import EstimatorParams, LoadParams, ModelBelief, NmpcSettings, SensorParams
from slung_drake.physics.dynamics import PredictionModel, rescaled_cable
from slung_drake.scenario import ScenarioError, load_scenario, resolve_scenario, scenario_from_data
from slung_drake.systems.cable_belief import CableBelief
from slung_drake.systems.estimator import NUM_ESTIMATED, SlungLoadEstimator
from slung_drake.systems.lqr import AdaptiveLqrController, design_lqr
from slung_drake.systems.nmpc import NmpcController

AT = PredictionState
NOISE_FREE = SensorParams(**dict.fromkeys(
    ("position_noise_density", "attitude_noise_density", "rates_noise_density",
     "acceleration_noise_density"), 0.0))
# The truth of run_filter is the prediction model itself: no rotor drag in the filter either.
IDENTIFY_BOTH = EstimatorParams(specific_force_sigma=0.0, rotor_drag=False,
                                identify=("load_mass", "cable_length"))


def _parameters(estimator: SlungLoadEstimator, context) -> tuple[np.ndarray, np.ndarray]:
    return (estimator.GetOutputPort("load_parameters").Eval(context),
            estimator.GetOutputPort("load_parameter_sigma").Eval(context))


#: The filter tuned for an exact model: unmodelled accelerations of 1 cm/s^2/sqrt(Hz) (the
#: defaults, 0.1 and 0.3, are the detailed plant's model error and let the swing states
#: absorb a wrong cable for seconds: 1.227 m for 1.2 m after 5 s).
EXACT_MODEL = dataclasses.replace(IDENTIFY_BOTH, acceleration_noise=0.01,
                                  load_acceleration_noise=0.01)


@pytest.mark.parametrize("truth", [(1.8, 1.2), (1.2, 1.8), (2.0, 1.0)],
                         ids=["1.8 kg 1.2 m", "1.2 kg 1.8 m", "2 kg 1 m"])
def test_a_free_swing_identifies_mass_and_cable_to_a_tenth_of_a_percent(
        vehicle, env, truth) -> None:
    """The filter alone, believing 1.5 kg on 1.5 m, on the exact prediction model of another
    load, noise-free sensors without the cable encoder: the load released 0.5 m out at the
    hover input, 5 s. The swing's frequency gives the cable, the quad's answer to the pull
    the mass: both to 0.1 % (the issue's target; measured 0.02-0.06 %)."""
    mass, length = truth
    model = PredictionModel(vehicle.mass, mass, length, env.gravity)
    estimator = SlungLoadEstimator(vehicle, LoadParams(), env, NOISE_FREE, EXACT_MODEL,
                                   initial_load_known=True)
    x0 = model.hover_state((0.0, 0.0, -2.0))
    x0[AT.R] = 0.5
    history: list = []
    run_filter(model, estimator, x0, np.zeros(6), 5.0, cable=False, manoeuvre=False,
               history=history)
    values, sigma = _parameters(estimator, history[-1][1])
    np.testing.assert_allclose(values, truth, rtol=1e-3)
    # ... and the filter knows it knows: its sigmas are below 2 % of the values.
    assert np.all(sigma < 0.02 * np.asarray(truth))


def test_a_hover_without_swing_claims_nothing_of_the_cable(vehicle, env) -> None:
    """At rest with the load straight below, the cable length leaves no trace in any
    measurement (every derivative with respect to l vanishes there), so its sigma stays at
    its prior (random walk included: above 0.99 of it after 5 s). The mass is seen through
    the vertical channel alone, m g against the known thrust, because the vertical force is
    held at zero while the mass is identified (the trade-off chosen): its sigma falls below a
    tenth of the prior, and the estimate goes to the truth."""
    model = PredictionModel(vehicle.mass, 1.8, 1.2, env.gravity)
    params = IDENTIFY_BOTH
    estimator = SlungLoadEstimator(vehicle, LoadParams(), env, NOISE_FREE, params,
                                   initial_load_known=True)
    history: list = []
    run_filter(model, estimator, model.hover_state((0.0, 0.0, -2.0)), np.zeros(6), 5.0,
               cable=False, manoeuvre=False, history=history)
    values, sigma = _parameters(estimator, history[-1][1])
    assert sigma[1] > 0.99 * params.cable_length_sigma
    assert values[1] == pytest.approx(1.5, abs=1e-6)  # the belief, untouched
    assert sigma[0] < 0.1 * params.load_mass_sigma
    assert values[0] == pytest.approx(1.8, rel=1e-3)
    # The vertical disturbance is not in the filter while the mass is identified.
    P = estimator.GetOutputPort("covariance").Eval(history[-1][1]).reshape(
        estimator.size, -1)
    assert P[AT.SIZE + 2, AT.SIZE + 2] == 0.0


def test_with_the_vertical_force_free_the_mass_alone_is_unidentified_in_hover(
        vehicle, env) -> None:
    """The counter-case: identifying only the cable length leaves the vertical force free; in
    a hover the mass then stays at its belief (nothing identifies it apart from f_z)."""
    model = PredictionModel(vehicle.mass, 1.8, 1.2, env.gravity)
    estimator = SlungLoadEstimator(
        vehicle, LoadParams(), env, NOISE_FREE,
        EstimatorParams(specific_force_sigma=0.0, rotor_drag=False,
                        identify=("cable_length",)),
        initial_load_known=True)
    history: list = []
    _, estimate, _ = run_filter(model, estimator, model.hover_state((0.0, 0.0, -2.0)),
                                np.zeros(6), 5.0, cable=False, manoeuvre=False,
                                history=history)
    values, sigma = _parameters(estimator, history[-1][1])
    assert values[0] == 1.5 and sigma[0] == 0.0  # not identified: the belief
    # the missing weight, 0.3 kg g, shows as a vertical force on the quad instead
    assert estimate[AT.SIZE + 2] == pytest.approx(0.3 * env.gravity, rel=1e-2)


def test_parameter_derivatives_match_drake_autodiff(vehicle, env) -> None:
    """The accelerometer's and the cable encoder's Jacobians with respect to the identified
    mass and cable length (complex step through the compiled model with per-column load
    parameters) against AutoDiffXd through ``PredictionModel`` built on AutoDiffXd
    parameters: two codings of one closed form, rounding only."""
    from slung_drake.physics.frames import specific_force
    from slung_drake.systems.sensors import cable_angles

    rng = np.random.default_rng(3)
    kinds = np.array([0, 1], dtype=np.int64)
    base = PredictionModel(vehicle.mass, 1.5, 1.5, env.gravity)
    for _ in range(4):
        x = rng.normal(size=AT.SIZE) * 0.3
        d = rng.normal(size=6) * 0.5
        u = base.hover_input() + rng.normal(size=3) * [0.3, 0.3, 3.0]
        p = np.array([rng.uniform(0.5, 2.5), rng.uniform(1.0, 2.0)])
        z = np.concatenate([x, d, p])
        _, H = kalman.accelerometer(z, u, kinds, *kalman.filter_constants(base))
        q = InitializeAutoDiff(p).reshape(-1)
        model = PredictionModel(vehicle.mass, q[0], q[1], env.gravity)
        xdot = model.derivatives(x, u, d)
        accel = specific_force((x[AT.PHI], x[AT.THETA], 0.0), vehicle.mass * xdot[AT.VELOCITY],
                               vehicle.mass, env.gravity)[:2]
        np.testing.assert_allclose(H[:, NUM_ESTIMATED:], ExtractGradient(accel), rtol=0,
                                   atol=1e-11)
        _, H = kalman.cable_encoder(z, 1.5, NUM_ESTIMATED + 1)
        r, s = x[AT.R], x[AT.S]
        angles = cable_angles((x[AT.PHI], x[AT.THETA], 0.0),
                              (r, s, np.sqrt(q[1] * q[1] - r * r - s * s)))
        np.testing.assert_allclose(H[:, NUM_ESTIMATED + 1], ExtractGradient(angles)[:, 1],
                                   rtol=0, atol=1e-12)


def test_rescaled_cable_keeps_the_cable_direction_and_angular_rate() -> None:
    """A load 1.1 m out on a 1.2 m cable (66 degrees) seen on a 1.5 m cable: the same
    direction, the offset scaled by 1.5 / 1.2, inside the new sphere; velocities other than
    the load's untouched."""
    x = np.arange(12, dtype=float) * 0.1
    x[AT.R], x[AT.S], x[AT.R_DOT], x[AT.S_DOT] = 1.1, 0.2, 0.3, -0.4
    y = rescaled_cable(x, 1.2, 1.5)
    np.testing.assert_allclose(y[AT.LOAD_OFFSET], x[AT.LOAD_OFFSET] * 1.25, rtol=1e-15)
    np.testing.assert_allclose(y[AT.LOAD_RATE], x[AT.LOAD_RATE] * 1.25, rtol=1e-15)
    np.testing.assert_array_equal(y[:AT.R], x[:AT.R])
    # and the other way: 1.1 m on the 1.2 m cable is an offset a 0.9 m cable could not hold
    # as such; rescaled, it lies at the same angle inside it
    z = rescaled_cable(x, 1.2, 0.9)
    assert np.hypot(z[AT.R], z[AT.S]) < 0.9
    assert np.arctan2(z[AT.S], z[AT.R]) == pytest.approx(np.arctan2(0.2, 1.1), abs=1e-15)


def test_cable_belief_block_reads_its_lengths_from_the_ports() -> None:
    block = CableBelief(None, 1.5)
    context = block.CreateDefaultContext()
    x = np.zeros(12)
    x[AT.R] = 0.6
    block.GetInputPort("prediction_state").FixValue(context, x)
    block.GetInputPort("source_parameters").FixValue(context, [1.8, 1.2])
    assert block.GetOutputPort("prediction_state").Eval(context)[AT.R] == pytest.approx(0.75)
    assert not block.HasInputPort("target_parameters")
    with pytest.raises(ValueError, match="source_length"):
        CableBelief(0.0, 1.0)


def test_adaptive_lqr_redesigns_on_the_identified_load(vehicle, env, weights) -> None:
    """Believing 1.5 kg on 1.5 m, told 1.8 kg on 1.2 m: after its discrete update the gain
    is Drake's LQR on the true load (the same design, to rounding) and the hover input the
    true weight's; an estimate within the tolerance changes nothing."""
    rule = AdaptationRule(period=0.5, tolerance=0.01)
    controller = AdaptiveLqrController(vehicle, LoadParams(), env, weights, rule)
    context = controller.CreateDefaultContext()
    hover = controller.design.model.hover_state((0.0, 0.0, -2.0))
    controller.GetInputPort("prediction_state").FixValue(context, hover)
    controller.GetInputPort("reference").FixValue(context, hover)
    for estimate, redesigns in (([1.505, 1.495], 0.0), ([1.8, 1.2], 1.0)):
        controller.GetInputPort("load_parameters").FixValue(context, estimate)
        context.SetDiscreteState(controller.EvalUniquePeriodicDiscreteUpdate(context))
        assert controller.GetOutputPort("redesigns").Eval(context)[0] == redesigns
    truth = design_lqr(vehicle, LoadParams(mass=1.8, cable_length=1.2), env, weights)
    state = context.get_discrete_state_vector().value()
    np.testing.assert_allclose(state[7:].reshape(3, 12), truth.K, rtol=1e-12, atol=1e-12)
    u = controller.GetOutputPort("u").Eval(context)
    np.testing.assert_allclose(u, [0.0, 0.0, -(vehicle.mass + 1.8) * env.gravity], atol=1e-9)


def test_adaptive_nmpc_predicts_with_the_identified_load(vehicle, env, weights) -> None:
    """The NMPC believing 1.5 kg on 1.5 m, told 1.8 kg on 1.2 m at its first update: it
    predicts with that model (no rebuild: the same OCP object), its sphere bound is the
    1.2 m cable's, its terminal weight the Riccati solution on the true load, and from the
    true hover state with the hover reference it commands the true hover input."""
    settings = NmpcSettings()
    controller = NmpcController(vehicle, LoadParams(), env, settings, weights=weights,
                                adaptation=AdaptationRule(0.5, 0.01))
    ocp = controller.ocp
    context = controller.CreateDefaultContext()
    truth = PredictionModel(vehicle.mass, 1.8, 1.2, env.gravity)
    hover = truth.hover_state((0.0, 0.0, -2.0))
    controller.GetInputPort("prediction_state").FixValue(context, hover)
    controller.GetInputPort("reference_preview").FixValue(
        context, np.tile(hover, controller.preview.count))
    controller.GetInputPort("load_parameters").FixValue(context, [1.8, 1.2])
    context.SetDiscreteState(controller.EvalUniquePeriodicDiscreteUpdate(context))
    assert controller.ocp is ocp and ocp.model == truth
    assert ocp.swing_limit == pytest.approx(ocp.swing_c2 * 1.2**2)
    reference = NmpcController(vehicle, LoadParams(mass=1.8, cable_length=1.2), env, settings,
                               weights=weights)
    np.testing.assert_allclose(ocp.P, reference.ocp.P, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(controller.GetOutputPort("u").Eval(context),
                               truth.hover_input(), atol=1e-6)


def _scenario_data(**sections) -> dict:
    data = {"duration": 1.0, "reference": {"kind": "hover"}, "load": {"mass": 1.8,
                                                                       "cable_length": 1.2}}
    data.update(sections)
    return data


@pytest.mark.parametrize("sections, key", [
    ({"model": {"load_mass": -1.0}}, "model.load_mass"),
    ({"model": {"cable_length": 0.0}}, "model.cable_length"),
    ({"model": {"stiffness": 1.0}}, "model.stiffness"),
    ({"estimator": {"identify": []}}, "estimator.identify"),
    ({"estimator": {"identify": ["load_mass", "load_mass"]}}, "estimator.identify"),
    ({"estimator": {"identify": ["drag"]}}, "estimator.identify"),
    ({"estimator": {"adaptive": True}}, "estimator.adaptive"),
    # the offset the believed 2 m cable could hold but the true 1.2 m one cannot
    ({"model": {"cable_length": 2.0}, "initial": {"load_offset": [1.3, 0.0]}},
     "initial.load_offset"),
], ids=lambda v: v if isinstance(v, str) else "")
def test_bad_belief_and_identification_input_is_one_line_naming_the_key(sections, key) -> None:
    with pytest.raises(ScenarioError) as error:
        scenario_from_data(_scenario_data(**sections), "bad.toml")
    assert error.value.key == key
    assert "\n" not in str(error.value) and str(error.value).startswith("bad.toml: ")


def test_model_defaults_to_the_truth_and_reads_the_belief() -> None:
    plain = scenario_from_data(_scenario_data(), "a.toml")
    assert plain.model is None and plain.believed_load == plain.load
    believed = scenario_from_data(_scenario_data(model={"load_mass": 1.5}), "a.toml")
    assert believed.model == ModelBelief(load_mass=1.5, cable_length=1.2)
    assert believed.believed_load == dataclasses.replace(believed.load, mass=1.5)


def test_model_mismatch_scenario_is_a_wrong_model_identified_and_adapted() -> None:
    scenario = load_scenario(resolve_scenario("model_mismatch"))
    assert (scenario.load.mass, scenario.load.cable_length) == (1.8, 1.2)
    assert (scenario.believed_load.mass, scenario.believed_load.cable_length) == (1.5, 1.5)
    assert scenario.identify == ("load_mass", "cable_length") and scenario.adaptive
    assert scenario.feedback == "estimated" and not scenario.sensors.cable_encoder


def test_fisher_information_says_what_a_hover_and_a_swing_can_tell() -> None:
    """The filter-independent analysis (slung_drake.estimation.identifiability, docs/estimation.md):
    in a hover without swing the cable length is invisible and the mass is not separable from a free
    vertical force; with the vertical force held the mass is determined; a 0.5 m swing
    determines both. 5 s of the default sensors, 1.8 kg on 1.2 m."""
    from slung_drake.estimation.identifiability import cramer_rao_sigmas, fisher_information

    def sigmas(swing: float, vertical_free: bool) -> np.ndarray:
        theta = np.zeros(20)
        theta[AT.Z], theta[AT.R], theta[-2:] = -2.0, swing, (1.8, 1.2)
        free = np.zeros(20, dtype=bool)
        free[-2:], free[AT.SIZE + 2] = True, vertical_free
        return cramer_rao_sigmas(fisher_information(theta, 5.0), free)

    hover_free, hover_held = sigmas(0.0, True), sigmas(0.0, False)
    assert np.isinf(hover_free[-1]) and np.isinf(hover_free[-2])
    assert np.isinf(hover_held[-1]) and hover_held[-2] < 1e-3
    swing = sigmas(0.5, True)
    assert swing[-2] < 0.05 and swing[-1] < 0.01
