"""``SlungLoadEstimator``: an extended Kalman filter on the prediction model, with disturbances.

It estimates the controllers' 12-state (prediction-model layout
:class:`~slung_drake.layouts.PredictionState`: inertial frame z down, SI units) and a constant
disturbance ``d = (f_q, f_l)`` [N] in I on quad and load
(:data:`slung_drake.dynamics.DISTURBANCE_NAMES`), from the measurements of
:class:`~slung_drake.systems.sensors.Sensors`; the design is docs/estimation.md.

Model (the augmented state ``z = (x, d)``, 18):

* ``x_dot = f(x, (phi_dot, theta_dot, T), d)``, the prediction model with the disturbance
  (:meth:`slung_drake.dynamics.PredictionModel.derivatives`): the thrust T is the controller's
  command, the roll and pitch rates are the gyros' body rates turned into Euler rates
  (:func:`slung_drake.systems.quadrotor.euler_rates`), which follows the vehicle's attitude
  better than the commanded rates the attitude loop lags behind;
* ``d_dot = w``: a random walk (white ``w`` of density ``quad_force_walk``,
  ``load_force_walk`` horizontally, ``vertical_force_walk`` vertically). Without the cable
  encoder the force on the load is not observable apart from the one on the quad (a steady
  load force, the load's offset it holds and an opposite force on the quad leave every
  vehicle measurement unchanged), so ``f_l`` is held at zero with zero variance and ``f_q``
  carries their sum, which is what the quad's position depends on;
* white process noise on the accelerations and on the attitude rates
  (:class:`~slung_drake.params.EstimatorParams`; the gyros' noise density is added to the
  latter).

Discretisation: every ``1 / rate`` seconds the mean is integrated by one RK4 step (the NMPC's
compiled model and step) and the covariance with that step's own Jacobian
``Phi = d z_next / d z`` (states and disturbances seeded by the complex step through the RK4
step: exact for the scheme); ``Q_d = diag(q) dt``.

Measurements, each used once when its sample time changes; all those new at an update are
stacked into one Joseph-form correction, linearised at the same prior (independent noises, so
for the linear channels it equals correcting them one by one):

* position ``p - age v`` (``age`` = the estimate's time minus the sample time: a first-order
  latency compensation), noise ``sigma_position``;
* roll and pitch ``(phi, theta) - age (phi_dot, theta_dot)``, noise ``sigma_attitude``;
* the specific force along body x and y,
  :func:`slung_drake.systems.sensors.specific_force` of ``M p_ddot`` from the model at yaw 0:
  thrust acts along body z, so these components are the cable's (and the disturbance's)
  pull alone, which is what makes the swing observable from the vehicle. The body z
  component is the thrust the rotors actually give, which the command does not tell (the
  mixer clips, the rotors' thrust changes with airspeed): it is not used;
* the cable's body-frame angles :func:`slung_drake.systems.sensors.cable_angles` at yaw 0,
  when the encoder is fitted.

The accelerometer's Jacobian comes from the complex step through the NMPC's compiled model
(all 18 directions at once), the cable encoder's from Drake's AutoDiffXd. The propagation, the
accelerometer and the correction are compiled kernels (:mod:`slung_drake.kalman`); this block
gathers the samples, builds the linear channels' rows and keeps the filter's state.

A numerical floor ``MIN_SIGMA`` keeps the innovation covariance invertible for noise-free
sensors. Biases are not estimated (docs/estimation.md#what-is-not-modelled).

Ports:

* inputs ``"u"`` (3, :class:`~slung_drake.layouts.Input`: what the vehicle receives — the
  diagram feeds the controller's commanded rates and the mixer's ``applied_thrust``),
  ``"position"`` (4), ``"attitude"`` (3), ``"rates"`` (4), ``"acceleration"`` (4) and, with
  the encoder, ``"cable"`` (3): the :class:`Sensors` outputs, each the value then its sample time;
* outputs ``"prediction_state"`` (12, the state estimate), ``"disturbance"`` (6, [N]) and
  ``"covariance"`` (18 x 18, row-major; states then disturbances, SI units squared).

The estimate is the prediction to the latest update time (a zero-order hold between updates,
so it lags the true state by at most one period ``1 / rate``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from slung_drake import kalman
from slung_drake.dynamics import NUM_DISTURBANCES, PredictionModel, load_depth
from slung_drake.kalman import NUM_ESTIMATED
from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, Input, PredictionState
from slung_drake.nmpc.jacobians import kernel_constants
from slung_drake.params import (
    EnvironmentParams,
    EstimatorParams,
    LoadParams,
    SensorParams,
    VehicleParams,
)
from slung_drake.params.estimation import SENSOR_CHANNELS
from slung_drake.systems.quadrotor import euler_rates
from slung_drake.systems.sensors import cable_angles

__all__ = ["SlungLoadEstimator", "MIN_SIGMA", "NUM_ESTIMATED"]

#: Numerical floor of every measurement's standard deviation [its SI unit]: 1 um, 1 urad.
MIN_SIGMA = 1e-6
_NX, _ND = NUM_PREDICTION_STATES, NUM_DISTURBANCES
_AT = PredictionState
_ANGLES = np.array([_AT.PHI, _AT.THETA])
#: The components of each channel the correction uses (the gyros drive the model instead; the
#: accelerometer's body z is not used: module docstring).
_MEASURED = {"position": 3, "attitude": 2, "acceleration": 2, "cable": 2}
# Discrete-state layout: z (18), P (18 x 18), estimate time, last sample time per channel.
_P = NUM_ESTIMATED
_TIME = _P + NUM_ESTIMATED**2
_STAMPS = _TIME + 1


def _autodiff_measurement(function: Callable[[np.ndarray], np.ndarray], z: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray]:
    """``function(z)`` and its Jacobian (m, 18), by Drake's AutoDiffXd."""
    values = function(InitializeAutoDiff(z).reshape(-1))
    return np.array([v.value() for v in values]), ExtractGradient(values)


class SlungLoadEstimator(LeafSystem):
    """EKF on the prediction model with a random-walk disturbance (module docstring).

    .. pydrake_system::

        name: SlungLoadEstimator
        input_ports:
        - u
        - position
        - attitude
        - rates
        - acceleration
        - cable
        output_ports:
        - prediction_state
        - disturbance
        - covariance

    The ``cable`` input exists only when ``sensors.cable_encoder`` is true.
    """

    def __init__(self, vehicle: VehicleParams, load: LoadParams, env: EnvironmentParams,
                 sensors: SensorParams, params: EstimatorParams,
                 initial_load_known: bool = False) -> None:
        super().__init__()
        #: whether :meth:`set_initial_estimate` takes the load's offset and rate as given
        self.initial_load_known = initial_load_known
        self.model = PredictionModel.from_params(vehicle, load, env)
        self.sensors, self.params = sensors, params
        self.period = 1.0 / params.rate
        self._constants = kernel_constants(self.model)
        kalman.compile_kernels()
        self.channels = tuple(c for c in SENSOR_CHANNELS if c != "cable" or sensors.cable_encoder)
        self._q = self._process_noise()
        sigma = {c: max(sensors.sigma(c), MIN_SIGMA) for c in self.channels}
        sigma["acceleration"] = math.hypot(sigma["acceleration"], params.specific_force_sigma)
        #: per channel, the noise variance of each measured component [its SI unit squared]
        self._variance = {c: np.full(size, sigma[c] ** 2) for c, size in _MEASURED.items()
                          if c in self.channels}
        # The linear channels' Jacobians (the position's velocity block is set per sample).
        self._H_position = np.zeros((3, NUM_ESTIMATED))
        self._H_position[:, _AT.POSITION] = np.eye(3)
        self._H_attitude = np.zeros((2, NUM_ESTIMATED))
        self._H_attitude[[0, 1], _ANGLES] = 1.0

        initial = np.full(_STAMPS + len(SENSOR_CHANNELS), math.nan)
        initial[:_P] = 0.0
        initial[_P:_TIME] = np.diag(self._initial_variance()).reshape(-1)
        initial[_TIME] = 0.0
        self._group = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

        self._u = self.DeclareVectorInputPort("u", NUM_INPUTS)
        self._inputs = {c: self.DeclareVectorInputPort(c, SENSOR_CHANNELS[c] + 1)
                        for c in self.channels}
        ticket = {self.discrete_state_ticket(self._group)}
        for name, start, size in ((PredictionState.PORT, 0, _NX), ("disturbance", _NX, _ND),
                                  ("covariance", _P, NUM_ESTIMATED**2)):
            self.DeclareVectorOutputPort(name, size, self._slice(start, size), ticket)

    def set_initial_estimate(self, context: Context, state: np.ndarray) -> None:
        """Start the filter at the true initial state (12,) the flight starts from: position,
        velocity and attitude as given (the vehicle knows where it is before it flies), the
        load at rest straight below unless ``initial_load_known``, no disturbance, the
        initial covariance of :class:`EstimatorParams`."""
        x = np.asarray(state, dtype=float).copy()
        if not self.initial_load_known:
            x[_AT.LOAD_OFFSET] = 0.0
            x[_AT.LOAD_RATE] = 0.0
        data = context.get_discrete_state(self._group).value().copy()
        data[:_NX], data[_NX:_P] = x, 0.0
        context.SetDiscreteState(self._group, data)

    def _slice(self, start: int, size: int):
        def calc(context: Context, output: BasicVector) -> None:
            output.SetFromVector(
                context.get_discrete_state(self._group).value()[start:start + size])
        return calc

    def _process_noise(self) -> np.ndarray:
        """Continuous process-noise densities squared (18,), per state (class docstring)."""
        p, s = self.params, self.sensors
        q = np.zeros(NUM_ESTIMATED)
        q[_AT.VELOCITY] = p.acceleration_noise**2
        q[_AT.LOAD_RATE] = p.load_acceleration_noise**2
        q[_AT.ANGLES] = p.attitude_noise**2 + s.rates_noise_density**2
        q[_NX:_NX + 2] = p.quad_force_walk**2
        q[_NX + 2] = p.vertical_force_walk**2
        if self.sensors.cable_encoder:
            q[_NX + 3:_NX + 5] = p.load_force_walk**2
            q[_NX + 5] = p.vertical_force_walk**2
        return q

    def _initial_variance(self) -> np.ndarray:
        p = self.params
        sigma = np.empty(NUM_ESTIMATED)
        sigma[_AT.POSITION] = p.initial_position_sigma
        sigma[_AT.VELOCITY] = p.initial_velocity_sigma
        sigma[_AT.ANGLES] = p.initial_attitude_sigma
        sigma[_AT.LOAD_OFFSET] = p.initial_load_sigma
        sigma[_AT.LOAD_RATE] = p.initial_load_rate_sigma
        sigma[_NX:] = p.initial_force_sigma
        if not self.sensors.cable_encoder:
            sigma[_NX + 3:] = 0.0  # f_l unobservable: held at 0 (docs/estimation.md)
        return sigma**2

    # The filter ----------------------------------------------------------------------------
    @staticmethod
    def _correct(z: np.ndarray, P: np.ndarray, residual: np.ndarray, H: np.ndarray,
                 variance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One Joseph-form update with innovation ``residual`` (m,), Jacobian ``H`` (m, 18)
        and independent measurement noises of variances ``variance`` (m,)."""
        return kalman.joseph_update(z, P, residual, np.ascontiguousarray(H), variance)

    def _measurement(self, channel: str, z: np.ndarray, value: np.ndarray, age: float,
                     u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Innovation and Jacobian (m, 18) of one channel's measurement ``value``, ``u`` the
        input driving the model (the gyros' attitude rates and the commanded thrust)."""
        if channel == "position":
            H = self._H_position.copy()
            H[:, _AT.VELOCITY] = -age * np.eye(3)
            return value - (z[_AT.POSITION] - age * z[_AT.VELOCITY]), H
        if channel == "attitude":
            return value - (z[_AT.ANGLES] - age * u[Input.RATES]), self._H_attitude
        if channel == "acceleration":
            predicted, H = self._specific_force(z, u)
            return value[:2] - predicted, H
        model = self.model

        def predict(q: np.ndarray) -> np.ndarray:
            r, s = q[_AT.R], q[_AT.S]
            return cable_angles((q[_AT.PHI], q[_AT.THETA], 0.0 * r),
                                (r, s, load_depth(r, s, model.cable_length)))
        predicted, H = _autodiff_measurement(predict, z)
        return value - predicted, H

    def _specific_force(self, z: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The accelerometer's body x and y [m/s^2] predicted from z (18,) under u at yaw 0,
        and its Jacobian (2, 18): :func:`slung_drake.kalman.accelerometer` (exact to
        rounding; the model's zeta floor is far outside any flight it estimates)."""
        return kalman.accelerometer(z, np.asarray(u, dtype=float), *self._constants)

    def _attitude_rates(self, z: np.ndarray, gyro: np.ndarray, command: np.ndarray
                        ) -> np.ndarray:
        """Roll and pitch rates [rad/s] that drive the angles: the gyros' (Euler rates at the
        estimated attitude, yaw 0) once there is a gyro sample, else the command's."""
        if not math.isfinite(gyro[-1]):  # its sample time: NaN before the first sample
            return command[Input.RATES]
        return euler_rates((float(z[_AT.PHI]), float(z[_AT.THETA]), 0.0),
                           gyro[:3].tolist())[:2]

    def _predict(self, z: np.ndarray, P: np.ndarray, u: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Mean and covariance one period ahead under input ``u`` and the estimated d."""
        return kalman.propagate(z, P, u, self._q * self.period, self.period,
                                *self._constants)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        data = context.get_discrete_state(self._group).value().copy()
        z, P = data[:_P].copy(), data[_P:_TIME].reshape(NUM_ESTIMATED, NUM_ESTIMATED).copy()
        estimate_time = data[_TIME]
        gyro = self._inputs["rates"].Eval(context)
        command = self._u.Eval(context)
        u = command.copy()
        u[Input.RATES] = self._attitude_rates(z, gyro, command)
        residuals, jacobians, variances = [], [], []
        for index, channel in enumerate(SENSOR_CHANNELS):
            if channel not in self.channels or channel == "rates":
                continue
            sample = self._inputs[channel].Eval(context)
            stamp = sample[-1]
            if not math.isfinite(stamp) or stamp == data[_STAMPS + index]:
                continue
            data[_STAMPS + index] = stamp
            residual, H = self._measurement(channel, z, sample[:-1], estimate_time - stamp, u)
            residuals.append(residual)
            jacobians.append(H)
            variances.append(self._variance[channel])
        if residuals:
            z, P = self._correct(z, P, np.concatenate(residuals), np.concatenate(jacobians),
                                 np.concatenate(variances))
        t = context.get_time()
        if t > estimate_time:
            u[Input.RATES] = self._attitude_rates(z, gyro, command)
            z, P = self._predict(z, P, u)
            data[_TIME] = t
        data[:_P], data[_P:_TIME] = z, P.reshape(-1)
        discrete_state.set_value(self._group, data)
