"""The NMPC's prediction model ``x_dot = f(x, u)`` and its batched first derivatives.

The model is :class:`slung_drake.dynamics.PredictionModel` (docs/model.md#prediction-model):
inertial frame z down, SI units, state ``(x, y, z, vx, vy, vz, phi, theta, r, s, r_dot, s_dot)``
(:class:`slung_drake.layouts.PredictionState`), input ``(phi_dot, theta_dot, T)``
(:class:`slung_drake.layouts.Input`) with T < 0 lifting. :func:`prediction_rates` evaluates f
for many samples at once in a component-major layout (rows = components, columns = samples);
its equations mirror ``PredictionModel.rhs_components`` / ``cable_coupling`` and use only
complex-analytic operations, so that derivatives come from the complex step: for a real
point z and a tiny real step t, ``f(z + i t e_j) = f(z) + i t df/dz_j + O(t^2)``, so
``Im f / t`` is ``df/dz_j`` to rounding (no cancellation, unlike finite differences) and
``Re f`` is f itself. f does not depend on the position and only its position rows depend on
the velocity, so only the nine columns of :data:`SEEDED_COLUMNS` are seeded
(:func:`seeded` / :func:`unseed`): one call evaluates f and the Jacobian of K samples as one
batch of 9 K complex samples (the NMPC's integrators seed whole RK4 steps the same way).
The tests check values against ``derivatives_batch`` and Jacobians against Drake's AutoDiffXd.

An optional constant disturbance ``d = (f_q, f_l)`` [N] in I (forces on quad and load,
:data:`slung_drake.dynamics.DISTURBANCE_NAMES`) enters through one substitution, derived in
docs/estimation.md#the-disturbance-in-the-prediction-model: the undisturbed equations with the
thrust force F replaced by ``G = F + f_q - (M / m) f_l``, plus ``f_l / m`` on the quad's
acceleration. Derivatives with respect to d (for the state estimator) come from the same
complex step, the forces seeded beside the states and inputs (:func:`disturbance_seeded`).

One regularisation, for the NMPC only: ``zeta = sqrt(l^2 - r^2 - s^2)`` is floored at
``ZETA_FLOOR * l``. The model is singular where the load reaches the quad's horizontal plane,
and a prediction from a fast-swinging measured state (or an RK4 stage of one) can cross it;
without the floor that is NaN and the solve fails exactly when the controller is needed most.
Where the floor is active (load within ~3 degrees of the horizontal plane, far outside the
sphere-surface constraint the plans must satisfy) zeta is held constant and its gradient is
zero; everywhere else the model is exact.
"""

from __future__ import annotations

import numpy as np

from slung_drake.dynamics import PredictionModel
from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, Input, PredictionState

__all__ = ["model_jacobians", "prediction_rates", "seeded", "unseed",
           "disturbance_seeded", "disturbance_unseed", "state_input_jacobians",
           "SEEDED_COLUMNS", "COMPLEX_STEP", "ZETA_FLOOR"]

#: Floor of zeta / l in the NMPC's predictions (module docstring).
ZETA_FLOOR = 0.05

_NX = NUM_PREDICTION_STATES  # the inputs follow the states in the (x, u) stack of 15
_IX = PredictionState        # index constants of a state x
#: The columns of the (x, u) stack that f depends on other than through the positions' unit
#: dependence on the velocities: phi, theta, r, s, r_dot, s_dot and the three inputs.
SEEDED_COLUMNS = np.r_[_IX.PHI:_NX + NUM_INPUTS]
_NSEED = SEEDED_COLUMNS.size
_POS_ROWS = np.arange(_NX)[_IX.POSITION]
_VEL_COLS = np.arange(_NX)[_IX.VELOCITY]
#: The complex step (module docstring): far below any rounding of the O(1e-3..1e2) SI values.
COMPLEX_STEP = 1e-20
_SEED = np.zeros((_NX + NUM_INPUTS, _NSEED))
_SEED[SEEDED_COLUMNS, np.arange(_NSEED)] = COMPLEX_STEP


def prediction_rates(model: PredictionModel, X: np.ndarray, U: np.ndarray,
                     disturbance: np.ndarray | None = None) -> np.ndarray:
    """f at the columns of X (12, K) and U (3, K), real or complex: x_dot (12, K) in SI units,
    under the constant disturbance forces ``disturbance`` [N] in I: (6,) for every column,
    (6, K) one per column, or None.

    Component-major, so that each component is one contiguous row; only complex-analytic
    operations (and the floor's branch, taken on the real part).
    """
    M, m, l, g = model.quad_mass, model.load_mass, model.cable_length, model.gravity
    r, s, rd, sd = X[_IX.R], X[_IX.S], X[_IX.R_DOT], X[_IX.S_DOT]
    # Thrust acceleration a = F / M = (T / M) (cphi sth, -sphi, cphi cth); with a disturbance
    # it stands for G / M, G = F + f_q - (M / m) f_l (module docstring).
    T_M = U[Input.THRUST] * (1.0 / M)
    tc = T_M * np.cos(X[_IX.PHI])
    ax, ay, az = tc * np.sin(X[_IX.THETA]), -T_M * np.sin(X[_IX.PHI]), tc * np.cos(X[_IX.THETA])
    if disturbance is not None:
        f_q, f_l = np.asarray(disturbance[:3]), np.asarray(disturbance[3:])
        G_M = f_q / M - f_l / m                            # (3,) or (3, K)
        ax, ay, az = ax + G_M[0], ay + G_M[1], az + G_M[2]
    # zeta = sqrt(l^2 - r^2 - s^2), floored; zeta_dot = -(r r_dot + s s_dot) / zeta.
    zeta_sq = l * l - (r * r + s * s)
    zeta_sq = np.where(zeta_sq.real > (ZETA_FLOOR * l) ** 2, zeta_sq, (ZETA_FLOOR * l) ** 2)
    zeta = np.sqrt(zeta_sq)
    num = r * rd + s * sd
    v2 = rd * rd + sd * sd + num * num / zeta_sq          # |rho_dot|^2
    rho_a = r * ax + s * ay + zeta * az                    # rho . F / M
    # Tension t = m (M v2 - rho.F) / ((M + m) l); the quad gets pull rho, pull = t / (M l),
    # and rho_ddot = -a - w rho with w = (v2 - rho.F / M) / l^2.
    d = v2 - rho_a
    pull = (m / ((M + m) * l * l)) * d
    w = (1.0 / (l * l)) * d
    out = np.empty_like(X, dtype=np.result_type(X, U))
    out[_IX.POSITION] = X[_IX.VELOCITY]
    out[_IX.VX] = ax + pull * r
    out[_IX.VY] = ay + pull * s
    out[_IX.VZ] = az + pull * zeta + g
    out[_IX.ANGLES] = U[Input.RATES]
    out[_IX.LOAD_OFFSET] = X[_IX.LOAD_RATE]
    out[_IX.R_DOT] = -(ax + w * r)
    out[_IX.S_DOT] = -(ay + w * s)
    if disturbance is not None:
        out[_IX.VELOCITY] += (f_l / m).reshape(3, -1)
    return out


def seeded(X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Complex-step seeds of K samples X (K, 12), U (K, 3): states (12, 9 K) and inputs
    (3, 9 K), column ``9 k + j`` sample k with the step in :data:`SEEDED_COLUMNS` [j]."""
    K = X.shape[0]
    Z = np.empty((_NX + NUM_INPUTS, K, _NSEED), complex)
    Z.real = np.concatenate([X, U], axis=1).T[:, :, None]
    Z.imag = _SEED[:, None, :]
    Z = Z.reshape(_NX + NUM_INPUTS, K * _NSEED)
    return Z[:_NX], Z[_NX:]


def unseed(Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Values (K, n) and derivatives (K, n, 9) along :data:`SEEDED_COLUMNS` of a seeded
    result Y (n, 9 K) (see :func:`seeded`)."""
    n = Y.shape[0]
    Y = Y.reshape(n, -1, _NSEED)
    return Y[:, :, 0].real.T, Y.imag.transpose(1, 0, 2) / COMPLEX_STEP


def model_jacobians(model: PredictionModel, X: np.ndarray, U: np.ndarray,
                    disturbance: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``f``, ``df/dx`` and ``df/du`` at K samples, by the complex step (module docstring).

    Args:
        model: the prediction model (masses [kg], cable length [m], gravity [m/s^2]).
        X: states (K, 12); U: inputs (K, 3).
        disturbance: constant forces ``(f_q, f_l)`` (6,) [N] in I, or None.

    Returns:
        ``(F, A, B)``: F (K, 12) state derivatives, A (K, 12, 12) = df/dx, B (K, 12, 3) = df/du.
    """
    f, D = unseed(prediction_rates(model, *seeded(X, U), disturbance))
    return (f, *state_input_jacobians(D))


def state_input_jacobians(D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``df/dx`` (K, 12, 12) and ``df/du`` (K, 12, 3) from the derivatives D (K, 12, 9) along
    :data:`SEEDED_COLUMNS`, with the positions' unit dependence on the velocities."""
    J = np.zeros((D.shape[0], _NX, _NX + NUM_INPUTS))
    J[:, :, SEEDED_COLUMNS] = D
    J[:, _POS_ROWS, _VEL_COLS] = 1.0
    return J[:, :, :_NX], J[:, :, _NX:]


def disturbance_seeded(X: np.ndarray, U: np.ndarray, disturbance: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Complex-step seeds of K samples X (K, 12), U (K, 3) and of the disturbance forces
    (6,): states (12, 15 K), inputs (3, 15 K), forces (6, 15 K); the first 9 K columns are
    :func:`seeded`'s, then column ``9 K + 6 k + j`` is sample k with the step in force j."""
    d = np.asarray(disturbance, dtype=float)
    K, nd = X.shape[0], d.size
    Xs, Us = seeded(X, U)
    Dd = np.empty((nd, K, nd), complex)
    Dd.real = d[:, None, None]
    Dd.imag = COMPLEX_STEP * np.eye(nd)[:, None, :]
    return (np.concatenate([Xs, np.repeat(np.asarray(X, dtype=float).T, nd, axis=1)], axis=1),
            np.concatenate([Us, np.repeat(np.asarray(U, dtype=float).T, nd, axis=1)], axis=1),
            np.concatenate([np.broadcast_to(d[:, None], (nd, Xs.shape[1])),
                            Dd.reshape(nd, K * nd)], axis=1))


def disturbance_unseed(Y: np.ndarray, nd: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Values (K, n), derivatives along :data:`SEEDED_COLUMNS` (K, n, 9) and along the nd
    forces (K, n, nd) of a result Y (n, (9 + nd) K) seeded by :func:`disturbance_seeded`."""
    n, K = Y.shape[0], Y.shape[1] // (_NSEED + nd)
    values, D = unseed(Y[:, :_NSEED * K])
    Dd = Y[:, _NSEED * K:].imag.reshape(n, K, nd).transpose(1, 0, 2) / COMPLEX_STEP
    return values, D, Dd
