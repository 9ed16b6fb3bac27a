"""A course through clutter: the obstacles in the world and what a plan through them must
keep (a scenario's ``[[obstacles]]`` and ``[plan]``; docs/planning.md).

Frames and units: the paper's inertial frame I (x forward, y right, **z down**), SI units.
The ground (z = 0) is always an obstacle, without a table of its own. A ``"box"`` is
axis-aligned, ``center`` its centre and ``size`` its edges along x, y, z; a ``"cylinder"`` is
vertical, ``center`` its centre (half its ``height`` above and below), ``radius`` across.
The plan's start is the load's (a team: the payload's) ``[initial]`` position, at rest; its
goal is ``[plan] goal``, at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

from slung_drake.params.base import NON_NEGATIVE, ParamSet, Range, choice_field, ranged
from slung_drake.params.physical import COORDINATE

__all__ = ["OBSTACLE_KINDS", "ObstacleParams", "PlanParams", "PlanSpec"]

#: The shapes an obstacle may have.
OBSTACLE_KINDS: tuple[str, ...] = ("box", "cylinder")
_EXTENT = Range(0.0, 1e3, lo_open=True)


@dataclass(frozen=True)
class ObstacleParams(ParamSet):
    """One obstacle (an ``[[obstacles]]`` table): a box's ``size`` or a cylinder's ``radius``
    and ``height``, not both."""

    kind: str = choice_field("box", OBSTACLE_KINDS, "axis-aligned box or vertical cylinder")
    center: tuple[float, float, float] = ranged((0.0, 0.0, -1.0), COORDINATE,
                                                "centre in I [m] (z down)")
    size: tuple[float, float, float] | None = ranged(None, _EXTENT,
                                                     "a box's edges along x, y, z [m]")
    radius: float | None = ranged(None, _EXTENT, "a cylinder's radius [m]")
    height: float | None = ranged(None, _EXTENT, "a cylinder's height along z [m]")

    def _check_relations(self) -> None:
        if self.kind == "box":
            if self.size is None or len(self.size) != 3:
                self._fail("size", None if self.size is None else list(self.size),
                           "[x, y, z] edges [m] > 0 for a box")
            for name in ("radius", "height"):
                if getattr(self, name) is not None:
                    self._fail(name, getattr(self, name), "left out for a box (size only)")
        else:
            if self.size is not None:
                self._fail("size", list(self.size), "left out for a cylinder (radius and height)")
            for name in ("radius", "height"):
                if getattr(self, name) is None:
                    self._fail(name, None, "a number [m] > 0 for a cylinder")


@dataclass(frozen=True)
class PlanParams(ParamSet):
    """What a plan through the obstacles keeps (a scenario's ``[plan]``).

    ``max_speed`` bounds the load's speed ``|v|``, ``max_acceleration`` its horizontal
    acceleration and ``max_vertical_acceleration`` its vertical one (None: from the NMPC's
    thrust cap, docs/planning.md); ``clearance`` is kept between any body or cable and any
    obstacle, the ground included.
    """

    goal: tuple[float, float, float] = ranged((0.0, 0.0, -2.0), COORDINATE,
                                              "the load's goal, at rest [m] (z down)")
    max_speed: float = ranged(2.0, Range(0.0, 20.0, lo_open=True), "the load's |v| [m/s]")
    max_acceleration: float = ranged(2.5, Range(0.0, 9.0, lo_open=True),
                                     "the load's horizontal acceleration [m/s^2]")
    max_vertical_acceleration: float | None = ranged(
        None, Range(0.0, 9.0, lo_open=True), "the load's vertical acceleration [m/s^2]")
    clearance: float = ranged(0.1, NON_NEGATIVE, "kept from every obstacle [m]")
    start_time: float = ranged(1.0, Range(0.0, 1e3), "hover before the plan starts [s]")


@dataclass(frozen=True)
class PlanSpec:
    """``[reference] kind = "plan"``: fly the planned trajectory (the full state by
    flatness). It takes no keys of its own: the plan is ``[plan]``'s."""
