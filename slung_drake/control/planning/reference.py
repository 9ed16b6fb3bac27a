"""Flying a plan: :class:`PlanReference` plays the planned load trajectory as a reference
(docs/planning.md#flying-the-plan)."""

from __future__ import annotations

import numpy as np

from slung_drake.control.flatness import flat_point
from slung_drake.control.planning.planner import Plan
from slung_drake.control.reference import FLAT_ORDER, Reference
from slung_drake.layouts import NUM_PREDICTION_STATES, PredictionState
from slung_drake.physics.dynamics import PredictionModel

__all__ = ["PlanReference"]


class PlanReference(Reference):
    """The planned trajectory from ``start_time`` [s] on; hover at the start before it and at
    the goal after it.

    ``model`` given (one vehicle): :meth:`at` is the quad's full prediction-model state by
    flatness from the load's planned derivatives (docs/controllers.md). ``model`` None (a
    team): the planned point is the payload, :meth:`at` its position and velocity (no swing),
    as a team's references are. :meth:`flat_output` is the plan's own derivatives 1..5 (the
    trajectory is C^5, no knots), whatever the controller's cable length."""

    def __init__(self, plan: Plan, start_time: float, model: PredictionModel | None) -> None:
        self.plan, self.start_time, self.model = plan, start_time, model
        self.trajectory = plan.trajectory.delayed(start_time)

    @property
    def duration(self) -> float:
        """The plan's duration [s]."""
        return self.plan.duration

    @property
    def end_time(self) -> float:
        """When the load reaches the goal [s]."""
        return self.start_time + self.plan.duration

    @property
    def plan_s(self) -> float:
        """The planning wall time [s]."""
        return self.plan.plan_s

    def region_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)``: the halfspaces ``A p_L <= b`` [m] of the box the load is in at ``t``."""
        return self.plan.region_at(t - self.start_time)

    def at(self, t: float) -> np.ndarray:
        flat = self.trajectory.derivatives(t, FLAT_ORDER + 1)
        if self.model is not None:
            return flat_point(self.model, flat).state
        x = np.zeros(NUM_PREDICTION_STATES)
        x[PredictionState.POSITION], x[PredictionState.VELOCITY] = flat[0], flat[1]
        return x

    def positions(self, times: np.ndarray) -> np.ndarray:
        """The load's (a team: the payload's) planned positions (K, 3) [m] at ``times``."""
        return self.trajectory.positions(np.asarray(times, dtype=float))

    def _smooth_flat_output(self, t: float, cable_length: float) -> np.ndarray:
        return self.trajectory.derivatives(t, FLAT_ORDER + 1)
