"""LQR and Riccati designs on the controllable part of a linear model (Kalman's controllability
decomposition), for the teams whose linearisation has modes no input reaches.

A payload hung from two cables attached on one line through its centre (a bar) cannot be
turned about that line: no cable force has a moment about it, so the bar's roll and roll rate
are an uncontrollable pair with eigenvalues at 0 (a free rotation). The pair is not
stabilisable, and Drake's Riccati solvers refuse the whole design. The design is then made on
the controllable subspace ``span(B, A B, A^2 B, ...)`` (an orthonormal basis ``V`` built by
orthogonalised Krylov steps): ``A_c = V' A V``, ``B_c = V' B``, ``Q_c = V' Q V``; the gain is
``K = K_c V'`` and the cost-to-go ``P = V P_c V'`` (the uncontrollable part gets no feedback
and no terminal weight: nothing can change it). Units are the model's.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.controllers import (
    DiscreteTimeLinearQuadraticRegulator,
    LinearQuadraticRegulator,
)

__all__ = ["controllable_basis", "riccati_on_controllable", "stabilising_lqr"]


def controllable_basis(A: np.ndarray, B: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """An orthonormal basis (n, r) of the controllable subspace of ``(A, B)``: the Krylov
    space of ``B`` under ``A``, each new direction kept when its part orthogonal to the basis
    so far is above ``tol`` times the largest column norm of ``[A B]``."""
    n = A.shape[0]
    scale = max(float(np.max(np.linalg.norm(np.hstack([A, B]), axis=0))), 1.0)
    basis = np.zeros((n, 0))
    block = np.asarray(B, float)
    for _ in range(n):
        block = block - basis @ (basis.T @ block)
        u, s, _ = np.linalg.svd(block, full_matrices=False)
        new = u[:, s > tol * scale]
        if new.shape[1] == 0:
            break
        basis = np.hstack([basis, new])
        if basis.shape[1] >= n:
            break
        block = A @ new
    return basis


def riccati_on_controllable(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
                            discrete: bool) -> tuple[np.ndarray, np.ndarray]:
    """``(K, P)``: the LQR gain (m, n) and cost-to-go (n, n) designed on the controllable part
    of ``(A, B)`` (module docstring), continuous (``LinearQuadraticRegulator``) or discrete
    (``DiscreteTimeLinearQuadraticRegulator``). Raises ``ValueError`` if even the
    controllable part has no stabilising solution."""
    V = controllable_basis(A, B)
    Ac, Bc, Qc = V.T @ A @ V, V.T @ B, V.T @ Q @ V
    design = DiscreteTimeLinearQuadraticRegulator if discrete else LinearQuadraticRegulator
    try:
        Kc, Pc = design(Ac, Bc, 0.5 * (Qc + Qc.T), R)
    except (RuntimeError, SystemExit) as exc:  # Drake's check fails by SystemExit
        raise ValueError("no stabilising Riccati solution on the controllable part either; "
                         "allowed: weights that are positive on every state") from exc
    P = V @ np.asarray(Pc) @ V.T
    return np.asarray(Kc) @ V.T, 0.5 * (P + P.T)


def stabilising_lqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
                    discrete: bool) -> tuple[np.ndarray, np.ndarray]:
    """``(K, P)`` of Drake's own design on ``(A, B)``, or, where Drake finds no stabilising
    solution because a mode is out of every input's reach, of the design on the controllable
    part (:func:`riccati_on_controllable`; module docstring). Raises ``ValueError`` where
    neither has one."""
    design = DiscreteTimeLinearQuadraticRegulator if discrete else LinearQuadraticRegulator
    try:
        K, P = design(A, B, Q, R)
    except (RuntimeError, SystemExit):  # Drake's stabilisability check fails by SystemExit
        return riccati_on_controllable(A, B, Q, R, discrete)
    return np.asarray(K), np.asarray(P)
