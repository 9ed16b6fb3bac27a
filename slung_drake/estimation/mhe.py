"""A moving-horizon estimator of the load's mass and cable length (issue 31,
docs/estimation.md#moving-horizon-identification).

The EKF (:mod:`slung_drake.estimation.kalman`) linearises once, at its prior, and a wrong
cable length is learnt slowly; the swing that carries the information is damped by the
controllers within seconds. The MHE re-linearises over a window of the last ``horizon``
seconds at every Gauss-Newton iteration.

The problem over the window's EKF steps ``j = 0 .. S`` (``S = N K``: N nodes, K filter steps
between nodes, the filter's period h) has the decision variables

* the prediction model's state at every node, ``X_0 .. X_N`` (12 each), and
* ``c = (d, p)``: the disturbance forces (6) and the identified parameters (1-2), constant
  over the window,

and the cost (all weights inverse variances)

* the arrival cost ``|(X_0, c) - z_0|^2`` weighted by the inverse of the EKF's prior
  covariance ``P_0`` at the window's first step (its information before the window);
* every measurement the EKF was given at a step of the window, each predicted from its
  segment's node by the model's RK4 steps under the inputs the EKF used (its own
  measurement models, :func:`_measurements`);
* the defects ``X_{k+1} - F^K(X_k, c)`` weighted by the EKF's process noise over K steps.

Components of c with a zero prior variance (the vertical forces while the mass is identified,
the load's forces without a cable encoder) are held at their prior.

Gauss-Newton (:func:`solve`): the normal equations are accumulated block by block by the
compiled :func:`normal_equations` (each segment's measurements depend on its node and c only;
the sensitivities are the complex step through the RK4 steps, as the EKF's), then solved by
Cholesky; a step that raises the cost is halved. The posterior covariance of
``(X_N, c)`` is the matching block of the inverse Hessian. :func:`mathematical_program` poses
the same cost as a Drake ``MathematicalProgram`` (for Ipopt: the test's reference).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numba import njit

from slung_drake.estimation.kalman import MEASURED_LAYOUT, NUM_MEASURED
from slung_drake.layouts import NUM_PREDICTION_STATES, PredictionState
from slung_drake.physics.dynamics import NUM_DISTURBANCES, load_depth
from slung_drake.physics.frames import to_body
from slung_drake.physics.jacobians import COMPLEX_STEP, _rates_load_kernel, _rk4_load_kernel
from slung_drake.physics.rotor_drag import add_rotor_drag

__all__ = ["Window", "solve", "normal_equations", "window_cost", "mathematical_program",
           "MheResult"]

_NX, _ND = NUM_PREDICTION_STATES, NUM_DISTURBANCES
_PHI, _THETA = int(PredictionState.PHI), int(PredictionState.THETA)
_VX = int(PredictionState.VX)
_R, _S = int(PredictionState.R), int(PredictionState.S)
_STARTS = tuple(start for start, _ in MEASURED_LAYOUT.values())
_POSITION, _ATTITUDE, _ACCELERATION, _CABLE = range(4)
#: Where a window's measured rows (and its variance) hold the accelerometer's body z, after
#: the EKF's :data:`~slung_drake.estimation.kalman.MEASURED_LAYOUT` (NaN: none).
VERTICAL = NUM_MEASURED


@njit(cache=True, error_model="numpy")
def _seeds(x, c, kinds, M, m, l, columns):
    """The node's state x (12,) and c = (d, p) as ``columns`` complex-step columns: column 0
    the real point, column ``1 + j`` stepped in the j-th of the n = 12 + nc variables (when
    ``columns`` is n + 1; 1: the real point only). Returns (X, D, ms, ls)."""
    n = _NX + c.size
    X = np.empty((_NX, columns), np.complex128)
    D = np.empty((_ND, columns), np.complex128)
    ms = np.full(columns, m + 0j)
    ls = np.full(columns, l + 0j)
    for col in range(columns):
        for i in range(_NX):
            X[i, col] = x[i]
        for i in range(_ND):
            D[i, col] = c[i]
    for i in range(kinds.size):
        target = ms if kinds[i] == 0 else ls
        for col in range(columns):
            target[col] = c[_ND + i]
    if columns > 1:
        for j in range(n):
            if j < _NX:
                X[j, j + 1] += 1j * COMPLEX_STEP
            elif j < _NX + _ND:
                D[j - _NX, j + 1] += 1j * COMPLEX_STEP
            else:
                target = ms if kinds[j - _NX - _ND] == 0 else ls
                target[j + 1] += 1j * COMPLEX_STEP
    return X, D, ms, ls


@njit(cache=True, error_model="numpy")
def _measurements(X, U, D, ms, ls, u, measured, ages, new, variance, M, g):
    """The residuals (rows,), their derivatives (rows, columns - 1) along the seeds and the
    variances (rows,) of one step's measurements predicted from the seeded columns X: the
    EKF's models (:func:`slung_drake.estimation.kalman.filter_update`), and where
    ``measured`` has a finite tenth entry (:data:`VERTICAL`) with a new accelerometer sample,
    the accelerometer's body z as well (the EKF does not use it)."""
    columns = X.shape[1]
    vertical = (new[_ACCELERATION] and measured.size > VERTICAL
                and np.isfinite(measured[VERTICAL]))
    rows = 1 if vertical else 0
    sizes = (3, 2, 3 if vertical else 2, 2)
    for channel in range(4):
        if new[channel]:
            rows += sizes[channel] - (1 if channel == _ACCELERATION and vertical else 0)
    residual = np.empty(rows)
    J = np.zeros((rows, columns - 1))
    var = np.empty(rows)
    predicted = np.empty((rows, columns), np.complex128)
    F = np.empty((1, 1), np.complex128)
    if new[_ACCELERATION]:
        F = _rates_load_kernel(X, U, D, ms, ls, M, g)
    row = 0
    for channel in range(4):
        if not new[channel]:
            continue
        age, start = ages[channel], _STARTS[channel]
        size = sizes[channel]
        for col in range(columns):
            if channel == _POSITION:
                for i in range(3):
                    predicted[row + i, col] = X[i, col] - age * X[_VX + i, col]
            elif channel == _ATTITUDE:
                predicted[row, col] = X[_PHI, col] - age * u[0]
                predicted[row + 1, col] = X[_THETA, col] - age * u[1]
            elif channel == _ACCELERATION:
                phi = X[_PHI, col]
                body = to_body((phi, X[_THETA, col], 0.0 * phi),
                               (F[_VX, col], F[_VX + 1, col], F[_VX + 2, col] - g))
                predicted[row, col], predicted[row + 1, col] = body[0], body[1]
                if vertical:
                    predicted[row + 2, col] = body[2]
            else:
                phi, r, s_ = X[_PHI, col], X[_R, col], X[_S, col]
                bx, by, bz = to_body((phi, X[_THETA, col], 0.0 * phi),
                                     (r, s_, load_depth(r, s_, ls[col])))
                predicted[row, col] = np.arctan(bx / bz)
                predicted[row + 1, col] = np.arctan(by / bz)
        for i in range(size):
            at = VERTICAL if channel == _ACCELERATION and i == 2 else start + i
            residual[row + i] = measured[at] - predicted[row + i, 0].real
            var[row + i] = variance[at]
            for col in range(1, columns):
                J[row + i, col - 1] = -predicted[row + i, col].imag / COMPLEX_STEP
        row += size
    return residual, J, var


@njit(cache=True, error_model="numpy")
def _accumulate(Hn, gv, index, J, w, r):
    """``Hn[index, index] += J' diag(w) J`` and ``gv[index] += J' diag(w) r``."""
    rows, cols = J.shape
    for a in range(cols):
        ia = index[a]
        total = 0.0
        for k in range(rows):
            total += J[k, a] * w[k] * r[k]
        gv[ia] += total
        for b in range(a + 1):
            s = 0.0
            for k in range(rows):
                s += J[k, a] * w[k] * J[k, b]
            Hn[ia, index[b]] += s
            if b != a:
                Hn[index[b], ia] += s


@njit(cache=True, error_model="numpy")
def normal_equations(nodes, c, U, measured, ages, new, variance, K, h, defect_weight,
                     kinds, M, m, l, g, floor_sq, drag, jacobians):
    """The window's cost without the arrival term, and (``jacobians``) its Gauss-Newton
    normal equations ``(H, g)`` over the variables ``(X_0 .. X_N, c)``: for residuals r with
    Jacobians J, ``H = sum J' W J`` and ``g = sum J' W r`` (the step is ``-H^-1 g``).

    nodes (N + 1, 12); c (nc,); U (S, 3), measured (S + 1, 9), ages and new (S + 1, 4),
    ``S = N K``; variance (9,); defect_weight (12,) the inverse variances of a defect."""
    N = nodes.shape[0] - 1
    nc = c.size
    n = _NX + nc
    V = _NX * (N + 1) + nc
    Hn = np.zeros((V, V)) if jacobians else np.zeros((1, 1))
    gv = np.zeros(V)
    cost = 0.0
    columns = n + 1 if jacobians else 1
    index = np.empty(n, np.int64)
    for i in range(nc):
        index[_NX + i] = _NX * (N + 1) + i
    defect_index = np.empty(n + _NX, np.int64)
    Uc = np.empty((3, columns), np.complex128)
    for k in range(N + 1):
        for i in range(_NX):
            index[i] = _NX * k + i
        # the node seeded in its n variables: the imaginary parts carried through the
        # segment's RK4 steps are the sensitivities to (X_k, c)
        X, D, ms, ls = _seeds(nodes[k], c, kinds, M, m, l, columns)
        steps = K if k < N else 1
        for i in range(steps):
            j = k * K + i
            u = U[j] if j < U.shape[0] else U[U.shape[0] - 1]
            for col in range(columns):
                for a in range(3):
                    Uc[a, col] = u[a]
            # the rotor drag at the step's start, held over it (as the EKF's)
            Dj = add_rotor_drag(X, Uc, D, drag)
            r, Jm, var = _measurements(X, Uc, Dj, ms, ls, u, measured[j], ages[j], new[j],
                                       variance, M, g)
            w = 1.0 / var
            for a in range(r.size):
                cost += r[a] * r[a] * w[a]
            if jacobians and r.size > 0:
                _accumulate(Hn, gv, index, Jm, w, r)
            if k < N:
                X = _rk4_load_kernel(X, Uc, Dj, ms, ls, h, np.int64(1), M, g)
        if k < N:
            e = np.empty(_NX)
            for a in range(_NX):
                e[a] = nodes[k + 1, a] - X[a, 0].real
                cost += e[a] * e[a] * defect_weight[a]
            if jacobians:
                J = np.zeros((_NX, n + _NX))
                for a in range(_NX):
                    for b in range(n):
                        J[a, b] = -X[a, b + 1].imag / COMPLEX_STEP
                    J[a, n + a] = 1.0
                defect_index[:n] = index
                for a in range(_NX):
                    defect_index[n + a] = _NX * (k + 1) + a
                _accumulate(Hn, gv, defect_index, J, defect_weight, e)
    return cost, Hn, gv


@dataclass
class Window:
    """One window's data (module docstring): the EKF's records from the window's first step.

    ``nodes`` (N + 1, 12) and ``c`` (nc,) are the initial guess; ``prior`` (12 + nc,) and
    ``prior_covariance`` the EKF's prior at step 0; ``free`` (nc,) the components of c that
    are decision variables."""

    nodes: np.ndarray
    c: np.ndarray
    U: np.ndarray
    measured: np.ndarray
    ages: np.ndarray
    new: np.ndarray
    variance: np.ndarray
    K: int
    h: float
    defect_weight: np.ndarray
    kinds: np.ndarray
    constants: tuple
    prior: np.ndarray
    prior_covariance: np.ndarray
    bounds: np.ndarray  # (np, 2) of the identified parameters

    def free_indices(self) -> np.ndarray:
        """The decision variables' indices in ``(X_0 .. X_N, c)``: all but the held ones."""
        N = self.nodes.shape[0] - 1
        free_c = np.flatnonzero(np.diag(self.prior_covariance)[_NX:] > 0.0)
        return np.r_[np.arange(_NX * (N + 1)), _NX * (N + 1) + free_c]

    def arrival(self) -> tuple[np.ndarray, np.ndarray]:
        """The arrival term's indices in ``(X_0, c)`` (the free ones) and its information
        matrix (inverse of the EKF's prior covariance there)."""
        keep = np.flatnonzero(np.diag(self.prior_covariance) > 0.0)
        info = np.linalg.inv(self.prior_covariance[np.ix_(keep, keep)])
        return keep, 0.5 * (info + info.T)

    def total(self, nodes: np.ndarray, c: np.ndarray, jacobians: bool):
        """Cost, H, g of the whole problem (arrival included), over all variables."""
        cost, H, g = normal_equations(
            nodes, c, self.U, self.measured, self.ages, self.new, self.variance, self.K,
            self.h, self.defect_weight, self.kinds, *self.constants, jacobians)
        keep, info = self.arrival()
        zeta = np.concatenate([nodes[0], c])[keep] - self.prior[keep]
        cost += float(zeta @ info @ zeta)
        if jacobians:
            N = nodes.shape[0] - 1
            at = np.where(keep < _NX, keep, _NX * (N + 1) + keep - _NX)
            H[np.ix_(at, at)] += info
            g[at] += info @ zeta
        return cost, H, g


@dataclass
class MheResult:
    """The solution: ``nodes`` (N + 1, 12), ``c``; ``covariance`` of ``(X_N, c)``
    (12 + nc)^2 (zero rows for held components); the cost, the iterations taken and the
    number of residuals (measured components, defects, arrival terms)."""

    nodes: np.ndarray
    c: np.ndarray
    covariance: np.ndarray
    cost: float
    iterations: int
    residuals: int

    @property
    def fit(self) -> float:
        """The cost per residual, ``chi^2 / n`` (about 1 where the weights are the errors'
        variances; well above 1 where the model cannot explain the data)."""
        return self.cost / max(self.residuals, 1)


def solve(window: Window, iterations: int = 3, tolerance: float = 1e-3,
          settled: float = 0.1) -> MheResult:
    """Gauss-Newton on the window's problem (module docstring), from its initial guess: at
    most ``iterations`` steps, ended when the next step's predicted decrease of the cost is
    below ``tolerance`` (the cost is a sum of squares in units of sigma: 1e-3 is nothing) or
    after a step whose actual decrease its linearisation predicted to within ``settled``
    (0.1, a tenth of one residual's expected share: the cost is quadratic there to that
    accuracy, so the next step would predict about nothing; measured in flight: a first
    step predicting 1e3, the next 1e-4); a step that raises the cost is halved (at most 4
    times). The covariance is that of the last
    linearisation (after the last step, the Hessian is not re-evaluated)."""
    nodes, c = window.nodes.copy(), window.c.copy()
    N = nodes.shape[0] - 1
    free = window.free_indices()
    nv = _NX * (N + 1)
    p_at = slice(_ND, None)
    cost, H, g = window.total(nodes, c, True)
    taken = 0
    factor = np.linalg.cholesky(H[np.ix_(free, free)])
    for iteration in range(iterations):
        step = np.zeros(H.shape[0])
        step[free] = -_cho_solve(factor, g[free])
        if -(g @ step) < tolerance:
            break
        for _ in range(4):
            trial_nodes = nodes + step[:nv].reshape(N + 1, _NX)
            trial_c = c + step[nv:]
            trial_c[p_at] = np.clip(trial_c[p_at], window.bounds[:, 0], window.bounds[:, 1])
            trial_cost = window.total(trial_nodes, trial_c, False)[0]
            if np.isfinite(trial_cost) and trial_cost <= cost:
                break
            step *= 0.5
        else:
            break
        nodes, c = trial_nodes, trial_c
        taken += 1
        if iteration == iterations - 1 or abs(cost - trial_cost + g @ step) < settled:
            # the covariance from the last linearisation: the last allowed step, or one whose
            # decrease the linearisation predicted to within ``settled`` (the cost is that
            # close to quadratic here: the next step would predict about nothing)
            cost = trial_cost
            break
        cost, H, g = window.total(nodes, c, True)
        factor = np.linalg.cholesky(H[np.ix_(free, free)])
    # The posterior covariance of (X_N, c): those columns of the inverse Hessian.
    wanted = np.r_[np.arange(_NX * N, _NX * (N + 1)), nv + np.arange(c.size)]
    position = {v: i for i, v in enumerate(free)}
    inside = np.array([v in position for v in wanted])
    cols = [position[v] for v in wanted[inside]]
    E = np.zeros((free.size, len(cols)))
    E[cols, np.arange(len(cols))] = 1.0
    block = _cho_solve(factor, E)[cols]
    covariance = np.zeros((wanted.size, wanted.size))
    covariance[np.ix_(inside, inside)] = 0.5 * (block + block.T)
    sizes = np.array([3, 2, 2, 2])  # rows of each channel (_measurements)
    new = window.new[:N * window.K + 1]
    residuals = int((new * sizes).sum()) + _NX * N + window.arrival()[0].size
    if window.measured.shape[1] > VERTICAL:  # the accelerometer's body z where there is one
        residuals += int((new[:, _ACCELERATION]
                          & np.isfinite(window.measured[:N * window.K + 1, VERTICAL])).sum())
    return MheResult(nodes, c, covariance, cost, taken, residuals)


def marginal_prior(window: Window, result: MheResult, drop: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The arrival cost of the window that starts ``drop`` nodes later, by marginalising the
    first ``drop`` nodes out of this window's problem at its solution (the sliding-window
    filters of visual-inertial odometry do the same): ``(mean, covariance)`` of
    ``(X_drop, c)``, in the EKF prior's layout (zero variance for the held components of c).

    The part of the cost that the next window no longer holds -- this window's arrival
    term, the measurements of the first ``drop`` segments and their defects -- is, to second
    order at the solution ``v``, ``2 g' dv + dv' H dv`` (Gauss-Newton). Its dropped nodes
    ``a`` are eliminated exactly (Schur complement) to leave a Gaussian in the kept variables
    ``b = (X_drop, c)``: information ``H_bb - H_ba H_aa^-1 H_ab`` and mean
    ``v_b - H_m^-1 (g_b - H_ba H_aa^-1 g_a)``. It holds the information of every measurement
    before ``X_drop`` once and none after it, and no filter's linearisation of the swing
    (the EKF's prior there is overconfident about a swing it linearised at the wrong length,
    and taking it as the next arrival cost echoes this window's errors a horizon later)."""
    K, nc = window.K, result.c.size
    cut = drop * K
    new = window.new[:cut + 1].copy()
    new[cut] = False  # the measurements at X_drop belong to the next window
    old = dataclasses.replace(window, nodes=result.nodes[:drop + 1], c=result.c,
                              U=window.U[:cut], measured=window.measured[:cut + 1],
                              ages=window.ages[:cut + 1], new=new)
    _, H, g = old.total(old.nodes, old.c, True)
    free = old.free_indices()
    dropped = free[free < _NX * drop]
    kept = free[free >= _NX * drop]
    Haa = H[np.ix_(dropped, dropped)]
    Hab = H[np.ix_(dropped, kept)]
    L = np.linalg.cholesky(Haa)
    info = H[np.ix_(kept, kept)] - Hab.T @ _cho_solve(L, Hab)
    gm = g[kept] - Hab.T @ _cho_solve(L, g[dropped])
    info = 0.5 * (info + info.T)
    covariance_kept = np.linalg.inv(info)
    point = np.concatenate([old.nodes[drop], old.c])
    mean = point.copy()
    at = kept - _NX * drop  # positions in (X_drop, c)
    mean[at] -= covariance_kept @ gm
    covariance = np.zeros((_NX + nc, _NX + nc))
    covariance[np.ix_(at, at)] = 0.5 * (covariance_kept + covariance_kept.T)
    return mean, covariance


def _cho_solve(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``L L' x = b`` for a lower-triangular Cholesky factor L."""
    from scipy.linalg import solve_triangular

    y = solve_triangular(L, b, lower=True, check_finite=False)
    return solve_triangular(L.T, y, lower=False, check_finite=False)


def window_cost(window: Window, nodes: np.ndarray, c: np.ndarray) -> float:
    """The whole cost of the window's problem at (nodes, c)."""
    return window.total(nodes, c, False)[0]


def mathematical_program(window: Window):
    """The window's problem as a Drake ``MathematicalProgram``: the same variables and cost
    (one generic cost over all of them, :func:`window_cost`, with its gradient from the
    Gauss-Newton g); the held components of c fixed by bounds, the parameters boxed.
    Returns ``(prog, nodes_vars, c_vars)``."""
    from pydrake.solvers import MathematicalProgram

    N = window.nodes.shape[0] - 1
    nc = window.c.size
    prog = MathematicalProgram()
    X = prog.NewContinuousVariables(N + 1, _NX, "X")
    C = prog.NewContinuousVariables(nc, "c")
    variables = np.concatenate([X.reshape(-1), C])

    def cost(v):
        v = np.asarray(v)
        if v.dtype == object:  # AutoDiffXd: value and gradient from the kernel
            from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue

            value = ExtractValue(v).reshape(-1)
            grad = ExtractGradient(v)
            f, _, g = window.total(value[:_NX * (N + 1)].reshape(N + 1, _NX),
                                   value[_NX * (N + 1):], True)
            return AutoDiffXd(f, (2.0 * g) @ grad)
        return window.total(v[:_NX * (N + 1)].reshape(N + 1, _NX), v[_NX * (N + 1):],
                            False)[0]

    prog.AddCost(cost, variables)
    held = np.diag(window.prior_covariance)[_NX:] <= 0.0
    for i in range(nc):
        if held[i]:
            prog.AddBoundingBoxConstraint(window.c[i], window.c[i], C[i])
    for i, (lo, hi) in enumerate(window.bounds):
        prog.AddBoundingBoxConstraint(lo, hi, C[_ND + i])
    prog.SetInitialGuess(X, window.nodes)
    prog.SetInitialGuess(C, window.c)
    return prog, X, C
