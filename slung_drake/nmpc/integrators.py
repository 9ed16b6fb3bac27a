"""One-interval integrators of the prediction model with batched sensitivities.

Each integrator maps the start states X (N, 12) and the inputs U (N, 3) of N shooting intervals
of length ``step`` [s] (inputs held constant over an interval) to the end states, and optionally
the sensitivities ``A_k = d x_{k+1} / d x_k`` (N, 12, 12) and ``B_k = d x_{k+1} / d u_k``
(N, 12, 3). All N intervals are integrated together (numpy batches), ``substeps`` equal steps
each. Frames, units and signs are the prediction model's (inertial z down, SI, T < 0 lifting).

* :class:`Rk4Integrator`: explicit Runge-Kutta 4; sensitivities by differentiating the stages
  (forward variational equations of the discrete scheme, exact for the scheme).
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

from slung_drake.dynamics import PredictionModel
from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES
from slung_drake.nmpc.jacobians import model_jacobians

__all__ = ["IntegrationError", "Integrator", "Rk4Integrator", "GaussLegendreIntegrator",
           "make_integrator"]

_NX = NUM_PREDICTION_STATES  #: prediction-model states
_NZ = _NX + NUM_INPUTS       #: states and inputs, (x, u)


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

    def integrate(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """End states (N, 12) of the intervals starting at X (N, 12) with inputs U (N, 3)."""
        return self.integrate_with_sensitivities(X, U)[0]

    def integrate_with_sensitivities(self, X: np.ndarray, U: np.ndarray
                                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """End states (N, 12), A (N, 12, 12) and B (N, 12, 3).

        Points outside the model's domain (load above the quad's horizon, r^2 + s^2 >= l^2)
        give NaN rather than an exception, so that a solver's line search can back off.
        """
        n = X.shape[0]
        x = np.array(X, dtype=float)
        S = np.zeros((n, _NX, _NZ))
        S[:, :, :_NX] = np.eye(_NX)
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            for _ in range(self.substeps):
                x, S = self._substep(x, S, U)
        return x, S[:, :, :_NX], S[:, :, _NX:]

    @abstractmethod
    def _substep(self, x: np.ndarray, S: np.ndarray, U: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """One step of length h: new states and d(new state)/d(x_k, u_k) (N, 12, 15)."""


def _stage_gradient(A: np.ndarray, B: np.ndarray, dY: np.ndarray) -> np.ndarray:
    """d f(Y, u) / d(x_k, u_k) = A dY + [0 | B] for a stage point Y with gradient dY."""
    out = A @ dY
    out[:, :, _NX:] += B
    return out


class Rk4Integrator(Integrator):
    """Classical explicit Runge-Kutta 4 (see module docstring)."""

    def _substep(self, x, S, U):
        h = self.h
        f1, A1, B1 = model_jacobians(self.model, x, U, self.disturbance)
        d1 = _stage_gradient(A1, B1, S)
        f2, A2, B2 = model_jacobians(self.model, x + 0.5 * h * f1, U, self.disturbance)
        d2 = _stage_gradient(A2, B2, S + 0.5 * h * d1)
        f3, A3, B3 = model_jacobians(self.model, x + 0.5 * h * f2, U, self.disturbance)
        d3 = _stage_gradient(A3, B3, S + 0.5 * h * d2)
        f4, A4, B4 = model_jacobians(self.model, x + h * f3, U, self.disturbance)
        d4 = _stage_gradient(A4, B4, S + h * d3)
        x_new = x + (h / 6.0) * (f1 + 2.0 * f2 + 2.0 * f3 + f4)
        S_new = S + (h / 6.0) * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
        return x_new, S_new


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

    def _substep(self, x, S, U):
        n, s = x.shape[0], self.stages
        f0 = self.model.derivatives_batch(x, U)[0]  # Newton's start; the disturbance is in f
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
