"""Flying a plan: :class:`PlanReference` plays the planned load trajectory as a reference
(docs/planning.md#flying-the-plan); :class:`CorridorSource` plays its free boxes as the NMPC's
corridor rows (docs/planning.md#the-corridor)."""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from slung_drake.control.flatness import flat_point
from slung_drake.control.planning.planner import Plan
from slung_drake.control.reference import FLAT_ORDER, PreviewGrid, Reference
from slung_drake.layouts import NUM_PREDICTION_STATES, PredictionState
from slung_drake.physics.dynamics import PredictionModel

__all__ = ["PlanReference", "CorridorSource", "CORRIDOR_ROWS", "CORRIDOR_NODE_SIZE"]

#: Corridor rows per node: the load's box's 6 faces, then the quad's box's 6.
CORRIDOR_ROWS = (6, 6)
#: Values per node on a ``"corridor"`` port: each row's ``(a_x, a_y, a_z, b)``.
CORRIDOR_NODE_SIZE = 4 * sum(CORRIDOR_ROWS)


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

    def quad_region_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)``: the halfspaces ``A p_Q <= b`` [m] of a box holding the quad's position
        that keeps it clear while the load is in :meth:`region_at`'s box (docs/planning.md,
        "The corridor"): that box grown horizontally by the cable's reach at the tilt bound,
        ``l sin(tilt_max)``, and moved up by between ``l`` (its top) and ``l cos(tilt_max)``
        (its bottom); ``l`` the footprint's cable height."""
        A, b = self.region_at(t)
        fp = self.plan.footprint
        reach = fp.cable_height * math.sin(fp.tilt_max)
        up, down = fp.cable_height, fp.cable_height * math.cos(fp.tilt_max)
        # axis-aligned rows: +-x, +-y grow by the reach; +z (the box's bottom) rises by
        # l cos(tilt_max), -z (its top) by l
        shift = (reach * (np.abs(A[:, 0]) + np.abs(A[:, 1]))
                 - down * np.maximum(A[:, 2], 0.0) + up * np.maximum(-A[:, 2], 0.0))
        return A, b + shift

    def corridor_at(self, t: float) -> np.ndarray:
        """The corridor rows at ``t``: (12, 4), each ``(a_x, a_y, a_z, b)``, the load's box's
        6 faces (:meth:`region_at`) then the quad's (:meth:`quad_region_at`)."""
        (A, b), (Aq, bq) = self.region_at(t), self.quad_region_at(t)
        return np.concatenate([np.column_stack([A, b]), np.column_stack([Aq, bq])])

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


class CorridorSource(LeafSystem):
    """Plays a :class:`PlanReference`'s corridor into the diagram.

    .. pydrake_system::

        name: CorridorSource
        output_ports:
        - corridor

    Output ``"corridor"`` (``preview.count * 48``) = :meth:`PlanReference.corridor_at` at
    ``t + k preview.step``, k = 0..count-1, flattened node by node (the NMPC's ``"corridor"``
    input); depends on time only.
    """

    def __init__(self, reference: PlanReference, preview: PreviewGrid) -> None:
        super().__init__()
        if not isinstance(reference, PlanReference):
            raise TypeError(f"reference must be a PlanReference, got {type(reference).__name__}")
        self.reference, self.preview = reference, preview
        self.DeclareVectorOutputPort("corridor", preview.count * CORRIDOR_NODE_SIZE, self._calc,
                                     {self.time_ticket()})

    def _calc(self, context: Context, output: BasicVector) -> None:
        times = self.preview.times(context.get_time())
        output.SetFromVector(np.concatenate([self.reference.corridor_at(t).reshape(-1)
                                             for t in times]))
