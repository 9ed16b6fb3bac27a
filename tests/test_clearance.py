"""Clearance distances (slung_drake.physics.clearance) against independent references.

Two kinds of reference: closed-form cases (a point over a face, by an edge, by a corner,
inside; a segment through a cylinder, beside a box, crossing over it) and brute force: the
least distance to points sampled on the shape's surface. A sample grid whose cells are at
most ``c`` across puts a sample within ``c / 2`` of the true nearest surface point, so the
brute-force distance is at least the true one and at most ``c / 2`` above it; a segment
sampled every ``s`` adds ``s / 2`` (the distance is 1-Lipschitz along it).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from slung_drake.params import LoadParams, PayloadParams, VehicleParams
from slung_drake.params.course import ObstacleParams
from slung_drake.physics.clearance import (
    box_distance,
    cylinder_distance,
    ground_distance,
    load_radius,
    point_distance,
    quad_radius,
    segment_distance,
    segment_ground_distance,
    sphere_distance,
    team_clearance,
    vehicle_clearance,
)

BOX = ObstacleParams(kind="box", center=(1.0, -0.5, -2.0), size=(2.0, 1.0, 0.6))
CYLINDER = ObstacleParams(kind="cylinder", center=(0.5, 1.0, -1.5), radius=0.4, height=1.2)
EXACT = 1e-12


def _box_surface(center: tuple, size: tuple, n: int) -> tuple[np.ndarray, float]:
    """Points on the box's six faces, an n x n grid on each, and the largest cell's
    diagonal [m]."""
    c, h = np.asarray(center), 0.5 * np.asarray(size)
    u = np.linspace(-1.0, 1.0, n)
    points = []
    for axis in range(3):
        others = [a for a in range(3) if a != axis]
        a, b = np.meshgrid(u * h[others[0]], u * h[others[1]], indexing="ij")
        for side in (-1.0, 1.0):
            face = np.zeros((a.size, 3))
            face[:, others[0]], face[:, others[1]] = a.ravel(), b.ravel()
            face[:, axis] = side * h[axis]
            points.append(face + c)
    cell = 2.0 * h / (n - 1)
    return np.concatenate(points), float(np.linalg.norm(np.sort(cell)[1:]))


def _cylinder_surface(center: tuple, radius: float, height: float,
                      n: int) -> tuple[np.ndarray, float]:
    """Points on the cylinder's side and caps (polar grids of n angles, n radii, n
    heights) and a bound on the largest cell's diagonal [m]."""
    theta = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    z = np.linspace(-0.5 * height, 0.5 * height, n)
    tt, zz = np.meshgrid(theta, z, indexing="ij")
    side = np.stack([radius * np.cos(tt), radius * np.sin(tt), zz], -1).reshape(-1, 3)
    rr, tc = np.meshgrid(np.linspace(0.0, radius, n), theta, indexing="ij")
    disc = np.stack([rr * np.cos(tc), rr * np.sin(tc)], -1).reshape(-1, 2)
    caps = [np.column_stack([disc, np.full(len(disc), s * 0.5 * height)]) for s in (-1, 1)]
    arc = radius * 2.0 * np.pi / n
    cell = max(math.hypot(arc, height / (n - 1)), math.hypot(arc, radius / (n - 1)))
    return np.concatenate([side, *caps]) + np.asarray(center), cell


def _brute(points: np.ndarray, surface: np.ndarray) -> np.ndarray:
    """The least distance of each point (M, 3) to the surface samples."""
    return np.min(np.linalg.norm(points[:, None, :] - surface[None, :, :], axis=-1), axis=1)


def _random_points(rng: np.random.Generator, center: tuple, spread: float,
                   count: int) -> np.ndarray:
    return np.asarray(center) + rng.uniform(-spread, spread, (count, 3))


def test_box_point_closed_form() -> None:
    """Over a face, by an edge, by a corner, inside: the box's distances by hand."""
    c, size = BOX.center, BOX.size  # x in [0, 2], y in [-1, 0], z in [-2.3, -1.7]
    points = np.array([[1.0, -0.5, -2.8],   # 0.5 above the top face (z down)
                       [2.3, 0.4, -2.0],    # by the edge x = 2, y = 0
                       [-0.3, 0.4, -1.1],   # by the corner (0, 0, -1.7)
                       [1.8, -0.5, -2.0],   # inside, 0.2 from the face x = 2
                       [1.0, -0.5, -2.0]])  # the centre: 0.3 from the faces z
    expected = [0.5, math.hypot(0.3, 0.4), math.sqrt(0.09 + 0.16 + 0.36), -0.2, -0.3]
    np.testing.assert_allclose(box_distance(points, c, size), expected, atol=EXACT)
    np.testing.assert_allclose(point_distance(BOX, points), expected, atol=EXACT)


def test_cylinder_point_closed_form() -> None:
    """Beside the side, over a cap, by the rim, inside."""
    c = np.asarray(CYLINDER.center)  # rho <= 0.4, z in [-2.1, -0.9]
    points = c + np.array([[0.0, 1.0, 0.0],     # 0.6 beside the side
                           [0.1, 0.1, -1.0],    # 0.4 above the top cap
                           [0.7, 0.0, 0.9],     # by the bottom rim: (0.3, 0.3)
                           [0.3, 0.0, 0.0],     # inside, 0.1 from the side
                           [0.0, 0.0, 0.55]])   # inside, 0.05 from the bottom cap
    expected = [0.6, 0.4, math.hypot(0.3, 0.3), -0.1, -0.05]
    np.testing.assert_allclose(
        cylinder_distance(points, CYLINDER.center, CYLINDER.radius, CYLINDER.height),
        expected, atol=EXACT)
    np.testing.assert_allclose(point_distance(CYLINDER, points), expected, atol=EXACT)


@pytest.mark.parametrize("obstacle", [BOX, CYLINDER], ids=["box", "cylinder"])
def test_point_distance_against_surface_samples(obstacle: ObstacleParams) -> None:
    """Random points in and around each shape: |distance| is the least distance to a fine
    sampling of its surface (within half a cell), negative exactly inside."""
    rng = np.random.default_rng(3)
    points = _random_points(rng, obstacle.center, 1.0, 150)
    if obstacle.kind == "box":
        surface, cell = _box_surface(obstacle.center, obstacle.size, 41)
        h = 0.5 * np.asarray(obstacle.size)
        inside = np.all(np.abs(points - obstacle.center) < h, axis=1)
    else:
        surface, cell = _cylinder_surface(obstacle.center, obstacle.radius, obstacle.height,
                                          60)
        rel = points - obstacle.center
        inside = ((np.hypot(rel[:, 0], rel[:, 1]) < obstacle.radius)
                  & (np.abs(rel[:, 2]) < 0.5 * obstacle.height))
    assert 10 < np.count_nonzero(inside) < 140  # both sides are exercised
    ours = point_distance(obstacle, points)
    brute = _brute(points, surface)
    np.testing.assert_array_equal(ours < 0.0, inside)
    assert np.all(np.abs(ours) <= brute + EXACT)
    assert np.all(brute - np.abs(ours) <= 0.5 * cell)


def test_ground_and_sphere() -> None:
    """The ground's distance is the altitude -z; a sphere's is its centre's minus r."""
    points = np.array([[0.0, 0.0, -1.25], [3.0, 1.0, 0.5]])
    np.testing.assert_allclose(ground_distance(points), [1.25, -0.5], atol=EXACT)
    np.testing.assert_allclose(sphere_distance(None, points, 0.25), [1.0, -0.75], atol=EXACT)
    np.testing.assert_allclose(sphere_distance(BOX, np.array([[1.0, -0.5, -2.8]]), 0.2),
                               [0.3], atol=EXACT)
    np.testing.assert_allclose(
        segment_ground_distance(np.array([[0.0, 0.0, -2.0]]), np.array([[1.0, 0.0, -0.5]])),
        [0.5], atol=EXACT)


def test_segment_closed_form() -> None:
    """A segment beside a box face, one crossing over a box edge, one through a cylinder's
    axis, one over its top, one skew past its side."""
    start = np.array([[2.5, -2.0, -2.0],    # parallel to the face x = 2, 0.5 off it
                      [3.0, -0.5, -1.0],    # crosses over the edge (2, ., -1.7) ...
                      [-0.5, 1.0, -1.5],    # through the cylinder's axis at mid-height
                      [0.5, 0.0, -2.5],     # over the top cap (z = -2.1), 0.4 above
                      [1.5, 0.0, -1.5]])    # skew: the line x + y = 1.5 at mid-height
    end = np.array([[2.5, 1.0, -2.0],
                    [2.0, -0.5, -0.5],      # ... ending below-right of it
                    [1.5, 1.0, -1.5],
                    [0.5, 2.0, -2.5],
                    [0.0, 1.5, -1.5]])
    # The edge case: the segment (3, -1) -> (2, -0.5) in (x, z); the nearest point of the
    # box's cross-section x <= 2, z <= -1.7 to it is the corner (2, -1.7), at
    # |cross((2 - 3, -1.7 + 1), (-1, 0.5))| / |(-1, 0.5)| from its line, inside the segment.
    edge = abs((2.0 - 3.0) * 0.5 - (-1.7 + 1.0) * (-1.0)) / math.hypot(1.0, 0.5)
    # The skew line's closest approach to the axis (0.5, 1): |0.5 + 1 - 1.5| / sqrt 2 = 0.
    expected_box = [0.5, edge]
    np.testing.assert_allclose(segment_distance(BOX, start[:2], end[:2]), expected_box,
                               atol=1e-10)
    expected_cylinder = [-0.4, 0.4, -0.4]  # the axis point: 0.4 from the side, 0.6 caps
    np.testing.assert_allclose(segment_distance(CYLINDER, start[2:], end[2:]),
                               expected_cylinder, atol=1e-10)


@pytest.mark.parametrize("obstacle", [BOX, CYLINDER], ids=["box", "cylinder"])
def test_segment_distance_against_sampling(obstacle: ObstacleParams) -> None:
    """Random segments (cables of 0.5-3 m) near each shape: the search's value is the least
    signed distance of 4001 points along the segment (within half a step), and, where the
    segment stays outside, the least distance between 101 of its points and the surface
    samples (within half a cell and half a step)."""
    rng = np.random.default_rng(5)
    start = _random_points(rng, obstacle.center, 1.5, 120)
    end = start + rng.normal(size=(120, 3)) * rng.uniform(0.5, 3.0, (120, 1)) / math.sqrt(3)
    ours = segment_distance(obstacle, start, end)
    t = np.linspace(0.0, 1.0, 4001)
    along = start[:, None, :] + t[None, :, None] * (end - start)[:, None, :]
    step = np.linalg.norm(end - start, axis=1) / 4000
    sampled = np.min(point_distance(obstacle, along), axis=1)
    assert np.all(ours <= sampled + EXACT) and np.all(sampled - ours <= 0.5 * step)
    assert np.count_nonzero(ours < 0.0) > 5 and np.count_nonzero(ours > 0.0) > 5
    if obstacle.kind == "box":
        surface, cell = _box_surface(obstacle.center, obstacle.size, 31)
    else:
        surface, cell = _cylinder_surface(obstacle.center, obstacle.radius, obstacle.height,
                                          40)
    outside = np.nonzero(ours > 0.05)[0][:10]
    t = np.linspace(0.0, 1.0, 101)
    for i in outside:
        points = start[i] + t[:, None] * (end[i] - start[i])
        brute = float(np.min(_brute(points, surface)))
        gap = 0.5 * cell + 0.5 * np.linalg.norm(end[i] - start[i]) / 100
        assert ours[i] <= brute + EXACT and brute - ours[i] <= gap


def test_radii() -> None:
    """Half the X-4's rotor span; the load's drag-area disc."""
    assert quad_radius(VehicleParams()) == pytest.approx(0.48)
    assert load_radius(LoadParams(drag_area=0.05)) == pytest.approx(math.sqrt(0.05 / math.pi))
    assert load_radius(LoadParams(drag_area=0.0)) == 0.0


def test_vehicle_clearance_beside_a_box() -> None:
    """A hovering vehicle 1 m beside a wall: the quad sphere is nearest; lower the wall's
    reach and the cable, then the load, become the nearest; the ground when low."""
    wall = ObstacleParams(kind="box", center=(2.0, 0.0, -2.0), size=(1.0, 4.0, 4.0))
    quad = np.array([[0.5, 0.0, -2.5], [0.5, 0.0, -2.5]])
    load = np.array([[0.5, 0.0, -1.0], [1.3, 0.0, -1.0]])
    clearance = vehicle_clearance([wall], quad, load, 0.48, 0.1)
    # wall face x = 1.5: the quad 1.0 - 0.48 = 0.52; the swung load 0.2 - 0.1 = 0.1
    np.testing.assert_allclose(clearance, [0.52, 0.1], atol=1e-10)
    low = vehicle_clearance([], quad, quad + [0.0, 0.0, 2.45], 0.48, 0.1)
    np.testing.assert_allclose(low, [-0.05, -0.05], atol=1e-10)  # the load sphere in the ground


def test_team_clearance_cable_nearest() -> None:
    """Two quads carrying a payload past a thin post: its sphere is nearest, and without a
    sphere the cables' ends at it."""
    post = ObstacleParams(kind="cylinder", center=(0.0, 0.0, -1.5), radius=0.05, height=3.0)
    quads = np.array([[[-1.0, 0.3, -3.0], [1.0, 0.3, -3.0]]])
    payload = np.array([[0.0, 0.3, -1.5]])
    ends = np.repeat(payload[:, None, :], 2, axis=1)
    clearance = team_clearance([post], quads, ends, payload, 0.48, PayloadParams().reach)
    # the payload sphere (reach 0.1) at 0.3 from the axis: 0.3 - 0.05 - 0.1 = 0.15;
    # the cables run at y = 0.3 too, reaching x = 0 only at the payload: 0.25 from the post
    np.testing.assert_allclose(clearance, [0.15], atol=1e-10)
    point = team_clearance([post], quads, ends, payload, 0.48, 0.0)
    np.testing.assert_allclose(point, [0.25], atol=1e-10)  # a point payload: the cables'
