"""Analytic, batched first derivatives of the prediction model ``x_dot = f(x, u)``.

The model is :class:`slung_drake.dynamics.PredictionModel` (docs/model.md#prediction-model):
inertial frame z down, SI units, state ``(x, y, z, vx, vy, vz, phi, theta, r, s, r_dot, s_dot)``
(:class:`slung_drake.layouts.PredictionState`), input ``(phi_dot, theta_dot, T)``
(:class:`slung_drake.layouts.Input`) with T < 0 lifting. Only seven quantities enter the
non-trivial rows: ``q = (phi, theta, r, s, r_dot, s_dot, T)``. Every intermediate below is
carried as a value (K,) and its gradient with respect to ``q`` (K, 7) (vectors in I as (3, K)
and (3, K, 7)) -- the chain rule
written out by hand, so one call evaluates f and both Jacobians for K samples at once
(the NMPC's integrators call it for every stage of every shooting interval together).

The equations mirror ``PredictionModel.rhs_components`` / ``cable_coupling``; the tests check
values against ``derivatives_batch`` and Jacobians against Drake's AutoDiffXd.

An optional constant disturbance ``d = (f_q, f_l)`` [N] in I (forces on quad and load,
:data:`slung_drake.dynamics.DISTURBANCE_NAMES`) enters through one substitution, derived in
docs/estimation.md#the-disturbance-in-the-prediction-model: the undisturbed equations with the
thrust force F replaced by ``G = F + f_q - (M / m) f_l``, plus ``f_l / m`` on the quad's
acceleration. So ``df/df_q = df/dG`` and ``df/df_l = -(M / m) df/dG + [p_ddot rows: I / m]``;
``df/dG`` is three more columns of ``q``, computed only when asked for.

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

__all__ = ["model_jacobians", "disturbance_jacobians", "ZETA_FLOOR"]

#: Floor of zeta / l in the NMPC's predictions (module docstring).
ZETA_FLOOR = 0.05

_NX = NUM_PREDICTION_STATES  # the inputs follow the states in the (x, u) stack of 15
_IX = PredictionState        # index constants of a state x
# Columns of q in the (x, u) stack: phi, theta, r, s, r_dot, s_dot (states) and T.
_Q_COLUMNS = np.array([_IX.PHI, _IX.THETA, _IX.R, _IX.S, _IX.R_DOT, _IX.S_DOT, _NX + Input.THRUST])
_PHI, _THETA, _R, _S, _RD, _SD, _T = range(len(_Q_COLUMNS))  # positions in q
_GX = len(_Q_COLUMNS)  # first of G's columns, when the disturbance Jacobian is asked for
# Constant unit entries of d(x_dot)/d(x, u): position <- velocity, angles <- rates,
# (r, s) <- (r_dot, s_dot).
_UNIT_ROWS = np.array([_IX.X, _IX.Y, _IX.Z, _IX.PHI, _IX.THETA, _IX.R, _IX.S])
_UNIT_COLS = np.array([_IX.VX, _IX.VY, _IX.VZ, _NX + Input.PHI_DOT, _NX + Input.THETA_DOT,
                       _IX.R_DOT, _IX.S_DOT])


def model_jacobians(model: PredictionModel, X: np.ndarray, U: np.ndarray,
                    disturbance: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``f``, ``df/dx`` and ``df/du`` at K samples.

    Args:
        model: the prediction model (masses [kg], cable length [m], gravity [m/s^2]).
        X: states (K, 12); U: inputs (K, 3).
        disturbance: constant forces ``(f_q, f_l)`` (6,) or (K, 6) [N] in I, or None.

    Returns:
        ``(F, A, B)``: F (K, 12) state derivatives, A (K, 12, 12) = df/dx, B (K, 12, 3) = df/du.
    """
    f, A, B, _ = _jacobians(model, X, U, disturbance, False)
    return f, A, B


def disturbance_jacobians(model: PredictionModel, X: np.ndarray, U: np.ndarray,
                          disturbance: np.ndarray | None = None
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`model_jacobians` and also ``df/dd`` (K, 12, 6), d the disturbance forces [N]."""
    return _jacobians(model, X, U, disturbance, True)


def _jacobians(model: PredictionModel, X: np.ndarray, U: np.ndarray,
               disturbance: np.ndarray | None, with_d: bool
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    K = X.shape[0]
    nq = len(_Q_COLUMNS) + (3 if with_d else 0)  # q, then G's three components if asked
    M, m, l, g = model.quad_mass, model.load_mass, model.cable_length, model.gravity
    phi, theta = X[:, _IX.PHI], X[:, _IX.THETA]
    r, s, rd, sd = X[:, _IX.R], X[:, _IX.S], X[:, _IX.R_DOT], X[:, _IX.S_DOT]
    T = U[:, Input.THRUST]
    cphi, sphi, cth, sth = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)

    # Vectors in I are stacked (3, K); their gradients with respect to q are (3, K, nq).
    # Thrust force F = T e, e = (cphi sth, -sphi, cphi cth); with a disturbance, F stands for
    # G = F + f_q - (M / m) f_l (module docstring).
    e = np.stack([cphi * sth, -sphi, cphi * cth])
    F = T * e
    if disturbance is not None:
        d = np.broadcast_to(np.asarray(disturbance, dtype=float), (K, 6)).T
        F = F + d[:3] - (M / m) * d[3:]
    dF = np.zeros((3, K, nq))
    dF[0, :, _PHI], dF[1, :, _PHI], dF[2, :, _PHI] = -T * sphi * sth, -T * cphi, -T * sphi * cth
    dF[0, :, _THETA], dF[2, :, _THETA] = T * cphi * cth, -T * cphi * sth
    dF[:, :, _T] = e
    if with_d:
        dF[0, :, _GX] = dF[1, :, _GX + 1] = dF[2, :, _GX + 2] = 1.0

    # Load offset rho = (r, s, zeta) and its rate (zeta_dot = -num / zeta).
    # zeta is floored at ZETA_FLOOR l (see module docstring): beyond it zeta is a constant.
    zeta_sq = l * l - r * r - s * s
    inside = zeta_sq > (ZETA_FLOOR * l) ** 2
    zeta = np.sqrt(np.where(inside, zeta_sq, (ZETA_FLOOR * l) ** 2))
    dzeta_r = np.where(inside, -r / zeta, 0.0)
    dzeta_s = np.where(inside, -s / zeta, 0.0)
    rho = np.stack([r, s, zeta])
    drho = np.zeros((3, K, nq))
    drho[0, :, _R] = 1.0
    drho[1, :, _S] = 1.0
    drho[2, :, _R] = dzeta_r
    drho[2, :, _S] = dzeta_s
    num = r * rd + s * sd
    zeta_dot = -num / zeta
    dzeta_dot = np.zeros((K, nq))
    dzeta_dot[:, _R] = -rd / zeta + num * dzeta_r / zeta**2
    dzeta_dot[:, _S] = -sd / zeta + num * dzeta_s / zeta**2
    dzeta_dot[:, _RD] = -r / zeta
    dzeta_dot[:, _SD] = -s / zeta

    # |rho_dot|^2 and rho . F.
    v2 = rd * rd + sd * sd + zeta_dot * zeta_dot
    dv2 = 2.0 * zeta_dot[:, None] * dzeta_dot
    dv2[:, _RD] += 2.0 * rd
    dv2[:, _SD] += 2.0 * sd
    rho_f = np.sum(rho * F, axis=0)
    drho_f = np.sum(rho[:, :, None] * dF + F[:, :, None] * drho, axis=0)

    # Tension t = m (M v2 - rho.F) / ((M + m) l); quad and offset accelerations.
    c_t = m / ((M + m) * l)
    tension = c_t * (M * v2 - rho_f)
    dtension = c_t * (M * dv2 - drho_f)
    w = v2 - rho_f / M  # rho_ddot = -F/M - rho w / l^2
    dw = dv2 - drho_f / M
    p_ddot = F / M + tension * rho / (M * l)
    p_ddot[2] += g
    if disturbance is not None:
        p_ddot = p_ddot + d[3:] / m
    dp_ddot = dF / M + (dtension[None] * rho[:, :, None] + tension[None, :, None] * drho) / (M * l)
    rho_ddot = -F[:2] / M - rho[:2] * w / (l * l)
    drho_ddot = -dF[:2] / M - (drho[:2] * w[None, :, None] + rho[:2, :, None] * dw[None]) / (l * l)

    f = np.empty((K, _NX))
    f[:, _IX.POSITION] = X[:, _IX.VELOCITY]
    f[:, _IX.VELOCITY] = p_ddot.T
    f[:, _IX.ANGLES] = U[:, Input.RATES]
    f[:, _IX.LOAD_OFFSET] = X[:, _IX.LOAD_RATE]
    f[:, _IX.LOAD_RATE] = rho_ddot.T

    nqx = len(_Q_COLUMNS)
    J = np.zeros((K, _NX, _NX + NUM_INPUTS))
    J[:, _UNIT_ROWS, _UNIT_COLS] = 1.0
    J[:, _IX.VELOCITY, _Q_COLUMNS] = dp_ddot[:, :, :nqx].transpose(1, 0, 2)
    J[:, _IX.LOAD_RATE, _Q_COLUMNS] = drho_ddot[:, :, :nqx].transpose(1, 0, 2)
    Jd = None
    if with_d:
        dG = np.zeros((K, _NX, 3))  # df/dG
        dG[:, _IX.VELOCITY] = dp_ddot[:, :, nqx:].transpose(1, 0, 2)
        dG[:, _IX.LOAD_RATE] = drho_ddot[:, :, nqx:].transpose(1, 0, 2)
        Jd = np.concatenate([dG, -(M / m) * dG], axis=2)
        Jd[:, _IX.VELOCITY, 3:] += np.eye(3) / m
    return f, J[:, :, :_NX], J[:, :, _NX:], Jd
