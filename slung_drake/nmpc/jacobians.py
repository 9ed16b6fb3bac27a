"""Analytic, batched first derivatives of the prediction model ``x_dot = f(x, u)``.

The model is :class:`slung_drake.dynamics.PredictionModel` (SPEC 2): inertial frame z down,
SI units, state ``(x, y, z, u, v, w, phi, theta, r, s, r_dot, s_dot)``, input
``(phi_dot, theta_dot, T)`` with T < 0 lifting. Only seven quantities enter the
non-trivial rows: ``q = (phi, theta, r, s, r_dot, s_dot, T)``. Every intermediate below is
carried as a value (K,) and its gradient with respect to ``q`` (K, 7) -- the chain rule
written out by hand, so one call evaluates f and both Jacobians for K samples at once
(the NMPC's integrators call it for every stage of every shooting interval together).

The equations mirror ``PredictionModel.rhs_components`` / ``cable_coupling``; the tests check
values against ``derivatives_batch`` and Jacobians against Drake's AutoDiffXd.
"""

from __future__ import annotations

import numpy as np

from slung_drake.dynamics import NUM_INPUTS, NUM_STATES, PredictionModel

__all__ = ["model_jacobians"]

# Columns of q in the (x, u) stack of 15: phi, theta, r, s, r_dot, s_dot (states) and T.
_Q_COLUMNS = np.array([6, 7, 8, 9, 10, 11, 14])
_PHI, _THETA, _R, _S, _RD, _SD, _T = range(7)


def _unit(k: int, count: int) -> np.ndarray:
    """Gradient (count, 7) of the q-component ``k`` itself."""
    g = np.zeros((count, 7))
    g[:, k] = 1.0
    return g


def model_jacobians(model: PredictionModel, X: np.ndarray, U: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``f``, ``df/dx`` and ``df/du`` at K samples.

    Args:
        model: the prediction model (masses [kg], cable length [m], gravity [m/s^2]).
        X: states (K, 12); U: inputs (K, 3).

    Returns:
        ``(F, A, B)``: F (K, 12) state derivatives, A (K, 12, 12) = df/dx, B (K, 12, 3) = df/du.
    """
    K = X.shape[0]
    M, m, l, g = model.quad_mass, model.load_mass, model.cable_length, model.gravity
    phi, theta, r, s, rd, sd = (X[:, i] for i in range(6, 12))
    T = U[:, 2]
    cphi, sphi, cth, sth = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    zero = np.zeros(K)

    # Thrust force F = T e, e = (cphi sth, -sphi, cphi cth); gradients (K, 7) per component.
    e = (cphi * sth, -sphi, cphi * cth)
    de_dphi = (-sphi * sth, -cphi, -sphi * cth)
    de_dth = (cphi * cth, zero, -cphi * sth)
    F = [T * e[i] for i in range(3)]
    dF = []
    for i in range(3):
        gi = np.zeros((K, 7))
        gi[:, _PHI] = T * de_dphi[i]
        gi[:, _THETA] = T * de_dth[i]
        gi[:, _T] = e[i]
        dF.append(gi)

    # Load offset rho = (r, s, zeta) and its rate.
    zeta = np.sqrt(l * l - r * r - s * s)
    dzeta = np.zeros((K, 7))
    dzeta[:, _R] = -r / zeta
    dzeta[:, _S] = -s / zeta
    num = r * rd + s * sd
    zeta_dot = -num / zeta
    dzeta_dot = np.zeros((K, 7))
    dzeta_dot[:, _R] = -rd / zeta - num * r / zeta**3
    dzeta_dot[:, _S] = -sd / zeta - num * s / zeta**3
    dzeta_dot[:, _RD] = -r / zeta
    dzeta_dot[:, _SD] = -s / zeta
    rho = (r, s, zeta)
    drho = (_unit(_R, K), _unit(_S, K), dzeta)

    # |rho_dot|^2 and rho . F.
    v2 = rd * rd + sd * sd + zeta_dot * zeta_dot
    dv2 = 2.0 * zeta_dot[:, None] * dzeta_dot
    dv2[:, _RD] += 2.0 * rd
    dv2[:, _SD] += 2.0 * sd
    rho_f = r * F[0] + s * F[1] + zeta * F[2]
    drho_f = sum(rho[i][:, None] * dF[i] + F[i][:, None] * drho[i] for i in range(3))

    # Tension t = m (M v2 - rho.F) / ((M + m) l); quad and offset accelerations.
    c_t = m / ((M + m) * l)
    tension = c_t * (M * v2 - rho_f)
    dtension = c_t * (M * dv2 - drho_f)
    w = v2 - rho_f / M  # rho_ddot = -F/M - rho w / l^2
    dw = dv2 - drho_f / M
    p_ddot, dp_ddot, rho_ddot, drho_ddot = [], [], [], []
    for i in range(3):
        p_ddot.append((g if i == 2 else 0.0) + F[i] / M + tension * rho[i] / (M * l))
        dp_ddot.append(dF[i] / M + (dtension * rho[i][:, None]
                                    + tension[:, None] * drho[i]) / (M * l))
    for i in range(2):
        rho_ddot.append(-F[i] / M - rho[i] * w / (l * l))
        drho_ddot.append(-dF[i] / M - (drho[i] * w[:, None] + rho[i][:, None] * dw) / (l * l))

    f = np.empty((K, NUM_STATES))
    f[:, 0:3] = X[:, 3:6]
    f[:, 3], f[:, 4], f[:, 5] = p_ddot
    f[:, 6:8] = U[:, 0:2]
    f[:, 8:10] = X[:, 10:12]
    f[:, 10], f[:, 11] = rho_ddot

    J = np.zeros((K, NUM_STATES, NUM_STATES + NUM_INPUTS))
    J[:, 0:3, 3:6] = np.eye(3)
    J[:, 6:8, 12:14] = np.eye(2)
    J[:, 8:10, 10:12] = np.eye(2)
    rows = np.stack(dp_ddot + drho_ddot, axis=1)  # (K, 5, 7) for rows 3, 4, 5, 10, 11
    J[:, 3:6, _Q_COLUMNS] = rows[:, 0:3, :]
    J[:, 10:12, _Q_COLUMNS] = rows[:, 3:5, :]
    return f, J[:, :, :NUM_STATES], J[:, :, NUM_STATES:]
