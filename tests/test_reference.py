"""Reference trajectories: positions, velocities consistent with positions, holds."""

from __future__ import annotations

import numpy as np
import pytest

from slung_drake.control.reference import (
    ConstantReference,
    FigureEightReference,
    LoadCircleReference,
    PreviewGrid,
    ReferenceSource,
    WaypointReference,
)
from slung_drake.layouts import PredictionState
from slung_drake.params import STATE_NAMES, ParameterError
from slung_drake.params.scenario import FigureEightSpec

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


def _ramped_eight() -> FigureEightReference:
    """The team figure-eight's shape: 4 m wide, 2 m/s peak, a 4 s ramp from t = 1 s."""
    spec = FigureEightSpec(centre=(0.5, -0.5, -2.0), size=4.0, peak_speed=2.0, start_time=1.0,
                           ramp_time=4.0)
    return FigureEightReference(spec.centre, spec.size, spec.lap_time, spec.start_time,
                                spec.ramp_time)


def test_figure_eight_peak_speed_sets_the_lap_and_is_reached_at_the_crossing() -> None:
    reference = _ramped_eight()
    assert reference.peak_speed == pytest.approx(2.0, rel=1e-12)
    assert reference.period == pytest.approx(2 * np.pi * 2.0 * np.sqrt(2.0) / 2.0, rel=1e-12)
    # After the ramp the phase runs w (t - start - T_r / 2): it is 0 mod pi at the crossings.
    w = 2 * np.pi / reference.period
    crossing = 1.0 + 2.0 + np.pi / w
    velocity = reference.at(crossing)[PredictionState.VELOCITY]
    assert np.linalg.norm(velocity) == pytest.approx(2.0, rel=1e-9)
    speeds = [np.linalg.norm(reference.at(t)[PredictionState.VELOCITY])
              for t in np.linspace(0.0, 30.0, 3001)]
    assert max(speeds) <= 2.0 + 1e-9


def test_ramped_figure_eight_starts_at_rest_and_its_flat_output_is_its_derivatives() -> None:
    """Each flat-output row is the finite difference of the row below it, through the ramp,
    beside its end and on the curve; every derivative to the 5th is continuous at the start
    (all vanish there) and at the ramp's end (only the 6th jumps), so the flat output needs
    no blend."""
    reference = _ramped_eight()
    assert reference.knots() == ()
    at_start = reference.flat_output(1.0, 0.0)
    np.testing.assert_array_equal(at_start[0], [0.5, -0.5, -2.0])
    np.testing.assert_array_equal(at_start[1:], 0.0)
    np.testing.assert_allclose(reference.flat_output(1.0 + 1e-3, 0.0)[1:4], 0.0, atol=1e-6)
    h = 1e-4
    for t in (1.7, 3.0, 4.9998, 5.0002, 6.3, 11.2):
        flat = reference.flat_output(t, 0.0)
        rate = (reference.flat_output(t + h, 0.0) - reference.flat_output(t - h, 0.0)) / (2 * h)
        np.testing.assert_allclose(rate[:-1], flat[1:], rtol=1e-6, atol=1e-6)
        state = reference.at(t)
        np.testing.assert_allclose(flat[0], state[PredictionState.POSITION], atol=1e-15)
        np.testing.assert_allclose(flat[1], state[PredictionState.VELOCITY], atol=1e-12)
    np.testing.assert_allclose(reference.flat_output(5.0 - 1e-9, 0.0),
                               reference.flat_output(5.0, 0.0), atol=1e-6)
    with_cable = reference.flat_output(6.3, 1.5)
    np.testing.assert_allclose(with_cable[0] - [0.0, 0.0, 1.5], reference.flat_output(6.3, 0.0)[0])


def test_figure_eight_without_a_ramp_is_the_old_curve() -> None:
    """No ``ramp_time``: the phase w (t - start) and a knot at the start, bit for bit."""
    reference = FigureEightReference([0.0, 0.0, -2.0], 4.0, 12.0, start_time=1.0)
    assert reference.knots() == (1.0,)
    w, t = 2.0 * np.pi / 12.0, 3.7
    phase = w * (t - 1.0)
    state = reference.at(t)
    assert state[PredictionState.X] == 2.0 * np.sin(phase)
    assert state[PredictionState.VY] == 2.0 * w * np.cos(2.0 * phase)


@pytest.mark.parametrize(("given", "message"), [
    ({"period": 10.0, "peak_speed": 1.0}, r"FigureEightSpec\.peak_speed = 1\.0 is invalid; "
                                          r"allowed: no peak_speed with a period"),
    ({"peak_speed": 0.0}, r"FigureEightSpec\.peak_speed = 0\.0 is invalid; allowed: a finite "
                          r"number in \(0, 20\]"),
    ({"ramp_time": -1.0}, r"FigureEightSpec\.ramp_time = -1\.0 is invalid"),
])
def test_figure_eight_spec_refuses_both_speeds_and_bad_numbers(given, message) -> None:
    with pytest.raises(ParameterError, match=message):
        FigureEightSpec(**given)


def test_figure_eight_spec_defaults_and_round_trip() -> None:
    assert FigureEightSpec().lap_time == 12.0
    assert FigureEightSpec(period=9.0).lap_time == 9.0
    spec = FigureEightSpec(peak_speed=1.0, ramp_time=4.0)
    assert "period" not in spec.to_dict()
    assert FigureEightSpec.from_dict(spec.to_dict()) == spec
