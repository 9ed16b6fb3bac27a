"""``SlungLoadEstimator``: an extended Kalman filter on the prediction model, with disturbances.

It estimates the controllers' 12-state (prediction-model layout
:class:`~slung_drake.layouts.PredictionState`: inertial frame z down, SI units) and a constant
disturbance ``d = (f_q, f_l)`` [N] in I on quad and load
(:data:`slung_drake.physics.dynamics.DISTURBANCE_NAMES`), from the measurements of
:class:`~slung_drake.systems.sensors.Sensors`; the design is docs/estimation.md.

Model (the augmented state ``z = (x, d)``, 18):

* ``x_dot = f(x, (phi_dot, theta_dot, T), d)``, the prediction model with the disturbance
  (:meth:`slung_drake.physics.dynamics.PredictionModel.derivatives`): the thrust T is the
  controller's command, the roll and pitch rates are the gyros' body rates turned into Euler rates
  (:func:`slung_drake.systems.quadrotor.euler_rates`), which follows the vehicle's attitude better
  than the commanded rates the attitude loop lags behind;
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
  :func:`slung_drake.physics.frames.specific_force` of ``M p_ddot`` from the model at yaw 0:
  thrust acts along body z, so these components are the cable's (and the disturbance's)
  pull alone, which is what makes the swing observable from the vehicle. The body z
  component is the thrust the rotors actually give, which the command does not tell (the
  mixer clips, the rotors' thrust changes with airspeed): it is not used;
* the cable's body-frame angles :func:`slung_drake.systems.sensors.cable_angles` at yaw 0,
  when the encoder is fitted.

The accelerometer's Jacobian comes from the complex step through the NMPC's compiled model
(all 18 directions at once), the cable encoder's from the complex step through the angles.
One update (stack the new channels' rows, correct, predict) is one compiled call,
:func:`slung_drake.estimation.kalman.filter_update`; this block gathers the new samples and keeps
the filter's state.

In-flight identification (``EstimatorParams.identify``, docs/estimation.md#identifying-the-
load): the load mass m [kg] and/or the cable length l [m] are appended to z as random walks
(``load_mass_walk``, ``cable_length_walk``), started at the belief (the ``load`` this block is
built with) with the prior sigmas ``load_mass_sigma``, ``cable_length_sigma``; the model's
derivatives with respect to them come from the same complex step (the kernels take the load
parameters per seed column). After each update they are projected onto
:data:`~slung_drake.params.estimation.PARAMETER_BOUNDS`. While the mass is identified the
vertical disturbance forces are held at zero (zero prior, no walk): in a steady hover only
``m g + f_z`` shows in the measurements, so the two cannot both be free; the mass then
carries the thrust model's vertical error too.

A numerical floor ``MIN_SIGMA`` keeps the innovation covariance invertible for noise-free
sensors. Biases are not estimated (docs/estimation.md#what-is-not-modelled).

Ports:

* inputs ``"u"`` (3, :class:`~slung_drake.layouts.Input`: what the vehicle receives — the
  diagram feeds the controller's commanded rates and the mixer's ``applied_thrust``),
  ``"position"`` (4), ``"attitude"`` (3), ``"rates"`` (4), ``"acceleration"`` (4) and, with
  the encoder, ``"cable"`` (3): the :class:`Sensors` outputs, each the value then its sample time;
* outputs ``"prediction_state"`` (12, the state estimate; the load offset on the filter's own
  cable, the believed or the identified one), ``"disturbance"`` (6, [N]) and ``"covariance"``
  (n x n, row-major; states, disturbances, then the identified parameters, SI units squared;
  n = 18 + the number identified);
* with ``identify``: ``"load_parameters"`` (2: m [kg], l [m]; a parameter not identified is
  the belief), ``"load_parameter_sigma"`` (2: their standard deviations, 0 when not
  identified) and ``"confident_parameters"`` (2: for each parameter the latest estimate whose
  sigma was at most ``adaptation_sigma`` of it, the belief until there is one: what an
  adaptive controller flies on, docs/estimation.md#adaptation-that-waits).

The estimate is the prediction to the latest update time (a zero-order hold between updates,
so it lags the true state by at most one period ``1 / rate``).
"""

from __future__ import annotations

import math
import time

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from slung_drake.estimation import kalman, mhe
from slung_drake.estimation.kalman import NUM_ESTIMATED
from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, PredictionState
from slung_drake.params import (
    EnvironmentParams,
    EstimatorParams,
    LoadParams,
    SensorParams,
    VehicleParams,
)
from slung_drake.params.estimation import IDENTIFIABLE, PARAMETER_BOUNDS, SENSOR_CHANNELS
from slung_drake.physics.cable import inside_view
from slung_drake.physics.dynamics import NUM_DISTURBANCES, PredictionModel, rescaled_cable
from slung_drake.physics.rotor_drag import NO_ROTOR_DRAG, rotor_drag_gains
from slung_drake.systems.quadrotor import check_gimbal

__all__ = ["SlungLoadEstimator", "MIN_SIGMA", "NUM_ESTIMATED", "NUM_LOAD_PARAMETERS"]

#: Size of the ``"load_parameters"`` output: (m [kg], l [m]).
NUM_LOAD_PARAMETERS = len(IDENTIFIABLE)

#: Numerical floor of every measurement's standard deviation [its SI unit]: 1 um, 1 urad.
MIN_SIGMA = 1e-6
_NX, _ND = NUM_PREDICTION_STATES, NUM_DISTURBANCES
_AT = PredictionState
# The clock's discrete state: the estimate's time, then the last sample time per channel.
_TIME, _STAMPS = 0, 1


def _mhe_flight_state() -> dict:
    """The MHE's records of one flight, empty: the filter steps recorded (and how many since
    the start), the last solution's nodes by step, the next window's arrival cost, the
    rejected solves and whether the last one was."""
    return dict(records=[], recorded=0, solution={}, marginal=None, rejected=0,
                rejected_last=False)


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
        - load_parameters
        - load_parameter_sigma
        - confident_parameters

    The ``cable`` input exists only when ``sensors.cable_encoder`` is true, the
    ``load_parameters`` outputs only when ``params.identify`` names a parameter.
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
        #: the kernels' model constants and the rotor drag's gains (zeros without it)
        self._constants = kalman.filter_constants(
            self.model, rotor_drag_gains(vehicle, env) if params.rotor_drag else NO_ROTOR_DRAG)
        #: the identified parameters, in :data:`IDENTIFIABLE` order, appended to z
        self.identified = tuple(name for name in IDENTIFIABLE if name in params.identify)
        self._kinds = np.array([kalman.LOAD_PARAMETER_KINDS[n] for n in self.identified],
                               dtype=np.int64)
        self.size = NUM_ESTIMATED + len(self.identified)  #: n, the filter's state size
        self.belief = np.array([self.model.load_mass, self.model.cable_length])
        #: where each identified parameter sits in the (m, l) outputs
        self._parameter_index = np.array([IDENTIFIABLE.index(n) for n in self.identified],
                                         dtype=np.int64)
        self._bounds = np.array([PARAMETER_BOUNDS[n] for n in self.identified]).reshape(-1, 2)
        kalman.compile_kernels()
        self.channels = tuple(c for c in SENSOR_CHANNELS if c != "cable" or sensors.cable_encoder)
        self._q_dt = self._process_noise() * self.period
        #: the noise variance of each measured component [its SI unit squared], in the
        #: kernel's layout (:data:`slung_drake.estimation.kalman.MEASURED_LAYOUT`)
        self._variance = self._measurement_variance(params.specific_force_sigma)

        # Discrete state: the estimate, the disturbance and the covariance (each the output
        # port of its name, read without a computation), and the filter's clock.
        self._estimate = self.DeclareDiscreteState(_NX)
        self._disturbance = self.DeclareDiscreteState(_ND)
        self._covariance = self.DeclareDiscreteState(
            np.diag(self._initial_variance()).reshape(-1))
        clock = np.full(_STAMPS + len(SENSOR_CHANNELS), math.nan)
        clock[_TIME] = 0.0
        self._clock = self.DeclareDiscreteState(clock)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

        self._u = self.DeclareVectorInputPort("u", NUM_INPUTS)
        self._inputs = {c: self.DeclareVectorInputPort(c, SENSOR_CHANNELS[c] + 1)
                        for c in self.channels}
        self.DeclareStateOutputPort(PredictionState.PORT, self._estimate)
        self.DeclareStateOutputPort("disturbance", self._disturbance)
        self.DeclareStateOutputPort("covariance", self._covariance)
        if self.identified:
            self._parameters = self.DeclareDiscreteState(self.belief)
            sigma = np.zeros(NUM_LOAD_PARAMETERS)
            sigma[self._parameter_index] = [params.prior_sigma(n) for n in self.identified]
            self._parameter_sigma = self.DeclareDiscreteState(sigma)
            #: the parameters an adaptive controller flies on, and when they last changed
            self._confident = self.DeclareDiscreteState(self.belief)
            self.DeclareStateOutputPort("load_parameters", self._parameters)
            self.DeclareStateOutputPort("load_parameter_sigma", self._parameter_sigma)
            self.DeclareStateOutputPort("confident_parameters", self._confident)
        #: the fitted channels the correction uses: (position in the kernel's ``new``, index
        #: in SENSOR_CHANNELS (its stamp's place in the state), input port, start and size in
        #: the kernel's layout)
        self._corrections = tuple(
            (k, list(SENSOR_CHANNELS).index(c), self._inputs[c], start, size)
            for k, (c, (start, size)) in enumerate(kalman.MEASURED_LAYOUT.items())
            if c in self.channels)
        #: the moving-horizon estimator's settings and records (``identification_method =
        #: "mhe"``, :meth:`_moving_horizon`); None for the EKF alone
        self._mhe = None
        # noise-free sensors (perfect feedback's parameter observer) leave the window weighted
        # by MIN_SIGMA alone, a problem no model fits: the EKF identifies alone there
        noisy = any(sensors.sigma(c) > 0.0 for c in self.channels)
        if params.identification_method == "mhe" and self.identified and noisy:
            per_node, nodes, every = params.mhe_steps()
            self._mhe = dict(per_node=per_node, nodes=nodes, every=every,
                             defect_weight=1.0 / self._defect_variance(per_node * self.period),
                             variance=self._mhe_variance(), last_time=-math.inf,
                             solve_times=[], **_mhe_flight_state())

    def set_initial_estimate(self, context: Context, state: np.ndarray,
                             cable_length: float | None = None) -> None:
        """Start the filter at the true initial state (12,) the flight starts from: position,
        velocity and attitude as given (the vehicle knows where it is before it flies), the
        load at rest straight below unless ``initial_load_known`` (then its direction and
        angular rate on the true cable of ``cable_length`` [m] carried over to the filter's
        believed cable, :func:`~slung_drake.physics.dynamics.rescaled_cable`), no disturbance, the
        load parameters at the belief, the initial covariance of :class:`EstimatorParams`."""
        x = np.asarray(state, dtype=float).copy()
        if not self.initial_load_known:
            x[_AT.LOAD_OFFSET] = 0.0
            x[_AT.LOAD_RATE] = 0.0
        elif cable_length is not None and cable_length != self.model.cable_length:
            x = rescaled_cable(x, cable_length, self.model.cable_length)
        context.SetDiscreteState(self._estimate, x)
        context.SetDiscreteState(self._disturbance, np.zeros(_ND))

    def _measurement_variance(self, specific_force_sigma: float) -> np.ndarray:
        """Each measured component's noise variance (:data:`kalman.MEASURED_LAYOUT`; 1 for
        the channels the vehicle lacks): the sensor's, floored at :data:`MIN_SIGMA`, and
        for the accelerometer's body x and y ``specific_force_sigma`` [m/s^2] of model
        error beside it."""
        sigma = {c: max(self.sensors.sigma(c), MIN_SIGMA) for c in self.channels}
        sigma["acceleration"] = math.hypot(sigma["acceleration"], specific_force_sigma)
        variance = np.ones(kalman.NUM_MEASURED)
        for channel, (start, size) in kalman.MEASURED_LAYOUT.items():
            if channel in self.channels:
                variance[start:start + size] = sigma[channel] ** 2
        return variance

    def _mhe_variance(self) -> np.ndarray:
        """The window's measurement variances (10,): the EKF's layout with the MHE's model
        error of the accelerometer, and the accelerometer's body z after it
        (:data:`slung_drake.estimation.mhe.VERTICAL`) with the same."""
        variance = self._measurement_variance(self.params.mhe_specific_force_sigma)
        start, _ = kalman.MEASURED_LAYOUT["acceleration"]
        return np.append(variance, variance[start])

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
        if "load_mass" in self.identified:
            q[_NX + 2] = q[_NX + 5] = 0.0  # m g + f_z: the mass takes it (class docstring)
        walks = [p.walk(name) ** 2 for name in self.identified]
        return np.concatenate([q, walks])

    def _defect_variance(self, span: float) -> np.ndarray:
        """The variance of the model's error over ``span`` [s] per state (12,), the MHE's
        defect weights: the process noise's integral, and for the positions and the load's
        offset the integral of their rates' (``q span^3 / 3``), the densities scaled by
        ``mhe_model_noise_scale``."""
        q = self._process_noise()[:_NX]
        var = q * span
        var[_AT.POSITION] = q[_AT.VELOCITY] * span**3 / 3.0
        var[_AT.LOAD_OFFSET] = q[_AT.LOAD_RATE] * span**3 / 3.0
        return np.maximum(var * self.params.mhe_model_noise_scale**2, 1e-12)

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
        if "load_mass" in self.identified:
            sigma[_NX + 2] = sigma[_NX + 5] = 0.0  # held at 0 while m is identified
        priors = [p.prior_sigma(name) for name in self.identified]
        return np.concatenate([sigma, priors]) ** 2

    # The filter ----------------------------------------------------------------------------
    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        """Gather the samples new since the last update and run the compiled update
        (:func:`slung_drake.estimation.kalman.filter_update`: correct with them, predict one
        period)."""
        clock = context.get_discrete_state(self._clock).value().copy()
        estimate_time = clock[_TIME]
        gyro = self._inputs["rates"].Eval(context)
        # The kernel's per-update arguments (fresh per update: contexts share this system).
        measured = np.zeros(kalman.NUM_MEASURED)
        ages = np.zeros(len(kalman.MEASURED_LAYOUT))
        new = np.zeros(len(kalman.MEASURED_LAYOUT), dtype=bool)
        for k, index, port, start, size in self._corrections:
            sample = port.Eval(context)
            stamp = sample[-1]
            new[k] = math.isfinite(stamp) and stamp != clock[_STAMPS + index]
            if new[k]:
                clock[_STAMPS + index] = stamp
                ages[k] = estimate_time - stamp
                measured[start:start + size] = sample[:size]
        x = context.get_discrete_state(self._estimate).value()
        check_gimbal(x[_AT.THETA])
        t = context.get_time()
        parts = [x, context.get_discrete_state(self._disturbance).value()]
        if self.identified:
            parameters = context.get_discrete_state(self._parameters).value()
            parts.append(parameters[self._parameter_index])
        z0 = np.concatenate(parts)
        # a writable copy: the kernel is compiled for writable arrays only
        P0 = context.get_discrete_state(self._covariance).value().reshape(
            self.size, self.size).copy()
        command = self._u.Eval(context)
        vertical = math.nan  # the accelerometer's body z, for the MHE (the EKF uses x, y)
        if self._mhe is not None and new[kalman.ACCELERATION_CHANNEL]:
            vertical = float(self._inputs["acceleration"].Eval(context)[2])
        if self._mhe is None:
            z, P = kalman.filter_update(
                z0, P0, command, gyro[:3], math.isfinite(gyro[-1]), measured, ages, new,
                self._variance, self._q_dt, self.period, t > estimate_time, self.size,
                self._kinds, *self._constants)
        else:
            z, P = self._moving_horizon(z0, P0, command, gyro, np.append(measured, vertical),
                                        ages, new, t, t > estimate_time)
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(P))):
            # A diverged update (seen when an identified cable is driven far from the truth
            # and the load's offset crosses its sphere) is dropped: the estimate and its
            # covariance stay those of the last good update, the samples are consumed.
            discrete_state.set_value(self._clock, clock)
            return
        if t > estimate_time:
            clock[_TIME] = t
        if self.identified:
            self._store_parameters(z, P, discrete_state)
        self._keep_load_in_view(z)
        discrete_state.set_value(self._estimate, z[:_NX])
        discrete_state.set_value(self._disturbance, z[_NX:NUM_ESTIMATED])
        discrete_state.set_value(self._covariance, P.reshape(-1))
        discrete_state.set_value(self._clock, clock)

    def _moving_horizon(self, z0: np.ndarray, P0: np.ndarray, command: np.ndarray,
                        gyro: np.ndarray, measured: np.ndarray, ages: np.ndarray,
                        new: np.ndarray, t: float, predict: bool
                        ) -> tuple[np.ndarray, np.ndarray]:
        """The EKF's update with the MHE (:mod:`slung_drake.estimation.mhe`): the correction,
        the step recorded (prior, measurements with the accelerometer's body z appended,
        input), and every ``mhe_rate`` the window's identified parameters and their
        covariance put into the corrected estimate (:meth:`_solve_window`), then the
        prediction.

        The records live on the system, not in its context: one flight per estimator at a
        time (a flight that starts earlier than the last record clears them)."""
        state = self._mhe
        if t < state["last_time"]:
            state.update(_mhe_flight_state())
        state["last_time"] = t
        use_gyro = math.isfinite(gyro[-1])
        z, P = kalman.filter_update(
            z0, P0, command, gyro[:3], use_gyro, measured[:kalman.NUM_MEASURED], ages, new,
            self._variance,
            self._q_dt, self.period, False,
            # the parameters held (the MHE's) unless its last solve was rejected
            self.size if state["rejected_last"] else NUM_ESTIMATED, self._kinds,
            *self._constants)
        if not predict:
            return z, P
        records = state["records"]
        u = kalman._driving_input(z, command, gyro[:3], use_gyro)
        records.append((z0, P0, u, measured, ages, new, round(t / self.period)))
        state["recorded"] += 1
        span = state["per_node"] * state["nodes"]
        if len(records) > span + 1:
            del records[0]
        if len(records) > state["per_node"] and self._due():
            started = time.perf_counter()
            # the whole nodes of the records: the window grows to the horizon from the start
            whole = (len(records) - 1) // state["per_node"] * state["per_node"]
            # (the solve changes only the identified parameters: the attitude u is driven
            # at is the same)
            z, P = self._solve_window(z, P, records[len(records) - 1 - whole:])
            state["solve_times"].append(time.perf_counter() - started)
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(P))):
            return z, P
        return kalman.propagate(z, P, u, self._q_dt, self.period, self._kinds,
                                *self._constants)

    def _due(self) -> bool:
        """Whether the MHE runs at this update: every ``mhe_rate``, counted in records from
        the first, so that a solve's window of whole nodes starts at the oldest record (while
        the window grows, the first: the EKF's prior there is the flight's initial one; a
        window starting a few steps later would take the EKF's prior after those steps as
        its arrival cost, overconfident about the swing it has not yet seen)."""
        return (self._mhe["recorded"] - 1) % self._mhe["every"] == 0

    def _solve_window(self, z: np.ndarray, P: np.ndarray, records: list
                      ) -> tuple[np.ndarray, np.ndarray]:
        """The EKF's corrected ``(z, P)`` with the MHE's identified parameters and their
        posterior covariance (widened by the fit) put in; unchanged for a failed solve or one
        whose fit is worse than ``mhe_max_fit`` (counted).

        The initial guess is warm: the last solution's node where it had one at the same
        step, the EKF's prior at the steps after it, the EKF's corrected state at the end,
        and the EKF's current c. The next window's arrival cost is this one's marginal at
        its start (:func:`slung_drake.estimation.mhe.marginal_prior`) once the window is
        full."""
        state = self._mhe
        K = state["per_node"]
        N = (len(records) - 1) // K
        nc = self.size - _NX
        last = state["solution"]
        steps = [records[k * K][6] for k in range(N + 1)]
        guess = [last.get(step, records[k * K][0][:_NX]) for k, step in enumerate(steps[:-1])]
        # the arrival cost: the last window's marginal where this window starts (sliding),
        # else the EKF's prior there (the first record while the window grows)
        marginal = state["marginal"]
        prior, prior_covariance = (marginal[1:] if marginal and marginal[0] == steps[0]
                                   else records[0][:2])
        window = mhe.Window(
            nodes=np.array([*guess, z[:_NX]]),
            c=z[_NX:].copy(),
            U=self._step_inputs(records),
            measured=np.array([r[3] for r in records]),
            ages=np.array([r[4] for r in records]),
            new=np.array([r[5] for r in records]),
            variance=state["variance"], K=K, h=self.period,
            defect_weight=state["defect_weight"], kinds=self._kinds,
            constants=self._constants, prior=prior, prior_covariance=prior_covariance,
            bounds=self._bounds)
        state["marginal"] = None
        try:
            result = mhe.solve(window, iterations=self.params.mhe_iterations)
        except np.linalg.LinAlgError:
            return z, P
        if result.covariance.shape != (self.size, self.size) or nc != result.c.size:
            return z, P
        state["solution"] = dict(zip(steps, result.nodes))
        drop = state["every"] // K
        if N == state["nodes"] and drop < N:  # the window is full: the next one slides
            try:
                state["marginal"] = (steps[drop], *mhe.marginal_prior(window, result, drop))
            except np.linalg.LinAlgError:
                pass
        # a fit worse than the weights allow (chi^2 / n > 1: measured 4-7 where a saturating
        # LQR's first second breaks the model, 0.5 elsewhere) widens the posterior by it, the
        # a-posteriori variance of unit weight of least-squares adjustment
        if result.fit > self.params.mhe_max_fit:
            # the model cannot explain the window (measured: a saturating LQR's first second,
            # the vehicle yawing 3-6 degrees under the priority mixer, which the yaw-0 model
            # lacks): the EKF's estimate stays, the solve is counted as rejected
            state["rejected"] += 1
            state["rejected_last"] = True
            return z, P
        state["rejected_last"] = False
        # The EKF takes the identified parameters and their covariance, uncorrelated with its
        # states; its state estimate is not replaced by the window's end node (a feedback
        # that jumped at every solve cost the adaptive NMPC up to 50 % more quad RMSD, measured
        # on benchmarks/identification_class.py's draws)
        covariance = result.covariance * max(1.0, result.fit)
        z_new, P_new = z.copy(), P.copy()
        at = slice(NUM_ESTIMATED, self.size)
        z_new[at] = result.c[_ND:]
        P_new[at, :] = 0.0
        P_new[:, at] = 0.0
        P_new[at, at] = covariance[at, at]
        return z_new, P_new

    @staticmethod
    def _step_inputs(records: list) -> np.ndarray:
        """The model's input over each step of the window (S, 3): the roll and pitch rates
        the mean of those recorded at the step's two ends (the gyros there: the trapezoidal
        rule, where the filter, causal, holds the start's), the thrust the one recorded a
        step earlier (what the mixer reports at an update is the thrust of the step before
        it: the controllers' outputs change only after the update). Measured on the windows
        of a saturating LQR's hover, against holding both at the step's start: chi^2 281
        against 299 and the cable's bias +3.7 cm against +4.7 (1.9 kg on 1.1 m), with the
        start's thrust +7 cm, with the end's +18 cm; no change under the NMPC, whose input
        is held 20 ms."""
        u = np.array([r[2] for r in records])
        inputs = u[:-1].copy()
        inputs[:, :2] = 0.5 * (u[:-1, :2] + u[1:, :2])
        inputs[1:, 2] = u[:-2, 2]
        return inputs

    def mhe_solve_times(self) -> np.ndarray:
        """Wall times [s] of the MHE's solves so far (empty for the EKF alone)."""
        return np.array([] if self._mhe is None else self._mhe["solve_times"])

    def mhe_rejected(self) -> int:
        """The MHE's solves so far whose fit was worse than ``mhe_max_fit`` (not used)."""
        return 0 if self._mhe is None else self._mhe["rejected"]

    def _keep_load_in_view(self, z: np.ndarray) -> None:
        """The estimated load offset kept where the prediction model can hold it, within
        :data:`slung_drake.physics.cable.VIEW_RADIUS` of the (identified or believed) cable, in
        place (:func:`slung_drake.physics.cable.inside_view`): a constraint projection, as for the
        parameters' bounds. Without it an estimate driven past the sphere's edge (no cable encoder,
        the cable slack: measured in load_toss) stays there and the controller
        fed it loses the vehicle."""
        l = self.model.cable_length
        if "cable_length" in self.identified:
            l = float(z[NUM_ESTIMATED + self.identified.index("cable_length")])
        load = [PredictionState.R, PredictionState.S, PredictionState.R_DOT, PredictionState.S_DOT]
        z[load] = inside_view(*z[load], l)

    def _store_parameters(self, z: np.ndarray, P: np.ndarray,
                          discrete_state: DiscreteValues) -> None:
        """The identified parameters of z, projected onto their physical bounds (in place in
        z), and their sigmas, into the ``load_parameters`` groups; and each identified
        parameter whose sigma is at most ``adaptation_sigma`` of it into
        ``confident_parameters``."""
        identified = z[NUM_ESTIMATED:]
        np.clip(identified, self._bounds[:, 0], self._bounds[:, 1], out=identified)
        parameters, sigma = self.belief.copy(), np.zeros(NUM_LOAD_PARAMETERS)
        parameters[self._parameter_index] = identified
        sigma[self._parameter_index] = np.sqrt(np.maximum(
            np.diag(P)[NUM_ESTIMATED:], 0.0))
        discrete_state.set_value(self._parameters, parameters)
        discrete_state.set_value(self._parameter_sigma, sigma)
        confident = discrete_state.get_mutable_vector(self._confident).get_mutable_value()
        known = sigma[self._parameter_index] <= self.params.adaptation_sigma * identified
        confident[self._parameter_index[known]] = identified[known]
