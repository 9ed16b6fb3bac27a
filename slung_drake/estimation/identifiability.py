"""What a flight can tell about the load: the Fisher information of (m, l) and the disturbance.

docs/estimation.md#identifiability. Independent of the filter: the prediction model
(:class:`~slung_drake.physics.dynamics.PredictionModel`) is flown noise-free by RK4 from a state
``x0`` under a constant input with constant disturbance forces ``d`` for a load mass m [kg]
and cable length l [m], and the measurements the EKF uses are sampled: the GNSS position
(3, every ``1 / position_rate`` s) and the accelerometer's body x, y specific force (2, every
``1 / acceleration_rate`` s; the body z component is not used,
:mod:`slung_drake.estimation.kalman`). Their sensitivities ``S = d y / d theta`` to ``theta = (x0,
d, m, l)`` (central differences) give the Fisher information ``F = S' W S`` with ``W`` the
measurement noise's inverse variances: ``sqrt(diag(F^-1))`` is the best standard deviation any
unbiased estimator can reach (Cramer-Rao), a zero singular value a direction nothing in the flight
determines. The attitude measurements do not depend on the load (the rates drive it) and are left
out.

Run ``python -m slung_drake.estimation.identifiability`` for the table of docs/estimation.md.
"""

from __future__ import annotations

import numpy as np

from slung_drake.layouts import NUM_PREDICTION_STATES, PredictionState
from slung_drake.params import EstimatorParams, SensorParams, VehicleParams
from slung_drake.physics.dynamics import NUM_DISTURBANCES, PredictionModel
from slung_drake.physics.frames import specific_force
from slung_drake.physics.jacobians import rk4_steps

__all__ = ["PARAMETER_NAMES", "measurements", "fisher_information", "cramer_rao_sigmas"]

#: theta's order: the initial state, the disturbance forces, the load mass and cable length.
PARAMETER_NAMES = (tuple(f"x0[{i}]" for i in range(NUM_PREDICTION_STATES))
                   + ("f_qx", "f_qy", "f_qz", "f_lx", "f_ly", "f_lz", "m", "l"))
_NX, _ND = NUM_PREDICTION_STATES, NUM_DISTURBANCES
_STEP = 0.01  # s: RK4 step, the accelerometer's and the filter's default period


def measurements(theta: np.ndarray, quad_mass: float, gravity: float, u: np.ndarray,
                 duration: float, sensors: SensorParams) -> np.ndarray:
    """The noise-free position and accelerometer samples (stacked, (K,)) of a flight of
    ``duration`` [s] from ``theta = (x0 (12,), d (6,), m, l)`` under the input ``u`` (3,)."""
    x, d = theta[:_NX].copy(), theta[_NX:_NX + _ND]
    model = PredictionModel(quad_mass, float(theta[-2]), float(theta[-1]), gravity)
    steps = int(round(duration / _STEP))
    every_position = int(round(1.0 / (sensors.position_rate * _STEP)))
    every_acceleration = max(int(round(1.0 / (sensors.acceleration_rate * _STEP))), 1)
    samples = []
    for k in range(1, steps + 1):
        x = rk4_steps(model, x[:, None], u[:, None], _STEP, 1, d)[:, 0]
        if k % every_position == 0:
            samples.extend(x[PredictionState.POSITION])
        if k % every_acceleration == 0:
            xdot = model.derivatives(x, u, d)
            body = specific_force((x[PredictionState.PHI], x[PredictionState.THETA], 0.0),
                                  quad_mass * xdot[PredictionState.VELOCITY], quad_mass,
                                  gravity)
            samples.extend(body[:2])
    return np.asarray(samples, dtype=float)


def _weights(duration: float, sensors: SensorParams, params: EstimatorParams) -> np.ndarray:
    """Inverse noise variances of :func:`measurements`' samples, in the same order."""
    position = sensors.sigma("position") ** -2
    acceleration = (sensors.sigma("acceleration") ** 2 + params.specific_force_sigma**2) ** -1
    steps = int(round(duration / _STEP))
    every_position = int(round(1.0 / (sensors.position_rate * _STEP)))
    every_acceleration = max(int(round(1.0 / (sensors.acceleration_rate * _STEP))), 1)
    weights = []
    for k in range(1, steps + 1):
        if k % every_position == 0:
            weights.extend([position] * 3)
        if k % every_acceleration == 0:
            weights.extend([acceleration] * 2)
    return np.asarray(weights)


def fisher_information(theta: np.ndarray, duration: float,
                       vehicle: VehicleParams | None = None, gravity: float = 9.81,
                       sensors: SensorParams | None = None,
                       params: EstimatorParams | None = None,
                       u: np.ndarray | None = None) -> np.ndarray:
    """F (20, 20) of ``theta`` (:data:`PARAMETER_NAMES`) for the flight of
    :func:`measurements` (defaults: the paper's vehicle, the default sensors and filter
    settings; ``u``: the hover input of theta's load)."""
    vehicle = vehicle or VehicleParams()
    sensors = sensors or SensorParams()
    params = params or EstimatorParams()
    theta = np.asarray(theta, dtype=float)
    if u is None:
        u = np.array([0.0, 0.0, -(vehicle.mass + theta[-2]) * gravity])
    columns = []
    for j in range(theta.size):
        h = 1e-6 * max(1.0, abs(theta[j]))
        step = np.zeros(theta.size)
        step[j] = h
        up = measurements(theta + step, vehicle.mass, gravity, u, duration, sensors)
        down = measurements(theta - step, vehicle.mass, gravity, u, duration, sensors)
        columns.append((up - down) / (2.0 * h))
    S = np.column_stack(columns)
    return S.T @ (S * _weights(duration, sensors, params)[:, None])


def cramer_rao_sigmas(F: np.ndarray, free: np.ndarray) -> np.ndarray:
    """``sqrt(diag(F^-1))`` over the ``free`` parameters (bool mask (20,)); the others are
    known. A direction F does not see gives infinity (its pseudo-inverse is not used)."""
    sub = F[np.ix_(free, free)]
    scale = np.sqrt(np.maximum(np.diag(sub), 1e-300))  # equilibrate: units differ
    eigenvalues, vectors = np.linalg.eigh(sub / np.outer(scale, scale))
    seen = eigenvalues > 1e-10 * eigenvalues.max()
    variance = (vectors[:, seen] ** 2 / eigenvalues[seen]).sum(axis=1) / scale**2
    unseen = (vectors[:, ~seen] ** 2).sum(axis=1) > 1e-12
    return np.where(unseen | (np.diag(sub) <= 1e-300), np.inf, np.sqrt(variance))


def _table() -> str:  # pragma: no cover - the docs' table, printed by __main__
    rows = ["| flight | free | sigma m [kg] | sigma l [m] |", "|---|---|---|---|"]
    for label, swing in (("hover, no swing", 0.0), ("free swing 0.5 m", 0.5)):
        theta = np.zeros(_NX + _ND + 2)
        theta[PredictionState.Z] = -2.0
        theta[PredictionState.R] = swing
        theta[-2:] = 1.8, 1.2
        F = fisher_information(theta, 5.0)
        for free_label, vertical, swing_free in (
                ("m, l, f_z", True, False), ("m, l (f_z held at 0)", False, False),
                ("m, l, the initial swing (f_z held)", False, True)):
            free = np.zeros(theta.size, dtype=bool)
            free[-2:] = True
            free[_NX + 2] = vertical
            free[PredictionState.R:_NX] = swing_free
            sigma = cramer_rao_sigmas(F, free)
            rows.append(f"| {label} | {free_label} | {sigma[-2]:.3g} | {sigma[-1]:.3g} |")
    return "\n".join(rows)


if __name__ == "__main__":  # pragma: no cover
    print(_table())
