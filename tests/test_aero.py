"""Quadratic drag: direction, magnitude, and row-wise evaluation of many samples."""

from __future__ import annotations

import numpy as np

from slung_drake.physics.aero import drag_force


def test_drag_pushes_along_the_relative_wind_quadratically() -> None:
    f = drag_force(np.array([1.0, 0, 0]), np.array([4.0, 0, 0]), 1.2, 0.1, 1.184)
    np.testing.assert_allclose(f, [0.5 * 1.184 * 1.2 * 0.1 * 9.0, 0, 0], rtol=1e-15)
    f2 = drag_force(np.zeros(3), np.array([0, 6.0, 0]), 1.2, 0.1, 1.184)
    assert f2[1] / f[0] == 4.0  # twice the relative speed, four times the force


def test_batches_are_evaluated_row_by_row() -> None:
    rng = np.random.default_rng(1)
    v, w = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    batch = drag_force(v, w, 1.0, 0.05, 1.2)
    rows = np.array([drag_force(a, b, 1.0, 0.05, 1.2) for a, b in zip(v, w)])
    np.testing.assert_allclose(batch, rows, rtol=1e-15)
