"""``Sensors``: noisy, sampled, delayed measurements of the detailed plant's true state.

Channels (:data:`slung_drake.params.estimation.SENSOR_CHANNELS`), each sampled at its own rate
with white noise of standard deviation ``noise_density * sqrt(rate)``, a constant bias and a
latency (:class:`~slung_drake.params.SensorParams`; docs/estimation.md#sensors):

* ``"position"`` (3): the quad's CoG position in I (z down) [m] -- a GNSS fix;
* ``"attitude"`` (2): roll and pitch [rad] -- an IMU/AHRS attitude;
* ``"rates"`` (3): body rates (p, q, r) about the body axes [rad/s] -- the gyros;
* ``"acceleration"`` (3): the specific force along the body axes,
  ``R' (F_nc + F_c - M g e3) / M`` [m/s^2] with ``F_nc`` the plant's non-cable force (thrust,
  weight, drag) and ``F_c`` the cable's -- the accelerometers (at hover ``(0, 0, -g)``);
* ``"cable"`` (2, only with ``cable_encoder``): the cable's direction in the body frame
  (:func:`cable_angles`) [rad] -- an encoder at the hitch.

Ports: inputs ``"plant_state"`` (12, detailed-plant layout
:class:`~slung_drake.layouts.PlantState`) and ``"load_state"`` (4,
:class:`~slung_drake.layouts.LoadState`), ``"non_cable_force"`` and ``"cable_force"`` (3
each, [N] in I: the plant's and the load block's outputs of those names); one output per
channel, ``"<channel>"``, of the channel's size plus one: the latest published measurement,
then the time it was *sampled* [s] (a consumer sees a new measurement when that time
changes; before the first one it is NaN).

Timing: channel samples are taken at ``k / rate`` (k = 0, 1, ...) by periodic discrete
updates, one per distinct rate for all the channels of that rate. A channel without latency
keeps its latest sample as its state, and its output is that state. A channel with latency
keeps the two latest; its output shows the latest once it is ``latency`` seconds old, the one
before until then (``latency < 1 / rate``, so no more are in flight). (Two
periodic events per channel, sampling and publishing, would be simpler, but Drake drops a
periodic event that falls within rounding of another system event.) Noise is a pure function
of (seed, channel, sample index), drawn in blocks of samples, so a flight is reproducible and
contexts are independent.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from slung_drake.layouts import (
    NUM_LOAD_STATES,
    NUM_PLANT_STATES,
    LoadState,
    PlantState,
)
from slung_drake.params import EnvironmentParams, LoadParams, SensorParams, VehicleParams
from slung_drake.params.estimation import SENSOR_CHANNELS
from slung_drake.physics.dynamics import load_offset
from slung_drake.physics.frames import specific_force, to_body

__all__ = ["Sensors", "to_body", "cable_angles", "specific_force", "channel_truth"]

#: Samples per block of noise drawn at once for a channel (:meth:`Sensors._noise`).
NOISE_BLOCK = 256
#: A sample ``latency`` seconds old counts as published this much early [s]: event times are
#: sums of floating-point periods.
_TIME_TOLERANCE = 1e-9


def cable_angles(euler: Any, rho: Any) -> np.ndarray:
    """The cable's direction in the body frame as two angles [rad], any scalar type.

    With ``rho_b = R(phi, theta, psi)' rho`` the load offset in body axes (z down, the load
    below has ``rho_b_z > 0``): ``alpha = atan(rho_b_x / rho_b_z)`` (the cable swung forward,
    a rotation about body y) and ``beta = atan(rho_b_y / rho_b_z)`` (swung right, about body
    x). Hanging straight below a level quad both are 0.
    """
    rho_b = to_body(euler, rho)
    return np.array([np.arctan(rho_b[0] / rho_b[2]), np.arctan(rho_b[1] / rho_b[2])])


def channel_truth(channel: str, plant_state: np.ndarray, load_state: np.ndarray | None,
                  force: np.ndarray | None, vehicle_mass: float, gravity: float,
                  cable_length: float) -> np.ndarray:
    """The noise-free value of ``channel`` for a plant state (12,), load state (4,) and the
    total force on the vehicle in I (3,) [N]; the load state is read by ``"cable"`` only, the
    force by ``"acceleration"`` only (either may be None for the other channels)."""
    if channel == "position":
        return plant_state[PlantState.POSITION]
    if channel == "attitude":
        return plant_state[PlantState.PHI:PlantState.THETA + 1]
    if channel == "rates":
        return plant_state[PlantState.BODY_RATES]
    if channel == "acceleration":
        return specific_force(plant_state[PlantState.EULER], force, vehicle_mass, gravity)
    if channel == "cable":
        rho, _ = load_offset(load_state[LoadState.R], load_state[LoadState.S],
                             load_state[LoadState.R_DOT], load_state[LoadState.S_DOT],
                             cable_length)
        return cable_angles(plant_state[PlantState.EULER], rho)
    raise ValueError(f"unknown sensor channel {channel!r}; allowed: {', '.join(SENSOR_CHANNELS)}")


class Sensors(LeafSystem):
    """Sampled, noisy, biased, delayed measurements (module docstring).

    .. pydrake_system::

        name: Sensors
        input_ports:
        - plant_state
        - load_state
        - non_cable_force
        - cable_force
        output_ports:
        - position
        - attitude
        - rates
        - acceleration
        - cable

    The ``cable`` output exists only when ``params.cable_encoder`` is true.
    """

    def __init__(self, params: SensorParams, vehicle: VehicleParams, load: LoadParams,
                 env: EnvironmentParams) -> None:
        super().__init__()
        self.params = params
        self.vehicle_mass, self.gravity = vehicle.mass, env.gravity
        self.cable_length = load.cable_length
        self.channels = tuple(c for c in SENSOR_CHANNELS if c != "cable" or params.cable_encoder)
        self._noise_blocks: dict[int, tuple[int, np.ndarray]] = {}
        #: per channel index: the noise's standard deviation and the bias [the channel's unit]
        self._sigma = {i: params.sigma(c) for i, c in enumerate(SENSOR_CHANNELS)
                       if c in self.channels}
        self._bias = {i: np.asarray(getattr(params, f"{c}_bias"), dtype=float)
                      for i, c in enumerate(SENSOR_CHANNELS) if c in self.channels}
        self._plant = self.DeclareVectorInputPort(PlantState.PORT, NUM_PLANT_STATES)
        self._load = self.DeclareVectorInputPort("load_state", NUM_LOAD_STATES)
        self._non_cable = self.DeclareVectorInputPort("non_cable_force", 3)
        self._cable = self.DeclareVectorInputPort("cable_force", 3)
        # One periodic event per distinct rate samples every channel of that rate: the
        # plant's outputs are read once per instant, not once per channel.
        by_rate: dict[float, list] = {}
        for index, channel in enumerate(SENSOR_CHANNELS):
            if channel in self.channels:
                rate = getattr(params, f"{channel}_rate")
                by_rate.setdefault(rate, []).append(self._declare_channel(index, channel))
        for rate, members in by_rate.items():
            self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate, 0.0, self._taker(members))

    def _declare_channel(self, index: int, channel: str) -> tuple:
        """The channel's state and output port; returns what its periodic event needs:
        ``(state index, channel, index, size, period, delayed)``.

        Without latency the state is the latest sample and the output is that state (no
        computation when it is read); with latency it is the two latest samples, older first
        (latency < period, so one of them is out), and the output picks the published one."""
        size = SENSOR_CHANNELS[channel] + 1  # value, sample time
        latency = getattr(self.params, f"{channel}_latency")
        period = 1.0 / getattr(self.params, f"{channel}_rate")
        delayed = latency > 0.0
        samples = self.DeclareDiscreteState(np.full((2 if delayed else 1) * size, math.nan))
        if not delayed:
            self.DeclareStateOutputPort(channel, samples)
            return samples, channel, index, size, period, delayed

        def calc(context: Context, output: BasicVector) -> None:
            both = context.get_discrete_state(samples).value()
            latest = both[size:]
            out = latest[-1] + latency <= context.get_time() + _TIME_TOLERANCE
            output.SetFromVector(latest if out else both[:size])
        self.DeclareVectorOutputPort(channel, size, calc,
                                     {self.discrete_state_ticket(samples), self.time_ticket()})
        return samples, channel, index, size, period, delayed

    def _taker(self, members: list):
        """The periodic update that samples the channels ``members`` (all of one rate)."""
        reads_force = any(channel == "acceleration" for _, channel, *_ in members)
        reads_load = any(channel == "cable" for _, channel, *_ in members)

        def take(context: Context, state: DiscreteValues) -> None:
            t = context.get_time()
            plant = self._plant.Eval(context)
            # Only the inputs these channels read are evaluated (the forces cost a rotor model).
            force = (self._non_cable.Eval(context) + self._cable.Eval(context)
                     if reads_force else None)
            load = self._load.Eval(context) if reads_load else None
            for samples, channel, index, size, period, delayed in members:
                truth = channel_truth(channel, plant, load, force, self.vehicle_mass,
                                      self.gravity, self.cable_length)
                if delayed:
                    value = context.get_discrete_state(samples).value().copy()
                    value[:size] = value[size:]  # the latest becomes the older
                    latest = value[size:]
                else:
                    value = latest = np.empty(size)
                noise = self._noise(index, int(round(t / period)), size - 1)
                np.multiply(noise, self._sigma[index], out=latest[:-1])
                latest[:-1] += truth + self._bias[index]
                latest[-1] = t
                state.set_value(samples, value)
        return take

    def _noise(self, index: int, k: int, size: int) -> np.ndarray:
        """Standard normal noise (size,) of sample k of channel ``index``: row ``k % B`` of the
        block ``k // B`` drawn from the generator seeded ``(seed, index, k // B)``
        (B = :data:`NOISE_BLOCK`), so a pure function of (seed, channel, k); the channel's
        latest block is kept (one generator per B samples instead of one per sample)."""
        block, row = divmod(k, NOISE_BLOCK)
        cached = self._noise_blocks.get(index)
        if cached is None or cached[0] != block:
            draws = np.random.default_rng((self.params.seed, index, block)).standard_normal(
                (NOISE_BLOCK, size))
            self._noise_blocks[index] = cached = (block, draws)
        return cached[1][row]
