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

__all__ = ["Reference", "ConstantReference", "ReferenceSource"]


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


class ReferenceSource(LeafSystem):
    """Outputs ``"reference"`` (12) = ``reference.at(t)``; keeps the object for the NMPC."""

    def __init__(self, reference: Reference) -> None:
        super().__init__()
        self.reference = reference
        self.DeclareVectorOutputPort("reference", NUM_STATES, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self.reference.at(context.get_time()))
