"""LQR and Riccati designs on the controllable part (slung_drake.control.controllable), and
the team whose linearisation needs them: two cables on a bar, whose roll about their line no
cable can move."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.controllers import (
    DiscreteTimeLinearQuadraticRegulator,
    LinearQuadraticRegulator,
)

from slung_drake.control.controllable import (
    controllable_basis,
    riccati_on_controllable,
    stabilising_lqr,
)
from slung_drake.params import EnvironmentParams, PayloadParams, TeamMember, VehicleParams
from slung_drake.params.team import TeamWeights
from slung_drake.physics.team_model import TeamPredictionModel
from slung_drake.systems.team_lqr import design_team_lqr, hover_jacobians


def _free_rotor_with_double_integrator() -> tuple[np.ndarray, np.ndarray]:
    """A double integrator (controlled) beside a free rotor (angle, rate: uncontrolled),
    mixed by a rotation so that the split is not along the coordinates."""
    A = np.zeros((4, 4))
    A[0, 1] = A[2, 3] = 1.0
    B = np.array([[0.0], [1.0], [0.0], [0.0]])
    rng = np.random.default_rng(3)
    T, _ = np.linalg.qr(rng.standard_normal((4, 4)))
    return T @ A @ T.T, T @ B


def test_basis_spans_the_controllable_subspace() -> None:
    """Rank 2 for the mixed system, orthonormal, A-invariant; the full rank for a
    controllable one."""
    A, B = _free_rotor_with_double_integrator()
    V = controllable_basis(A, B)
    assert V.shape == (4, 2)
    np.testing.assert_allclose(V.T @ V, np.eye(2), atol=1e-12)
    residual = A @ V - V @ (V.T @ A @ V)
    assert np.abs(residual).max() < 1e-12
    rng = np.random.default_rng(5)
    assert controllable_basis(rng.standard_normal((5, 5)), rng.standard_normal((5, 2))
                              ).shape == (5, 5)


@pytest.mark.parametrize("discrete", [False, True])
def test_on_a_controllable_system_it_is_drakes_design(discrete: bool) -> None:
    """Where the whole system is controllable, the gain and the cost-to-go are Drake's own
    (to 1e-8 relative)."""
    rng = np.random.default_rng(11)
    A = 0.3 * rng.standard_normal((6, 6))
    B = rng.standard_normal((6, 2))
    Q, R = np.diag(rng.uniform(1.0, 5.0, 6)), np.diag([0.5, 2.0])
    design = DiscreteTimeLinearQuadraticRegulator if discrete else LinearQuadraticRegulator
    K0, P0 = design(A, B, Q, R)
    np.testing.assert_array_equal(stabilising_lqr(A, B, Q, R, discrete)[0], K0)
    K, P = riccati_on_controllable(A, B, Q, R, discrete)
    np.testing.assert_allclose(K, K0, rtol=1e-8, atol=1e-8 * np.abs(K0).max())
    np.testing.assert_allclose(P, P0, rtol=1e-8, atol=1e-8 * np.abs(P0).max())


def test_the_free_rotor_is_left_alone_and_the_rest_stabilised() -> None:
    """Drake refuses the mixed system; on its controllable part the closed loop's two
    controllable poles are stable and the free rotor's two stay at 0 (to 1e-6: a Jordan
    block's double eigenvalue is computed to about the square root of the rounding)."""
    A, B = _free_rotor_with_double_integrator()
    with pytest.raises((RuntimeError, SystemExit)):
        LinearQuadraticRegulator(A, B, np.eye(4), np.eye(1))
    K, _ = riccati_on_controllable(A, B, np.eye(4), np.eye(1), discrete=False)
    np.testing.assert_array_equal(stabilising_lqr(A, B, np.eye(4), np.eye(1), False)[0], K)
    poles = np.sort_complex(np.linalg.eigvals(A - B @ K))
    assert np.sum(np.abs(poles) < 1e-6) == 2
    assert np.all(poles[np.abs(poles) > 1e-6].real < -0.1)


def test_two_cables_on_a_bar_design_and_stabilise_all_they_can() -> None:
    """A 1.2 m bar on two cables at its ends: the team LQR designs (its roll about the
    bar is out of the cables' reach: two poles at 0, every other pole below -0.3 /s)."""
    payload = PayloadParams(kind="rigid", mass=1.0, inertia=(0.001, 0.12, 0.12), shape="bar",
                            size=(1.2, 0.05, 0.05))
    members = [TeamMember(attachment=(0.6, 0.0, 0.0)), TeamMember(attachment=(-0.6, 0.0, 0.0))]
    model = TeamPredictionModel.from_params(VehicleParams(), payload, members,
                                            EnvironmentParams())
    x, u, _ = model.hover((0.0, 0.0, -2.0), np.radians(30.0))
    K = design_team_lqr(model, x, u, TeamWeights())
    A, B = hover_jacobians(model, x, u)
    poles = np.linalg.eigvals(A - B @ K)
    assert np.sum(np.abs(poles) < 1e-6) == 2
    assert np.all(poles[np.abs(poles) >= 1e-6].real < -0.3)
