"""The Gauss-Newton QP of the multiple-shooting OCP, condensed onto the inputs and solved
densely: a structured alternative to a general sparse QP solver.

Frames and units are the OCP's (SI, inertial z down). With the linearisation
``dx_{k+1} = A_k dx_k + B_k du_k + c_k`` (``c_k = F(xbar_k, ubar_k) - xbar_{k+1}``) and the
fixed ``dx_0 = x0 - xbar_0``, the state deltas are affine in the input deltas,
``dX = w + G dU``, so the QP becomes

    min 0.5 dU' H dU + g' dU,   H = 2 (G' W G + (1 + mu) R + E' S E),
                                g = 2 (G' W (w - ex) - R eu + E' S (E ubar - c)),
    s.t. input bounds (a box on dU) and general rows C dU <= d for the angle bounds, the
    linearised sphere-surface constraints and, with a plan, the corridor rows
    (:meth:`SlungLoadOcp.corridor_of_states`, linearised) at nodes 1..N,

where W holds the node weights (block diagonal: Q per node, the full terminal P last),
``ex = xref - xbar``, ``eu = u_ref - ubar``, ``E`` the input-change operator with
``c = (u_prev, 0, ..)`` (the OCP's change penalty S), and
``mu dU' R dU`` is a Levenberg-Marquardt term (``NmpcSettings.levenberg_marquardt``): it damps
the step without moving the fixed point (at convergence dU = 0), and it keeps the iteration from
diverging when the plan is far from the plant's motion (measured on the detailed X-4 plant with
the paper-era low-level loop: scenario 1 from a 1 m offset diverged with mu = 0 and flew cleanly
with mu >= 0.1). The box QP is solved by a warm-started primal active-set method
(:func:`solve_box_qp`); if its solution violates a general row, the full QP is solved by the
dense interior-point method (:func:`solve_dense_qp`).
"""

from __future__ import annotations

import numpy as np
from numba import njit, types

from slung_drake.control.nmpc.dense_qp import solve_box_qp, solve_dense_qp
from slung_drake.control.nmpc.ocp import SlungLoadOcp
from slung_drake.layouts import NUM_INPUTS, PredictionState
from slung_drake.loop_linalg import product_into

__all__ = ["CondensedQp"]


@njit(cache=True, error_model="numpy")
def _condense_passes(A, B, c, w0, W, P, ex):
    """The forward and backward passes of :meth:`CondensedQp.condense` as loops: A (N, 12, 12),
    B (N, 12, 3), c (N, 12), w0 (12,), node weights W (N, 12), terminal P (12, 12),
    ex (N+1, 12) -> the upper block triangle of ``G' W G`` mirrored (3N, 3N), ``B_k' lam_{k+1}``
    (N, 3), w (N+1, 12), G (N+1, 12, 3N). Products skip the structural zeros of G."""
    N, nx, nu = B.shape
    n = N * nu
    G = np.zeros((N + 1, nx, n))
    w = np.empty((N + 1, nx))
    w[0] = w0
    for k in range(N):
        for i in range(nx):
            acc = c[k, i]
            for l in range(nx):
                a = A[k, i, l]
                acc += a * w[k, l]
                if a != 0.0:
                    for j in range(k * nu):
                        G[k + 1, i, j] += a * G[k, l, j]
            w[k + 1, i] = acc
            for j in range(nu):
                G[k + 1, i, k * nu + j] = B[k, i, j]
    e = w - ex
    Pk = P.copy()
    lam = np.zeros(nx)
    for i in range(nx):
        for l in range(nx):
            lam[i] += P[i, l] * e[N, l]
    H = np.zeros((n, n))
    BtLam = np.zeros((N, nu))
    PB = np.empty((nx, nu))
    PA = np.empty((nx, nx))
    for k in range(N - 1, -1, -1):
        product_into(Pk, B[k], PB)
        for j in range(nu):
            acc = 0.0
            for l in range(nx):
                acc += B[k, l, j] * lam[l]
            BtLam[k, j] = acc
        # block column k, rows of blocks 0..k: G_{k+1}' (P_{k+1} B_k)
        product_into(G[k + 1, :, :(k + 1) * nu].T, PB, H[:(k + 1) * nu, k * nu:(k + 1) * nu])
        if k > 0:
            product_into(Pk, A[k], PA)
            newlam = np.empty(nx)
            for i in range(nx):
                acc = W[k, i] * e[k, i]
                for l in range(nx):
                    acc += A[k, l, i] * lam[l]
                newlam[i] = acc
            lam = newlam
            product_into(A[k].T, PA, Pk)
            for i in range(nx):
                Pk[i, i] += W[k, i]
    for r in range(n):
        for q in range(r // nu * nu + nu, n):
            H[q, r] = H[r, q]
    return H, BtLam, w, G


_F8 = types.float64
#: The one specialisation :func:`_condense_passes` is called with (C-contiguous arrays).
CONDENSE_SIGNATURE = (_F8[:, :, ::1], _F8[:, :, ::1], _F8[:, ::1], _F8[::1], _F8[:, ::1],
                      _F8[:, ::1], _F8[:, ::1])


class CondensedQp:
    """Builds and solves the condensed QP; keeps the last working set as a warm start."""

    def __init__(self, ocp: SlungLoadOcp, levenberg_marquardt: float = 0.0,
                 tol: float = 1e-10) -> None:
        self.ocp = ocp
        self.tol = tol
        N = ocp.N
        self._W = ocp.stage_weights()                         # (N, 12), diagonal Q
        self._P = np.ascontiguousarray(ocp.P)                 # (12, 12), terminal
        self._Rdiag = np.tile(ocp.r, N)                       # (3N,)
        self._Sdiag = np.tile(ocp.s, N)                       # (3N,)
        self._ESE = {with_prev: E.T @ (self._Sdiag[:, None] * E) for with_prev, E in
                     ((key, ocp.change_operator(key)) for key in (False, True))}
        self._lm = float(levenberg_marquardt)
        #: The constant input part of H, 2 ((1 + mu) R + E' S E), with and without u_prev.
        self._H_inputs = {key: 2.0 * (np.diag((1.0 + self._lm) * self._Rdiag) + ESE)
                          for key, ESE in self._ESE.items()}
        self._bounded = np.flatnonzero(np.isfinite(ocp.x_lb) | np.isfinite(ocp.x_ub))
        n = N * NUM_INPUTS
        self._at_lower = np.zeros(n, bool)
        self._at_upper = np.zeros(n, bool)
        _condense_passes.compile(CONDENSE_SIGNATURE)  # now, not in the first timed solve

    def condense(self, x0: np.ndarray, Xref: np.ndarray, Xbar: np.ndarray, Ubar: np.ndarray,
                 Fbar: np.ndarray, A: np.ndarray, B: np.ndarray,
                 u_prev: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The condensed QP about (Xbar, Ubar): ``(H (3N, 3N), g (3N,), w (N+1, 12),
        G (N+1, 12, 3N))`` with ``dX = w + G dU`` (see module docstring).

        One compiled pass each way (:func:`_condense_passes`). Forward:
        ``w_{k+1} = A_k w_k + c_k``, ``G_{k+1} = A_k G_k`` with B_k in column block k. ``G' W G``
        is not formed as a product of the (12 (N+1), 3N) matrix G: with
        ``P_k = W_k + A_k' P_{k+1} A_k`` (``P_N``: the terminal weight) and the adjoint
        ``lam_k = W_k e_k + A_k' lam_{k+1}`` (``e = w - ex``) of one backward pass, block
        column j of its upper triangle is ``G_{j+1}' P_{j+1} B_j`` (G_{j+1}: the block row of
        node j + 1, zero right of column block j) and ``(G' W e)_j = B_j' lam_{j+1}``.
        """
        ocp, nu = self.ocp, NUM_INPUTS
        H, BtLam, w, G = _condense_passes(
            np.ascontiguousarray(A), np.ascontiguousarray(B), Fbar - Xbar[1:], x0 - Xbar[0],
            self._W, self._P, Xref - Xbar)
        H *= 2.0
        with_prev = u_prev is not None
        H += self._H_inputs[with_prev]          # 2 ((1 + mu) R + E' S E)
        # g's input terms: -2 R eu + 2 E' S (E ubar - c), c = (u_prev, 0, ..).
        g = 2.0 * (BtLam.reshape(-1) - self._Rdiag * (ocp.u_ref - Ubar).reshape(-1)
                   + self._ESE[with_prev] @ Ubar.reshape(-1))
        if with_prev:
            # E' S c = (S u_prev, 0, ..): E's first block row is I.
            g[:nu] -= 2.0 * self._Sdiag[:nu] * u_prev
        return H, g, w, G

    def solve(self, x0: np.ndarray, Xref: np.ndarray, Xbar: np.ndarray, Ubar: np.ndarray,
              Fbar: np.ndarray, A: np.ndarray, B: np.ndarray,
              u_prev: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray, bool, str]:
        """QP step ``(dX (N+1, 12), dU (N, 3), ok, message)`` about (Xbar, Ubar)."""
        ocp, N, nu = self.ocp, self.ocp.N, NUM_INPUTS
        H, g, w, G = self.condense(x0, Xref, Xbar, Ubar, Fbar, A, B, u_prev)
        lb = (ocp.u_lb - Ubar).reshape(-1)
        ub = (ocp.u_ub - Ubar).reshape(-1)
        box = solve_box_qp(H, g, lb, ub, self._at_lower, self._at_upper, tol=self.tol)
        if box.converged:
            dX = w + G @ box.z
            if self._rows_satisfied(Xbar, dX):
                self._at_lower, self._at_upper = box.at_lower, box.at_upper
                return dX, box.z.reshape(N, nu), True, f"box active set, {box.iterations} it"
        C, d = self._general_rows(Xbar, w, G)
        full = solve_dense_qp(H, g, lb, ub, C, d, tol=self.tol)
        if not full.converged:
            return np.zeros_like(Xbar), np.zeros_like(Ubar), False, \
                f"dense QP did not converge in {full.iterations} iterations (infeasible?)"
        du = full.z
        self._at_lower = np.isclose(du, lb, rtol=0, atol=1e-9)
        self._at_upper = np.isclose(du, ub, rtol=0, atol=1e-9)
        dX = w + G @ du
        return dX, du.reshape(N, nu), True, f"interior point, {full.iterations} it"

    def _rows_satisfied(self, Xbar: np.ndarray, dX: np.ndarray, slack: float = 1e-9) -> bool:
        """Whether a step satisfies the angle bounds and linearised sphere rows (nodes 1..N)."""
        ocp, b = self.ocp, self._bounded
        x = Xbar[1:, b] + dX[1:, b]
        if np.any(x > ocp.x_ub[b] + slack) or np.any(x < ocp.x_lb[b] - slack):
            return False
        lin = ocp.swing_linearised(Xbar[1:, PredictionState.R], Xbar[1:, PredictionState.S],
                                   dX[1:, PredictionState.R], dX[1:, PredictionState.S])
        if not np.all(lin <= ocp.swing_limit + slack):
            return False
        if ocp.corridor is None:
            return True
        values, J = ocp.corridor_of_states(Xbar[1:])
        return bool(np.all(values + np.einsum("kmi,ki->km", J, dX[1:]) <= slack))

    def _general_rows(self, Xbar: np.ndarray, w: np.ndarray, G: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """Angle bounds and linearised sphere constraints at nodes 1..N as C dU <= d."""
        ocp, b = self.ocp, self._bounded
        Gb = G[1:, b, :].reshape(-1, G.shape[2])          # (N * |b|, 3N)
        base = (Xbar[1:, b] + w[1:, b]).reshape(-1)
        x_ub = np.tile(ocp.x_ub[b], ocp.N)
        x_lb = np.tile(ocp.x_lb[b], ocp.N)
        g_sw, J = ocp.swing_of_states(Xbar[1:])            # (N, 2), (N, 2, 2)
        Grs = G[1:, PredictionState.LOAD_OFFSET, :]        # (N, 2, 3N)
        C_sw = np.einsum("kij,kjn->kin", J, Grs).reshape(-1, G.shape[2])
        w_rs = w[1:, PredictionState.LOAD_OFFSET]
        d_sw = (ocp.swing_limit - g_sw - np.einsum("kij,kj->ki", J, w_rs)).reshape(-1)
        C = np.concatenate([Gb, -Gb, C_sw])
        d = np.concatenate([x_ub - base, base - x_lb, d_sw])
        if ocp.corridor is not None:  # A (p(xbar) + J dx) <= b, dx = w + G dU
            values, J = ocp.corridor_of_states(Xbar[1:])
            C = np.concatenate([C, np.einsum("kmi,kin->kmn", J, G[1:]).reshape(-1, G.shape[2])])
            d = np.concatenate([d, (-values - np.einsum("kmi,ki->km", J, w[1:])).reshape(-1)])
        keep = np.isfinite(d)
        return C[keep], d[keep]
