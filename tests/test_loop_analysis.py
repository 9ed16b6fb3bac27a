"""The loop analysis behind the attitude gains (docs/attitude_loop.md)."""

from __future__ import annotations

import numpy as np
import pytest

from slung_drake.params import LowLevelSettings
from slung_drake.report.loop_analysis import analyse_loops


def test_ideal_loop_is_the_lqr_closed_loop() -> None:
    analysis = analyse_loops()
    assert analysis.ideal.shape == (12,) and analysis.cascaded.shape == (16,)
    assert analysis.slowest_decay[0] > 0.1  # the LQR stabilises the hover (A - B K Hurwitz)


def test_default_gains_keep_the_top_level_loops_damping() -> None:
    analysis = analyse_loops(low_level=LowLevelSettings())
    ideal_damping, cascaded_damping = analysis.least_damping
    ideal_decay, cascaded_decay = analysis.slowest_decay
    # The cascade must not lose damping or decay rate against ideal rates (round-off margin).
    assert cascaded_damping >= ideal_damping - 1e-6
    assert cascaded_decay == pytest.approx(ideal_decay, rel=1e-3)
    assert analysis.phase_lag_deg() < 15.0


def test_the_analysis_tells_a_slow_attitude_loop_apart() -> None:
    """A 5 rad/s attitude loop makes the LQR cascade unstable; 10 rad/s halves its damping."""
    ideal = analyse_loops().least_damping[0]
    assert analyse_loops(low_level=LowLevelSettings(attitude_frequency=5.0)).slowest_decay[1] < 0
    assert analyse_loops(low_level=LowLevelSettings(attitude_frequency=10.0)).least_damping[1] \
        < 0.6 * ideal


def test_inner_poles_match_frequency_and_damping() -> None:
    settings = LowLevelSettings(attitude_frequency=17.0, attitude_damping=0.6)
    inner = analyse_loops(low_level=settings).inner
    np.testing.assert_allclose(np.abs(inner), 17.0, rtol=1e-9)
    np.testing.assert_allclose(-inner.real / np.abs(inner), 0.6, rtol=1e-9)
