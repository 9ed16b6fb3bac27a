"""Reference trajectories: positions, velocities consistent with positions, holds."""

from __future__ import annotations

import numpy as np
import pytest

from slung_drake.control.reference import (
    ConstantReference,
    LoadCircleReference,
    PreviewGrid,
    ReferenceSource,
    WaypointReference,
)
from slung_drake.layouts import PredictionState
from slung_drake.params import STATE_NAMES

IDX = {name: i for i, name in enumerate(STATE_NAMES)}


def test_waypoints_are_reached_on_time_and_held() -> None:
    points = [[0, 0, -2], [5, 0, -3], [5, 5, -4]]
    ref = WaypointReference(points, segment_time=5.0, start_time=1.0)
    position, velocity = PredictionState.POSITION, PredictionState.VELOCITY
    np.testing.assert_array_equal(ref.at(0.0)[position], points[0])
    np.testing.assert_allclose(ref.at(6.0)[position], points[1], atol=1e-12)
    np.testing.assert_allclose(ref.at(3.5)[position], [2.5, 0, -2.5], atol=1e-12)
    np.testing.assert_array_equal(ref.at(100.0)[position], points[2])
    np.testing.assert_array_equal(ref.at(100.0)[velocity], 0.0)
    assert ref.end_time == 11.0


@pytest.mark.parametrize("reference", [
    WaypointReference([[0, 0, -2], [5, 0, -3], [5, 5, -4]], segment_time=5.0, start_time=1.0),
    LoadCircleReference([0, 0, -2], radius=1.0, period=3.0),
], ids=["waypoints", "load_circle"])
def test_rates_are_the_derivatives_of_positions(reference) -> None:
    # Central differences away from the corners: truncation error O(h^2) ~ 1e-8 for h = 1e-4.
    h = 1e-4
    for t in (2.3, 4.1, 7.7, 8.9):
        d = (reference.at(t + h) - reference.at(t - h)) / (2 * h)
        x = reference.at(t)
        np.testing.assert_allclose(d[PredictionState.POSITION], x[PredictionState.VELOCITY],
                                   atol=1e-6)
        np.testing.assert_allclose(d[[IDX["r"], IDX["s"]]], x[[IDX["r_dot"], IDX["s_dot"]]],
                                   atol=1e-6)


def test_load_circle_has_the_requested_radius_and_period() -> None:
    ref = LoadCircleReference([0, 0, -2], radius=1.0, period=3.0)
    samples = ref.sample(0.0, 0.1, 31)
    radius = np.hypot(samples[:, IDX["r"]], samples[:, IDX["s"]])
    np.testing.assert_allclose(radius, 1.0, rtol=1e-12)
    np.testing.assert_allclose(samples[30], samples[0], atol=1e-12)  # one period later
    np.testing.assert_array_equal(samples[:, :3], np.tile([0, 0, -2], (31, 1)))


def test_sample_matches_pointwise_and_bad_input_is_rejected() -> None:
    ref = WaypointReference([[0, 0, -2], [1, 0, -2]], segment_time=2.0)
    np.testing.assert_array_equal(ref.sample(0.5, 0.25, 4),
                                  np.stack([ref.at(0.5 + 0.25 * k) for k in range(4)]))
    with pytest.raises(ValueError, match="non-empty"):
        WaypointReference([], segment_time=1.0)
    with pytest.raises(ValueError, match="radius"):
        LoadCircleReference([0, 0, -2], radius=-1.0, period=3.0)
    with pytest.raises(ValueError, match="12 finite"):
        ConstantReference(np.zeros(11))


def test_reference_source_plays_the_reference_now_and_over_a_horizon() -> None:
    reference = WaypointReference([[0, 0, -2], [5, 0, -3]], segment_time=5.0, start_time=1.0)
    grid = PreviewGrid(step=0.1, count=31)
    source = ReferenceSource(reference, grid)
    context = source.CreateDefaultContext()
    context.SetTime(2.345)
    np.testing.assert_array_equal(source.GetOutputPort("reference").Eval(context),
                                  reference.at(2.345))
    preview = source.GetOutputPort("reference_preview").Eval(context)
    assert preview.size == grid.size == 31 * len(STATE_NAMES)
    # Bit for bit the samples a planner would take itself.
    np.testing.assert_array_equal(preview, reference.sample(2.345, 0.1, 31).reshape(-1))
    assert not ReferenceSource(reference).HasOutputPort("reference_preview")
    with pytest.raises(ValueError, match="count"):
        PreviewGrid(step=0.1, count=0)
