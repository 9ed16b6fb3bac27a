"""Free space as axis-aligned boxes: the obstacles inflated for the whole vehicle, the course's
bounding box cut on every inflated face, and the free cells merged greedily into maximal,
overlapping boxes (docs/planning.md#regions).

Frames and units: the inertial frame I (x forward, y right, **z down**), metres. A box is
``(lo, hi)``, two (3,) corners with ``lo < hi``; a load position inside a region (a box that
meets no inflated obstacle) keeps the whole vehicle clear of every real obstacle by the
clearance, given the cable's tilt bound (:class:`Footprint`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from slung_drake.params.course import ObstacleParams

__all__ = ["Footprint", "Box", "obstacle_box", "inflate", "course_bounds", "free_boxes",
           "region_graph", "corridor_regions", "box_of"]

#: A box: its lower and upper corners (3,) [m] in I.
Box = tuple[np.ndarray, np.ndarray]
#: How far the course's bounding box reaches beyond the start, the goal and the inflated
#: obstacles, horizontally and upward [m]: room to fly around or over the clutter.
BOUNDS_MARGIN = 1.5
#: Two boxes are neighbours when they share a face at least this wide on both of its axes [m].
MIN_PASSAGE = 0.05


@dataclass(frozen=True)
class Footprint:
    """The vehicle the plan must keep clear, about the planned point (the load; a team's
    payload), at rest and tilted by at most ``tilt_max``.

    The quad (a team: each vehicle) hangs ``cable_height`` [m] above the planned point and
    ``spread_radius`` [m] out from its vertical (0 for one vehicle; a team's formation:
    the cable's horizontal reach at the spread), along the unit cable direction tilted by the
    load's acceleration (:func:`tilt_bound`) up to ``tilt_max`` [rad]; ``load_radius`` [m]
    is the planned body's sphere, ``quad_radius`` [m] each quad's (half its rotor span);
    ``azimuths`` [rad] the vehicles' directions about the vertical (one vehicle: (0,))."""

    load_radius: float
    cable_height: float
    quad_radius: float
    tilt_max: float
    spread_radius: float = 0.0
    azimuths: tuple[float, ...] = (0.0,)

    @property
    def horizontal(self) -> float:
        """How far the vehicle reaches horizontally from the planned point [m]: the quad's
        offset at the tilt bound plus its sphere (at least the load's sphere)."""
        return max(self.load_radius, self.spread_radius
                   + self.cable_height * math.sin(self.tilt_max) + self.quad_radius)

    @property
    def above(self) -> float:
        """How far it reaches above the planned point (-z) [m]: the quads and their spheres."""
        return max(self.load_radius, self.cable_height + self.quad_radius)


def tilt_bound(max_acceleration: float, max_vertical_acceleration: float,
               gravity: float) -> float:
    """The cable's largest tilt from the vertical [rad] under the load's acceleration bounds:
    the cable points along ``g e3 - a``, so ``tan(tilt) <= a_h / (g - a_v)``."""
    return math.atan2(max_acceleration, gravity - max_vertical_acceleration)


def obstacle_box(obstacle: ObstacleParams) -> Box:
    """An obstacle's axis-aligned bounding box (a cylinder's: the square about its disc)."""
    centre = np.asarray(obstacle.center, dtype=float)
    if obstacle.kind == "box":
        half = 0.5 * np.asarray(obstacle.size, dtype=float)
    else:
        half = np.array([obstacle.radius, obstacle.radius, 0.5 * obstacle.height])
    return centre - half, centre + half


def inflate(box: Box, footprint: Footprint, clearance: float) -> Box:
    """The load positions at which the vehicle could come within ``clearance`` [m] of
    ``box``: horizontally by the vehicle's reach, upward (-z) by the load's sphere, downward
    (+z, where the quad and the cable above the load would meet the box's underside) by the
    quad's height and sphere."""
    lo, hi = box
    h = footprint.horizontal + clearance
    return (lo - np.array([h, h, footprint.load_radius + clearance]),
            hi + np.array([h, h, footprint.above + clearance]))


def course_bounds(start: np.ndarray, goal: np.ndarray, inflated: Sequence[Box],
                  footprint: Footprint, clearance: float) -> Box:
    """The bounding box the plan stays in [m]: the start, the goal and the inflated obstacles
    with :data:`BOUNDS_MARGIN` around (not upward beyond the clutter's top by more), and
    the load's lowest point above the ground (z = -(load radius + clearance))."""
    points = [start, goal] + [c for box in inflated for c in box]
    lo = np.min(points, axis=0) - BOUNDS_MARGIN
    hi = np.max(points, axis=0) + BOUNDS_MARGIN
    hi[2] = -(footprint.load_radius + clearance)
    return lo, hi


def free_boxes(bounds: Box, obstacles: Sequence[Box]) -> list[Box]:
    """Overlapping boxes covering the free part of ``bounds`` outside ``obstacles``.

    The bounds are cut on every obstacle face (a rectilinear grid whose cells are each free
    or blocked, exactly); then, while a free cell is uncovered, the first one grows into a
    maximal free box, one cell layer at a time round the six faces, over covered cells too
    (so that neighbours overlap), tested in O(1) by a summed-volume table. Boxes inside
    another are dropped."""
    lo, hi = bounds
    cuts = []
    for axis in range(3):
        values = {lo[axis], hi[axis]}
        for b_lo, b_hi in obstacles:
            values.update(v for v in (b_lo[axis], b_hi[axis]) if lo[axis] < v < hi[axis])
        cuts.append(np.array(sorted(values)))
    shape = tuple(len(c) - 1 for c in cuts)
    blocked = np.zeros(shape, dtype=bool)
    for b_lo, b_hi in obstacles:
        index = [slice(int(np.searchsorted(c, b_lo[a])), int(np.searchsorted(c, b_hi[a])))
                 for a, c in enumerate(cuts)]
        blocked[tuple(index)] = True
    table = np.zeros(tuple(n + 1 for n in shape))
    table[1:, 1:, 1:] = blocked.cumsum(0).cumsum(1).cumsum(2)

    def count(a: list[int], b: list[int]) -> float:
        """Blocked cells in the index box [a, b)."""
        t = table
        return (t[b[0], b[1], b[2]] - t[a[0], b[1], b[2]] - t[b[0], a[1], b[2]]
                - t[b[0], b[1], a[2]] + t[a[0], a[1], b[2]] + t[a[0], b[1], a[2]]
                + t[b[0], a[1], a[2]] - t[a[0], a[1], a[2]])

    uncovered = ~blocked
    boxes: list[tuple[list[int], list[int]]] = []
    while uncovered.any():
        seed = np.unravel_index(int(np.argmax(uncovered)), shape)
        a, b = [int(i) for i in seed], [int(i) + 1 for i in seed]
        grew = True
        while grew:
            grew = False
            for axis in range(3):
                if b[axis] < shape[axis]:
                    trial = b.copy()
                    trial[axis] += 1
                    if count(a, trial) == 0:
                        b, grew = trial, True
                if a[axis] > 0:
                    trial = a.copy()
                    trial[axis] -= 1
                    if count(trial, b) == 0:
                        a, grew = trial, True
        uncovered[a[0]:b[0], a[1]:b[1], a[2]:b[2]] = False
        boxes.append((a, b))
    kept = [(a, b) for i, (a, b) in enumerate(boxes)
            if not any(j != i and all(c[k] <= a[k] and b[k] <= d[k] for k in range(3))
                       and (c, d) != (a, b) for j, (c, d) in enumerate(boxes))]
    return [(np.array([cuts[k][a[k]] for k in range(3)]),
             np.array([cuts[k][b[k]] for k in range(3)])) for a, b in kept]


def region_graph(boxes: Sequence[Box]) -> list[tuple[int, int]]:
    """Directed edges (both ways) between boxes that overlap, or share a face at least
    :data:`MIN_PASSAGE` wide on both its axes."""
    lo = np.array([b[0] for b in boxes])
    hi = np.array([b[1] for b in boxes])
    width = np.minimum(hi[:, None, :], hi[None, :, :]) - np.maximum(lo[:, None, :],
                                                                     lo[None, :, :])
    ordered = np.sort(width, axis=2)
    touching = (ordered[..., 0] >= -1e-9) & (ordered[..., 1] >= MIN_PASSAGE)
    np.fill_diagonal(touching, False)
    return [(int(i), int(j)) for i, j in zip(*np.nonzero(touching))]


def box_of(point: np.ndarray, boxes: Sequence[Box], tol: float = 1e-9) -> list[int]:
    """The indices of the boxes holding ``point`` [m]."""
    return [i for i, (lo, hi) in enumerate(boxes)
            if np.all(point >= lo - tol) and np.all(point <= hi + tol)]


def corridor_regions(boxes: Sequence[Box], edges: Sequence[tuple[int, int]],
                     starts: Sequence[int], goals: Sequence[int], detour: float = 1.5,
                     keep: int = 12
                     ) -> list[int] | None:
    """The boxes worth handing to GCS: those on some route from start to goal at most
    ``detour`` times the shortest (a Dijkstra over box centres from both ends), the
    ``keep`` best (the shortest route's boxes first); None when no route joins the start's
    boxes to the goal's. GCS's time grows steeply with its regions: a random 10-obstacle
    course's 40 boxes took 49 s to route, its best 12 0.4 s (benchmarks/planning_speed.py:
    every course of 5-30 obstacles, one vehicle or a team, planned in 0.2-1.3 s with 12)."""
    centres = np.array([0.5 * (lo + hi) for lo, hi in boxes])
    n = len(boxes)
    rows = [i for i, _ in edges]
    cols = [j for _, j in edges]
    weights = [float(np.linalg.norm(centres[i] - centres[j])) + 1e-6 for i, j in edges]
    graph = csr_matrix((weights, (rows, cols)), shape=(n, n))
    from_start = dijkstra(graph, indices=list(starts), min_only=True)
    to_goal = dijkstra(graph, indices=list(goals), min_only=True)
    total = from_start + to_goal
    best = float(np.min(total))
    if not math.isfinite(best):
        return None
    order = np.argsort(total)
    chosen = [int(i) for i in order if total[i] <= detour * best + 1.0][:keep]
    return sorted(set(chosen) | set(starts) | set(goals))
