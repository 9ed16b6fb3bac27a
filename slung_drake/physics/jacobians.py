"""The NMPC's prediction model ``x_dot = f(x, u)`` and its batched first derivatives.

The model is :class:`slung_drake.physics.dynamics.PredictionModel` (docs/model.md#prediction-model):
inertial frame z down, SI units, state ``(x, y, z, vx, vy, vz, phi, theta, r, s, r_dot, s_dot)``
(:class:`slung_drake.layouts.PredictionState`), input ``(phi_dot, theta_dot, T)``
(:class:`slung_drake.layouts.Input`) with T < 0 lifting. :func:`prediction_rates` evaluates f
for many samples at once in a component-major layout (rows = components, columns = samples);
its equations mirror ``PredictionModel.rhs_components`` / ``cable_coupling``, one compiled
(numba) loop over the samples, and use only complex-analytic operations (cos, sin and sqrt
of a complex argument taken to first order in its imaginary part, which is exact to rounding
for the step used here), so that derivatives come from the complex step: for a real
point z and a tiny real step t, ``f(z + i t e_j) = f(z) + i t df/dz_j + O(t^2)``, so
``Im f / t`` is ``df/dz_j`` to rounding (no cancellation, unlike finite differences) and
``Re f`` is f itself. f does not depend on the position and only its position rows depend on
the velocity, so only the nine columns of :data:`SEEDED_COLUMNS` are seeded
(:func:`seeded` / :func:`unseed`): one call evaluates f and the Jacobian of K samples as one
batch of 9 K complex samples (the NMPC's integrators seed whole RK4 steps the same way).
The tests check values against ``derivatives_batch`` and Jacobians against Drake's AutoDiffXd.

An optional constant disturbance ``d = (f_q, f_l)`` [N] in I (forces on quad and load,
:data:`slung_drake.physics.dynamics.DISTURBANCE_NAMES`) enters through one substitution, derived in
docs/estimation.md#the-disturbance-in-the-prediction-model: the undisturbed equations with the
thrust force F replaced by ``G = F + f_q - (M / m) f_l``, plus ``f_l / m`` on the quad's
acceleration. Derivatives with respect to d (for the state estimator) come from the same
complex step, the forces seeded beside the states (:mod:`slung_drake.estimation.kalman`).

One regularisation, for the NMPC only: ``zeta = sqrt(l^2 - r^2 - s^2)`` is floored at
``ZETA_FLOOR * l``. The model is singular where the load reaches the quad's horizontal plane,
and a prediction from a fast-swinging measured state (or an RK4 stage of one) can cross it;
without the floor that is NaN and the solve fails exactly when the controller is needed most.
Where the floor is active (load within ~3 degrees of the horizontal plane, far outside the
sphere-surface constraint the plans must satisfy) zeta is held constant and its gradient is
zero; everywhere else the model is exact.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.extending import overload

from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, Input, PredictionState
from slung_drake.physics.dynamics import NUM_DISTURBANCES, PredictionModel

__all__ = ["model_jacobians", "prediction_rates", "rk4_steps", "compile_kernels",
           "kernel_constants",
           "KERNEL_SIGNATURES", "seeded", "unseed",
           "state_input_jacobians",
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


# Layout indices as plain ints: the compiled kernels read them as constants.
_X, _Y, _Z = (int(i) for i in (_IX.X, _IX.Y, _IX.Z))
_VX, _VY, _VZ = (int(i) for i in (_IX.VX, _IX.VY, _IX.VZ))
_PHI, _THETA = int(_IX.PHI), int(_IX.THETA)
_R, _S, _RD, _SD = int(_IX.R), int(_IX.S), int(_IX.R_DOT), int(_IX.S_DOT)
_PHI_DOT, _THETA_DOT, _THRUST = int(Input.PHI_DOT), int(Input.THETA_DOT), int(Input.THRUST)


# Targets of the overloads below, which the kernels call; from Python they are numpy's own.
def _seed_cos(z):
    return np.cos(z)


def _seed_sin(z):
    return np.sin(z)


def _seed_sqrt(z):
    return np.sqrt(z)


@overload(_seed_cos)
def _seed_cos_impl(z):
    """cos of a real number, or of a complex-step seed ``a + i b`` to first order in b:
    ``cos a - i b sin a`` (exact to rounding for steps like :data:`COMPLEX_STEP`, where
    cosh b = 1 and sinh b = b; the full complex cosine costs 3x as much)."""
    if isinstance(z, types.Complex):
        return lambda z: complex(math.cos(z.real), -math.sin(z.real) * z.imag)
    return lambda z: math.cos(z)


@overload(_seed_sin)
def _seed_sin_impl(z):
    """sin, as :func:`_seed_cos_impl`: ``sin a + i b cos a``."""
    if isinstance(z, types.Complex):
        return lambda z: complex(math.sin(z.real), math.cos(z.real) * z.imag)
    return lambda z: math.sin(z)


@overload(_seed_sqrt)
def _seed_sqrt_impl(z):
    """sqrt of a positive real or of a seed with positive real part: ``sqrt a + i b / (2
    sqrt a)``."""
    if isinstance(z, types.Complex):
        def seed_sqrt(z):
            q = math.sqrt(z.real)
            return complex(q, 0.5 * z.imag / q)
        return seed_sqrt
    return lambda z: math.sqrt(z)


@njit(cache=True, error_model="numpy")
def _column_rates(x, u, d, M, m, l, g, floor_sq, out):
    """f at one sample: state x (12,), input u (3,), disturbance forces d (6,) -> out (12,).
    The equations of the module docstring, one sample at a time."""
    r, s, rd, sd = x[_R], x[_S], x[_RD], x[_SD]
    # Thrust acceleration a = F / M = (T / M) (cphi sth, -sphi, cphi cth); with a disturbance
    # it stands for G / M, G = F + f_q - (M / m) f_l (module docstring).
    T_M = u[_THRUST] * (1.0 / M)
    tc = T_M * _seed_cos(x[_PHI])
    ax = tc * _seed_sin(x[_THETA]) + (d[0] / M - d[3] / m)
    ay = -T_M * _seed_sin(x[_PHI]) + (d[1] / M - d[4] / m)
    az = tc * _seed_cos(x[_THETA]) + (d[2] / M - d[5] / m)
    # zeta = sqrt(l^2 - r^2 - s^2), floored (its gradient is then zero).
    zeta_sq = l * l - (r * r + s * s)
    if zeta_sq.real <= floor_sq:
        zeta_sq = zeta_sq * 0.0 + floor_sq
    zeta = _seed_sqrt(zeta_sq)
    num = r * rd + s * sd
    v2 = rd * rd + sd * sd + num * num / zeta_sq          # |rho_dot|^2
    # Tension t = m (M v2 - rho.F) / ((M + m) l); the quad gets pull rho, pull = t / (M l),
    # and rho_ddot = -a - w rho with w = (v2 - rho.F / M) / l^2.
    dd = v2 - (r * ax + s * ay + zeta * az)
    pull = (m / ((M + m) * l * l)) * dd
    w = (1.0 / (l * l)) * dd
    out[_X], out[_Y], out[_Z] = x[_VX], x[_VY], x[_VZ]
    out[_VX] = ax + pull * r + d[3] / m
    out[_VY] = ay + pull * s + d[4] / m
    out[_VZ] = az + pull * zeta + g + d[5] / m
    out[_PHI], out[_THETA] = u[_PHI_DOT], u[_THETA_DOT]
    out[_R], out[_S] = rd, sd
    out[_RD] = -(ax + w * r)
    out[_SD] = -(ay + w * s)


@njit(cache=True, error_model="numpy")
def _rates_kernel(X, U, D, M, m, l, g, floor_sq):
    """f at every column of X (12, K), U (3, K), D (6, 1 or K) [component-major]."""
    out = np.empty_like(X)
    x, u, d, f = (np.empty(X.shape[0], X.dtype), np.empty(U.shape[0], X.dtype),
                  np.empty(D.shape[0], X.dtype), np.empty(X.shape[0], X.dtype))
    for c in range(X.shape[1]):
        x[:], u[:], d[:] = X[:, c], U[:, c], D[:, c if D.shape[1] > 1 else 0]
        _column_rates(x, u, d, M, m, l, g, floor_sq, f)
        out[:, c] = f
    return out


@njit(cache=True, error_model="numpy")
def _rk4_column(x, u, d, h, substeps, M, m, l, g, floor_sq, k1, k2, k3, k4, t):
    """``substeps`` RK4 steps of h [s] of one sample, x (12,) overwritten by the end state;
    ``k1 .. k4, t`` (12,) are scratch."""
    for _ in range(substeps):
        _column_rates(x, u, d, M, m, l, g, floor_sq, k1)
        t[:] = x + (0.5 * h) * k1
        _column_rates(t, u, d, M, m, l, g, floor_sq, k2)
        t[:] = x + (0.5 * h) * k2
        _column_rates(t, u, d, M, m, l, g, floor_sq, k3)
        t[:] = x + h * k3
        _column_rates(t, u, d, M, m, l, g, floor_sq, k4)
        x[:] = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@njit(cache=True, error_model="numpy")
def _rk4_scratch(X, U, D):
    """One sample's state, stage and RK4 scratch arrays (12,) and its input and forces, of
    X's dtype, for the RK4 kernels."""
    n = X.shape[0]
    return (np.empty(n, X.dtype), np.empty(n, X.dtype), np.empty(n, X.dtype),
            np.empty(n, X.dtype), np.empty(n, X.dtype), np.empty(n, X.dtype),
            np.empty(U.shape[0], X.dtype), np.empty(D.shape[0], X.dtype))


@njit(cache=True, error_model="numpy")
def _rk4_kernel(X, U, D, h, substeps, M, m, l, g, floor_sq):
    """``substeps`` RK4 steps of h [s] from every column of X (12, K) under U (3, K) and the
    forces D (6, 1 or K): the end states (12, K)."""
    out = np.empty_like(X)
    x, t, k1, k2, k3, k4, u, d = _rk4_scratch(X, U, D)
    for c in range(X.shape[1]):
        x[:], u[:], d[:] = X[:, c], U[:, c], D[:, c if D.shape[1] > 1 else 0]
        _rk4_column(x, u, d, h, substeps, M, m, l, g, floor_sq, k1, k2, k3, k4, t)
        out[:, c] = x
    return out


@njit(cache=True, error_model="numpy")
def _rk4_load_kernel(X, U, D, ms, ls, h, substeps, M, g):
    """:func:`_rk4_kernel` with a load mass ``ms[c]`` and cable length ``ls[c]`` per column
    (complex-step seeds too: the estimator's derivatives with respect to the load
    parameters), the zeta floor :data:`ZETA_FLOOR` of each column's cable."""
    out = np.empty_like(X)
    x, t, k1, k2, k3, k4, u, d = _rk4_scratch(X, U, D)
    for c in range(X.shape[1]):
        x[:], u[:], d[:] = X[:, c], U[:, c], D[:, c if D.shape[1] > 1 else 0]
        floor_sq = (ZETA_FLOOR * ls[c].real) ** 2
        _rk4_column(x, u, d, h, substeps, M, ms[c], ls[c], g, floor_sq, k1, k2, k3, k4, t)
        out[:, c] = x
    return out


@njit(cache=True, error_model="numpy")
def _rates_load_kernel(X, U, D, ms, ls, M, g):
    """:func:`_rates_kernel` with a load mass and cable length per column (as
    :func:`_rk4_load_kernel`)."""
    out = np.empty_like(X)
    x, u, d, f = (np.empty(X.shape[0], X.dtype), np.empty(U.shape[0], X.dtype),
                  np.empty(D.shape[0], X.dtype), np.empty(X.shape[0], X.dtype))
    for c in range(X.shape[1]):
        x[:], u[:], d[:] = X[:, c], U[:, c], D[:, c if D.shape[1] > 1 else 0]
        _column_rates(x, u, d, M, ms[c], ls[c], g, (ZETA_FLOOR * ls[c].real) ** 2, f)
        out[:, c] = f
    return out


def _signatures(*scalars: types.Type) -> list[tuple[types.Type, ...]]:
    """A kernel's argument types for real and for complex-step arrays: three C-contiguous
    (rows, columns) arrays of one dtype, then ``scalars``."""
    return [(array,) * 3 + scalars for array in (types.float64[:, ::1], types.complex128[:, ::1])]


_CONSTANTS = (types.float64,) * 5  # M, m, l, g, floor_sq
#: Every specialisation the kernels are called with (:func:`_kernel_arguments` casts to them).
KERNEL_SIGNATURES = {
    _rates_kernel: _signatures(*_CONSTANTS),
    _rk4_kernel: _signatures(types.float64, types.int64, *_CONSTANTS),
}


def compile_kernels() -> None:
    """Compile the kernels for :data:`KERNEL_SIGNATURES` now (or load them from numba's disk
    cache; a no-op once done in this process). Integrators call it when they are built, so
    that no NMPC solve, whose wall time counts against its budget, pays for a compile
    (seconds per specialisation on a cold cache)."""
    for kernel, signatures in KERNEL_SIGNATURES.items():
        for signature in signatures:
            kernel.compile(signature)


def _kernel_arguments(model: PredictionModel, X: np.ndarray, U: np.ndarray,
                      disturbance: np.ndarray | None) -> tuple:
    """X, U, D as contiguous arrays of one dtype (float or complex: one compiled kernel
    each, :data:`KERNEL_SIGNATURES`) and the model's constants, for the kernels above."""
    D = np.zeros((NUM_DISTURBANCES, 1)) if disturbance is None else np.asarray(disturbance)
    D = D.reshape(NUM_DISTURBANCES, -1)
    dtype = np.result_type(X, U, D)
    cast = (np.ascontiguousarray(a, dtype=dtype) for a in (X, U, D))
    return (*cast, *kernel_constants(model))


def kernel_constants(model: PredictionModel) -> tuple[float, float, float, float, float]:
    """The model's constants as the kernels take them: ``M, m`` [kg], ``l`` [m], ``g``
    [m/s^2] and the squared zeta floor ``(ZETA_FLOOR l)^2`` [m^2]."""
    return (model.quad_mass, model.load_mass, model.cable_length, model.gravity,
            (ZETA_FLOOR * model.cable_length) ** 2)


def prediction_rates(model: PredictionModel, X: np.ndarray, U: np.ndarray,
                     disturbance: np.ndarray | None = None) -> np.ndarray:
    """f at the columns of X (12, K) and U (3, K), real or complex-step seeds: x_dot (12, K)
    in SI units, under the constant disturbance forces ``disturbance`` [N] in I: (6,) for
    every column, (6, K) one per column, or None.

    Component-major, one compiled loop over the columns (:func:`_column_rates`, numba): a
    complex argument is a complex-step seed, its imaginary part taken to first order.
    """
    X_, U_, D, *constants = _kernel_arguments(model, X, U, disturbance)
    return _rates_kernel(X_, U_, D, *constants)


def rk4_steps(model: PredictionModel, X: np.ndarray, U: np.ndarray, h: float, substeps: int,
              disturbance: np.ndarray | None = None) -> np.ndarray:
    """``substeps`` classical RK4 steps of ``h`` [s] of :func:`prediction_rates` from the
    columns of X (12, K) under U (3, K) held constant (and the forces as there): the end
    states (12, K), real or complex-step seeds, in one compiled loop."""
    X_, U_, D, *constants = _kernel_arguments(model, X, U, disturbance)
    return _rk4_kernel(X_, U_, D, float(h), int(substeps), *constants)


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
