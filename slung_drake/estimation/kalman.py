"""The extended Kalman filter's arithmetic as compiled kernels (numba), for
:class:`slung_drake.systems.estimator.SlungLoadEstimator` (docs/estimation.md).

The filter's augmented state is ``z = (x, d[, p])`` (18, or 19-20 with ``p`` the identified
load mass and/or cable length, :func:`_seeded_load`): the prediction model's 12-state
(:class:`~slung_drake.layouts.PredictionState`: inertial frame z down, SI units) and the
disturbance forces ``d = (f_q, f_l)`` [N] in I
(:data:`slung_drake.physics.dynamics.DISTURBANCE_NAMES`).
One call per filter update, :func:`filter_update`: the channels new since the last update
stacked into one correction linearised at the prior, then one propagation. Its parts, each a
kernel of its own (and tested on its own):

* :func:`propagate`: mean and covariance one RK4 step ahead (``x_next = F(x, u, d)``,
  ``d_next = d``), ``P_next = Phi P Phi' + diag(q_dt)`` with ``Phi = dz_next / dz`` from the
  complex step through the step itself (all 18 directions seeded beside the real point: exact
  for the scheme to rounding), symmetrised;
* :func:`accelerometer`: the accelerometer's body x and y [m/s^2] at yaw 0 predicted from z
  under u, ``R(phi, theta, 0)' (p_ddot - g e3)`` (what
  :func:`slung_drake.physics.frames.specific_force` gives for ``M p_ddot``), and its
  Jacobian (2, 18), by the same complex step through the model;
* :func:`cable_encoder`: the cable's body-frame angles at yaw 0 predicted from z and their
  Jacobian, by the complex step in the four states they depend on;
* :func:`joseph_update`: one Joseph-form correction with independent measurement noises
  (innovation covariance by Cholesky: it is symmetric positive definite).

The model and the RK4 step are the NMPC's compiled ones (:mod:`slung_drake.physics.jacobians`), so
the filter and the controller predict with the same code. Every argument is a C-contiguous
float64 array, a bool array, a bool or a float; :func:`compile_kernels` compiles exactly those
specialisations.
The products are loops (:mod:`slung_drake.loop_linalg`).
"""

from __future__ import annotations

import numpy as np
from numba import njit, types

from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, PredictionState
from slung_drake.loop_linalg import product
from slung_drake.physics.dynamics import NUM_DISTURBANCES, PredictionModel, load_depth
from slung_drake.physics.frames import euler_rates_kernel, to_body
from slung_drake.physics.jacobians import (
    COMPLEX_STEP,
    _rates_kernel,
    _rates_load_kernel,
    _rk4_kernel,
    _rk4_load_kernel,
    kernel_constants,
)
from slung_drake.physics.rotor_drag import NO_ROTOR_DRAG, add_rotor_drag

__all__ = ["propagate", "accelerometer", "cable_encoder", "joseph_update", "filter_update",
           "compile_kernels", "filter_constants", "KERNEL_SIGNATURES", "NUM_ESTIMATED",
           "MEASURED_LAYOUT", "NUM_MEASURED", "NO_LOAD_PARAMETERS", "LOAD_PARAMETER_KINDS"]

_NX, _ND = NUM_PREDICTION_STATES, NUM_DISTURBANCES
NUM_ESTIMATED = _NX + _ND  #: the augmented state (x, d), before any identified load parameter
#: The code of each identifiable load parameter in a kernel's ``kinds`` (:func:`_seeded_load`).
LOAD_PARAMETER_KINDS = {"load_mass": 0, "cable_length": 1}
#: ``kinds`` of a filter that identifies no load parameter.
NO_LOAD_PARAMETERS = np.zeros(0, dtype=np.int64)
_PHI, _THETA = int(PredictionState.PHI), int(PredictionState.THETA)
_R, _S = int(PredictionState.R), int(PredictionState.S)
_VX, _VY, _VZ = (int(i) for i in (PredictionState.VX, PredictionState.VY, PredictionState.VZ))


@njit(cache=True, error_model="numpy")
def _seeded(z, u):
    """Complex-step seeds of the point (z, u): states (12, 19), inputs (3, 19) and forces
    (6, 19), column 0 the real point, column ``1 + j`` the point stepped in ``z_j``."""
    n = z.size + 1
    X = np.empty((_NX, n), np.complex128)
    U = np.empty((NUM_INPUTS, n), np.complex128)
    D = np.empty((_ND, n), np.complex128)
    for c in range(n):
        for i in range(_NX):
            X[i, c] = z[i]
        for i in range(NUM_INPUTS):
            U[i, c] = u[i]
        for i in range(_ND):
            D[i, c] = z[_NX + i]
    for j in range(z.size):
        if j < _NX:
            X[j, j + 1] += 1j * COMPLEX_STEP
        elif j < _NX + _ND:
            D[j - _NX, j + 1] += 1j * COMPLEX_STEP
    return X, U, D


@njit(cache=True, error_model="numpy")
def _seeded_load(z, kinds, m, l):
    """The load mass and cable length of every seed column of :func:`_seeded` (n + 1,)
    complex: the constants ``m, l``, or, for each identified parameter (``kinds[i]`` 0: the
    mass, 1: the cable length, at ``z[18 + i]``), its estimate, stepped in its own column."""
    n = z.size
    ms = np.full(n + 1, m + 0j)
    ls = np.full(n + 1, l + 0j)
    for i in range(kinds.size):
        j = _NX + _ND + i
        target = ms if kinds[i] == 0 else ls
        for c in range(n + 1):
            target[c] = z[j]
        target[j + 1] += 1j * COMPLEX_STEP
    return ms, ls


@njit(cache=True, error_model="numpy")
def _sandwich(A, P):
    """``A P A'`` for square A and P (loops, as :mod:`slung_drake.loop_linalg`)."""
    n = P.shape[0]
    AP = product(A, P)
    out = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            total = 0.0
            for k in range(n):
                total += AP[i, k] * A[j, k]
            out[i, j] = total
    return out


@njit(cache=True, error_model="numpy")
def propagate(z, P, u, q_dt, h, kinds, M, m, l, g, floor_sq, drag):
    """Mean z (n,) and covariance P (n, n) one RK4 step of h [s] ahead under the input u
    (3,) held constant, the disturbance z[12:18] and the identified load parameters z[18:]
    (``kinds``: :func:`_seeded_load`; random walks: their means are kept), with the
    process-noise variances ``q_dt`` (n,) added: ``(z_next, P_next)``. ``M, m, l, g,
    floor_sq``: :func:`slung_drake.physics.jacobians.kernel_constants`; ``drag`` the rotor
    drag's gains (:func:`slung_drake.physics.rotor_drag.rotor_drag_gains`, zeros: none),
    evaluated at the step's start and held over it."""
    X, U, D = _seeded(z, u)
    D = add_rotor_drag(X, U, D, drag)
    # one step; a typed int, not the literal 1, which would compile another _rk4_kernel
    if kinds.size == 0:
        Y = _rk4_kernel(X, U, D, h, np.int64(1), M, m, l, g, floor_sq)
    else:
        ms, ls = _seeded_load(z, kinds, m, l)
        Y = _rk4_load_kernel(X, U, D, ms, ls, h, np.int64(1), M, g)
    n = z.size
    z_next = z.copy()
    Phi = np.eye(n)
    for i in range(_NX):
        z_next[i] = Y[i, 0].real
        for j in range(n):
            Phi[i, j] = Y[i, j + 1].imag / COMPLEX_STEP
    P_next = _sandwich(Phi, P)
    for i in range(n):
        P_next[i, i] += q_dt[i]
        for j in range(i):
            mean = 0.5 * (P_next[i, j] + P_next[j, i])
            P_next[i, j] = mean
            P_next[j, i] = mean
    return z_next, P_next


@njit(cache=True, error_model="numpy")
def accelerometer(z, u, kinds, M, m, l, g, floor_sq, drag):
    """The accelerometer's body x and y [m/s^2] predicted from z (n,) under u (3,) at yaw 0,
    and its Jacobian (2, n): ``(value, H)``. ``kinds`` and constants as :func:`propagate`'s."""
    X, U, D = _seeded(z, u)
    D = add_rotor_drag(X, U, D, drag)
    if kinds.size == 0:
        F = _rates_kernel(X, U, D, M, m, l, g, floor_sq)
    else:
        ms, ls = _seeded_load(z, kinds, m, l)
        F = _rates_load_kernel(X, U, D, ms, ls, M, g)
    n = z.size
    value = np.empty(2)
    H = np.empty((2, n))
    for c in range(n + 1):
        # R(phi, theta, 0)' a with a = p_ddot - g e3
        phi = X[_PHI, c]
        body = to_body((phi, X[_THETA, c], 0.0 * phi), (F[_VX, c], F[_VY, c], F[_VZ, c] - g))
        if c == 0:
            value[0], value[1] = body[0].real, body[1].real
        else:
            H[0, c - 1] = body[0].imag / COMPLEX_STEP
            H[1, c - 1] = body[1].imag / COMPLEX_STEP
    return value, H


@njit(cache=True, error_model="numpy")
def cable_encoder(z, l, l_at):
    """The cable's body-frame angles (alpha, beta) [rad] at yaw 0 predicted from z (n,)
    (:func:`slung_drake.systems.sensors.cable_angles` of ``rho = (r, s, zeta)``), and their
    Jacobian (2, n), by the complex step in phi, theta, r, s and, when it is identified
    (``l_at`` its index in z, else -1 and the cable is ``l``), the cable length (the angles
    depend on no other state): ``(value, H)``."""
    n = z.size
    value = np.empty(2)
    H = np.zeros((2, n))
    for c in range(5 if l_at < 0 else 6):  # the real point, then one seed per dependency
        phi, theta = z[_PHI] + 0j, z[_THETA] + 0j
        r, s = z[_R] + 0j, z[_S] + 0j
        length = (l if l_at < 0 else z[l_at]) + 0j
        if c == 5:
            length += 1j * COMPLEX_STEP
        elif c == 1:
            phi += 1j * COMPLEX_STEP
        elif c == 2:
            theta += 1j * COMPLEX_STEP
        elif c == 3:
            r += 1j * COMPLEX_STEP
        elif c == 4:
            s += 1j * COMPLEX_STEP
        bx, by, bz = to_body((phi, theta, 0.0 * phi), (r, s, load_depth(r, s, length)))
        alpha, beta = np.arctan(bx / bz), np.arctan(by / bz)
        if c == 0:
            value[0], value[1] = alpha.real, beta.real
        else:
            column = (_PHI, _THETA, _R, _S, l_at)[c - 1]
            H[0, column] = alpha.imag / COMPLEX_STEP
            H[1, column] = beta.imag / COMPLEX_STEP
    return value, H


@njit(cache=True, error_model="numpy")
def joseph_update(z, P, residual, H, variance, held):
    """One Joseph-form correction of z (n,), P (n, n) by the innovation ``residual`` (k,)
    with Jacobian H (k, n) and independent noise variances ``variance`` (k,):
    ``K = P H' S^-1``, ``S = H P H' + diag(variance)``; ``z + K residual`` and
    ``(I - K H) P (I - K H)' + K diag(variance) K'``.

    The components from ``held`` on (``held = n``: none) are *considered*, not estimated
    (Schmidt-Kalman): their rows of K are zero, so they keep their value while their
    covariance with the rest is updated (the Joseph form holds for any gain)."""
    k, n = H.shape
    HP = product(H, P)
    # S = HP H' + diag(variance), factored S = L L' (Cholesky).
    L = np.zeros((k, k))
    for a in range(k):
        for c in range(a + 1):
            total = variance[a] if a == c else 0.0
            for b in range(n):
                total += HP[a, b] * H[c, b]
            for j in range(c):
                total -= L[a, j] * L[c, j]
            L[a, c] = np.sqrt(total) if a == c else total / L[c, c]
    # K' = S^-1 HP (k, n): forward then back substitution, column by column.
    KT = HP.copy()
    for j in range(n):
        for a in range(k):
            total = KT[a, j]
            for c in range(a):
                total -= L[a, c] * KT[c, j]
            KT[a, j] = total / L[a, a]
        for a in range(k - 1, -1, -1):
            total = KT[a, j]
            for c in range(a + 1, k):
                total -= L[c, a] * KT[c, j]
            KT[a, j] = total / L[a, a]
    for j in range(held, n):
        for a in range(k):
            KT[a, j] = 0.0
    z_new = z.copy()
    IKH = np.eye(n)
    for i in range(n):
        for a in range(k):
            z_new[i] += KT[a, i] * residual[a]
            for j in range(n):
                IKH[i, j] -= KT[a, i] * H[a, j]
    P_new = _sandwich(IKH, P)
    for i in range(n):
        for j in range(n):
            total = 0.0
            for a in range(k):
                total += KT[a, i] * variance[a] * KT[a, j]
            P_new[i, j] += total
    return z_new, P_new


#: The fused update's measurement layout: channel -> (start, size) in its ``measured``,
#: ``variance`` vectors; its ``ages`` and ``new`` have one entry per channel in this order.
MEASURED_LAYOUT = {"position": (0, 3), "attitude": (3, 2), "acceleration": (5, 2),
                   "cable": (7, 2)}
NUM_MEASURED = sum(size for _, size in MEASURED_LAYOUT.values())
_STARTS = tuple(start for start, _ in MEASURED_LAYOUT.values())
_SIZES = tuple(size for _, size in MEASURED_LAYOUT.values())
_POSITION, _ATTITUDE, _ACCELERATION, _CABLE = (
    list(MEASURED_LAYOUT).index(c) for c in ("position", "attitude", "acceleration", "cable"))
#: The accelerometer's place in an update's ``new`` and ``ages``.
ACCELERATION_CHANNEL = _ACCELERATION


#: A model-based channel (accelerometer, cable encoder) whose innovation is beyond this many of
#: its predicted sigmas is not used in that update (innovation gating, as PX4's EKF2 does).
#: 10 sigma is never reached by the sensors' own noise (a Gaussian's 1.5e-23); it is by a
#: measurement the filter's taut-cable model cannot explain (the cable slack, the load over
#: the top), which would otherwise drive the estimate away (measured: to 1e69 in load_toss).
GATE_SIGMA = 10.0
#: The variance a gated measurement is given [its units^2]: it then carries no information.
_GATED_VARIANCE = 1e12


@njit(cache=True, error_model="numpy")
def _gate(P, residual, H, var, row):
    """Innovation gating of the two rows from ``row`` of a model-based channel: if either
    innovation exceeds GATE_SIGMA sigmas of ``H P H' + var``, both get a variance that makes
    them uninformative (in place in ``var``)."""
    n = P.shape[0]
    rejected = False
    for i in range(row, row + 2):
        spread = var[i]
        for a in range(n):
            if H[i, a] != 0.0:
                total = 0.0
                for b in range(n):
                    total += P[a, b] * H[i, b]
                spread += H[i, a] * total
        if residual[i] * residual[i] > GATE_SIGMA * GATE_SIGMA * spread:
            rejected = True
    if rejected:
        var[row] = var[row + 1] = _GATED_VARIANCE


@njit(cache=True, error_model="numpy")
def _driving_input(z, command, gyro, use_gyro):
    """The model's input: the commanded thrust, and roll and pitch rates from the gyros' body
    rates (Euler rates at the estimated attitude, yaw 0) once there is a gyro sample
    (``use_gyro``), else the commanded ones."""
    u = command.copy()
    if use_gyro:
        phi_dot, theta_dot, _ = euler_rates_kernel(z[_PHI], z[_THETA], gyro[0], gyro[1], gyro[2])
        u[0], u[1] = phi_dot, theta_dot
    return u


@njit(cache=True, error_model="numpy")
def filter_update(z, P, command, gyro, use_gyro, measured, ages, new, variance, q_dt, h,
                  predict, held, kinds, M, m, l, g, floor_sq, drag):
    """One whole filter update: correct z (n,), P (n, n) with the channels flagged in
    ``new`` (4,), stacked into one :func:`joseph_update` linearised at the prior, then, if
    ``predict``, :func:`propagate` them ``h`` [s] ahead: ``(z, P)``.

    ``measured`` (9,) and ``variance`` (9,) hold each channel's used components and their
    noise variances in :data:`MEASURED_LAYOUT`; ``ages`` (4,) [s] is how much older each
    sample is than the prior. Measurement models (docs/estimation.md): position
    ``p - age v``, roll and pitch ``(phi, theta) - age (phi_dot, theta_dot)``, the
    accelerometer's body x and y (:func:`accelerometer`), the cable encoder's angles
    (:func:`cable_encoder`). ``command`` (3,) is what the vehicle receives, ``gyro`` (3,)
    the latest body rates; the model is driven by :func:`_driving_input`, re-evaluated at
    the corrected attitude for the prediction. ``kinds``: the identified load parameters
    appended to z (:func:`_seeded_load`; empty: none); ``held``: the first component the
    correction leaves unchanged (:func:`joseph_update`; n: none).
    """
    n = z.size
    l_at = -1
    for i in range(kinds.size):
        if kinds[i] == 1:
            l_at = _NX + _ND + i
    u = _driving_input(z, command, gyro, use_gyro)
    rows = 0
    for channel in range(len(_SIZES)):
        if new[channel]:
            rows += _SIZES[channel]
    if rows > 0:
        residual = np.empty(rows)
        H = np.zeros((rows, n))
        var = np.empty(rows)
        row = 0
        for channel in range(len(_SIZES)):
            if not new[channel]:
                continue
            age, start = ages[channel], _STARTS[channel]
            if channel == _POSITION:
                for i in range(3):
                    residual[row + i] = measured[start + i] - (z[i] - age * z[_VX + i])
                    H[row + i, i] = 1.0
                    H[row + i, _VX + i] = -age
                    var[row + i] = variance[start + i]
                row += 3
                continue
            if channel == _ATTITUDE:
                predicted = np.empty(2)
                predicted[0] = z[_PHI] - age * u[0]
                predicted[1] = z[_THETA] - age * u[1]
                H[row, _PHI] = 1.0
                H[row + 1, _THETA] = 1.0
            else:
                if channel == _ACCELERATION:
                    predicted, Hc = accelerometer(z, u, kinds, M, m, l, g, floor_sq, drag)
                else:
                    predicted, Hc = cable_encoder(z, l, l_at)
                H[row:row + 2, :] = Hc
            for i in range(2):
                residual[row + i] = measured[start + i] - predicted[i]
                var[row + i] = variance[start + i]
            if channel != _ATTITUDE:
                _gate(P, residual, H, var, row)
            row += 2
        z, P = joseph_update(z, P, residual, H, var, held)
    if predict:
        u = _driving_input(z, command, gyro, use_gyro)
        z, P = propagate(z, P, u, q_dt, h, kinds, M, m, l, g, floor_sq, drag)
    return z, P


_VECTOR, _MATRIX, _FLOAT = types.float64[::1], types.float64[:, ::1], types.float64
_KINDS = types.int64[::1]
_CONSTANTS = (*(_FLOAT,) * 5, _VECTOR)  # M, m, l, g, floor_sq, the rotor drag's gains
#: Every specialisation the kernels are called with (the estimator passes exactly these).
KERNEL_SIGNATURES = {
    propagate: [(_VECTOR, _MATRIX, _VECTOR, _VECTOR, _FLOAT, _KINDS, *_CONSTANTS)],
    accelerometer: [(_VECTOR, _VECTOR, _KINDS, *_CONSTANTS)],
    joseph_update: [(_VECTOR, _MATRIX, _VECTOR, _MATRIX, _VECTOR, types.int64)],
    cable_encoder: [(_VECTOR, _FLOAT, types.int64)],
    filter_update: [(_VECTOR, _MATRIX, _VECTOR, _VECTOR, types.boolean, _VECTOR, _VECTOR,
                     types.boolean[::1], _VECTOR, _VECTOR, _FLOAT, types.boolean, types.int64,
                     _KINDS,
                     *_CONSTANTS)],
}


def filter_constants(model: PredictionModel, drag: np.ndarray = NO_ROTOR_DRAG) -> tuple:
    """The constants every kernel here takes after its own arguments: the model's
    (:func:`slung_drake.physics.jacobians.kernel_constants`) and the rotor drag's gains
    ``drag`` (:func:`slung_drake.physics.rotor_drag.rotor_drag_gains`; zeros: none)."""
    return (*kernel_constants(model), np.ascontiguousarray(drag, dtype=float))


def compile_kernels() -> None:
    """Compile the kernels for :data:`KERNEL_SIGNATURES` now (or load them from numba's disk
    cache; a no-op once done in this process): the estimator calls it when it is built, so
    no filter update pays for a compile."""
    for kernel, signatures in KERNEL_SIGNATURES.items():
        for signature in signatures:
            kernel.compile(signature)
