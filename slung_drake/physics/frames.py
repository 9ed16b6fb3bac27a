"""ZYX Euler angles: the rotation into body axes and the kinematics, for Python and for the
numba kernels alike (the plant, the sensors and the estimator share them).

``R = Rz(psi) Ry(theta) Rx(phi)`` maps the body frame A to the inertial frame I
(docs/model.md#frames-units-and-signs); :func:`to_body` applies ``R'``. The body rates
``(p, q, r)`` [rad/s] about A's axes give the Euler-angle rates

    phi_dot   = p + (q sin phi + r cos phi) tan theta
    theta_dot = q cos phi - r sin phi
    psi_dot   = (q sin phi + r cos phi) / cos theta

which are undefined at gimbal lock, ``cos theta = 0``: callers check it first
(:func:`slung_drake.systems.quadrotor.euler_rates`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numba.extending import register_jitable

__all__ = ["rotation_matrix", "to_body", "from_body", "euler_rates_kernel", "euler_rates_generic",
           "specific_force"]


@njit(cache=True)
def rotation_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """``R = Rz(psi) Ry(theta) Rx(phi)``, body A to inertial I (3, 3)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array([
        [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
        [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
        [-st, sf * ct, cf * ct],
    ])


@register_jitable  # also compiled where a numba kernel calls it
def to_body(euler: Any, vector: Any) -> np.ndarray:
    """``R(phi, theta, psi)' v``: a vector in I along the body axes (3, ...).

    ``R = Rz(psi) Ry(theta) Rx(phi)`` (docs/model.md#frames-units-and-signs), so
    ``R' = Rx(phi)' Ry(theta)' Rz(psi)'``, applied as three plane rotations. Element-wise in
    numpy, so the angles and components may be floats, complex numbers (the estimator's
    complex-step Jacobians) or Drake AutoDiffXd, and arrays of them (one column per sample);
    inside a numba kernel, tuples of real or complex scalars.
    """
    phi, theta, psi = euler
    vx, vy, vz = vector
    cp, sp = np.cos(psi), np.sin(psi)
    x1, y1 = cp * vx + sp * vy, cp * vy - sp * vx            # Rz(psi)'
    ct, st = np.cos(theta), np.sin(theta)
    x2, z2 = ct * x1 - st * vz, st * x1 + ct * vz            # Ry(theta)'
    cf, sf = np.cos(phi), np.sin(phi)
    return np.array([x2, cf * y1 + sf * z2, cf * z2 - sf * y1])  # Rx(phi)'


def from_body(euler: Any, vector: Any) -> np.ndarray:
    """``R(phi, theta, psi) v``: a body-axes vector in I (3, ...), the inverse of
    :func:`to_body` (``R = Rz(psi) Ry(theta) Rx(phi)``: Rx first), any scalar type numpy ufuncs
    accept (float, AutoDiffXd, symbolic Expression, arrays of them)."""
    phi, theta, psi = euler
    vx, vy, vz = vector
    cf, sf = np.cos(phi), np.sin(phi)
    y1, z1 = cf * vy - sf * vz, sf * vy + cf * vz             # Rx(phi)
    ct, st = np.cos(theta), np.sin(theta)
    x2, z2 = ct * vx + st * z1, ct * z1 - st * vx             # Ry(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    return np.array([cp * x2 - sp * y1, sp * x2 + cp * y1, z2])  # Rz(psi)


def euler_rates_generic(phi: Any, theta: Any, p: Any, q: Any, r: Any) -> tuple[Any, Any, Any]:
    """:func:`euler_rates_kernel`'s ``(phi_dot, theta_dot, psi_dot)`` (module docstring) for
    any scalar type numpy ufuncs accept (the team prediction model's AutoDiffXd Jacobians);
    undefined at gimbal lock, which the caller avoids."""
    cos_theta = np.cos(theta)
    sin_phi, cos_phi = np.sin(phi), np.cos(phi)
    yaw_part = q * sin_phi + r * cos_phi
    return (p + yaw_part * np.sin(theta) / cos_theta, q * cos_phi - r * sin_phi,
            yaw_part / cos_theta)


def specific_force(euler: Any, force: Any, mass: float, gravity: float) -> np.ndarray:
    """What an accelerometer at the CoG reads [m/s^2], along the body axes, any scalar type:
    ``R(phi, theta, psi)' (force / mass - g e3)`` for the total force on the vehicle in I [N]
    (gravity included)."""
    acceleration = np.asarray(force) / mass
    acceleration[2] = acceleration[2] - gravity
    return to_body(euler, acceleration)


@njit(cache=True, error_model="numpy")
def euler_rates_kernel(phi, theta, p, q, r):
    """``(phi_dot, theta_dot, psi_dot)`` [rad/s] from the attitude [rad] and the body rates
    ``(p, q, r)`` [rad/s] (module docstring), away from gimbal lock."""
    cos_theta = math.cos(theta)
    sin_phi, cos_phi = math.sin(phi), math.cos(phi)
    yaw_part = q * sin_phi + r * cos_phi
    return (p + yaw_part * math.sin(theta) / cos_theta, q * cos_phi - r * sin_phi,
            yaw_part / cos_theta)
