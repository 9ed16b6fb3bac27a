"""Matrix products as plain loops, for the numba kernels.

Numba compiles ``@`` and ``np.dot`` on arrays through SciPy's BLAS, which only the Riccati QP's
kernels use (:mod:`slung_drake.control.nmpc.riccati_qp`, at sizes where BLAS pays); these
kernels' matrices are small (at most 18 x 18 in the filter, 12 x 12 blocks
in the condensing, 4 x 4 in the mixer), so loops cost microseconds. Each sum runs over the
inner index in ascending order, so every caller gets the same rounding.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["product_into", "product", "apply"]


@njit(cache=True, error_model="numpy")
def product_into(X, Y, out):
    """``out = X Y`` for 2-D arrays (views allowed)."""
    for i in range(X.shape[0]):
        for j in range(Y.shape[1]):
            acc = 0.0
            for k in range(X.shape[1]):
                acc += X[i, k] * Y[k, j]
            out[i, j] = acc


@njit(cache=True, error_model="numpy")
def product(X, Y):
    """``X Y`` for 2-D arrays, a new array."""
    out = np.empty((X.shape[0], Y.shape[1]))
    product_into(X, Y, out)
    return out


@njit(cache=True, error_model="numpy")
def apply(A, x):
    """``A x`` for a 2-D A and a 1-D x, a new array."""
    out = np.empty(A.shape[0])
    for i in range(A.shape[0]):
        acc = 0.0
        for k in range(A.shape[1]):
            acc += A[i, k] * x[k]
        out[i] = acc
    return out
