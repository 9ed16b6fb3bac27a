"""Known answers that pin single tokens of the metrics (simulation/metrics.py,
team_metrics.py) which the rest of the suite left free: each test names the mutant of
benchmarks/mutation_score.py it kills."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slung_drake.simulation.metrics import Course, chi2_quantile, course_metrics, fine_samples


def test_a_two_sample_log_is_cut_into_fine_steps_too() -> None:
    """Two log samples 0.05 m apart: 5 fine steps of 1 cm and both ends (kills the
    ``time.size < 2`` guard made ``<= 2`` or ``< 3``, which would return the log as it is)."""
    quad = np.array([[0.0, 0.0, -2.0], [0.05, 0.0, -2.0]])
    fine_t, fine = fine_samples(np.array([0.0, 1.0]), quad[:, None, :])
    np.testing.assert_allclose(fine_t, [0.0, 0.2, 0.4, 0.6, 0.8, 1.0], atol=1e-12)
    np.testing.assert_allclose(fine[:, 0, 0], 0.05 * fine_t, atol=1e-12)


def test_a_clearance_of_exactly_zero_is_a_collision() -> None:
    """Touching counts: the first sample at clearance 0.0 is the collision time (kills
    ``values <= 0.0`` made ``< 0.0``)."""
    course = Course(obstacles=(), goal=None, quad_radius=0.3, load_radius=0.1)
    metrics = course_metrics(course, (np.array([0.0, 0.5, 1.0]), np.array([0.2, 0.0, -0.1])),
                             np.zeros(3), None)
    assert metrics["collision_s"] == 0.5 and metrics["min_clearance_m"] == -0.1


@pytest.mark.parametrize(("probability", "dof"), [(0.5, 0), (0.0, 2), (1.0, 2), (1.5, 2)])
def test_chi2_quantile_refuses_what_it_cannot_invert(probability: float, dof: int) -> None:
    """dof 0, probability 0, 1 or above 1: refused (kills ``dof <= 0`` made ``< 0``, the open
    interval's ``<`` made ``<=`` at either end, its 1.0 made 2.0)."""
    with pytest.raises(ValueError, match="even dof > 0"):
        chi2_quantile(probability, dof)


@pytest.mark.parametrize(("probability", "dof", "quantile"),
                         [(0.05, 2, -2.0 * math.log(0.95)), (0.99, 200, 249.4451229814416)])
def test_chi2_quantile_below_one_and_far_above_the_first_bracket(probability: float, dof: int,
                                                                 quantile: float) -> None:
    """0.1026 (closed form for 2 dof; below the bisection's lower end made 1.0) and SciPy's
    249.4 for 200 dof (``chi2.ppf``; above ``10 dof + 100`` made ``10 / dof + 100``)."""
    assert chi2_quantile(probability, dof) == pytest.approx(quantile, rel=1e-10)
