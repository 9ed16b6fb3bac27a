"""A noise-free harness for the EKF alone: the prediction model flown exactly, its measurements
fed to a :class:`SlungLoadEstimator` with the Sensors' timing (tests/test_estimation.py,
tests/test_identification.py)."""

from __future__ import annotations

import math

import numpy as np

from slung_drake.control.nmpc.integrators import Rk4Integrator
from slung_drake.layouts import PredictionState
from slung_drake.physics.dynamics import PredictionModel, load_depth
from slung_drake.physics.frames import specific_force
from slung_drake.systems.estimator import SlungLoadEstimator
from slung_drake.systems.sensors import cable_angles

AT = PredictionState


def run_filter(model: PredictionModel, estimator: SlungLoadEstimator, x0: np.ndarray,
               disturbance: np.ndarray, duration: float, cable: bool,
               manoeuvre: bool = True, history: list | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fly the exact prediction model (RK4 at the filter's period, the filter's own
    discretisation) with a pitch manoeuvre and feed the filter its noise-free measurements with
    the Sensors' timing: the sample taken at one tick is seen at the next. ``manoeuvre``
    False: the hover input held (a free swing). ``history``, if given, receives the
    estimator's context after each update (its outputs can be read there). Returns the final
    truth, the final estimate (x, d) and covariance (n, n)."""
    period = estimator.period
    truth = Rk4Integrator(model, period, 1)
    truth.disturbance = disturbance
    context = estimator.CreateDefaultContext()
    estimator.set_initial_estimate(context, x0, model.cable_length)
    x = x0.copy()
    x_prev, u_prev = x0.copy(), model.hover_input()
    stamps: dict[str, np.ndarray] = {}
    steps = int(round(duration / period))
    for k in range(steps + 1):
        t = k * period
        context.SetTime(t)
        u = model.hover_input() + (
            [0.0, 0.4 * math.sin(3.0 * t), 0.5 * math.cos(2.0 * t)] if manoeuvre else 0.0)
        for channel, rate in (("position", 10.0), ("attitude", 200.0), ("acceleration", 200.0),
                              ("cable", 100.0)):
            if channel == "cable" and not cable:
                continue
            if k > 0 and round((k - 1) * period * rate, 9) % 1 == 0:  # sampled last tick
                stamps[channel] = np.append(
                    measure(model, channel, x_prev, u_prev, disturbance), t - period)
            value = stamps.get(channel, np.full(estimator.GetInputPort(channel).size(), np.nan))
            estimator.GetInputPort(channel).FixValue(context, value)
        estimator.GetInputPort("rates").FixValue(context, np.full(4, np.nan))  # no gyros
        estimator.GetInputPort("u").FixValue(context, u_prev)  # flown since the last tick
        update = estimator.EvalUniquePeriodicDiscreteUpdate(context)
        context.SetDiscreteState(update)
        if history is not None:
            history.append((t, context.Clone()))
        if k == steps:
            break
        x_prev, u_prev = x.copy(), u
        x = truth.integrate(x[None], u[None])[0]
    estimate = np.concatenate([estimator.GetOutputPort(AT.PORT).Eval(context),
                               estimator.GetOutputPort("disturbance").Eval(context)])
    P = estimator.GetOutputPort("covariance").Eval(context).reshape(estimator.size, -1)
    return x, estimate, P


def measure(model: PredictionModel, channel: str, x: np.ndarray, u: np.ndarray,
             disturbance: np.ndarray) -> np.ndarray:
    """The noise-free measurement of ``channel`` for the prediction model's state x."""
    if channel == "position":
        return x[AT.POSITION]
    if channel == "attitude":
        return x[AT.ANGLES]
    if channel == "cable":
        r, s = x[AT.R], x[AT.S]
        return cable_angles((x[AT.PHI], x[AT.THETA], 0.0),
                            (r, s, load_depth(r, s, model.cable_length)))
    xdot = model.derivatives(x, u, disturbance)
    return specific_force((x[AT.PHI], x[AT.THETA], 0.0), model.quad_mass * xdot[AT.VELOCITY],
                          model.quad_mass, model.gravity)
