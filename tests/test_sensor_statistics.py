"""Sample statistics of every noisy sensor channel against its configured parameters.

The model under test (docs/estimation.md#sensors, :class:`SensorParams`): channel ``c`` is
sampled at ``k / rate`` and reads ``truth + bias + sigma n_k`` with ``n_k`` independent
standard normal vectors and ``sigma = noise_density * sqrt(rate)``; the sample is published
``latency`` seconds later. There is no bias random walk in the sensor model (``SensorParams``
has none: the bias is a constant), so what is pinned about walks is their absence: no drift of
the mean between halves of a record and no correlation between samples.

How: the :class:`Sensors` block is simulated alone on a constant plant state (nothing else in
the diagram), one simulation per group of channels that share a rate, with the other
channels slowed to one sample per 1000 s; n = 20 000 samples a channel, for the defaults
(cable encoder switched on, its defaults) and for one setting with a different seed and a
different rate, density, bias and latency on every channel. The seed makes every run, and
so every assertion's outcome, deterministic.

Confidence bounds: every assertion below is a two-sided test at ``ALPHA = 1e-4`` (a false
failure in fewer than 1 in 10^4 runs of a correct code with an arbitrary seed), Bonferroni-split
over the axes (or pairs) it covers:

* variance: ``sum (e - mean e)^2 / sigma^2 ~ chi2(n - 1)`` per axis and
  ``chi2(d (n - 1))`` pooled (exact for normal noise; quantiles by Wilson-Hilferty,
  :func:`_chi2`). The relative band is about ``4.1 sqrt(2 / n) = 4.1 %`` per axis at
  n = 20 000 (2.2 to 2.8 % pooled), so a density 10 % off (variance x 1.21 / 0.81) or a rate
  10 % off (variance x 1.1 / 0.91) fails it; the realised ratios lie within 2.5 % of 1;
* mean: ``mean(e) ~ N(bias, sigma^2 / n)`` (exact); the band is ``4.1 sigma / sqrt(n) =
  0.03 sigma``. The non-default biases are at least 1.5 sigma, so 10 % of them (>= 0.15 sigma)
  is outside. The default gyro bias (0.17 to 0.29 deg/s against a 1 deg/s sigma) would need
  ~2e5 samples for that; it is pinned exactly instead, by the difference of two runs with the
  same seed (the noise of sample k does not depend on the bias: it is drawn from
  ``(seed, channel, k)``, docs/estimation.md#sensors);
* no walk, white noise: the lag-L autocorrelation ``sum u_t u_{t+L} / (n - L)`` of the
  standardised noise ``u`` has mean 0 and variance ``1 / (n - L)`` (uncorrelated terms of
  unit variance); a sum of 2e4 such L-dependent terms with finite fourth moment is normal to
  well within the band's needs, and so is the difference of the two halves' means,
  ``N(0, 4 sigma^2 / n)``. Lags 1 and 256 (the noise is drawn in blocks of 256 samples, so a
  block drawn twice shows there); also the correlation between sample k of every two axes
  (a generator shared between channels shows there);
* rate and latency are deterministic: every sample's time stamp is ``k / rate`` (to 1e-9 s,
  event times are sums of floating-point periods) and the published sample changes exactly
  ``latency`` after it was taken (probed 1 us either side; latencies here are >= 1 ms, so
  10 % is >= 100 us).
"""

from __future__ import annotations

import dataclasses
import math
from functools import cache
from statistics import NormalDist

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from slung_drake.layouts import PlantState
from slung_drake.params import EnvironmentParams, LoadParams, SensorParams, VehicleParams
from slung_drake.params.estimation import SENSOR_CHANNELS
from slung_drake.systems.sensors import NOISE_BLOCK, Sensors

VEHICLE, LOAD, ENV = VehicleParams(), LoadParams(), EnvironmentParams()
ALPHA = 1e-4  #: false-failure probability of one assertion
SAMPLES = 20_000  #: samples a channel for the statistics
SLOW_RATE = 1e-3  #: [Hz] the rate of the channels a simulation does not look at

SETTINGS = {
    "default": SensorParams(cable_encoder=True),
    # Every channel's rate, density, bias and latency changed; biases >= 1.5 sigma.
    "custom": SensorParams(
        seed=20261221, cable_encoder=True,
        position_rate=40.0, position_noise_density=0.0035,            # sigma 0.0221 m
        position_bias=(0.06, -0.05, 0.04), position_latency=0.012,
        attitude_rate=250.0, attitude_noise_density=2e-4,             # sigma 3.16e-3 rad
        attitude_bias=(0.008, -0.006), attitude_latency=0.0015,
        rates_rate=250.0, rates_noise_density=4e-3,                   # sigma 0.0632 rad/s
        rates_bias=(-0.12, 0.15, 0.1), rates_latency=0.003,
        acceleration_rate=400.0, acceleration_noise_density=1.5e-3,   # sigma 0.030 m/s^2
        acceleration_bias=(0.06, -0.08, 0.05), acceleration_latency=0.0011,
        cable_rate=40.0, cable_noise_density=1.2e-3,                  # sigma 7.59e-3 rad
        cable_bias=(0.015, -0.02), cable_latency=0.007),
}
CHANNELS = tuple(SENSOR_CHANNELS)

# The constant true state: quad at (1, -2, -3) m, roll 0.1, pitch -0.2, yaw 0.3 rad, body
# rates (0.4, -0.5, 0.6) rad/s, the load hanging straight below (r = s = 0), no force on the
# vehicle (something holds it; not even its weight).
PHI, THETA, PSI = 0.1, -0.2, 0.3
PLANT_STATE = np.zeros(PlantState.SIZE)
PLANT_STATE[PlantState.POSITION] = (1.0, -2.0, -3.0)
PLANT_STATE[PlantState.EULER] = (PHI, THETA, PSI)
PLANT_STATE[PlantState.BODY_RATES] = (0.4, -0.5, 0.6)
# The truth, by hand. R = Rz(psi) Ry(theta) Rx(phi), so R' e3 is R's third row
# (-sin theta, cos theta sin phi, cos theta cos phi). Accelerometer: R' (0 / M - g e3) =
# -g R' e3. Cable: rho = (0, 0, l) (z down), rho_b = l R' e3, alpha = atan(rho_b_x / rho_b_z)
# = atan(-tan theta / cos phi), beta = atan(rho_b_y / rho_b_z) = atan(tan phi) = phi.
_THIRD_ROW = np.array([-math.sin(THETA), math.cos(THETA) * math.sin(PHI),
                       math.cos(THETA) * math.cos(PHI)])
TRUTH = {"position": np.array([1.0, -2.0, -3.0]), "attitude": np.array([PHI, THETA]),
         "rates": np.array([0.4, -0.5, 0.6]), "acceleration": -ENV.gravity * _THIRD_ROW,
         "cable": np.array([math.atan(-math.tan(THETA) / math.cos(PHI)), PHI])}


def _build(params: SensorParams, logged: tuple[str, ...] = CHANNELS
           ) -> tuple[Simulator, Sensors, dict]:
    """The Sensors block alone on the constant state; the outputs of the channels ``logged``
    logged at every step."""
    builder = DiagramBuilder()
    sensors = builder.AddSystem(Sensors(params, VEHICLE, LOAD, ENV))
    for port, value in ((PlantState.PORT, PLANT_STATE), ("load_state", np.zeros(4)),
                        ("non_cable_force", np.zeros(3)), ("cable_force", np.zeros(3))):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), sensors.GetInputPort(port))
    logs = {c: LogVectorOutput(sensors.GetOutputPort(c), builder) for c in logged}
    return Simulator(builder.Build()), sensors, logs


@cache
def _group(setting: str, rate: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``channel -> (stamps (m,), values (m, size))``: every distinct sample of the channels
    of ``setting`` at ``rate`` in ``[0, (SAMPLES + 1.5) / rate)``, the others slowed."""
    params = SETTINGS[setting]
    members = [c for c in CHANNELS if getattr(params, f"{c}_rate") == rate]
    slowed = dataclasses.replace(params, **{f"{c}_rate": SLOW_RATE for c in CHANNELS
                                            if c not in members})
    simulator, _, logs = _build(slowed, tuple(members))
    simulator.AdvanceTo((SAMPLES + 1.5) / rate)
    context = simulator.get_context()
    out = {}
    for channel in members:
        data = logs[channel].FindLog(context).data().T
        data = data[np.isfinite(data[:, -1])]
        _, first = np.unique(data[:, -1], return_index=True)
        out[channel] = data[first, -1], data[first, :-1]
    return out


def _record(setting: str, channel: str) -> tuple[np.ndarray, np.ndarray, float]:
    """``(stamps, noise, sigma)``: the first SAMPLES sample times of ``channel`` and the
    reading minus truth minus the configured bias (SAMPLES, size), and the configured sigma."""
    params = SETTINGS[setting]
    stamps, values = _group(setting, getattr(params, f"{channel}_rate"))[channel]
    bias = np.asarray(getattr(params, f"{channel}_bias"))
    return (stamps, values[:SAMPLES] - TRUTH[channel] - bias,
            getattr(params, f"{channel}_noise_density") * math.sqrt(
                getattr(params, f"{channel}_rate")))


def _z(tail: float) -> float:
    """The standard normal quantile with ``tail`` above it (exact: the standard library's
    inverse CDF; scipy.stats alone would add 0.8 s of import to the suite)."""
    return NormalDist().inv_cdf(1.0 - tail)


def _chi2(tail: float, dof: int, upper: bool) -> float:
    """The chi-square quantile of ``dof`` degrees of freedom with ``tail`` below it (or above
    it, ``upper``), by Wilson and Hilferty's cube-root normal approximation,
    ``dof (1 - 2 / (9 dof) +- z sqrt(2 / (9 dof)))^3``: its relative error is O(1 / dof),
    below 1e-6 at the 2e4 degrees of freedom here (checked against scipy.stats), against a
    band of +-4 %."""
    z = _z(tail) * (1.0 if upper else -1.0)
    return dof * (1.0 - 2.0 / (9.0 * dof) + z * math.sqrt(2.0 / (9.0 * dof))) ** 3


CASES = [(s, c) for s in SETTINGS for c in CHANNELS]
IDS = [f"{s}-{c}" for s, c in CASES]


@pytest.mark.parametrize("setting, channel", CASES, ids=IDS)
def test_samples_are_taken_at_k_over_rate(setting: str, channel: str) -> None:
    """The distinct samples published by ``t = (n + 1.5) / rate`` are exactly those at
    ``k / rate`` with ``k / rate + latency <= t``, none missing or extra: a rate 10 % off
    gives 10 % fewer or more samples and stamps off by up to 200 s."""
    rate = getattr(SETTINGS[setting], f"{channel}_rate")
    latency = getattr(SETTINGS[setting], f"{channel}_latency")
    stamps = _group(setting, rate)[channel][0]
    # k <= n + 1.5 - latency rate, latency rate < 1: the last, n + 1, is out unless it is
    # less than half a period old.
    count = SAMPLES + 1 + (1 if latency * rate <= 0.5 else 0)
    assert stamps.size == count
    np.testing.assert_allclose(stamps, np.arange(count) / rate, rtol=0.0, atol=1e-9)


@pytest.mark.parametrize("setting, channel", CASES, ids=IDS)
def test_noise_variance_is_density_squared_times_rate(setting: str, channel: str) -> None:
    """Per axis and pooled, ``sum (e - mean)^2 / sigma^2`` lies inside the chi-square band
    for the configured ``sigma = density sqrt(rate)`` (module docstring: ~4 % per axis)."""
    _, noise, sigma = _record(setting, channel)
    n, size = noise.shape
    squares = np.sum((noise - noise.mean(axis=0)) ** 2, axis=0) / sigma**2
    per_axis = ALPHA / size  # Bonferroni over the axes
    lo, hi = _chi2(per_axis / 2, n - 1, False), _chi2(per_axis / 2, n - 1, True)
    assert np.all((lo <= squares) & (squares <= hi)), (
        f"variance / sigma^2 per axis {squares / (n - 1)}, allowed [{lo / (n - 1):.4f}, "
        f"{hi / (n - 1):.4f}]")
    dof = size * (n - 1)
    lo, hi = _chi2(ALPHA / 2, dof, False), _chi2(ALPHA / 2, dof, True)
    assert lo <= squares.sum() <= hi, (
        f"pooled variance / sigma^2 {squares.sum() / dof}, allowed [{lo / dof:.4f}, "
        f"{hi / dof:.4f}]")


@pytest.mark.parametrize("setting, channel", CASES, ids=IDS)
def test_noise_mean_is_the_bias(setting: str, channel: str) -> None:
    """The reading's mean is truth plus the configured bias, per axis, inside
    ``z sigma / sqrt(n)`` (z for ALPHA split over the axes: 0.03 sigma)."""
    _, noise, sigma = _record(setting, channel)
    n, size = noise.shape
    band = _z(ALPHA / (2 * size)) * sigma / math.sqrt(n)
    assert np.all(np.abs(noise.mean(axis=0)) <= band), (
        f"mean minus truth minus bias {noise.mean(axis=0)}, allowed +-{band:.3g}")


@pytest.mark.parametrize("setting, channel", CASES, ids=IDS)
def test_noise_is_white_and_does_not_walk(setting: str, channel: str) -> None:
    """No random walk and no repeated noise: the standardised noise's autocorrelation at
    lags 1 and NOISE_BLOCK, and the difference between the means of the first and second
    halves, are inside their normal bands (module docstring). The sample mean is removed
    first (its own test pins it), which biases the correlation by -1 / n = -5e-5, nothing
    against the band of 0.03."""
    _, noise, sigma = _record(setting, channel)
    n, size = noise.shape
    u = (noise - noise.mean(axis=0)) / sigma
    z = _z(ALPHA / (2 * 2 * size))  # two lags, every axis
    for lag in (1, NOISE_BLOCK):
        correlation = np.sum(u[lag:] * u[:-lag], axis=0) / (n - lag)
        assert np.all(np.abs(correlation) <= z / math.sqrt(n - lag)), (
            f"lag-{lag} autocorrelation {correlation}, allowed +-{z / math.sqrt(n - lag):.3g}")
    half = n // 2
    drift = noise[half:2 * half].mean(axis=0) - noise[:half].mean(axis=0)
    band = _z(ALPHA / (2 * size)) * sigma * math.sqrt(2.0 / half)
    assert np.all(np.abs(drift) <= band), f"mean drift {drift}, allowed +-{band:.3g}"


@pytest.mark.parametrize("setting", list(SETTINGS))
def test_channels_and_axes_have_independent_noise(setting: str) -> None:
    """Sample k of every two axes (of one channel or of two, whatever their rates) has
    uncorrelated noise: ``|sum u_a u_b / n| <= z / sqrt(n)``, z for ALPHA split over the 78
    pairs of the 13 axes, sample means removed. The noise of sample k is drawn from
    ``(seed, channel, k)``, so a generator shared between channels gives a correlation of 1
    for channels of one size, whatever their rates."""
    columns = []
    for channel in CHANNELS:
        _, noise, sigma = _record(setting, channel)
        columns.extend(((noise - noise.mean(axis=0)) / sigma).T)
    u = np.array(columns)
    pairs = [(a, b) for a in range(len(u)) for b in range(a + 1, len(u))]
    n = u.shape[1]
    z = _z(ALPHA / (2 * len(pairs)))
    correlation = np.array([np.mean(u[a] * u[b]) for a, b in pairs])
    assert np.max(np.abs(correlation)) <= z / math.sqrt(n), (
        f"largest cross-correlation {np.max(np.abs(correlation)):.3g} (pair "
        f"{pairs[int(np.argmax(np.abs(correlation)))]}), allowed {z / math.sqrt(n):.3g}")


@pytest.mark.parametrize("setting", list(SETTINGS))
def test_bias_is_added_exactly(setting: str) -> None:
    """Same seed, with and without the biases: the readings differ by exactly the
    configured bias on every sample and channel (the noise does not depend on it). This pins
    the default gyro bias, which is too small against the noise for the mean test to see
    10 % of it."""
    params = SETTINGS[setting]
    unbiased = dataclasses.replace(params, **{
        f"{c}_bias": (0.0,) * size for c, size in SENSOR_CHANNELS.items()})
    readings = []
    for p in (params, unbiased):
        simulator, _, logs = _build(p)
        simulator.AdvanceTo(0.35)  # >= 3 samples of every channel
        readings.append({c: log.FindLog(simulator.get_context()).data().T
                         for c, log in logs.items()})
    for channel in CHANNELS:
        biased, plain = readings[0][channel], readings[1][channel]
        np.testing.assert_array_equal(biased[:, -1], plain[:, -1])  # same samples
        taken = np.isfinite(biased[:, -1])
        assert np.count_nonzero(taken) >= 3
        np.testing.assert_allclose(biased[taken, :-1] - plain[taken, :-1],
                                   np.broadcast_to(getattr(params, f"{channel}_bias"),
                                                   plain[taken, :-1].shape),
                                   rtol=0.0, atol=1e-12)


@pytest.mark.parametrize("setting", list(SETTINGS))
def test_each_sample_is_published_latency_after_it_is_taken(setting: str) -> None:
    """For samples k = 0, 1, 5 of every channel: 1 us before ``k / rate + latency`` the
    output still shows sample k - 1 (NaN before k = 0), 1 us after it shows sample k, with
    sample k's value from a run without latency (same seed: latency only delays)."""
    params = SETTINGS[setting]
    simulator, _, logs = _build(dataclasses.replace(
        params, **{f"{c}_latency": 0.0 for c in CHANNELS}))
    simulator.AdvanceTo(0.6)  # past sample 5 of every channel (the slowest: 10 Hz)
    taken = {c: {round(row[-1] * 1e9): row[:-1] for row in log.FindLog(
        simulator.get_context()).data().T if np.isfinite(row[-1])} for c, log in logs.items()}
    probes = []  # (time, channel, the sample index the output should show)
    for channel in CHANNELS:
        period = 1.0 / getattr(params, f"{channel}_rate")
        latency = getattr(params, f"{channel}_latency")
        for k in (0, 1, 5):
            probes += [(k * period + latency - 1e-6, channel, k - 1),
                       (k * period + latency + 1e-6, channel, k)]
    simulator, sensors, _ = _build(params)
    for time, channel, k in sorted(p for p in probes if p[0] > 0.0):
        simulator.AdvanceTo(time)
        out = sensors.GetOutputPort(channel).Eval(
            sensors.GetMyContextFromRoot(simulator.get_context()))
        if k < 0:
            assert np.all(np.isnan(out)), f"{channel} at {time} s: published before taken"
            continue
        stamp = k / getattr(params, f"{channel}_rate")
        assert out[-1] == pytest.approx(stamp, abs=1e-9), f"{channel} at {time} s"
        np.testing.assert_array_equal(out[:-1], taken[channel][round(stamp * 1e9)])
