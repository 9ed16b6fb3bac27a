"""``Sensors``: noisy, sampled, delayed measurements of the detailed plant's true state.

Channels (:data:`slung_drake.params.estimation.SENSOR_CHANNELS`), each sampled at its own rate
with white noise of standard deviation ``noise_density * sqrt(rate)``, a constant bias and a
latency (:class:`~slung_drake.params.SensorParams`; docs/estimation.md#sensors):

* ``"position"`` (3): the quad's CoG position in I (z down) [m] -- a GNSS fix;
* ``"attitude"`` (2): roll and pitch [rad] -- an IMU/AHRS attitude;
* ``"rates"`` (3): body rates (p, q, r) about the body axes [rad/s] -- the gyros;
* ``"cable"`` (2, only with ``cable_encoder``): the cable's direction in the body frame
  (:func:`cable_angles`) [rad] -- an encoder at the hitch.

Ports: inputs ``"plant_state"`` (12, detailed-plant layout
:class:`~slung_drake.layouts.PlantState`) and ``"load_state"`` (4,
:class:`~slung_drake.layouts.LoadState`); one output per channel, ``"<channel>"``, of the
channel's size plus one: the latest published measurement, then the time it was *sampled* [s]
(a consumer sees a new measurement when that time changes; before the first one it is NaN).

Timing: channel samples are taken at ``k / rate`` (k = 0, 1, ...) and published ``latency``
seconds later, by periodic discrete updates. Noise is a pure function of (seed, channel,
sample index), so a flight is reproducible and contexts are independent.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from slung_drake.dynamics import load_offset
from slung_drake.layouts import (
    NUM_LOAD_STATES,
    NUM_PLANT_STATES,
    LoadState,
    PlantState,
)
from slung_drake.params import SensorParams
from slung_drake.params.estimation import SENSOR_CHANNELS
from slung_drake.systems.quadrotor import rotation_matrix

__all__ = ["Sensors", "cable_angles", "channel_truth"]


def cable_angles(euler: Any, rho: Any) -> np.ndarray:
    """The cable's direction in the body frame as two angles [rad], any scalar type.

    With ``rho_b = R(phi, theta, psi)' rho`` the load offset in body axes (z down, the load
    below has ``rho_b_z > 0``): ``alpha = atan(rho_b_x / rho_b_z)`` (the cable swung forward,
    a rotation about body y) and ``beta = atan(rho_b_y / rho_b_z)`` (swung right, about body
    x). Hanging straight below a level quad both are 0.
    """
    rho_b = rotation_matrix(euler[0], euler[1], euler[2]).T @ np.asarray(rho)
    return np.array([np.arctan(rho_b[0] / rho_b[2]), np.arctan(rho_b[1] / rho_b[2])])


def channel_truth(channel: str, plant_state: np.ndarray, load_state: np.ndarray,
                  cable_length: float) -> np.ndarray:
    """The noise-free value of ``channel`` for a plant state (12,) and load state (4,)."""
    if channel == "position":
        return plant_state[PlantState.POSITION]
    if channel == "attitude":
        return plant_state[[PlantState.PHI, PlantState.THETA]]
    if channel == "rates":
        return plant_state[PlantState.BODY_RATES]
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
        output_ports:
        - position
        - attitude
        - rates
        - cable

    The ``cable`` output exists only when ``params.cable_encoder`` is true.
    """

    def __init__(self, params: SensorParams, cable_length: float) -> None:
        super().__init__()
        self.params = params
        self.cable_length = float(cable_length)
        self.channels = tuple(c for c in SENSOR_CHANNELS if c != "cable" or params.cable_encoder)
        self._plant = self.DeclareVectorInputPort(PlantState.PORT, NUM_PLANT_STATES)
        self._load = self.DeclareVectorInputPort("load_state", NUM_LOAD_STATES)
        for index, channel in enumerate(SENSOR_CHANNELS):
            if channel in self.channels:
                self._declare_channel(index, channel)

    def _declare_channel(self, index: int, channel: str) -> None:
        size = SENSOR_CHANNELS[channel] + 1  # value, sample time
        period = 1.0 / getattr(self.params, f"{channel}_rate")
        latency = getattr(self.params, f"{channel}_latency")
        blank = np.full(size, math.nan)
        published = self.DeclareDiscreteState(blank)
        sample = self._sampler(index, channel, period)
        if latency == 0.0:
            def publish_now(context: Context, state: DiscreteValues) -> None:
                state.set_value(published, sample(context))
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, publish_now)
        else:
            pending = self.DeclareDiscreteState(blank)

            def take(context: Context, state: DiscreteValues) -> None:
                state.set_value(pending, sample(context))

            def publish(context: Context, state: DiscreteValues) -> None:
                state.set_value(published, context.get_discrete_state(pending).value())
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, take)
            self.DeclarePeriodicDiscreteUpdateEvent(period, latency, publish)

        def calc(context: Context, output: BasicVector) -> None:
            output.SetFromVector(context.get_discrete_state(published).value())
        self.DeclareVectorOutputPort(channel, size, calc,
                                     {self.discrete_state_ticket(published)})

    def _sampler(self, index: int, channel: str, period: float):
        sigma = self.params.sigma(channel)
        bias = np.asarray(getattr(self.params, f"{channel}_bias"), dtype=float)

        def sample(context: Context) -> np.ndarray:
            t = context.get_time()
            k = int(round(t / period))
            noise = np.random.default_rng((self.params.seed, index, k)).standard_normal(
                SENSOR_CHANNELS[channel])
            truth = channel_truth(channel, self._plant.Eval(context), self._load.Eval(context),
                                  self.cable_length)
            return np.append(truth + bias + sigma * noise, t)
        return sample
