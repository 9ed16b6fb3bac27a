"""A dense primal-dual interior-point QP solver (Mehrotra predictor-corrector) in numpy.

Solves  min 0.5 z' H z + g' z  s.t.  lb <= z <= ub (entries may be infinite),  A z <= b,
for a small dense problem (the condensed RTI QP: 3 N inputs). Box bounds enter the Newton
system as diagonal terms, so the cost per iteration is one factorisation of
``H + diag + A' W A``. Units are whatever the caller's are; tolerances are absolute.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DenseQpResult", "solve_dense_qp", "BoxQpResult", "solve_box_qp", "weighted_gram"]


def weighted_gram(A: np.ndarray, w: np.ndarray, chunk: int = 12) -> np.ndarray:
    """``A' diag(w) A`` as a sum of products of ``chunk``-row blocks.

    One (m x n)' (m x n) product with m ~ 100-400, n ~ 90 crosses OpenBLAS's threading
    threshold; on a loaded 2-core machine that was measured 10-50x slower than these small
    single-threaded products.
    """
    m, n = A.shape
    pad = (-m) % chunk
    if pad:
        A = np.concatenate([A, np.zeros((pad, n))])
        w = np.concatenate([w, np.zeros(pad)])
    blocks = A.reshape(-1, chunk, n)
    return np.sum(np.matmul(blocks.transpose(0, 2, 1), w.reshape(-1, chunk, 1) * blocks), axis=0)


@dataclass
class DenseQpResult:
    """Primal solution ``z``, inequality multipliers stacked (lower, upper, general), status."""

    z: np.ndarray
    converged: bool
    iterations: int


def _max_step(v: np.ndarray, dv: np.ndarray) -> float:
    """Largest a in (0, 1] with v + a dv >= 0."""
    neg = dv < 0.0
    if not np.any(neg):
        return 1.0
    return float(min(1.0, np.min(-v[neg] / dv[neg])))


def solve_dense_qp(H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray,
                   A: np.ndarray, b: np.ndarray, tol: float = 1e-10,
                   max_iterations: int = 60) -> DenseQpResult:
    """Mehrotra predictor-corrector on the inequality-form QP (see module docstring).

    Converged when the stationarity and primal residuals and the mean complementarity are
    below ``tol`` times ``1 + max(|g|, |h|)`` (h: the stacked inequality right-hand sides).

    ``H`` must be symmetric positive definite (the condensed OCP Hessian is: R > 0).
    Infeasible problems end with ``converged = False`` after ``max_iterations``.
    """
    n = g.size
    lo = np.flatnonzero(np.isfinite(lb))
    hi = np.flatnonzero(np.isfinite(ub))
    m_l, m_u, m_g = lo.size, hi.size, b.size
    # Inequalities G z <= h, G = [-I_lo; I_hi; A], h = [-lb_lo; ub_hi; b].
    h = np.concatenate([-lb[lo], ub[hi], b])

    def G_times(z: np.ndarray) -> np.ndarray:
        return np.concatenate([-z[lo], z[hi], A @ z])

    def Gt_times(y: np.ndarray) -> np.ndarray:
        out = A.T @ y[m_l + m_u:] if m_g else np.zeros(n)
        out[lo] -= y[:m_l]  # lo, hi hold distinct indices: fancy-index updates are exact
        out[hi] += y[m_l:m_l + m_u]
        return out

    z = np.zeros(n)
    mid = np.where(np.isfinite(lb) & np.isfinite(ub), 0.5 * (lb + ub), 0.0)
    z = np.clip(mid, np.where(np.isfinite(lb), lb, -np.inf), np.where(np.isfinite(ub), ub, np.inf))
    s = np.maximum(h - G_times(z), 1.0)
    lam = np.ones(h.size)
    m = h.size
    scale = 1.0 + max(np.max(np.abs(g)), np.max(np.abs(h)) if m else 0.0)
    for iteration in range(1, max_iterations + 1):
        r_d = H @ z + g + Gt_times(lam)
        r_p = G_times(z) + s - h
        mu = float(s @ lam) / m if m else 0.0
        if (np.max(np.abs(r_d)) < tol * scale and (m == 0 or np.max(np.abs(r_p)) < tol * scale)
                and mu < tol * scale):
            return DenseQpResult(z, True, iteration - 1)
        w = lam / s
        K = H.copy()
        K[lo, lo] += w[:m_l]
        K[hi, hi] += w[m_l:m_l + m_u]
        if m_g:
            K += weighted_gram(A, w[m_l + m_u:])

        def newton(r_c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            rhs = -r_d - Gt_times((lam * r_p - r_c) / s)
            dz = np.linalg.solve(K, rhs)
            ds = -r_p - G_times(dz)
            dlam = (-r_c - lam * ds) / s
            return dz, ds, dlam

        try:
            dz, ds, dlam = newton(s * lam)
        except np.linalg.LinAlgError:
            return DenseQpResult(z, False, iteration)
        a_aff = min(_max_step(s, ds), _max_step(lam, dlam))
        mu_aff = float((s + a_aff * ds) @ (lam + a_aff * dlam)) / m if m else 0.0
        sigma = (mu_aff / mu) ** 3 if mu > 0 else 0.0
        dz, ds, dlam = newton(s * lam + ds * dlam - sigma * mu)
        alpha = min(1.0, 0.995 * min(_max_step(s, ds), _max_step(lam, dlam)))
        z = z + alpha * dz
        s = s + alpha * ds
        lam = lam + alpha * dlam
    return DenseQpResult(z, False, max_iterations)


@dataclass
class BoxQpResult:
    """Solution of a box-constrained QP and its final working set (for warm starts)."""

    z: np.ndarray
    at_lower: np.ndarray  #: bool (n,): fixed at its lower bound
    at_upper: np.ndarray  #: bool (n,): fixed at its upper bound
    converged: bool
    iterations: int


def solve_box_qp(H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray,
                 at_lower: np.ndarray | None = None, at_upper: np.ndarray | None = None,
                 tol: float = 1e-10, max_iterations: int | None = None) -> BoxQpResult:
    """Primal active-set method for  min 0.5 z' H z + g' z  s.t.  lb <= z <= ub.

    ``H`` symmetric positive definite. The working set can be warm-started (``at_lower`` /
    ``at_upper`` from a previous, similar problem); each iteration solves the reduced system
    on the free variables, then either adds the first blocking bound or, at a stationary
    point, releases the bound with the most negative multiplier. Finite termination: the
    working set never repeats while the cost strictly decreases. ``tol`` is the multiplier
    tolerance (units of the gradient).
    """
    n = g.size
    max_iterations = max_iterations or 4 * n + 10
    lower = np.zeros(n, bool) if at_lower is None else at_lower & np.isfinite(lb)
    upper = np.zeros(n, bool) if at_upper is None else at_upper & np.isfinite(ub) & ~lower
    if not (np.any(lower) or np.any(upper)):
        # Empty working set: the unconstrained minimiser, if it is inside the box, is the
        # solution (what the iteration below reaches in two passes, without its bookkeeping).
        z = np.linalg.solve(H, -g)
        if np.all(z >= lb) and np.all(z <= ub):
            return BoxQpResult(z, lower, upper, True, 1)
    z = np.clip(np.zeros(n), lb, ub)
    z[lower], z[upper] = lb[lower], ub[upper]
    stationary = False  # z minimises the QP on the current working set
    for iteration in range(1, max_iterations + 1):
        free = ~(lower | upper)
        if stationary or not np.any(free):
            grad = H @ z + g
            mult = np.where(lower, grad, np.where(upper, -grad, np.inf))
            worst = int(np.argmin(mult))
            if mult[worst] >= -tol:
                return BoxQpResult(z, lower, upper, True, iteration)
            lower[worst] = upper[worst] = False
            free[worst] = True
        # Minimiser on the working set: z_F solves H_FF z_F = -(g_F + H_FA z_A).
        fixed = ~free
        if not np.any(fixed):  # no bound in the working set: the unconstrained minimiser
            target = np.linalg.solve(H, -g)
        else:
            target = np.linalg.solve(H[np.ix_(free, free)],
                                     -(g[free] + H[np.ix_(free, fixed)] @ z[fixed]))
        p = np.zeros(n)
        p[free] = target - z[free]
        # Largest step in [0, 1] keeping the free variables inside their bounds.
        with np.errstate(divide="ignore", invalid="ignore"):
            to_lb = np.where(free & (p < 0), (lb - z) / p, np.inf)
            to_ub = np.where(free & (p > 0), (ub - z) / p, np.inf)
        i_lb, i_ub = int(np.argmin(to_lb)), int(np.argmin(to_ub))
        alpha = min(1.0, to_lb[i_lb], to_ub[i_ub])
        stationary = alpha >= 1.0
        if stationary:
            z[free] = target
        else:
            z = z + max(alpha, 0.0) * p
            if to_lb[i_lb] <= to_ub[i_ub]:
                lower[i_lb], z[i_lb] = True, lb[i_lb]
            else:
                upper[i_ub], z[i_ub] = True, ub[i_ub]
    return BoxQpResult(z, lower, upper, False, max_iterations)
