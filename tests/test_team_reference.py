"""The team's reference state along its payload's path, and the reference preview a team
controller that plans ahead reads (slung_drake.control.team_reference,
TeamReferenceSource's ``"reference_preview"``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slung_drake.control.reference import (
    TEAM_FLAT_REFERENCE_SIZE,
    FigureEightReference,
    PreviewGrid,
    TeamReferenceSource,
    YawSchedule,
    team_flat_reference,
)
from slung_drake.control.team_reference import (
    team_reference_state,
    team_reference_trajectory,
    yawed_hover,
)
from slung_drake.physics.team_model import TeamPredictionModel

SPREAD = math.radians(30.0)
TRIANGLE = ((0.4, 0.0, 0.0), (-0.2, 0.34641, 0.0), (-0.2, -0.34641, 0.0))


def _plate(lengths=(1.0, 1.0, 1.0)) -> TeamPredictionModel:
    return TeamPredictionModel((4.0,) * 3, 1.5, (0.03, 0.03, 0.06), TRIANGLE, lengths, 9.81,
                               True)


@pytest.mark.parametrize("yaw", [0.3, 2.5, -3.0, math.pi])
@pytest.mark.parametrize("lengths", [(1.0, 1.0, 1.0), (0.8, 1.0, 1.3)])
def test_yawed_hover_is_the_hover_solved_at_that_yaw(yaw: float, lengths) -> None:
    """Turning the yaw-0 hover about the vertical gives the hover the model solves at that
    yaw (least-norm tensions, thrust attitudes): the same state to 1e-12 m / rad and the same
    thrusts to 1e-12 relative, unequal cables included."""
    model = _plate(lengths)
    x0, u0, _ = model.hover((0.0, 0.0, 0.0), SPREAD, 0.0)
    expected_x, expected_u, _ = model.hover((0.0, 0.0, 0.0), SPREAD, yaw)
    X, U = yawed_hover(model, x0, u0, np.array([yaw]))
    psi = model.layout.payload.start + 5
    X[0, psi] = math.remainder(X[0, psi] - expected_x[psi], 2 * math.pi) + expected_x[psi]
    assert np.abs(X[0] - expected_x).max() < 1e-12
    assert np.abs(U[0] - expected_u).max() < 1e-12 * np.abs(expected_u).max()


def test_trajectory_carries_the_yawed_hover_along_the_reference() -> None:
    """Each sample of the trajectory is the hover at its yaw moved to its position and
    velocity (team_reference_state), and its rates are zero."""
    model = _plate()
    x0, u0, _ = model.hover((0.0, 0.0, 0.0), SPREAD, 0.0)
    flats = []
    for k, yaw in enumerate((0.0, 0.7, 2.5)):
        flat = np.zeros((6, 3))
        flat[0], flat[1] = (1.0 + k, -0.5, -3.0), (0.4, 0.2 * k, -0.1)
        flats.append(team_flat_reference(flat, (yaw, 0.3, 0.0)))
    X, U = team_reference_trajectory(model, x0, u0, np.array(flats))
    for k, flat in enumerate(flats):
        hover_x, hover_u, _ = model.hover((0.0, 0.0, 0.0), SPREAD, flat[-3])
        assert np.abs(X[k] - team_reference_state(hover_x, model, flat)).max() < 1e-12
        assert np.abs(U[k] - hover_u).max() < 1e-11


def test_preview_port_samples_the_flat_reference_on_its_grid() -> None:
    """``"reference_preview"`` is ``"flat_reference"`` at t + k step, node by node; a grid of
    another width is refused."""
    reference = FigureEightReference((0.0, 0.0, -2.0), 4.0, 12.0, 1.0)
    yaw = YawSchedule(((0.0, 0.0), (5.0, 1.0)))
    grid = PreviewGrid(0.1, 5, TEAM_FLAT_REFERENCE_SIZE)
    source = TeamReferenceSource(reference, yaw, grid)
    context = source.CreateDefaultContext()
    context.SetTime(2.3)
    preview = source.GetOutputPort("reference_preview").Eval(context).reshape(5, -1)
    for k in range(5):
        context.SetTime(2.3 + 0.1 * k)
        assert np.array_equal(preview[k], source.GetOutputPort("flat_reference").Eval(context))
    with pytest.raises(ValueError, match="width"):
        TeamReferenceSource(reference, yaw, PreviewGrid(0.1, 5))
