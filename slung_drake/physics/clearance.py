"""Clearance: how far a flight's bodies and cables are from the obstacles and the ground.

Frames and units: the paper's inertial frame I (x forward, y right, **z down**), SI units.
The shapes are a scenario's ``[[obstacles]]`` (:class:`~slung_drake.params.ObstacleParams`:
an axis-aligned box, ``center`` and edges ``size``; a vertical cylinder, ``center``,
``radius`` and ``height``) and the ground, the plane z = 0 with everything at z > 0 below it.

Sign: every distance is **signed**. Positive: the gap [m] between the body and the shape;
0: touching; negative: overlapping, the value minus the penetration depth [m] (for a point,
minus its distance to the shape's nearest surface point). The distance of a point is the
shape's exact signed distance function; a sphere's is its centre's minus its radius (exact
for the gap; inside, minus the depth of the sphere's deepest point below the nearest face).
A segment's is the least signed distance of its points: the signed distance of a convex
shape is convex along any line, so a golden-section search on the segment's parameter finds
it; :data:`SEGMENT_ITERATIONS` steps bound the error by ``0.618^60 |b - a| < 3e-13 |b - a|``
(the distance is 1-Lipschitz in the point), i.e. below 1e-12 m for any cable here.

The bodies: a quad is the sphere of half its rotor span (:func:`quad_radius`, 0.48 m for the
X-4: the blades' reach in any attitude); a single load is the sphere whose disc is its drag
area (:func:`load_radius`, ``sqrt(A / pi)``, 0.126 m for the default 0.05 m^2: the same
extent the drag model already gives it, no second size to keep consistent); a team's payload
is the sphere of its reach (:attr:`~slung_drake.params.PayloadParams.reach`, the one ground
contact uses); a cable is the segment from its vehicle's CoG to its end on the load.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from slung_drake.params import LoadParams, VehicleParams
from slung_drake.params.course import ObstacleParams
from slung_drake.params.team import rotor_span

__all__ = ["SEGMENT_ITERATIONS", "box_distance", "cylinder_distance", "ground_distance",
           "load_radius", "point_distance", "quad_radius", "segment_distance",
           "segment_ground_distance", "sphere_distance", "team_clearance",
           "vehicle_clearance"]

#: Golden-section steps of :func:`segment_distance` (module docstring: error < 3e-13 |b - a|).
SEGMENT_ITERATIONS = 60
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def _rounded(q: np.ndarray) -> np.ndarray:
    """The signed distance from per-axis excesses ``q`` (..., n) (how far outside each
    slab, negative inside): ``|max(q, 0)| + min(max_i q_i, 0)``."""
    return (np.linalg.norm(np.maximum(q, 0.0), axis=-1)
            + np.minimum(np.max(q, axis=-1), 0.0))


def box_distance(points: np.ndarray, center: Sequence[float],
                 size: Sequence[float]) -> np.ndarray:
    """Signed distance [m] of ``points`` (..., 3) in I to the axis-aligned box of centre
    ``center`` and edges ``size`` [m] (module docstring: negative inside)."""
    q = (np.abs(np.asarray(points, dtype=float) - np.asarray(center, dtype=float))
         - 0.5 * np.asarray(size, dtype=float))
    return _rounded(q)


def cylinder_distance(points: np.ndarray, center: Sequence[float], radius: float,
                      height: float) -> np.ndarray:
    """Signed distance [m] of ``points`` (..., 3) in I to the vertical cylinder of centre
    ``center``, ``radius`` and ``height`` along z [m] (negative inside)."""
    rel = np.asarray(points, dtype=float) - np.asarray(center, dtype=float)
    q = np.stack([np.hypot(rel[..., 0], rel[..., 1]) - radius,
                  np.abs(rel[..., 2]) - 0.5 * height], axis=-1)
    return _rounded(q)


def ground_distance(points: np.ndarray) -> np.ndarray:
    """Signed distance [m] of ``points`` (..., 3) to the ground: their altitude ``-z``."""
    return -np.asarray(points, dtype=float)[..., 2]


def point_distance(obstacle: ObstacleParams, points: np.ndarray) -> np.ndarray:
    """Signed distance [m] of ``points`` (..., 3) to ``obstacle`` (a box or a cylinder)."""
    if obstacle.kind == "box":
        return box_distance(points, obstacle.center, obstacle.size)
    return cylinder_distance(points, obstacle.center, obstacle.radius, obstacle.height)


def sphere_distance(obstacle: ObstacleParams | None, centres: np.ndarray,
                    radius: float) -> np.ndarray:
    """Signed distance [m] of the spheres of ``centres`` (..., 3) and ``radius`` [m] to
    ``obstacle`` (None: the ground)."""
    inner = (ground_distance(centres) if obstacle is None
             else point_distance(obstacle, centres))
    return inner - radius


def segment_distance(obstacle: ObstacleParams, start: np.ndarray,
                     end: np.ndarray) -> np.ndarray:
    """Signed distance [m] of the segments ``start`` -> ``end`` (..., 3) to ``obstacle``: the
    least over their points (golden-section search, module docstring)."""
    a = np.asarray(start, dtype=float)
    d = np.asarray(end, dtype=float) - a

    def at(t: np.ndarray) -> np.ndarray:
        return point_distance(obstacle, a + t[..., None] * d)

    lo, hi = np.zeros(a.shape[:-1]), np.ones(a.shape[:-1])
    left, right = hi - _GOLDEN, lo + _GOLDEN
    f_left, f_right = at(left), at(right)
    for _ in range(SEGMENT_ITERATIONS):
        keep_left = f_left <= f_right  # a minimiser lies in [lo, right]
        hi = np.where(keep_left, right, hi)
        lo = np.where(keep_left, lo, left)
        left, right = (np.where(keep_left, hi - _GOLDEN * (hi - lo), right),
                       np.where(keep_left, left, lo + _GOLDEN * (hi - lo)))
        fresh = at(np.where(keep_left, left, right))
        f_left, f_right = (np.where(keep_left, fresh, f_right),
                           np.where(keep_left, f_left, fresh))
    return np.minimum.reduce([f_left, f_right, at(np.zeros_like(lo)), at(np.ones_like(lo))])


def segment_ground_distance(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Signed distance [m] of the segments ``start`` -> ``end`` (..., 3) to the ground: the
    lower end's altitude."""
    return np.minimum(ground_distance(start), ground_distance(end))


def quad_radius(vehicle: VehicleParams) -> float:
    """A quad's clearance sphere [m]: half its rotor span (0.48 m for the X-4)."""
    return 0.5 * rotor_span(vehicle)


def load_radius(load: LoadParams) -> float:
    """A single load's clearance sphere [m]: the radius of the disc of its drag area,
    ``sqrt(A / pi)`` (0.126 m for 0.05 m^2; 0, a point, without drag area)."""
    return math.sqrt(load.drag_area / math.pi)


def _least(obstacles: Sequence[ObstacleParams], spheres: Sequence[tuple[np.ndarray, float]],
           segments: Sequence[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """The least signed distance over every sphere and segment to every obstacle and the
    ground."""
    parts = [sphere_distance(None, centre, radius) for centre, radius in spheres]
    parts += [segment_ground_distance(a, b) for a, b in segments]
    for obstacle in obstacles:
        parts += [sphere_distance(obstacle, centre, radius) for centre, radius in spheres]
        parts += [segment_distance(obstacle, a, b) for a, b in segments]
    return np.minimum.reduce(parts)


def vehicle_clearance(obstacles: Sequence[ObstacleParams], quad_position: np.ndarray,
                      load_position: np.ndarray, quad_radius: float,
                      load_radius: float) -> np.ndarray:
    """One vehicle's clearance (K,) [m]: the least signed distance of its quad sphere
    (``quad_position`` (K, 3), ``quad_radius``), its load sphere (``load_position`` (K, 3),
    ``load_radius``) and the cable between their centres to every obstacle and the ground."""
    quad = np.asarray(quad_position, dtype=float)
    load = np.asarray(load_position, dtype=float)
    return _least(obstacles, [(quad, quad_radius), (load, load_radius)], [(quad, load)])


def team_clearance(obstacles: Sequence[ObstacleParams], vehicle_position: np.ndarray,
                   attachment_position: np.ndarray, payload_position: np.ndarray,
                   quad_radius: float, payload_radius: float) -> np.ndarray:
    """A team's clearance (K,) [m]: the least signed distance of every quad sphere
    (``vehicle_position`` (K, N, 3), ``quad_radius``), every cable (from the quad's CoG to
    its end ``attachment_position`` (K, N, 3)) and the payload's sphere
    (``payload_position`` (K, 3), ``payload_radius``, its reach) to every obstacle and the
    ground."""
    quads = np.asarray(vehicle_position, dtype=float)
    ends = np.asarray(attachment_position, dtype=float)
    spheres = [(quads[:, i], quad_radius) for i in range(quads.shape[1])]
    spheres.append((np.asarray(payload_position, dtype=float), payload_radius))
    segments = [(quads[:, i], ends[:, i]) for i in range(quads.shape[1])]
    return _least(obstacles, spheres, segments)
