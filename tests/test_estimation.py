"""Sensors, the EKF and offset-free control: the disturbance in the model, the disturbed
equilibrium, the sensors' statistics and timing, and the filter's convergence on an exact model.

The flights on the detailed plant (NEES, swing, steady offset) are in
tests/test_estimation_flights.py."""

from __future__ import annotations

import numpy as np
import pytest
from filter_harness import run_filter
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from slung_drake.control.nmpc.integrators import Rk4Integrator
from slung_drake.control.offset_free import target_correction
from slung_drake.estimation import kalman
from slung_drake.estimation.kalman import NO_LOAD_PARAMETERS
from slung_drake.layouts import PlantState, PredictionState
from slung_drake.params import (
    EstimatorParams,
    ParameterError,
    SensorParams,
)
from slung_drake.physics.dynamics import NUM_DISTURBANCES, PredictionModel, load_depth
from slung_drake.physics.frames import specific_force
from slung_drake.simulation.metrics import chi2_quantile
from slung_drake.systems.estimator import NUM_ESTIMATED, SlungLoadEstimator
from slung_drake.systems.sensors import Sensors, cable_angles

AT = PredictionState
DISTURBANCE = np.array([1.2, -0.6, 0.4, 0.5, 0.3, -0.2])  # N, wind-like magnitudes


def _samples(model: PredictionModel, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(count, AT.SIZE)) * 0.3
    U = np.tile(model.hover_input(), (count, 1)) + rng.normal(size=(count, 3)) * [0.3, 0.3, 3]
    return X, U


def _spd(rng: np.random.Generator, n: int) -> np.ndarray:
    """A random symmetric positive definite (n, n) matrix, eigenvalues in [0.1, 2.1]."""
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return (Q * rng.uniform(0.1, 2.1, n)) @ Q.T


def test_filter_propagation_is_the_rk4_step_and_its_transition_jacobian(model) -> None:
    """The EKF's compiled propagation against independent codings: the mean is the NMPC's RK4
    step under the disturbance (same arithmetic: rounding only), the covariance is
    ``Phi P Phi' + diag(q dt)`` with Phi's state block the integrator's own complex-step A
    (rounding only) and its disturbance block the central difference of the step in d
    (h = 1e-3 N: the step is smooth in d, the O(h^2) error measured < 1e-12; 1e-9 bounds it),
    and the disturbance rows the identity (a random walk)."""
    rng = np.random.default_rng(2)
    step = 0.005
    rk4 = Rk4Integrator(model, step, 1)
    X, U = _samples(model, 4, 2)
    for x, u in zip(X, U):
        z = np.concatenate([x, DISTURBANCE])
        P, q_dt = _spd(rng, NUM_ESTIMATED), rng.uniform(0.0, 1e-3, NUM_ESTIMATED)
        z_next, P_next = kalman.propagate(z, P, u, q_dt, step, NO_LOAD_PARAMETERS,
                                           *kalman.filter_constants(model))
        rk4.disturbance = DISTURBANCE
        x_plain, A, _ = rk4.integrate_with_sensitivities(x[None], u[None])
        np.testing.assert_allclose(z_next[:AT.SIZE], x_plain[0], rtol=0, atol=1e-14)
        np.testing.assert_array_equal(z_next[AT.SIZE:], DISTURBANCE)
        Phi = np.eye(NUM_ESTIMATED)
        Phi[:AT.SIZE, :AT.SIZE] = A[0]
        h = 1e-3
        for j in range(NUM_DISTURBANCES):
            force = h * np.eye(NUM_DISTURBANCES)[j]
            rk4.disturbance = DISTURBANCE + force
            up = rk4.integrate(x[None], u[None])[0]
            rk4.disturbance = DISTURBANCE - force
            down = rk4.integrate(x[None], u[None])[0]
            Phi[:AT.SIZE, AT.SIZE + j] = (up - down) / (2 * h)
        np.testing.assert_allclose(P_next, Phi @ P @ Phi.T + np.diag(q_dt), rtol=0, atol=1e-8)
        np.testing.assert_array_equal(P_next, P_next.T)


def test_joseph_correction_equals_the_textbook_formula() -> None:
    """The compiled Joseph-form correction (Cholesky of the innovation covariance) against
    the formula written with numpy's LU solve: two factorisations of one SPD system, so
    rounding only (1e-10 on O(1) entries); and it is a correction: the covariance shrinks
    along the measured directions (trace down)."""
    rng = np.random.default_rng(5)
    for rows in (1, 3, 7):
        z, P = rng.normal(size=NUM_ESTIMATED), _spd(rng, NUM_ESTIMATED)
        H = rng.normal(size=(rows, NUM_ESTIMATED))
        residual, variance = rng.normal(size=rows), rng.uniform(1e-4, 1.0, rows)
        S = H @ P @ H.T + np.diag(variance)
        K = np.linalg.solve(S, H @ P).T
        IKH = np.eye(NUM_ESTIMATED) - K @ H
        z_new, P_new = kalman.joseph_update(z, P, residual, H, variance, NUM_ESTIMATED)
        np.testing.assert_allclose(z_new, z + K @ residual, rtol=0, atol=1e-10)
        np.testing.assert_allclose(P_new, IKH @ P @ IKH.T + (K * variance) @ K.T, rtol=0,
                                   atol=1e-10)
        assert np.trace(P_new) < np.trace(P)


def test_a_schmidt_correction_holds_the_considered_components() -> None:
    """``held``: the components from it on keep their value (their gain rows are zero) and
    the covariance is the Joseph form with that gain, the textbook Schmidt-Kalman update
    (rounding only); the considered block itself is unchanged (nothing was learnt about
    it), its cross-covariance with the corrected states is not."""
    rng = np.random.default_rng(6)
    held = NUM_ESTIMATED - 2
    z, P = rng.normal(size=NUM_ESTIMATED), _spd(rng, NUM_ESTIMATED)
    H = rng.normal(size=(3, NUM_ESTIMATED))
    residual, variance = rng.normal(size=3), rng.uniform(1e-4, 1.0, 3)
    K = np.linalg.solve(H @ P @ H.T + np.diag(variance), H @ P).T
    K[held:] = 0.0
    IKH = np.eye(NUM_ESTIMATED) - K @ H
    z_new, P_new = kalman.joseph_update(z, P, residual, H, variance, held)
    np.testing.assert_array_equal(z_new[held:], z[held:])
    np.testing.assert_allclose(z_new, z + K @ residual, rtol=0, atol=1e-10)
    np.testing.assert_allclose(P_new, IKH @ P @ IKH.T + (K * variance) @ K.T, rtol=0,
                               atol=1e-10)
    np.testing.assert_allclose(P_new[held:, held:], P[held:, held:], rtol=0, atol=1e-12)
    assert np.abs(P_new[:held, held:] - P[:held, held:]).max() > 1e-3


def test_to_body_is_the_transpose_of_drakes_roll_pitch_yaw_rotation() -> None:
    """``to_body`` (numpy, any scalar type) against Drake's ``RollPitchYaw`` (the project's
    ZYX convention): the same rotation, so rounding only; for AutoDiffXd angles its
    derivative is the complex step's."""
    from pydrake.math import RollPitchYaw

    from slung_drake.systems.sensors import to_body

    rng = np.random.default_rng(4)
    for euler, v in zip(rng.uniform(-1.2, 1.2, (20, 3)), rng.normal(size=(20, 3))):
        R = RollPitchYaw(*euler).ToRotationMatrix().matrix()
        np.testing.assert_allclose(to_body(euler, v), R.T @ v, rtol=0, atol=1e-14)
        angles = InitializeAutoDiff(euler).reshape(-1)
        step = 1e-20
        for j in range(3):
            seeded = euler.astype(complex)
            seeded[j] += 1j * step
            np.testing.assert_allclose(
                ExtractGradient(to_body(angles, v))[:, j], to_body(seeded, v).imag / step,
                rtol=0, atol=1e-14)


def test_accelerometer_jacobian_matches_drake_autodiff_through_the_model(model) -> None:
    """The EKF's accelerometer prediction and Jacobian (complex step through the compiled
    model) against Drake's AutoDiffXd through ``PredictionModel.derivatives`` and
    ``specific_force``: two codings of the same closed form, rounding only."""
    X, U = _samples(model, 5, 7)
    for x, u in zip(X, U):
        z = np.concatenate([x, DISTURBANCE])
        value, H = kalman.accelerometer(z, u, NO_LOAD_PARAMETERS, *kalman.filter_constants(model))
        q = InitializeAutoDiff(z).reshape(-1)
        xdot = model.derivatives(q[:AT.SIZE], u, q[AT.SIZE:])
        reference = specific_force((q[AT.PHI], q[AT.THETA], 0.0 * q[AT.PHI]),
                                   model.quad_mass * xdot[AT.VELOCITY], model.quad_mass,
                                   model.gravity)[:2]
        np.testing.assert_allclose(value, ExtractValue(reference).reshape(-1), rtol=0,
                                   atol=1e-12)
        np.testing.assert_allclose(H, ExtractGradient(reference), rtol=0, atol=1e-11)


def test_cable_encoder_prediction_matches_drake_autodiff_through_cable_angles(model) -> None:
    """The EKF's cable-angle prediction and Jacobian (compiled, complex step in phi, theta,
    r, s) against Drake's AutoDiffXd through the sensors' own ``cable_angles`` at yaw 0: the
    same closed form, rounding only; no other state moves the angles (zero columns)."""
    l = model.cable_length
    rng = np.random.default_rng(8)
    for x in rng.normal(size=(6, AT.SIZE)) * 0.3:
        z = np.concatenate([x, DISTURBANCE])
        value, H = kalman.cable_encoder(z, l, -1)
        q = InitializeAutoDiff(z).reshape(-1)
        r, s = q[AT.R], q[AT.S]
        reference = cable_angles((q[AT.PHI], q[AT.THETA], 0.0 * r), (r, s, load_depth(r, s, l)))
        np.testing.assert_allclose(value, ExtractValue(reference).reshape(-1), rtol=0,
                                   atol=1e-14)
        np.testing.assert_allclose(H, ExtractGradient(reference), rtol=0, atol=1e-13)


def test_fused_filter_update_is_the_stacked_correction_then_the_prediction(model) -> None:
    """The compiled whole update against the same EKF assembled here from its parts, each
    tested above: the new channels' rows stacked in one Joseph correction at the prior
    (position ``p - age v``, roll and pitch ``- age`` times the gyro-driven Euler rates, the
    accelerometer, the encoder), then one RK4 propagation driven by the gyros' Euler rates at
    the corrected attitude. Same arithmetic in another order: rounding only. Channels not
    flagged new leave no trace, and with no channel new and no prediction nothing changes."""
    from slung_drake.systems.quadrotor import euler_rates

    constants = kalman.filter_constants(model)
    rng = np.random.default_rng(9)
    X, U = _samples(model, 4, 11)
    q_dt, h = rng.uniform(0.0, 1e-3, NUM_ESTIMATED), 0.01
    variance = rng.uniform(1e-4, 1e-2, kalman.NUM_MEASURED)
    layout = kalman.MEASURED_LAYOUT
    for case, (x, command) in enumerate(zip(X, U)):
        z, P = np.concatenate([x, DISTURBANCE]), _spd(rng, NUM_ESTIMATED) * 1e-2
        gyro = rng.normal(size=3) * 0.2
        measured, ages = rng.normal(size=kalman.NUM_MEASURED) * 0.1, rng.uniform(0, 0.02, 4)
        new = np.array([case % 2 == 0, True, case != 1, case >= 2])

        def driving(state: np.ndarray, command: np.ndarray = command,
                    gyro: np.ndarray = gyro) -> np.ndarray:
            u = command.copy()
            u[:2] = euler_rates(np.array([state[AT.PHI], state[AT.THETA], 0.0]), gyro)[:2]
            return u

        u = driving(z)
        rows, jacobians = [], []
        for k, (channel, (start, size)) in enumerate(layout.items()):
            if not new[k]:
                continue
            H = np.zeros((size, NUM_ESTIMATED))
            if channel == "position":
                H[:, AT.POSITION], H[:, AT.VELOCITY] = np.eye(3), -ages[k] * np.eye(3)
                predicted = H @ z
            elif channel == "attitude":
                H[[0, 1], [AT.PHI, AT.THETA]] = 1.0
                predicted = z[AT.ANGLES] - ages[k] * u[:2]
            elif channel == "acceleration":
                predicted, H = kalman.accelerometer(z, u, NO_LOAD_PARAMETERS, *constants)
            else:
                predicted, H = kalman.cable_encoder(z, model.cable_length, -1)
            rows.append(measured[start:start + size] - predicted)
            jacobians.append(H)
        used = np.concatenate([np.arange(start, start + size)
                               for k, (start, size) in enumerate(layout.values()) if new[k]])
        z_ref, P_ref = kalman.joseph_update(z, P, np.concatenate(rows),
                                            np.ascontiguousarray(np.vstack(jacobians)),
                                            variance[used], NUM_ESTIMATED)
        z_ref, P_ref = kalman.propagate(z_ref, P_ref, driving(z_ref), q_dt, h,
                                         NO_LOAD_PARAMETERS, *constants)
        z_new, P_new = kalman.filter_update(z, P, command, gyro, True, measured, ages, new,
                                            variance, q_dt, h, True, NUM_ESTIMATED,
                                            NO_LOAD_PARAMETERS, *constants)
        np.testing.assert_allclose(z_new, z_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(P_new, P_ref, rtol=0, atol=1e-12)
    nothing = np.zeros(4, dtype=bool)
    z_same, P_same = kalman.filter_update(z, P, command, gyro, True, measured, ages, nothing,
                                          variance, q_dt, h, False, NUM_ESTIMATED,
                                          NO_LOAD_PARAMETERS, *constants)
    np.testing.assert_array_equal(z_same, z)
    np.testing.assert_array_equal(P_same, P)


def test_a_force_on_the_quad_alone_accelerates_the_quad_alone_at_first(model) -> None:
    # At hover with the load at rest straight below, the cable is vertical: a horizontal
    # force f on the quad accelerates the quad alone, f / M, and the load is left behind.
    x, u = model.hover_state((0.0, 0.0, -2.0)), model.hover_input()
    d = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    xdot = model.derivatives(x, u, d)
    assert xdot[AT.VX] == pytest.approx(1.0 / model.quad_mass, rel=1e-12)
    # The load lags behind the quad: its offset accelerates backwards by the same amount.
    assert xdot[AT.R_DOT] == pytest.approx(-1.0 / model.quad_mass, rel=1e-12)


def test_disturbed_equilibrium_is_an_equilibrium(model) -> None:
    x_s, u_s = model.equilibrium((1.0, -2.0, -3.0), DISTURBANCE)
    np.testing.assert_allclose(model.derivatives(x_s, u_s, DISTURBANCE), 0.0, atol=1e-12)
    # The thrust carries weight and the disturbance: |T| = |(M + m) g e3 + f_q + f_l|.
    total = np.array([0.0, 0.0, -model.hover_thrust]) + DISTURBANCE[:3] + DISTURBANCE[3:]
    assert u_s[2] == pytest.approx(-np.linalg.norm(total), rel=1e-12)
    assert model.tension(x_s, u_s) > 0.0
    # Pushed in +x, the load trails in +x (r > 0) and the quad leans into the wind, nose up
    # (theta > 0: the thrust force T (cphi sth, ..) with T < 0 then points to -x).
    x_plus, _ = model.equilibrium((0.0, 0.0, 0.0), [2.0, 0.0, 0.0, 0.5, 0.0, 0.0])
    assert x_plus[AT.R] > 0.0 and x_plus[AT.THETA] > 0.0


def test_no_disturbance_no_correction(model) -> None:
    dx, u_s = target_correction(model, np.zeros(NUM_DISTURBANCES))
    np.testing.assert_array_equal(dx, 0.0)
    np.testing.assert_array_equal(u_s, model.hover_input())


def test_latency_of_a_sample_period_or_more_is_refused() -> None:
    with pytest.raises(ParameterError, match=r"^SensorParams.position_latency = 0.1 is invalid; "
                       r"allowed: a finite number in \[0, 0.1\)"):
        SensorParams(position_latency=0.1)
    with pytest.raises(ParameterError, match="SensorParams.rates_rate"):
        SensorParams(rates_rate=0.0)


def _sensor_log(params: SensorParams, vehicle, load, env, plant_state: np.ndarray,
                duration: float) -> dict[str, np.ndarray]:
    builder = DiagramBuilder()
    sensors = builder.AddSystem(Sensors(params, vehicle, load, env))
    for port, value in ((PlantState.PORT, plant_state), ("load_state", np.zeros(4)),
                        ("non_cable_force", np.zeros(3)), ("cable_force", np.zeros(3))):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), sensors.GetInputPort(port))
    logs = {c: LogVectorOutput(sensors.GetOutputPort(c), builder, 1e-3)
            for c in sensors.channels}
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(duration)
    context = simulator.get_context()
    return {c: log.FindLog(context).data().T for c, log in logs.items()}


def test_sensor_noise_has_the_stated_sigma_and_is_reproducible(vehicle, load, env) -> None:
    truth = np.zeros(PlantState.SIZE)
    truth[PlantState.POSITION] = (1.0, 2.0, -3.0)
    params = SensorParams(attitude_bias=(0.01, -0.02), rates_bias=(0.0, 0.0, 0.0))
    data = _sensor_log(params, vehicle, load, env, truth, 5.0)
    attitude = np.unique(data["attitude"], axis=0)  # one row per sample
    attitude = attitude[np.isfinite(attitude[:, -1])]
    count = 5.0 * params.attitude_rate  # samples in 5 s
    assert attitude.shape[0] == pytest.approx(count, abs=2)
    error = attitude[:, :2] - np.array(params.attitude_bias)
    # Sample std of n normal samples: relative standard error 1 / sqrt(2 n) (3.2 % for
    # n = 500); 15 % is more than 4.5 of them.
    np.testing.assert_allclose(np.std(error, axis=0), params.sigma("attitude"), rtol=0.15)
    # The bias is the mean: standard error sigma / sqrt(n) = 1.3e-4 rad; 6e-4 is ~4.5 of them.
    np.testing.assert_allclose(np.mean(error, axis=0), 0.0, atol=6e-4)
    again = _sensor_log(params, vehicle, load, env, truth, 5.0)
    np.testing.assert_array_equal(again["attitude"], data["attitude"])  # same seed, same noise
    other = _sensor_log(SensorParams(seed=1, attitude_bias=(0.01, -0.02)), vehicle, load, env,
                        truth, 5.0)
    assert not np.array_equal(other["attitude"], data["attitude"])


def test_sensor_rate_and_latency(vehicle, load, env) -> None:
    params = dict.fromkeys(("position_noise_density", "attitude_noise_density",
                            "rates_noise_density", "acceleration_noise_density"), 0.0)
    truth = np.zeros(PlantState.SIZE)
    truth[PlantState.POSITION] = (1.0, 2.0, -3.0)
    data = _sensor_log(SensorParams(**params, position_latency=0.03), vehicle, load, env,
                       truth, 0.5)
    stamps = data["position"][:, -1]
    # 10 Hz fixes sampled at k / 10 s; with 30 ms latency the one sampled at 0 appears at 0.03 s.
    published = np.unique(stamps[np.isfinite(stamps)])
    np.testing.assert_allclose(published, [0.0, 0.1, 0.2, 0.3, 0.4], atol=1e-12)
    first = int(np.argmax(np.isfinite(stamps)))
    assert first * 1e-3 == pytest.approx(0.03, abs=1.5e-3)
    np.testing.assert_allclose(data["position"][first, :3], truth[PlantState.POSITION])
    # A total force of zero (not even weight: something holds the vehicle) reads -g on the
    # accelerometer's body z, level attitude, z down.
    np.testing.assert_allclose(data["acceleration"][-1, :3], [0.0, 0.0, -env.gravity],
                               atol=1e-12)


def test_specific_force_at_hover_reads_minus_g(model) -> None:
    # Hovering, the total force is zero: an accelerometer reads -g along body z (z down).
    np.testing.assert_allclose(specific_force((0.0, 0.0, 0.0), np.zeros(3), 4.0, 9.81),
                               [0.0, 0.0, -9.81])


@pytest.mark.parametrize("cable", [False, True], ids=["no encoder", "cable encoder"])
def test_noise_free_filter_converges_to_the_true_state_and_disturbance(
        vehicle, load, env, model, cable) -> None:
    sensors = SensorParams.perfect() if cable else SensorParams(
        **dict.fromkeys(("position_noise_density", "attitude_noise_density",
                         "rates_noise_density", "acceleration_noise_density"), 0.0))
    estimator = SlungLoadEstimator(vehicle, load, env, sensors,
                                   # the truth below is the prediction model: no rotor drag
                                   EstimatorParams(specific_force_sigma=0.0, rotor_drag=False))
    # Truth: the load 0.4 m out and swinging, which the filter does not know (it starts with
    # the load straight below), and a constant disturbance on quad and load.
    x0 = model.hover_state((0.0, 0.0, -2.0))
    x0[AT.R], x0[AT.S_DOT] = 0.4, -0.3
    disturbance = DISTURBANCE if cable else np.array([1.2, -0.6, 0.4, 0.0, 0.0, 0.0])
    x, estimate, P = run_filter(model, estimator, x0, disturbance, 8.0, cable)
    # Exact model, noise-free measurements: what is left is the filter's numerical floor
    # (MIN_SIGMA = 1e-6 m, rad) amplified by the slow disturbance states; 1 mm, 1 mrad,
    # 1 mm/s bound it with margin (measured below 1e-4).
    np.testing.assert_allclose(estimate[:AT.SIZE], x, atol=1e-3)
    # The disturbance: what the quad's motion can tell apart. Vertically only the sum of the
    # forces on quad and load matters (the cable angles say nothing of the tension), so that
    # sum is what converges; horizontally quad and load forces separate with the encoder
    # through the swing's dynamics, more slowly: 0.05 N (1/300 of the load's weight) after 8 s.
    # With the encoder the vertical load force also changes the pendulum's frequency, which
    # couples the vertical sum to the slow horizontal split: 0.1 N there (measured 0.06).
    d_hat = estimate[AT.SIZE:]
    assert d_hat[2] + d_hat[5] == pytest.approx(disturbance[2] + disturbance[5],
                                                abs=0.1 if cable else 2e-2)
    horizontal = [0, 1, 3, 4] if cable else [0, 1]
    np.testing.assert_allclose(d_hat[horizontal], disturbance[horizontal], atol=5e-2)
    # ... and its covariance covers what error there is (the process noise keeps it open).
    sigma = np.sqrt(np.diag(P))
    assert np.all(np.abs(estimate[:AT.SIZE] - x) <= 3.0 * sigma[:AT.SIZE])


def test_chi2_quantile_matches_tables() -> None:
    # Standard tables: chi2(0.95, 2) = 5.991, chi2(0.99, 10) = 23.209.
    assert chi2_quantile(0.95, 2) == pytest.approx(5.991, abs=5e-4)
    assert chi2_quantile(0.99, 10) == pytest.approx(23.209, abs=5e-4)


def test_an_accelerometer_reading_the_model_cannot_explain_is_gated(model) -> None:
    """Innovation gating (kalman.GATE_SIGMA): an accelerometer reading 1e3 sigmas from the
    prediction (a slack cable's missing pull, say) leaves the update as if the channel had
    no new sample; one at 3 sigmas is used."""
    constants = kalman.filter_constants(model)
    rng = np.random.default_rng(3)
    z = np.concatenate([model.hover_state(), DISTURBANCE])
    P = _spd(rng, NUM_ESTIMATED) * 1e-2
    variance = np.full(kalman.NUM_MEASURED, 1e-2)
    command, gyro, ages = model.hover_input(), np.zeros(3), np.zeros(4)
    start, _ = kalman.MEASURED_LAYOUT["acceleration"]
    predicted, H = kalman.accelerometer(z, command, NO_LOAD_PARAMETERS, *constants)
    sigma = np.sqrt(np.diag(H @ P @ H.T) + variance[start:start + 2])
    only_accelerometer = np.array([False, False, True, False])

    def update(offset_sigmas: float):
        measured = np.zeros(kalman.NUM_MEASURED)
        measured[start:start + 2] = predicted + offset_sigmas * sigma
        return kalman.filter_update(z, P, command, gyro, False, measured, ages,
                                    only_accelerometer, variance, np.zeros(NUM_ESTIMATED),
                                    0.01, False, NUM_ESTIMATED, NO_LOAD_PARAMETERS, *constants)

    gated_z, gated_P = update(1e3)
    # a variance of 1e12 instead of 1e-2: what is left of the reading is ~1e-14 of it
    np.testing.assert_allclose(gated_z, z, rtol=0, atol=1e-9)
    np.testing.assert_allclose(gated_P, P, rtol=0, atol=1e-9)
    used_z, _ = update(3.0)
    assert np.max(np.abs(used_z - z)) > 1e-4
