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

Discretisation: every ``1 / rate`` seconds the mean is integrated by one RK4 step
(:class:`slung_drake.nmpc.integrators.Rk4Integrator`) and the covariance with that step's own
Jacobian ``Phi = d z_next / d z`` (states and disturbances seeded by the complex step through
the RK4 step, one batch: exact for the scheme); ``Q_d = diag(q) dt``.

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

The accelerometer's Jacobian comes from the complex step through the NMPC's batched model
(:func:`slung_drake.nmpc.jacobians.prediction_rates`, one call for all 18 directions), the
cable encoder's from Drake's AutoDiffXd.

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

from slung_drake.dynamics import NUM_DISTURBANCES, PredictionModel, load_depth
from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, Input, PredictionState
from slung_drake.nmpc.integrators import Rk4Integrator
from slung_drake.nmpc.jacobians import COMPLEX_STEP, prediction_rates
from slung_drake.params import (
    EnvironmentParams,
    EstimatorParams,
    LoadParams,
    SensorParams,
    VehicleParams,
)
from slung_drake.params.estimation import SENSOR_CHANNELS
from slung_drake.systems.quadrotor import euler_rates
from slung_drake.systems.sensors import cable_angles, specific_force

__all__ = ["SlungLoadEstimator", "MIN_SIGMA", "NUM_ESTIMATED"]

#: Numerical floor of every measurement's standard deviation [its SI unit]: 1 um, 1 urad.
MIN_SIGMA = 1e-6
_NX, _ND = NUM_PREDICTION_STATES, NUM_DISTURBANCES
NUM_ESTIMATED = _NX + _ND  #: the augmented state (x, d)
_AT = PredictionState
_ANGLES = np.array([_AT.PHI, _AT.THETA])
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
        self._integrator = Rk4Integrator(self.model, self.period, 1)
        self.channels = tuple(c for c in SENSOR_CHANNELS if c != "cable" or sensors.cable_encoder)
        self._q = self._process_noise()
        self._sigma = {c: max(sensors.sigma(c), MIN_SIGMA) for c in self.channels}
        self._sigma["acceleration"] = math.hypot(self._sigma["acceleration"],
                                                 params.specific_force_sigma)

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
                 sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One Joseph-form update with innovation ``residual`` (m,), Jacobian ``H`` (m, 18)
        and independent measurement noises of standard deviations ``sigma`` (m,)."""
        variance = sigma**2
        HP = H @ P
        S = HP @ H.T + np.diag(variance)
        K = np.linalg.solve(S, HP).T
        IKH = np.eye(NUM_ESTIMATED) - K @ H
        return z + K @ residual, IKH @ P @ IKH.T + (K * variance) @ K.T

    def _measurement(self, channel: str, z: np.ndarray, value: np.ndarray, age: float,
                     u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Innovation and Jacobian (m, 18) of one channel's measurement ``value``, ``u`` the
        input driving the model (the gyros' attitude rates and the commanded thrust)."""
        rates = u[Input.RATES]
        if channel == "position":
            H = np.zeros((3, NUM_ESTIMATED))
            H[:, _AT.POSITION] = np.eye(3)
            H[:, _AT.VELOCITY] = -age * np.eye(3)
            return value - H @ z, H
        if channel == "attitude":
            H = np.zeros((2, NUM_ESTIMATED))
            H[[0, 1], _ANGLES] = 1.0
            return value - (z[_ANGLES] - age * rates), H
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
        and its Jacobian (2, 18): the model's ``M p_ddot`` through
        :func:`~slung_drake.systems.sensors.specific_force`, all 18 directions seeded by the
        complex step in one batched call of :func:`~slung_drake.nmpc.jacobians.prediction_rates`
        (exact to rounding; the model's zeta floor is far outside any flight it estimates)."""
        model = self.model
        Z = np.empty((NUM_ESTIMATED, NUM_ESTIMATED + 1), complex)
        Z.real = z[:, None]
        Z.imag = 0.0
        Z.imag[:, 1:] = COMPLEX_STEP * np.eye(NUM_ESTIMATED)
        U = np.broadcast_to(np.asarray(u, dtype=float)[:, None], (NUM_INPUTS, Z.shape[1]))
        xdot = prediction_rates(model, Z[:_NX], U, Z[_NX:])
        force = specific_force((Z[_AT.PHI], Z[_AT.THETA], 0.0 * Z[_AT.PHI]),
                               model.quad_mass * xdot[_AT.VELOCITY], model.quad_mass,
                               model.gravity)[:2]
        return force[:, 0].real, force[:, 1:].imag / COMPLEX_STEP

    def _attitude_rates(self, z: np.ndarray, gyro: np.ndarray, command: np.ndarray
                        ) -> np.ndarray:
        """Roll and pitch rates [rad/s] that drive the angles: the gyros' (Euler rates at the
        estimated attitude, yaw 0) once there is a gyro sample, else the command's."""
        if not np.all(np.isfinite(gyro)):
            return command[Input.RATES]
        return euler_rates(np.array([z[_AT.PHI], z[_AT.THETA], 0.0]), gyro[:3])[:2]

    def _predict(self, z: np.ndarray, P: np.ndarray, u: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Mean and covariance one period ahead under input ``u`` and the estimated d."""
        x, d = z[:_NX], z[_NX:]
        self._integrator.disturbance = d
        x_next, A, _, Ad = self._integrator.integrate_with_disturbance_sensitivities(
            x[None], u[None])
        Phi = np.eye(NUM_ESTIMATED)
        Phi[:_NX, :_NX], Phi[:_NX, _NX:] = A[0], Ad[0]
        z_next = z.copy()
        z_next[:_NX] = x_next[0]
        P_next = Phi @ P @ Phi.T + np.diag(self._q * self.period)
        return z_next, 0.5 * (P_next + P_next.T)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        data = context.get_discrete_state(self._group).value().copy()
        z, P = data[:_P], data[_P:_TIME].reshape(NUM_ESTIMATED, NUM_ESTIMATED)
        estimate_time = data[_TIME]
        gyro = self._inputs["rates"].Eval(context)
        command = self._u.Eval(context)
        u = command.copy()
        u[Input.RATES] = self._attitude_rates(z, gyro, command)
        residuals, jacobians, sigmas = [], [], []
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
            sigmas.append(np.full(residual.size, self._sigma[channel]))
        if residuals:
            z, P = self._correct(z, P, np.concatenate(residuals), np.concatenate(jacobians),
                                 np.concatenate(sigmas))
        t = context.get_time()
        if t > estimate_time:
            u[Input.RATES] = self._attitude_rates(z, gyro, command)
            z, P = self._predict(z, P, u)
            data[_TIME] = t
        data[:_P], data[_P:_TIME] = z, P.reshape(-1)
        discrete_state.set_value(self._group, data)
