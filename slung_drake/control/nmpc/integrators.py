"""One-interval integrators of the prediction model with batched sensitivities.

Each integrator maps the start states X (N, 12) and the inputs U (N, 3) of N shooting intervals
of length ``step`` [s] (inputs held constant over an interval) to the end states, and optionally
the sensitivities ``A_k = d x_{k+1} / d x_k`` (N, 12, 12) and ``B_k = d x_{k+1} / d u_k``
(N, 12, 3). All N intervals are integrated together (numpy batches), ``substeps`` equal steps
each. Frames, units and signs are the prediction model's (inertial z down, SI, T < 0 lifting).

* :class:`Rk4Integrator`: explicit Runge-Kutta 4; sensitivities by the complex step through
  the whole interval (exact for the scheme, to rounding).
* :class:`GaussLegendreIntegrator`: implicit Gauss-Legendre collocation with 1-3 stages (order
  2, 4, 6). The stage equations ``K_i = f(x + h sum_j a_ij K_j, u)`` are solved by Newton's
  method (exact Jacobian, batched linear solves); sensitivities follow from the implicit
  function theorem, ``dK = (I - h A (x) J)^-1 (J S + [0 | B])``, exact for the converged stages.

Both integrate the model under the constant disturbance force :attr:`Integrator.disturbance`
(None: none; docs/estimation.md#offset-free-control), which the NMPC sets before each solve.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, PredictionState
from slung_drake.physics.dynamics import PredictionModel
from slung_drake.physics.jacobians import (
    SEEDED_COLUMNS,
    compile_kernels,
    model_jacobians,
    rk4_steps,
    seeded,
    unseed,
)

__all__ = ["IntegrationError", "Integrator", "Rk4Integrator", "GaussLegendreIntegrator",
           "make_integrator"]

_NX = NUM_PREDICTION_STATES  #: prediction-model states
_NZ = _NX + NUM_INPUTS       #: states and inputs, (x, u)
_IX = PredictionState


class IntegrationError(RuntimeError):
    """The implicit stage equations did not converge."""


class Integrator(ABC):
    """Integrates the prediction model over N shooting intervals at once."""

    def __init__(self, model: PredictionModel, step: float, substeps: int) -> None:
        if not step > 0 or substeps < 1:
            raise ValueError(f"integrator step must be > 0 s and substeps >= 1; "
                             f"got step={step}, substeps={substeps}")
        self.model = model
        self.step = float(step)
        self.substeps = int(substeps)
        self.h = self.step / self.substeps
        #: constant disturbance forces (f_q, f_l) (6,) [N] in I held over every interval, or None
        self.disturbance: np.ndarray | None = None
        compile_kernels()

    def integrate(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """End states (N, 12) of the intervals starting at X (N, 12) with inputs U (N, 3)."""
        return self.integrate_with_sensitivities(X, U)[0]

    @abstractmethod
    def integrate_with_sensitivities(self, X: np.ndarray, U: np.ndarray
                                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """End states (N, 12), A (N, 12, 12) and B (N, 12, 3).

        Points outside the model's domain (load above the quad's horizon, r^2 + s^2 >= l^2)
        give NaN rather than an exception, so that a solver's line search can back off.
        """


class Rk4Integrator(Integrator):
    """Classical explicit Runge-Kutta 4 (see module docstring).

    The sensitivities are the complex step through the whole interval
    (:mod:`slung_drake.physics.jacobians`): the ``substeps`` RK4 steps are run on the nine seeded
    copies of every interval at once, and ``Im / step`` of the end state is the derivative of
    the discrete map along each seeded column, exact to rounding. The position and velocity
    columns need no seed: f ignores the position, and the velocity only moves the position,
    so ``d x_{k+1} / d p = I`` on the position rows and ``d x_{k+1} / d v`` is I on the
    velocity rows and ``step * I`` on the position rows.
    """

    def __init__(self, model: PredictionModel, step: float, substeps: int) -> None:
        super().__init__(model, step, substeps)
        seeded_states = SEEDED_COLUMNS[SEEDED_COLUMNS < _NX]
        self._a_columns = seeded_states
        self._b_seeds = np.flatnonzero(SEEDED_COLUMNS >= _NX)
        self._a_seeds = np.flatnonzero(SEEDED_COLUMNS < _NX)
        free = np.setdiff1d(np.arange(_NX), seeded_states)   # positions and velocities
        self._fixed = np.eye(_NX)[:, free]
        rows = np.arange(_NX)
        self._fixed[rows[_IX.POSITION], np.searchsorted(free, rows[_IX.VELOCITY])] = self.step
        self._free = free

    def _steps(self, x: np.ndarray, U: np.ndarray, d: np.ndarray | None = None) -> np.ndarray:
        """``substeps`` RK4 steps of h from x (12, n) under U (3, n), component-major, under
        the disturbance forces d ((6,) or (6, n); default :attr:`disturbance`): one compiled
        loop (:func:`slung_drake.physics.jacobians.rk4_steps`)."""
        return rk4_steps(self.model, x, U, self.h, self.substeps,
                         self.disturbance if d is None else d)

    def integrate(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            return self._steps(np.asarray(X, dtype=float).T, np.asarray(U, dtype=float).T).T

    def integrate_with_sensitivities(self, X: np.ndarray, U: np.ndarray
                                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            x, D = unseed(self._steps(*seeded(np.asarray(X, dtype=float),
                                               np.asarray(U, dtype=float))))
        return (x, *self._state_input_sensitivities(D))

    def _state_input_sensitivities(self, D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A (n, 12, 12), B (n, 12, 3) from the end state's derivatives D (n, 12, 9) along
        :data:`SEEDED_COLUMNS` (class docstring)."""
        A = np.empty((D.shape[0], _NX, _NX))
        A[:, :, self._free] = self._fixed
        A[:, :, self._a_columns] = D[:, :, self._a_seeds]
        return A, D[:, :, self._b_seeds]


def _gauss_legendre_tableau(stages: int) -> tuple[np.ndarray, np.ndarray]:
    """Butcher matrix a (s, s) and weights b (s,) of the s-stage Gauss-Legendre method."""
    if stages == 1:
        return np.array([[0.5]]), np.array([1.0])
    if stages == 2:
        r3 = math.sqrt(3.0) / 6.0
        return (np.array([[0.25, 0.25 - r3], [0.25 + r3, 0.25]]), np.array([0.5, 0.5]))
    if stages == 3:
        r15 = math.sqrt(15.0)
        a = np.array([
            [5 / 36, 2 / 9 - r15 / 15, 5 / 36 - r15 / 30],
            [5 / 36 + r15 / 24, 2 / 9, 5 / 36 - r15 / 24],
            [5 / 36 + r15 / 30, 2 / 9 + r15 / 15, 5 / 36],
        ])
        return a, np.array([5 / 18, 4 / 9, 5 / 18])
    raise ValueError(f"Gauss-Legendre stages must be 1, 2 or 3; got {stages}")


class GaussLegendreIntegrator(Integrator):
    """Implicit Gauss-Legendre collocation, solved by Newton (see module docstring).

    Args:
        stages: 1, 2 or 3 collocation points (order 2, 4, 6).
        newton_tol: stop when the largest stage-equation residual is below this [state/s].
        max_newton: Newton iterations allowed per step before :class:`IntegrationError`.
    """

    def __init__(self, model: PredictionModel, step: float, substeps: int, stages: int = 2,
                 newton_tol: float = 1e-10, max_newton: int = 20) -> None:
        super().__init__(model, step, substeps)
        self.a, self.b = _gauss_legendre_tableau(stages)
        self.stages = stages
        self.newton_tol = newton_tol
        self.max_newton = max_newton

    def _stage_points(self, x: np.ndarray, K: np.ndarray) -> np.ndarray:
        """Y_i = x + h sum_j a_ij K_j, shape (N, s, 12)."""
        return x[:, None, :] + self.h * np.einsum("ij,njk->nik", self.a, K)

    def _evaluate(self, Y: np.ndarray, U: np.ndarray):
        n, s = Y.shape[0], self.stages
        f, A, B = model_jacobians(self.model, Y.reshape(n * s, _NX), np.repeat(U, s, axis=0),
                                  self.disturbance)
        return (f.reshape(n, s, _NX), A.reshape(n, s, _NX, _NX),
                B.reshape(n, s, _NX, NUM_INPUTS))

    def _newton_matrix(self, A: np.ndarray) -> np.ndarray:
        """d(residual)/dK = I - h a_ij A_i, shape (N, 12 s, 12 s)."""
        n, s = A.shape[0], self.stages
        blocks = -self.h * self.a[None, :, None, :, None] * A[:, :, :, None, :]  # n,i,r,j,c
        Mat = blocks.reshape(n, s * _NX, s * _NX)
        Mat += np.eye(s * _NX)
        return Mat

    def integrate_with_sensitivities(self, X: np.ndarray, U: np.ndarray
                                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = X.shape[0]
        x = np.array(X, dtype=float)
        S = np.zeros((n, _NX, _NZ))
        S[:, :, :_NX] = np.eye(_NX)
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            for _ in range(self.substeps):
                x, S = self._substep(x, S, U)
        return x, S[:, :, :_NX], S[:, :, _NX:]

    def _substep(self, x: np.ndarray, S: np.ndarray, U: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """One step of length h: new states and d(new state)/d(x_k, u_k) (N, 12, 15)."""
        n, s = x.shape[0], self.stages
        f0 = self.model.derivatives_batch(x, U)[0]
        K = np.repeat(f0[:, None, :], s, axis=1)
        for _ in range(self.max_newton + 1):
            f, A, B = self._evaluate(self._stage_points(x, K), U)
            residual = K - f
            if not np.all(np.isfinite(residual)):
                nan = np.full_like(x, np.nan)
                return nan, np.full_like(S, np.nan)
            Mat = self._newton_matrix(A)
            if np.max(np.abs(residual)) < self.newton_tol:
                break
            dK = np.linalg.solve(Mat, residual.reshape(n, s * _NX, 1))
            K = K - dK.reshape(n, s, _NX)
        else:
            raise IntegrationError(
                f"Gauss-Legendre stages did not converge in {self.max_newton} Newton iterations "
                f"(residual {np.max(np.abs(residual)):.3g})")
        # Implicit function theorem: Mat dK = A_i S + [0 | B_i] for each stage i.
        rhs = np.einsum("nirc,ncz->nirz", A, S)
        rhs[:, :, :, _NX:] += B
        dK = np.linalg.solve(Mat, rhs.reshape(n, s * _NX, _NZ)).reshape(
            n, s, _NX, _NZ)
        x_new = x + self.h * np.einsum("i,nik->nk", self.b, K)
        S_new = S + self.h * np.einsum("i,nirz->nrz", self.b, dK)
        return x_new, S_new


def make_integrator(model: PredictionModel, kind: str, step: float, substeps: int,
                    stages: int = 2) -> Integrator:
    """``kind`` "rk4" or "gl" (Gauss-Legendre with ``stages`` collocation points)."""
    if kind == "rk4":
        return Rk4Integrator(model, step, substeps)
    if kind == "gl":
        return GaussLegendreIntegrator(model, step, substeps, stages)
    raise ValueError(f"integrator must be 'rk4' or 'gl'; got {kind!r}")
