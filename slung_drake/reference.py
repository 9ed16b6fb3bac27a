"""Reference trajectories for the top-level controllers, and a Drake source that plays them.

A reference gives the desired 12-state (:data:`slung_drake.params.STATE_NAMES` order, inertial
frame, z down) as a function of time. The LQR uses one point per instant (``at``); the NMPC
uses the whole horizon (``sample``), which is why references are objects and not just signals.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Sequence

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from slung_drake.dynamics import NUM_STATES
from slung_drake.params import STATE_NAMES

__all__ = ["Reference", "ConstantReference", "WaypointReference", "LoadCircleReference",
           "ReferenceSource"]

_IDX = {name: i for i, name in enumerate(STATE_NAMES)}


class Reference(ABC):
    """The desired state over time."""

    @abstractmethod
    def at(self, t: float) -> np.ndarray:
        """Desired state (12,) at time ``t`` [s]."""

    def sample(self, t0: float, step: float, count: int) -> np.ndarray:
        """Desired states at ``t0 + k step`` for k = 0..count-1, shape (count, 12)."""
        return np.stack([self.at(t0 + k * step) for k in range(count)])


class ConstantReference(Reference):
    """A fixed set point, e.g. hover with the load at rest."""

    def __init__(self, state: Sequence[float]) -> None:
        state = np.asarray(state, dtype=float)
        if state.shape != (NUM_STATES,) or not np.all(np.isfinite(state)):
            raise ValueError(f"reference state must be {NUM_STATES} finite numbers, got {state}")
        self._state = state

    def at(self, t: float) -> np.ndarray:
        return self._state.copy()

    def sample(self, t0: float, step: float, count: int) -> np.ndarray:
        return np.tile(self._state, (count, 1))


class WaypointReference(Reference):
    """Straight segments between waypoints at constant speed, then hold the last waypoint.

    The quad is at ``waypoints[0]`` until ``start_time``, takes ``segment_time`` seconds per
    segment, and holds the last point afterwards. Velocities are the segment velocities (zero
    while holding); the load reference is no swing (r = s = 0) and the attitude reference level.
    """

    def __init__(self, waypoints: Sequence[Sequence[float]], segment_time: float,
                 start_time: float = 0.0) -> None:
        points = np.asarray(waypoints, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
            raise ValueError(f"waypoints must be a non-empty list of [x, y, z], got {waypoints}")
        if not (np.all(np.isfinite(points)) and segment_time > 0 and start_time >= 0):
            raise ValueError("waypoints must be finite, segment_time > 0 and start_time >= 0")
        self.waypoints, self.segment_time, self.start_time = points, segment_time, start_time

    @property
    def end_time(self) -> float:
        """Time the last waypoint is reached [s]."""
        return self.start_time + self.segment_time * (len(self.waypoints) - 1)

    def at(self, t: float) -> np.ndarray:
        x = np.zeros(NUM_STATES)
        segments = len(self.waypoints) - 1
        progress = (t - self.start_time) / self.segment_time
        if segments == 0 or progress <= 0:
            x[:3] = self.waypoints[0]
        elif progress >= segments:
            x[:3] = self.waypoints[-1]
        else:
            k = int(progress)
            a, b = self.waypoints[k], self.waypoints[k + 1]
            x[:3] = a + (progress - k) * (b - a)
            x[3:6] = (b - a) / self.segment_time
        return x


class LoadCircleReference(Reference):
    """Quad holds ``position``; the load follows a circle of ``radius`` with ``period``.

    ``r* = R cos(2 pi (t - t0) / P)``, ``s* = R sin(2 pi (t - t0) / P)`` and their rates, from
    ``start_time`` t0 on (load at rest straight below before it).
    """

    def __init__(self, position: Sequence[float], radius: float, period: float,
                 start_time: float = 0.0) -> None:
        position = np.asarray(position, dtype=float)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise ValueError(f"position must be 3 finite numbers, got {position}")
        if not (radius > 0 and period > 0 and start_time >= 0):
            raise ValueError("radius and period must be > 0 and start_time >= 0")
        self.position, self.radius, self.period = position, radius, period
        self.start_time = start_time

    def at(self, t: float) -> np.ndarray:
        x = np.zeros(NUM_STATES)
        x[:3] = self.position
        if t >= self.start_time:
            omega = 2 * np.pi / self.period
            angle = omega * (t - self.start_time)
            x[_IDX["r"]], x[_IDX["s"]] = self.radius * np.cos(angle), self.radius * np.sin(angle)
            x[_IDX["r_dot"]] = -self.radius * omega * np.sin(angle)
            x[_IDX["s_dot"]] = self.radius * omega * np.cos(angle)
        return x


class ReferenceSource(LeafSystem):
    """Outputs ``"reference"`` (12) = ``reference.at(t)``; keeps the object for the NMPC."""

    def __init__(self, reference: Reference) -> None:
        super().__init__()
        self.reference = reference
        self.DeclareVectorOutputPort("reference", NUM_STATES, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self.reference.at(context.get_time()))
