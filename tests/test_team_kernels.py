"""The team prediction model's compiled kernels (slung_drake/physics/team_kernels.py) against
the model itself (slung_drake/physics/team_model.py) and Drake's AutoDiffXd.

Frames: inertial z down, SI units. Teams of 1, 2, 3, 6 and 9 vehicles of unequal masses on
unequal cables, point and rigid payloads. References: ``TeamPredictionModel.derivatives`` and
``tensions`` in floats; for the sensitivities, AutoDiffXd through ``derivatives`` inside the
test's own plain-Python RK4, so the kernels' tangents, their LDL' tangent solve and the
invariance-derived payload columns are all checked against an independent derivative.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.autodiffutils import InitializeAutoDiff

from slung_drake.layouts import PayloadState
from slung_drake.physics import team_kernels
from slung_drake.physics.team_kernels import TeamKernels
from slung_drake.physics.team_model import HOVER_WRENCH_TOLERANCE, TeamPredictionModel

SPREAD = math.radians(30.0)
GRAVITY = 9.81
TEAMS = [(n, rigid) for n in (1, 2, 3, 6, 9) for rigid in (False, True)]
STEP = 0.1  #: the team NMPC's interval [s]
#: Rounding bound, relative to the largest entry of the compared quantity: the kernels and the
#: references agree to a few 1e-16 (measured up to 2e-15 at N = 9); 1e-13 leaves a margin of 50.
RTOL = 1e-13


def _model(n: int, rigid: bool, payload_mass: float = 3.0, rate: float = 5.0
           ) -> TeamPredictionModel:
    """n vehicles of 3.5, 3.9, ... kg on cables of 1.0, 1.15, ... m; a rigid payload's
    attachments on a ring of 0.3 m, 0.1 m above its centre of mass (a lone vehicle's right
    above it, so that the hover balances)."""
    ring = [(0.3 * math.cos(2 * math.pi * i / n), 0.3 * math.sin(2 * math.pi * i / n), -0.1)
            for i in range(n)] if n > 1 else [(0.0, 0.0, -0.1)]
    attachments = tuple(ring) if rigid else ((0.0, 0.0, 0.0),) * n
    return TeamPredictionModel(tuple(3.5 + 0.4 * i for i in range(n)), payload_mass,
                               (0.08, 0.1, 0.15), attachments,
                               tuple(1.0 + 0.15 * i for i in range(n)), GRAVITY, rigid,
                               baumgarte_rate=rate)


def _hover(model: TeamPredictionModel) -> tuple[np.ndarray, np.ndarray]:
    x, u, _ = model.hover((0.5, -0.2, -3.0), SPREAD if model.num_vehicles > 1 else 0.0,
                          payload_yaw=0.3)
    return x, u


def _samples(model: TeamPredictionModel, kernels: TeamKernels, count: int, seed: int
             ) -> tuple[np.ndarray, np.ndarray]:
    """States and inputs near hover (the first half) and along motion (the second: a start
    with velocities ~1 m/s, payload rates ~1 rad/s and tilts ~0.2 rad, flown for 0.3 s by
    the model under perturbed hover inputs), each off the manifold by ~1 cm."""
    rng = np.random.default_rng(seed)
    x, u = _hover(model)
    near = count // 2
    X = x + 0.01 * rng.normal(size=(count, x.size))
    U = u + 0.3 * rng.normal(size=(count, u.size))
    moving = X[near:]
    lay = model.layout
    moving[:, lay.payload_velocity] += rng.normal(0.0, 1.0, (count - near, 3))
    if model.rigid:
        moving[:, PayloadState.EULER] += rng.normal(0.0, 0.2, (count - near, 3))
        moving[:, PayloadState.ANGULAR_VELOCITY] += rng.normal(0.0, 1.0, (count - near, 3))
    for i in range(model.num_vehicles):
        moving[:, lay.vehicle(i)][:, 3:8] += rng.normal(0.0, [1.0, 1.0, 1.0, 0.2, 0.2],
                                                        (count - near, 5))
    X[near:] = kernels.integrate(moving, U[near:], STEP, 3)
    return X, U


def _rk4(model: TeamPredictionModel, x, u, h: float, substeps: int):
    """Classical RK4 on ``model.derivatives``, any scalar type."""
    for _ in range(substeps):
        k1 = model.derivatives(x, u)
        k2 = model.derivatives(x + 0.5 * h * k1, u)
        k3 = model.derivatives(x + 0.5 * h * k2, u)
        k4 = model.derivatives(x + h * k3, u)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def _autodiff(function, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                               np.ndarray]:
    """``function(x, u)``'s value and Jacobians along x and u by AutoDiffXd."""
    z = InitializeAutoDiff(np.concatenate([x, u]))[:, 0]
    y = function(z[:x.size], z[x.size:])
    value = np.array([v.value() for v in y])
    J = np.vstack([v.derivatives() for v in y])
    return value, J[:, :x.size], J[:, x.size:]


def _close(actual: np.ndarray, expected: np.ndarray) -> None:
    np.testing.assert_allclose(actual, expected, rtol=0.0,
                               atol=RTOL * max(np.abs(expected).max(), 1.0))


@pytest.fixture(scope="module", params=TEAMS, ids=[f"{n}-{'rigid' if r else 'point'}"
                                                   for n, r in TEAMS])
def team(request) -> tuple[TeamPredictionModel, TeamKernels]:
    model = _model(*request.param)
    return model, TeamKernels(model)


def test_derivatives_and_tensions_are_the_models(team) -> None:
    model, kernels = team
    X, U = _samples(model, kernels, 8, seed=1)
    F = kernels.derivatives(X, U)
    for x, u, f, t in zip(X, U, F, kernels.tensions(X, U)):
        _close(f, model.derivatives(x, u))
        _close(t, model.tensions(x, u))


def test_hover_is_an_equilibrium(team) -> None:
    """At the model's hover every rate is 0 to the hover's tolerance, relative to g."""
    model, kernels = team
    x, u = _hover(model)
    f = kernels.derivatives(x[None], u[None])[0]
    assert np.abs(f).max() <= HOVER_WRENCH_TOLERANCE * GRAVITY


def test_interval_sensitivities_are_the_autodiff_ones(team) -> None:
    """End states, A = dx+/dx and B = dx+/du of one RK4 step (two substeps for the small
    teams), against AutoDiffXd through the plain-Python RK4 of the model."""
    model, kernels = team
    substeps = 2 if model.num_vehicles <= 3 else 1
    X, U = _samples(model, kernels, 2, seed=2)
    Xn, A, B = kernels.integrate_with_sensitivities(X, U, STEP, substeps)
    _close(kernels.integrate(X, U, STEP, substeps), Xn)
    for c in range(len(X)):
        value, Ax, Bu = _autodiff(lambda x, u: _rk4(model, x, u, STEP, substeps), X[c], U[c])
        _close(Xn[c], value)
        _close(A[c], Ax)
        _close(B[c], Bu)


def test_tension_jacobians_are_the_autodiff_ones(team) -> None:
    model, kernels = team
    X, U = _samples(model, kernels, 2, seed=3)
    t, Tx, Tu = kernels.tensions_with_jacobians(X, U)
    for c in range(len(X)):
        value, Ax, Bu = _autodiff(model.tensions, X[c], U[c])
        _close(t[c], value)
        _close(Tx[c], Ax)
        _close(Tu[c], Bu)


def test_a_changed_model_changes_the_results_without_a_recompile() -> None:
    """Another payload mass and Baumgarte rate through set_model: the new model's results, by
    the same compiled specialisations; another team size is refused."""
    first, second = _model(3, True), _model(3, True, payload_mass=4.5, rate=2.0)
    kernels = TeamKernels(first)
    X, U = _samples(first, kernels, 4, seed=4)
    before = kernels.derivatives(X, U)
    compiled = {k: len(k.signatures) for k in (team_kernels._point_kernel,
                                               team_kernels._interval_kernel)}
    kernels.set_model(second)
    after = kernels.derivatives(X, U)
    assert kernels.model is second
    assert np.abs(after - before).max() > 0.1
    for x, u, f in zip(X, U, after):
        _close(f, second.derivatives(x, u))
    Xn, A, _ = kernels.integrate_with_sensitivities(X[:1], U[:1], STEP, 1)
    value, Ax, _ = _autodiff(lambda x, u: _rk4(second, x, u, STEP, 1), X[0], U[0])
    _close(A[0], Ax)
    kernels.tensions_with_jacobians(X, U)
    assert {k: len(k.signatures) for k in compiled} == compiled
    with pytest.raises(ValueError, match="vehicles"):
        kernels.set_model(_model(2, True))
    with pytest.raises(ValueError, match="vehicles"):
        kernels.model = _model(3, False)
