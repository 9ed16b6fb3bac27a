"""A structure-exploiting interior-point solver for the stage-wise QP of multiple-shooting MPC.

The problem, over the states ``x_0..x_K`` (nx each) and inputs ``u_0..u_{K-1}`` (nu each)::

    min  sum_{k<K} ( 0.5 x_k' Q_k x_k + u_k' S_k x_k + 0.5 u_k' R_k u_k + q_k' x_k + r_k' u_k )
         + 0.5 x_K' Q_K x_K + q_K' x_K
    s.t. x_0 = x0,   x_{k+1} = A_k x_k + B_k u_k + c_k                      (k < K)
         u_lb_k <= u_k <= u_ub_k                                           (k < K)
         x_lb_k <= x_k <= x_ub_k                                           (1 <= k <= K)
         Cx_k x_k + Cu_k u_k <= d_k   (k < K),   Cx_K x_K <= d_K           (m rows each)

Units are the caller's (the solver is unit-free; the tolerances are relative to the data, see
:func:`solve_stage_qp`). Infinite bounds and rows with ``d = +inf`` are left out of the barrier.

Method. A primal-dual interior point with Mehrotra's predictor-corrector, as in Rao, Wright &
Rawlings (1998), "Application of interior-point methods to model predictive control", J. Optim.
Theory Appl. 99(3), and in HPIPM (Frison & Diehl (2020), "HPIPM: a high-performance quadratic
programming framework for model predictive control", IFAC-PapersOnLine 53(2)). With the
inequalities written ``G_k z_k + s_k = h_k``, ``s, lam > 0``, eliminating the slack and
multiplier steps from each Newton system leaves an equality-constrained LQ problem of the same
stage structure: the barrier's weights ``W = lam / s`` add ``G_k' W G_k`` (diagonal for the
boxes, ``C' W C`` for the general rows) to the stage Hessians and the complementarity residuals
add to the gradients. That LQ problem is solved by a backward Riccati recursion in square-root
form (as HPIPM's): with the cost-to-go ``P_{k+1} = Lx_{k+1} Lx_{k+1}'`` kept as its Cholesky
factor, the stage's reduced Hessian ``Hbar_k = H_k + G_k' W G_k + [B A]' P_{k+1} [B A]`` is
``H_k + diag(W_boxes) + D' D`` with ``D = [Lx_{k+1}' [B A]; W_rows^1/2 C_k]`` (a triangular
product and a symmetric rank-k update, about half the flops of forming ``P [B A]`` and then
``[B A]' (P [B A])``), and one Cholesky factor of ``Hbar_k`` (z = (u, x) ordered) holds the
input block's factor, the feedback and ``Lx_k``. Its pivots are floored, which regularises
a singular input block or a semidefinite ``P_k`` (directions of no cost) by at most
:data:`PIVOT_FLOOR` relative. A forward pass follows; an iteration costs
``O(K (nx^2 (nx + nu) + (nx + m) (nx + nu)^2))`` instead of the ``O((K nu)^3)`` of a
condensed dense QP. The predictor and corrector share one factorisation; the corrector only
repeats the vector passes. The whole iteration is one numba kernel; the dense products and the
Cholesky factor's panels call BLAS (dtrmm, dsyrk, dtrsm) through SciPy's Cython bindings,
which numba calls without Python overhead: Drake has no BLAS callable from compiled code, and
for one stage's products at nx = 84, nu = 27 BLAS was measured 2x faster than numba's own
SIMD loops and the square-root form another 1.6x (benchmarks/riccati_qp_speed.py: the team
QPs' solves, 1.1x - 1.7x faster for 3 - 9 vehicles). The other loops
stay plain numba code. BLAS runs single-threaded under ``OPENBLAS_NUM_THREADS=1``.

Sign conventions of the multipliers (all returned ``>= 0``; zero where a bound is infinite):
``lam_u_lb`` for ``-u <= -u_lb``, ``lam_u_ub`` for ``u <= u_ub``, likewise for x, ``lam_d`` for the
general rows; the costates ``pi_k`` (k >= 1) multiply ``A x_{k-1} + B u_{k-1} + c - x_k = 0`` in the
Lagrangian ``cost + sum pi_{k+1}' (A_k x_k + B_k u_k + c_k - x_{k+1}) + sum lam' (G z - h)``;
``pi_0`` is the multiplier of ``x_0 = x0`` (the gradient of the optimal cost in x0).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from llvmlite import binding
from numba import njit, types
from numba.extending import get_cython_function_address

__all__ = ["StageQp", "StageQpResult", "solve_stage_qp", "condense_stage_qp"]

#: LLVM fast-math flags for the products: reassociation and FMA contraction (SIMD), but not
#: 'nnan' / 'ninf', so the NaN and infinity checks keep working.
_FAST = {"reassoc", "contract", "nsz", "arcp"}
#: Relative floor of the Cholesky pivots (times 1 + the pivot's diagonal entry).
PIVOT_FLOOR = 1e-13
#: Status codes of the kernel.
_CONVERGED, _ITERATION_LIMIT, _NON_FINITE = 0, 1, 2
_MESSAGES = {_CONVERGED: "converged",
             _ITERATION_LIMIT: "iteration limit (infeasible or ill-posed?)",
             _NON_FINITE: "non-finite value in the iteration (bad data or a diverging problem)"}


def _stacked(value: np.ndarray | None, shape: tuple[int, ...], fill: float) -> np.ndarray:
    if value is None:
        return np.full(shape, fill)
    array = np.ascontiguousarray(value, dtype=np.float64)
    if array.shape != shape:
        raise ValueError(f"expected shape {shape}, got {array.shape}")
    return array


@dataclass
class StageQp:
    """The stage-wise QP of the module docstring, arrays stacked over the stages.

    Shapes: Q (K+1, nx, nx), R (K, nu, nu), q (K+1, nx), r (K, nu), A (K, nx, nx),
    B (K, nx, nu), c (K, nx), x0 (nx,); optional: S (K, nu, nx) (default 0), u_lb / u_ub
    (K, nu), x_lb / x_ub (K+1, nx) (row 0 unused: x_0 is fixed; default -inf / +inf),
    Cx (K+1, m, nx), Cu (K, m, nu), d (K+1, m) (default m = 0; pad unused rows with d = +inf).
    Q_k and R_k are taken as symmetric; the QP must be convex (the stage Hessians
    ``[[Q, S'], [S, R]]`` positive semidefinite) and the reduced Hessians positive definite on
    the inputs (R > 0, or the bounds' barrier making them so).
    """

    Q: np.ndarray
    R: np.ndarray
    q: np.ndarray
    r: np.ndarray
    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    x0: np.ndarray
    S: np.ndarray | None = None
    u_lb: np.ndarray | None = None
    u_ub: np.ndarray | None = None
    x_lb: np.ndarray | None = None
    x_ub: np.ndarray | None = None
    Cx: np.ndarray | None = None
    Cu: np.ndarray | None = None
    d: np.ndarray | None = None

    def __post_init__(self) -> None:
        K, nx, nu = np.shape(self.B)
        m = 0 if self.d is None else np.shape(self.d)[1]
        self.Q = _stacked(self.Q, (K + 1, nx, nx), 0.0)
        self.R = _stacked(self.R, (K, nu, nu), 0.0)
        self.q = _stacked(self.q, (K + 1, nx), 0.0)
        self.r = _stacked(self.r, (K, nu), 0.0)
        self.A = _stacked(self.A, (K, nx, nx), 0.0)
        self.B = _stacked(self.B, (K, nx, nu), 0.0)
        self.c = _stacked(self.c, (K, nx), 0.0)
        self.x0 = _stacked(self.x0, (nx,), 0.0)
        self.S = _stacked(self.S, (K, nu, nx), 0.0)
        self.u_lb = _stacked(self.u_lb, (K, nu), -np.inf)
        self.u_ub = _stacked(self.u_ub, (K, nu), np.inf)
        self.x_lb = _stacked(self.x_lb, (K + 1, nx), -np.inf)
        self.x_ub = _stacked(self.x_ub, (K + 1, nx), np.inf)
        self.Cx = _stacked(self.Cx, (K + 1, m, nx), 0.0)
        self.Cu = _stacked(self.Cu, (K, m, nu), 0.0)
        self.d = _stacked(self.d, (K + 1, m), np.inf)

    @property
    def sizes(self) -> tuple[int, int, int, int]:
        """``(K, nx, nu, m)``."""
        K, nx, nu = self.B.shape
        return K, nx, nu, self.d.shape[1]

    def cost(self, X: np.ndarray, U: np.ndarray) -> float:
        """The objective at states X (K+1, nx) and inputs U (K, nu)."""
        quad = 0.5 * (np.einsum("ki,kij,kj->", X, self.Q, X)
                      + np.einsum("ki,kij,kj->", U, self.R, U))
        return float(quad + np.einsum("ki,kij,kj->", U, self.S, X[:-1])
                     + np.sum(self.q * X) + np.sum(self.r * U))


@dataclass
class StageQpResult:
    """Solution and multipliers (sign conventions: module docstring) of :func:`solve_stage_qp`."""

    X: np.ndarray          #: (K+1, nx) states
    U: np.ndarray          #: (K, nu) inputs
    converged: bool
    iterations: int
    status: str
    pi: np.ndarray         #: (K+1, nx) costates
    lam_u_lb: np.ndarray   #: (K, nu)
    lam_u_ub: np.ndarray   #: (K, nu)
    lam_x_lb: np.ndarray   #: (K+1, nx), row 0 zero
    lam_x_ub: np.ndarray   #: (K+1, nx), row 0 zero
    lam_d: np.ndarray      #: (K+1, m)
    #: Final (stationarity, primal, complementarity) residuals: max-norms and the mean s' lam.
    residuals: tuple[float, float, float] = field(default=(np.nan, np.nan, np.nan))


# ----------------------------------------------------------------------------------------------
# Dense kernels. The arrays are row-major; BLAS is column-major, so a row-major X (r x c, row
# stride ld) is handed over as the column-major X' (c x r, ld), and a lower triangle becomes an
# upper one. The BLAS routines are SciPy's (scipy.linalg.cython_blas), linked by symbol name
# so the numba kernels stay cacheable.

for _name in ("dsyrk", "dtrmm", "dtrsm"):
    binding.add_symbol(f"slung_drake_{_name}",
                       get_cython_function_address("scipy.linalg.cython_blas", _name))
_dsyrk = types.ExternalFunction("slung_drake_dsyrk", types.void(*(types.voidptr,) * 10))
_dtrmm = types.ExternalFunction("slung_drake_dtrmm", types.void(*(types.voidptr,) * 11))
_dtrsm = types.ExternalFunction("slung_drake_dtrsm", types.void(*(types.voidptr,) * 11))
#: Block size of the Cholesky factorisation (the diagonal blocks are factorised by loops).
_BLOCK = 32


@njit(cache=True)
def _syrk_lower(A, C, alpha, gram):
    """The lower triangle of ``C += alpha A' A`` (gram) or ``C += alpha A A'`` (dsyrk)."""
    r, c = A.shape
    n, k = (c, r) if gram else (r, c)
    if n == 0 or k == 0:
        return
    ch = np.array([ord("U"), ord("N") if gram else ord("T")], np.uint8)
    iv = np.array([n, k, A.strides[0] // 8, C.strides[0] // 8], np.int32)
    fv = np.array([alpha, 1.0])
    _dsyrk(ch[0:].ctypes, ch[1:].ctypes, iv[0:].ctypes, iv[1:].ctypes, fv[0:].ctypes,
           A.ctypes, iv[2:].ctypes, fv[1:].ctypes, C.ctypes, iv[3:].ctypes)


@njit(cache=True)
def _lower_t_times(L, X):
    """``X = L' X`` in place, L lower triangular (dtrmm)."""
    r, c = X.shape
    ch = np.array([ord("R"), ord("U"), ord("T"), ord("N")], np.uint8)
    iv = np.array([c, r, L.strides[0] // 8, X.strides[0] // 8], np.int32)
    fv = np.array([1.0])
    _dtrmm(ch[0:].ctypes, ch[1:].ctypes, ch[2:].ctypes, ch[3:].ctypes, iv[0:].ctypes,
           iv[1:].ctypes, fv.ctypes, L.ctypes, iv[2:].ctypes, X.ctypes, iv[3:].ctypes)


@njit(cache=True)
def _times_lower_inv_t(L, X):
    """``X = X L'^-1`` in place, L lower triangular (dtrsm)."""
    r, c = X.shape
    ch = np.array([ord("L"), ord("U"), ord("T"), ord("N")], np.uint8)
    iv = np.array([c, r, L.strides[0] // 8, X.strides[0] // 8], np.int32)
    fv = np.array([1.0])
    _dtrsm(ch[0:].ctypes, ch[1:].ctypes, ch[2:].ctypes, ch[3:].ctypes, iv[0:].ctypes,
           iv[1:].ctypes, fv.ctypes, L.ctypes, iv[2:].ctypes, X.ctypes, iv[3:].ctypes)


@njit(cache=True, fastmath=_FAST)
def _cholesky(H):
    """Cholesky ``H = L L'`` in place from (and into) the lower triangle of H, the pivots
    floored at PIVOT_FLOOR (1 + |H_jj|): blocked, the diagonal blocks by loops, the panels
    and trailing updates by dtrsm and dsyrk. A floored pivot adds to that diagonal entry, so
    a semidefinite H (a cost-to-go P with directions of no cost) still factorises."""
    n = H.shape[0]
    floors = np.empty(n)
    for i in range(n):
        floors[i] = PIVOT_FLOOR * (1.0 + abs(H[i, i]))
    for j0 in range(0, n, _BLOCK):
        j1 = min(j0 + _BLOCK, n)
        for i in range(j0, j1):
            for j in range(j0, i + 1):
                acc = H[i, j]
                for t in range(j0, j):
                    acc -= H[i, t] * H[j, t]
                if i == j:
                    H[i, i] = np.sqrt(acc if acc > floors[i] else floors[i])
                else:
                    H[i, j] = acc / H[j, j]
        if j1 < n:
            _times_lower_inv_t(H[j0:j1, j0:j1], H[j1:, j0:j1])
            _syrk_lower(H[j1:, j0:j1], H[j1:, j1:], -1.0, False)


@njit(cache=True, fastmath=_FAST)
def _cost_to_go_add(Lx, z, w, out):
    """``out += P z`` with ``P = Lx Lx'`` (Lx lower triangular); w is work space."""
    n = z.size
    w[:] = 0.0
    for i in range(n):
        a = z[i]
        for j in range(i + 1):
            w[j] += Lx[i, j] * a
    for i in range(n):
        acc = 0.0
        for j in range(i + 1):
            acc += Lx[i, j] * w[j]
        out[i] += acc


@njit(cache=True)
def _forward_solve(L, b, out):
    """``out = L^-1 b`` (L lower triangular)."""
    for i in range(b.size):
        acc = b[i]
        for t in range(i):
            acc -= L[i, t] * out[t]
        out[i] = acc / L[i, i]


@njit(cache=True)
def _backward_solve(L, b, out):
    """``out = L'^-1 b`` (L lower triangular)."""
    n = b.size
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for t in range(i + 1, n):
            acc -= L[t, i] * out[t]
        out[i] = acc / L[i, i]


# ----------------------------------------------------------------------------------------------
# The stage inequalities G_k z_k <= h_k, z_k = (u_k, x_k); rows [u lower, u upper, x lower,
# x upper, general]: G = [[-I, 0], [I, 0], [0, -I], [0, I], [Cu, Cx]].


@njit(cache=True)
def _g_times(Cst, z, nu, nx, out):
    """``out = G z`` for one stage."""
    for i in range(nu):
        out[i] = -z[i]
        out[nu + i] = z[i]
    for i in range(nx):
        out[2 * nu + i] = -z[nu + i]
        out[2 * nu + nx + i] = z[nu + i]
    base = 2 * nu + 2 * nx
    for r in range(Cst.shape[0]):
        acc = 0.0
        for j in range(nu + nx):
            acc += Cst[r, j] * z[j]
        out[base + r] = acc


@njit(cache=True)
def _gt_add(Cst, y, nu, nx, out):
    """``out += G' y`` for one stage."""
    for i in range(nu):
        out[i] += y[nu + i] - y[i]
    for i in range(nx):
        out[nu + i] += y[2 * nu + nx + i] - y[2 * nu + i]
    base = 2 * nu + 2 * nx
    for r in range(Cst.shape[0]):
        a = y[base + r]
        if a != 0.0:
            for j in range(nu + nx):
                out[j] += a * Cst[r, j]


@njit(cache=True)
def _max_step(v, dv, mask):
    """Largest a > 0 with v + a dv >= 0 on the active entries (inf if none blocks)."""
    alpha = np.inf
    for k in range(v.shape[0]):
        for i in range(v.shape[1]):
            if mask[k, i] and dv[k, i] < 0.0:
                a = -v[k, i] / dv[k, i]
                if a < alpha:
                    alpha = a
    return alpha


@njit(cache=True, fastmath=_FAST)
def _sym_matvec_add(H, z, out):
    """``out += H z``."""
    for i in range(H.shape[0]):
        acc = 0.0
        for j in range(H.shape[1]):
            acc += H[i, j] * z[j]
        out[i] += acc


@njit(cache=True)
def _newton(BA, Cst, mask, L, gr, rb, s, lam, rp, rc, nu, nx,
            dZ, pi_new, ds, dlam, p, y, v, w, gt, tmp):
    """Vector passes of one Newton step with the factors L (:func:`_ipm`) in place.

    The LQ gradient is ``gt = gr + G' ((lam rp - rc) / s)``; writes the steps
    dZ, ds, dlam and the new costates pi_new (all (K+1, .) arrays)."""
    K = BA.shape[0]
    nz = nu + nx
    for k in range(K + 1):
        gt[k, :] = gr[k]
        for i in range(tmp.shape[0]):
            tmp[i] = (lam[k, i] * rp[k, i] - rc[k, i]) / s[k, i] if mask[k, i] else 0.0
        _gt_add(Cst[k], tmp, nu, nx, gt[k])
    # Backward: p_K = gt_K(x); v = P_{k+1} rb_k + p_{k+1}, gbar = gt_k + BA' v,
    # y_k = Luu^-1 gbar_u, p_k = gbar_x - Lxu y_k.
    p[K, :] = gt[K, nu:]
    gbar = np.empty(nz)
    for k in range(K - 1, -1, -1):
        for i in range(nx):
            v[i] = p[k + 1, i]
        _cost_to_go_add(L[k + 1, nu:, nu:], rb[k], w, v)
        gbar[:] = gt[k]
        for l in range(nx):
            a = v[l]
            if a != 0.0:
                for j in range(nz):
                    gbar[j] += a * BA[k, l, j]
        _forward_solve(L[k], gbar[:nu], y[k])
        if k > 0:
            for j in range(nx):
                acc = gbar[nu + j]
                for t in range(nu):
                    acc -= L[k, nu + j, t] * y[k, t]
                p[k, j] = acc
    # Forward: dx_0 = 0, du_k = -Luu'^-1 (Lxu' dx_k + y_k), dx_{k+1} = BA dz_k + rb_k.
    dZ[0, nu:] = 0.0
    t_u = np.empty(nu)
    for k in range(K):
        t_u[:] = y[k]
        for j in range(nx):
            a = dZ[k, nu + j]
            for t in range(nu):
                t_u[t] += L[k, nu + j, t] * a
        _backward_solve(L[k], t_u, dZ[k, :nu])
        for t in range(nu):
            dZ[k, t] = -dZ[k, t]
        for i in range(nx):
            acc = rb[k, i]
            for j in range(nz):
                acc += BA[k, i, j] * dZ[k, j]
            dZ[k + 1, nu + i] = acc
        # pi_{k+1} = P_{k+1} dx_{k+1} + p_{k+1}
        pi_new[k + 1, :] = p[k + 1]
        _cost_to_go_add(L[k + 1, nu:, nu:], dZ[k + 1, nu:], w, pi_new[k + 1])
    dZ[K, :nu] = 0.0
    for k in range(K + 1):
        _g_times(Cst[k], dZ[k], nu, nx, tmp)
        for i in range(tmp.shape[0]):
            if mask[k, i]:
                ds[k, i] = -rp[k, i] - tmp[i]
                dlam[k, i] = (-rc[k, i] - lam[k, i] * ds[k, i]) / s[k, i]
            else:
                ds[k, i] = 0.0
                dlam[k, i] = 0.0


@njit(cache=True)
def _ipm(Hc, gc, BA, c, Cst, h, mask, x0, nu, tol, max_iterations):
    """The interior-point iteration on the stacked data (see :func:`solve_stage_qp`).

    Hc (K+1, nz, nz) stage Hessians in z = (u, x) order, gc (K+1, nz) gradients,
    BA (K, nx, nz) = [B A], c (K, nx), Cst (K+1, m, nz) = [Cu Cx], h (K+1, ni) right-hand sides and
    mask (K+1, ni) of the active rows of G z <= h. Returns Z, pi, s, lam, iterations, status
    and the residual norms."""
    K, nx, nz = BA.shape
    ni = h.shape[1]
    m = Cst.shape[1]
    n_active = 0
    scale = 1.0
    for k in range(K + 1):
        for i in range(ni):
            if mask[k, i]:
                n_active += 1
                scale = max(scale, 1.0 + abs(h[k, i]))
        for i in range(nz):
            scale = max(scale, 1.0 + abs(gc[k, i]))
    for i in range(nx):
        scale = max(scale, 1.0 + abs(x0[i]))
    for k in range(K):
        for i in range(nx):
            scale = max(scale, 1.0 + abs(c[k, i]))
    # Start: inputs and states at the middle of their boxes (0 where a side is open, clipped),
    # x_0 = x0; slacks max(h - G z, 1), multipliers 1.
    Z = np.zeros((K + 1, nz))
    for k in range(K + 1):
        for i in range(nu + nx):
            row_lo = i if i < nu else 2 * nu + (i - nu)
            row_hi = row_lo + (nu if i < nu else nx)
            lo_on, hi_on = mask[k, row_lo], mask[k, row_hi]
            lo, hi = -h[k, row_lo], h[k, row_hi]
            if lo_on and hi_on:
                Z[k, i] = 0.5 * (lo + hi)
            elif lo_on:
                Z[k, i] = max(lo, 0.0)
            elif hi_on:
                Z[k, i] = min(hi, 0.0)
    Z[0, nu:] = x0
    s = np.ones((K + 1, ni))
    lam = np.zeros((K + 1, ni))
    tmp = np.empty(ni)
    for k in range(K + 1):
        _g_times(Cst[k], Z[k], nu, nx, tmp)
        for i in range(ni):
            if mask[k, i]:
                s[k, i] = max(h[k, i] - tmp[i], 1.0)
                lam[k, i] = 1.0
    pi = np.zeros((K + 1, nx))
    # Work arrays.
    gr = np.empty((K + 1, nz))
    rb = np.empty((K, nx))
    rp = np.zeros((K + 1, ni))
    rc = np.empty((K + 1, ni))
    L = np.zeros((K + 1, nz, nz))
    D = np.empty((nx + m, nz))
    W = np.zeros((K + 1, ni))
    dZ = np.zeros((K + 1, nz))
    pi_new = np.zeros((K + 1, nx))
    ds = np.zeros((K + 1, ni))
    dlam = np.zeros((K + 1, ni))
    p = np.zeros((K + 1, nx))
    y = np.zeros((K, nu))
    v = np.empty(nx)
    w = np.empty(nx)
    gt = np.empty((K + 1, nz))
    res_d = res_p = mu = np.inf
    status = _ITERATION_LIMIT
    iteration = 0
    for iteration in range(max_iterations + 1):
        # Residuals: gr = Hc z + gc + G' lam (the stationarity without the costates),
        # rd = gr + BA' pi_{k+1} - [0; pi_k], rb = BA z + c - x_{k+1}, rp = G z + s - h.
        res_d = 0.0
        res_p = 0.0
        mu = 0.0
        checksum = 0.0
        for k in range(K + 1):
            gr[k, :] = gc[k]
            _sym_matvec_add(Hc[k], Z[k], gr[k])
            _gt_add(Cst[k], lam[k], nu, nx, gr[k])
            _g_times(Cst[k], Z[k], nu, nx, tmp)
            for i in range(ni):
                if mask[k, i]:
                    rp[k, i] = tmp[i] + s[k, i] - h[k, i]
                    res_p = max(res_p, abs(rp[k, i]))
                    checksum += rp[k, i]
                    mu += s[k, i] * lam[k, i]
            first = 0 if k < K else nu     # no inputs at node K
            last = nz if k > 0 else nu     # x_0 is fixed
            for j in range(first, last):
                acc = gr[k, j]
                if k < K:
                    for l in range(nx):
                        acc += BA[k, l, j] * pi[k + 1, l]
                if j >= nu:
                    acc -= pi[k, j - nu]
                res_d = max(res_d, abs(acc))
                checksum += acc
        for k in range(K):
            for i in range(nx):
                acc = c[k, i] - Z[k + 1, nu + i]
                for j in range(nz):
                    acc += BA[k, i, j] * Z[k, j]
                rb[k, i] = acc
                res_p = max(res_p, abs(acc))
                checksum += acc
        mu = mu / n_active if n_active else 0.0
        # max() drops NaN: check a sum that propagates it.
        if not np.isfinite(checksum + mu):
            status = _NON_FINITE
            break
        if res_d < tol * scale and res_p < tol * scale and mu < tol * scale:
            status = _CONVERGED
            break
        if iteration == max_iterations:
            break
        # Factorise (square-root Riccati): Hbar_k = Hc_k + G' W G + BA' P_{k+1} BA = L_k L_k',
        # the Gram part as D' D with D = [Lx_{k+1}' BA; W^1/2 C], so that L_k's blocks are
        # [[Luu, 0], [Lxu, Lx]] with Lx Lx' = P_k (stage K: Lx only).
        for k in range(K + 1):
            for i in range(ni):
                W[k, i] = lam[k, i] / s[k, i] if mask[k, i] else 0.0
        for k in range(K, -1, -1):
            Hk = L[k]
            for i in range(nz):
                for j in range(i + 1):
                    Hk[i, j] = Hc[k, i, j]
            for i in range(nu):
                Hk[i, i] += W[k, i] + W[k, nu + i]
            for i in range(nx):
                Hk[nu + i, nu + i] += W[k, 2 * nu + i] + W[k, 2 * nu + nx + i]
            rows = 0
            if k < K:
                D[:nx] = BA[k]
                _lower_t_times(L[k + 1, nu:, nu:], D[:nx])
                rows = nx
            for r in range(m):
                wr = W[k, 2 * nu + 2 * nx + r]
                if wr != 0.0:
                    root = np.sqrt(wr)
                    for j in range(nz):
                        D[rows, j] = root * Cst[k, r, j]
                    rows += 1
            _syrk_lower(D[:rows], Hk, 1.0, True)
            _cholesky(Hk[nu:, nu:] if k == K else Hk)
        # Predictor (affine): rc = s lam.
        for k in range(K + 1):
            for i in range(ni):
                rc[k, i] = s[k, i] * lam[k, i]
        _newton(BA, Cst, mask, L, gr, rb, s, lam, rp, rc, nu, nx,
                dZ, pi_new, ds, dlam, p, y, v, w, gt, tmp)
        alpha = min(1.0, _max_step(s, ds, mask), _max_step(lam, dlam, mask))
        mu_aff = 0.0
        for k in range(K + 1):
            for i in range(ni):
                if mask[k, i]:
                    mu_aff += (s[k, i] + alpha * ds[k, i]) * (lam[k, i] + alpha * dlam[k, i])
        mu_aff = mu_aff / n_active if n_active else 0.0
        sigma = (mu_aff / mu) ** 3 if mu > 0.0 else 0.0
        # Corrector: rc = s lam + ds_aff dlam_aff - target, the centring target sigma mu
        # floored at a tenth of the tolerance: s and lam going to zero much faster than the
        # stationarity converges only makes W = lam / s, and the Riccati factors' cancellation
        # errors, huge (measured: stationarity stalling at ~1e-9 with s' lam / n ~ 1e-15).
        target = max(sigma * mu, 0.1 * tol * scale)
        for k in range(K + 1):
            for i in range(ni):
                rc[k, i] = s[k, i] * lam[k, i] + ds[k, i] * dlam[k, i] - target
        _newton(BA, Cst, mask, L, gr, rb, s, lam, rp, rc, nu, nx,
                dZ, pi_new, ds, dlam, p, y, v, w, gt, tmp)
        alpha = min(1.0, 0.995 * min(_max_step(s, ds, mask), _max_step(lam, dlam, mask)))
        if not np.isfinite(alpha + np.sum(dZ) + np.sum(pi_new) + np.sum(ds) + np.sum(dlam)):
            status = _NON_FINITE  # keep the last finite iterate
            break
        for k in range(K + 1):
            for j in range(nz):
                Z[k, j] += alpha * dZ[k, j]
            for i in range(nx):
                pi[k, i] += alpha * (pi_new[k, i] - pi[k, i])
            for i in range(ni):
                if mask[k, i]:
                    s[k, i] += alpha * ds[k, i]
                    lam[k, i] += alpha * dlam[k, i]
    # pi_0: the multiplier of x_0 = x0, from the stationarity in x_0.
    for i in range(nx):
        acc = gr[0, nu + i]
        for l in range(nx):
            acc += BA[0, l, nu + i] * pi[1, l]
        pi[0, i] = acc
    return Z, pi, s, lam, iteration, status, res_d, res_p, mu


def _kernel_data(qp: StageQp) -> tuple[np.ndarray, ...]:
    """The stacked arrays of :func:`_ipm` in z = (u, x) order (stage K's inputs are zero)."""
    K, nx, nu, m = qp.sizes
    nz = nu + nx
    Hc = np.zeros((K + 1, nz, nz))
    Hc[:K, :nu, :nu] = 0.5 * (qp.R + qp.R.transpose(0, 2, 1))
    Hc[:K, :nu, nu:] = qp.S
    Hc[:K, nu:, :nu] = qp.S.transpose(0, 2, 1)
    Hc[:, nu:, nu:] = 0.5 * (qp.Q + qp.Q.transpose(0, 2, 1))
    gc = np.zeros((K + 1, nz))
    gc[:K, :nu] = qp.r
    gc[:, nu:] = qp.q
    BA = np.ascontiguousarray(np.concatenate([qp.B, qp.A], axis=2))
    Cst = np.zeros((K + 1, m, nz))
    Cst[:K, :, :nu] = qp.Cu
    Cst[:, :, nu:] = qp.Cx
    u_lb = np.vstack([qp.u_lb, np.full((1, nu), -np.inf)])
    u_ub = np.vstack([qp.u_ub, np.full((1, nu), np.inf)])
    x_lb, x_ub = qp.x_lb.copy(), qp.x_ub.copy()
    x_lb[0], x_ub[0] = -np.inf, np.inf
    h = np.concatenate([-u_lb, u_ub, -x_lb, x_ub, qp.d], axis=1)
    mask = h < np.inf
    return Hc, gc, BA, Cst, np.where(mask, h, 0.0), mask


def solve_stage_qp(qp: StageQp, tol: float = 1e-8, max_iterations: int = 50) -> StageQpResult:
    """Solve the stage-wise QP (module docstring) by the Riccati-based interior point.

    Converged when the max-norms of the stationarity residual (all inputs and states but x_0)
    and of the primal residuals (dynamics, inequalities) and the mean complementarity
    ``s' lam / n`` are all below ``tol (1 + max |data|)``, the data being q, r, c, x0 and the
    finite bounds and d (as :func:`~slung_drake.control.nmpc.dense_qp.solve_dense_qp`).
    Start (no warm start): inputs and states at the middle of their boxes (or at 0 clipped to
    a one-sided bound), ``x_0 = x0``, slacks ``max(h - G z, 1)``, multipliers 1. An infeasible
    or unbounded problem ends with ``converged = False`` after ``max_iterations``; a non-finite
    value stops the iteration with ``converged = False`` and says so in ``status``. Never raises
    for numerical reasons (only for inconsistent shapes).
    """
    K, nx, nu, m = qp.sizes
    if np.any(qp.u_lb > qp.u_ub) or np.any(qp.x_lb[1:] > qp.x_ub[1:]):
        bad = np.zeros((K + 1, nx))
        return StageQpResult(np.full((K + 1, nx), np.nan), np.full((K, nu), np.nan), False, 0,
                             "infeasible: a lower bound exceeds its upper bound",
                             bad, np.zeros((K, nu)), np.zeros((K, nu)), bad, bad.copy(),
                             np.zeros((K + 1, m)))
    Hc, gc, BA, Cst, h, mask = _kernel_data(qp)
    Z, pi, _, lam, iterations, status, res_d, res_p, mu = _ipm(
        Hc, gc, BA, qp.c, Cst, h, mask, qp.x0, nu, float(tol), int(max_iterations))
    o = (0, nu, 2 * nu, 2 * nu + nx, 2 * nu + 2 * nx)
    return StageQpResult(
        X=Z[:, nu:].copy(), U=Z[:K, :nu].copy(), converged=status == _CONVERGED,
        iterations=int(iterations), status=_MESSAGES[status], pi=pi,
        lam_u_lb=lam[:K, o[0]:o[1]].copy(), lam_u_ub=lam[:K, o[1]:o[2]].copy(),
        lam_x_lb=lam[:, o[2]:o[3]].copy(), lam_x_ub=lam[:, o[3]:o[4]].copy(),
        lam_d=lam[:, o[4]:].copy(), residuals=(float(res_d), float(res_p), float(mu)))


def condense_stage_qp(qp: StageQp) -> tuple[np.ndarray, ...]:
    """The same QP condensed onto the inputs, in :func:`~.dense_qp.solve_dense_qp`'s form.

    With ``X = w + G U`` (U stacked (K nu,), ``w`` (K+1, nx), ``G`` (K+1, nx, K nu) from the
    dynamics), returns ``(H, g, lb, ub, C, b, w, G)``: the cost ``0.5 U' H U + g' U`` (up to a
    constant), the input box and the state bounds and general rows as ``C U <= b`` (the finite
    ones only). A reference form for cross-checks and baselines: forming it costs
    ``O(K^3 nu^2 nx)`` flops, solving it ``O((K nu)^3)`` per interior-point iteration.
    """
    K, nx, nu, _ = qp.sizes
    n = K * nu
    G = np.zeros((K + 1, nx, n))
    w = np.empty((K + 1, nx))
    w[0] = qp.x0
    for k in range(K):
        w[k + 1] = qp.A[k] @ w[k] + qp.c[k]
        G[k + 1, :, :k * nu] = qp.A[k] @ G[k, :, :k * nu]
        G[k + 1, :, k * nu:(k + 1) * nu] = qp.B[k]
    E = np.zeros((K, nu, n))                       # u_k = E_k U
    for k in range(K):
        E[k, :, k * nu:(k + 1) * nu] = np.eye(nu)
    Gt = G.transpose(0, 2, 1)
    SG = qp.S @ G[:K]                              # (K, nu, n)
    ESG = np.sum(E.transpose(0, 2, 1) @ SG, axis=0)
    H = np.sum(Gt @ qp.Q @ G, axis=0) + ESG + ESG.T
    for k in range(K):
        H[k * nu:(k + 1) * nu, k * nu:(k + 1) * nu] += qp.R[k]
    g = (np.einsum("kan,ka->n", G, np.einsum("kij,kj->ki", qp.Q, w) + qp.q)
         + np.einsum("kan,ka->n", E, np.einsum("kij,kj->ki", qp.S, w[:K]) + qp.r))
    rows, rhs = [], []
    for k in range(1, K + 1):
        hi, lo = np.isfinite(qp.x_ub[k]), np.isfinite(qp.x_lb[k])
        rows += [G[k][hi], -G[k][lo]]
        rhs += [qp.x_ub[k][hi] - w[k][hi], w[k][lo] - qp.x_lb[k][lo]]
    for k in range(K + 1):
        on = np.isfinite(qp.d[k])
        Ck = qp.Cx[k] @ G[k] + (qp.Cu[k] @ E[k] if k < K else 0.0)
        rows.append(Ck[on])
        rhs.append(qp.d[k][on] - qp.Cx[k][on] @ w[k])
    return (0.5 * (H + H.T), g, qp.u_lb.reshape(-1), qp.u_ub.reshape(-1),
            np.concatenate(rows), np.concatenate(rhs), w, G)
