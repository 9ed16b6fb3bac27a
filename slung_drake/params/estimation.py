"""What the vehicle measures and how the state estimator weighs it (docs/estimation.md).

* :class:`SensorParams` -- the sensors of :class:`slung_drake.systems.sensors.Sensors`: a
  GNSS-like position fix, an IMU/AHRS-like attitude, body-rate and specific-force
  (accelerometer) measurement, and optionally an encoder at the hitch measuring the cable's
  angles in the body frame. Each channel has a rate
  [Hz], a white-noise density, a constant bias and a latency [s]. The per-sample standard
  deviation of a channel sampled at ``rate`` is ``noise_density * sqrt(rate)`` (the discrete
  equivalent of continuous white noise of that density, as IMU data sheets and Kalibr state it).
* :class:`EstimatorParams` -- the process noise, initial uncertainty and rate of the extended
  Kalman filter :class:`slung_drake.systems.estimator.SlungLoadEstimator`, and whether the
  controllers use its disturbance estimate (offset-free control).

Units are SI (m, s, rad, N); the inertial frame has z down; positions, forces and the
position bias are along the inertial axes, body rates and their bias about the body axes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from slung_drake.params.base import (
    NON_NEGATIVE,
    POSITIVE,
    ParamSet,
    Range,
    choice_field,
    flag_field,
    integer_field,
    ranged,
    subset_field,
)

__all__ = ["SensorParams", "EstimatorParams", "SENSOR_CHANNELS", "FEEDBACKS", "IDENTIFIABLE",
           "PARAMETER_BOUNDS", "IDENTIFICATION_METHODS"]

#: How the controllers learn the state: the true state (y = x, the paper's) or the estimate.
FEEDBACKS = ("perfect", "estimated")

_RATE = Range(0.0, 10_000.0, lo_open=True)  # Hz
_BIAS = Range(-1.0, 1.0)                     # SI units of the channel
_DENSITY = Range(0.0, 1.0)                   # SI units of the channel per sqrt(Hz)
_WALK = Range(0.0, 1e3)

#: The load parameters the EKF can identify in flight (``[estimator] identify``), in the order
#: they are appended to its state.
IDENTIFIABLE = ("load_mass", "cable_length")
#: Physical bounds [kg], [m] the identified parameters are kept inside (projected onto after
#: every update): a load of at least 10 g on a cable of at least 10 cm; at most 20 kg (beyond
#: any multirotor of this class) on a 10 m cable.
PARAMETER_BOUNDS = {"load_mass": (0.01, 20.0), "cable_length": (0.1, 10.0)}
#: How the identified parameters are estimated: the EKF's augmentation alone, or a
#: moving-horizon estimator over its recent records that resets its estimate at ``mhe_rate``
#: (:mod:`slung_drake.estimation.mhe`, docs/estimation.md#moving-horizon-identification).
IDENTIFICATION_METHODS = ("ekf", "mhe")

#: The sensor channels: name -> its size.
SENSOR_CHANNELS: dict[str, int] = {"position": 3, "attitude": 2, "rates": 3, "acceleration": 3,
                                   "cable": 2}


@dataclass(frozen=True)
class SensorParams(ParamSet):
    """Rates, noise, biases and latencies of the vehicle's sensors (module docstring).

    Defaults: a 10 Hz GNSS fix with ~2 cm noise (RTK-class), IMU/AHRS attitude, gyro rates and
    accelerometers at 100 Hz (the logging rate: faster samples would cut the plant's
    integration steps, and cost the flight a third more time, for no better estimate; see
    docs/estimation.md#measured-issue-12s-targets) with noise densities of 3e-4 rad/sqrt(Hz),
    0.1 degree/s/sqrt(Hz) with a bias of a few tenths of a degree per second, and
    200 ug/sqrt(Hz) (a mid-range MEMS part), no cable-angle encoder (its defaults apply when it
    is switched on), zero latencies. ``seed`` makes a flight reproducible.
    """

    seed: int = integer_field(0, Range(0, 2**32 - 1), "seed of the measurement noise")
    position_rate: float = ranged(10.0, _RATE, "GNSS fix rate [Hz]")
    position_noise_density: float = ranged(
        0.006, _DENSITY, "GNSS position noise density [m/sqrt(Hz)] (sigma = 1.9 cm at 10 Hz)")
    position_bias: tuple[float, float, float] = ranged(
        (0.0, 0.0, 0.0), _BIAS, "constant GNSS position bias in I [m]")
    position_latency: float = ranged(0.0, NON_NEGATIVE, "GNSS latency [s], < 1 / rate")
    attitude_rate: float = ranged(100.0, _RATE, "attitude (roll, pitch) rate [Hz]")
    attitude_noise_density: float = ranged(
        3e-4, _DENSITY, "attitude noise density [rad/sqrt(Hz)] (sigma = 0.17 deg at 100 Hz)")
    attitude_bias: tuple[float, float] = ranged((0.0, 0.0), _BIAS,
                                                "constant roll, pitch bias [rad]")
    attitude_latency: float = ranged(0.0, NON_NEGATIVE, "attitude latency [s], < 1 / rate")
    rates_rate: float = ranged(100.0, _RATE, "gyro rate [Hz]")
    rates_noise_density: float = ranged(
        1.7e-3, _DENSITY, "gyro noise density [rad/s/sqrt(Hz)] (sigma = 1.0 deg/s at 100 Hz)")
    rates_bias: tuple[float, float, float] = ranged(
        (0.005, -0.004, 0.003), _BIAS, "constant gyro bias about body x, y, z [rad/s]")
    rates_latency: float = ranged(0.0, NON_NEGATIVE, "gyro latency [s], < 1 / rate")
    acceleration_rate: float = ranged(100.0, _RATE, "accelerometer rate [Hz]")
    acceleration_noise_density: float = ranged(
        2e-3, _DENSITY, "accelerometer noise density [m/s^2/sqrt(Hz)] (sigma = 0.02 m/s^2 at "
        "100 Hz)")
    acceleration_bias: tuple[float, float, float] = ranged(
        (0.0, 0.0, 0.0), _BIAS, "constant accelerometer bias along body x, y, z [m/s^2]")
    acceleration_latency: float = ranged(0.0, NON_NEGATIVE,
                                         "accelerometer latency [s], < 1 / rate")
    cable_encoder: bool = flag_field(False, "whether an encoder measures the cable's angles")
    cable_rate: float = ranged(100.0, _RATE, "cable encoder rate [Hz]")
    cable_noise_density: float = ranged(
        5e-4, _DENSITY, "cable encoder noise density [rad/sqrt(Hz)] (sigma = 0.29 deg at 100 Hz)")
    cable_bias: tuple[float, float] = ranged((0.0, 0.0), _BIAS, "constant cable-angle bias [rad]")
    cable_latency: float = ranged(0.0, NON_NEGATIVE, "cable encoder latency [s], < 1 / rate")

    def _check_relations(self) -> None:
        for channel in SENSOR_CHANNELS:
            rate = getattr(self, f"{channel}_rate")
            latency = getattr(self, f"{channel}_latency")
            if latency >= 1.0 / rate:
                self._fail(f"{channel}_latency", latency,
                           f"a finite number in [0, {1.0 / rate:g}) (below one sample period)")

    def sigma(self, channel: str) -> float:
        """Per-sample noise standard deviation of ``channel`` [its unit]:
        ``noise_density * sqrt(rate)``."""
        return getattr(self, f"{channel}_noise_density") * math.sqrt(
            getattr(self, f"{channel}_rate"))

    @classmethod
    def perfect(cls) -> SensorParams:
        """Noise-free, bias-free sensors with the cable encoder on: the measurements a
        disturbance observer fed with the true state would have."""
        zero = {f"{c}_noise_density": 0.0 for c in SENSOR_CHANNELS}
        return cls(**zero, rates_bias=(0.0, 0.0, 0.0), cable_encoder=True)


@dataclass(frozen=True)
class EstimatorParams(ParamSet):
    """The EKF's rate, process noise and initial uncertainty (docs/estimation.md).

    Process noise densities are those of continuous white noise driving the named state's
    derivative: an unmodelled acceleration on the quad and on the load's offset, an attitude
    rate error, and the random walk of each disturbance force. The defaults were tuned on the
    bundled scenarios (docs/estimation.md#tuning).
    """

    feedback: str = choice_field("estimated", FEEDBACKS,
                                 "what the controllers see: the estimate or the true state")
    offset_free: bool = flag_field(
        False, "whether the controllers use the disturbance estimate (offset-free control)")
    rate: float = ranged(100.0, _RATE, "estimator update rate [Hz]")
    acceleration_noise: float = ranged(
        0.1, _WALK, "unmodelled acceleration of the quad [m/s^2/sqrt(Hz)]")
    load_acceleration_noise: float = ranged(
        0.3, _WALK, "unmodelled acceleration of the load's offset [m/s^2/sqrt(Hz)]")
    attitude_noise: float = ranged(0.05, _WALK, "roll and pitch rate error [rad/s/sqrt(Hz)]")
    quad_force_walk: float = ranged(
        1.0, _WALK, "random walk of the horizontal force on the quad [N/sqrt(s)]")
    load_force_walk: float = ranged(
        0.2, _WALK, "random walk of the horizontal force on the load [N/sqrt(s)]")
    vertical_force_walk: float = ranged(
        1.0, _WALK, "random walk of the vertical forces on quad and load [N/sqrt(s)] (thrust "
        "model error; wind is mostly horizontal)")
    rotor_drag: bool = flag_field(
        True, "whether the filter's model has the rotors' first-order flapping force on the "
        "quad (rotor drag, docs/estimation.md#rotor-drag-in-the-estimators-model)")
    specific_force_sigma: float = ranged(
        1.0, _WALK, "model error of the predicted body x, y specific force (blade flapping and "
        "rotor drag the prediction model lacks) [m/s^2]")
    initial_position_sigma: float = ranged(0.05, POSITIVE, "initial position uncertainty [m]")
    initial_velocity_sigma: float = ranged(0.1, POSITIVE, "initial velocity uncertainty [m/s]")
    initial_attitude_sigma: float = ranged(0.02, POSITIVE, "initial roll, pitch uncertainty [rad]")
    initial_load_sigma: float = ranged(
        0.5, POSITIVE, "initial load offset uncertainty [m] (the swing is not measured)")
    initial_load_rate_sigma: float = ranged(0.5, POSITIVE, "initial load rate uncertainty [m/s]")
    initial_force_sigma: float = ranged(2.0, POSITIVE, "initial disturbance uncertainty [N]")
    identify: tuple[str, ...] = subset_field(
        IDENTIFIABLE, "load parameters the filter identifies in flight, started at the belief")
    adaptive: bool = flag_field(
        False, "whether the controllers use the identified parameters (needs identify)")
    load_mass_sigma: float = ranged(
        0.5, POSITIVE, "prior uncertainty of the identified load mass [kg]")
    cable_length_sigma: float = ranged(
        0.3, POSITIVE, "prior uncertainty of the identified cable length [m] (0.5 m let the "
        "displaced start of scenario model_mismatch drive the estimate to 0.9 m before the swing "
        "was known, docs/estimation.md#identifying-the-load)")
    load_mass_walk: float = ranged(
        0.01, _WALK, "random walk of the identified load mass [kg/sqrt(s)] (keeps the filter "
        "listening: the plant is not the prediction model)")
    cable_length_walk: float = ranged(
        0.01, _WALK, "random walk of the identified cable length [m/sqrt(s)]")
    adaptation_period: float = ranged(
        0.5, Range(0.0, 60.0, lo_open=True),
        "how often an adaptive controller looks at the identified parameters [s]")
    adaptation_tolerance: float = ranged(
        0.01, Range(0.0, 1.0),
        "relative change of an identified parameter that makes an adaptive controller "
        "redesign (its gain, terminal weight, hover input) [-]")
    adaptation_sigma: float = ranged(
        0.1, Range(0.0, 1e3),
        "an identified parameter's standard deviation, relative to its value, at or below "
        "which adaptive controllers adopt it; they fly the belief until then [-]")
    identification_method: str = choice_field(
        "ekf", IDENTIFICATION_METHODS,
        "how the identified parameters are estimated: the EKF alone, or a moving-horizon "
        "estimator feeding it (needs identify)")
    mhe_horizon: float = ranged(1.0, Range(0.1, 10.0), "the MHE's window [s]")
    mhe_rate: float = ranged(5.0, Range(0.1, 100.0), "how often the MHE runs [Hz]")
    mhe_node_period: float = ranged(
        0.1, Range(0.0, 1.0, lo_open=True),
        "the MHE's spacing of state nodes [s] (a multiple of the filter's period)")
    mhe_iterations: int = integer_field(
        6, Range(1, 20), "most Gauss-Newton iterations per MHE solve (it stops when converged)")
    mhe_model_noise_scale: float = ranged(
        0.2, Range(0.0, 10.0, lo_open=True),
        "the MHE's model-error densities (its defect sigmas) relative to the EKF's process "
        "noise [-]")
    mhe_max_fit: float = ranged(
        3.0, Range(1.0, 1e6),
        "the worst cost per residual (chi^2 / n) of an MHE solve that is used; a worse one "
        "is rejected and counted, the EKF's estimate kept [-]")
    mhe_specific_force_sigma: float = ranged(
        0.03, _WALK, "the MHE's model error of the predicted body x, y specific force [m/s^2] "
        "(the EKF's is specific_force_sigma)")

    def _check_relations(self) -> None:
        if self.adaptive and not self.identify:
            self._fail("adaptive", self.adaptive,
                       "false unless identify names the parameters to adapt to")
        if self.identification_method == "mhe":
            if not self.identify:
                self._fail("identification_method", self.identification_method,
                           '"ekf" unless identify names the parameters to identify')
            period = 1.0 / self.rate
            for name, value in (("mhe_node_period", self.mhe_node_period),
                                ("mhe_horizon", self.mhe_horizon),
                                ("mhe_rate", 1.0 / self.mhe_rate)):
                unit = period if name == "mhe_node_period" else self.mhe_node_period
                steps = value / unit
                if round(steps) < 1 or abs(steps - round(steps)) > 1e-6 * steps:
                    shown = self.mhe_rate if name == "mhe_rate" else value
                    what = ("1 / a multiple of mhe_node_period" if name == "mhe_rate"
                            else "a multiple of " + ("1 / rate" if name == "mhe_node_period"
                                                     else "mhe_node_period"))
                    self._fail(name, shown, what)

    def mhe_steps(self) -> tuple[int, int, int]:
        """The MHE's filter steps per node, nodes per window and filter steps between
        solves."""
        period = 1.0 / self.rate
        per_node = round(self.mhe_node_period / period)
        return (per_node, round(self.mhe_horizon / self.mhe_node_period),
                round(1.0 / (self.mhe_rate * period)))

    def prior_sigma(self, name: str) -> float:
        """The prior standard deviation of the identified parameter ``name`` [kg or m]."""
        return getattr(self, f"{name}_sigma")

    def walk(self, name: str) -> float:
        """The random-walk density of the identified parameter ``name`` [kg or m per
        sqrt(s)]."""
        return getattr(self, f"{name}_walk")
