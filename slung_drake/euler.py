"""ZYX Euler-angle kinematics as a compiled kernel, shared by the plant and the estimator.

``R = Rz(psi) Ry(theta) Rx(phi)`` maps the body frame A to the inertial frame I
(docs/model.md#frames-units-and-signs); the body rates ``(p, q, r)`` [rad/s] about A's axes
give the Euler-angle rates

    phi_dot   = p + (q sin phi + r cos phi) tan theta
    theta_dot = q cos phi - r sin phi
    psi_dot   = (q sin phi + r cos phi) / cos theta

which are undefined at gimbal lock, ``cos theta = 0``: callers check it first
(:func:`slung_drake.systems.quadrotor.euler_rates`).
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["euler_rates_kernel"]


@njit(cache=True, error_model="numpy")
def euler_rates_kernel(phi, theta, p, q, r):
    """``(phi_dot, theta_dot, psi_dot)`` [rad/s] from the attitude [rad] and the body rates
    ``(p, q, r)`` [rad/s] (module docstring), away from gimbal lock."""
    cos_theta = math.cos(theta)
    sin_phi, cos_phi = math.sin(phi), math.cos(phi)
    yaw_part = q * sin_phi + r * cos_phi
    return (p + yaw_part * math.sin(theta) / cos_theta, q * cos_phi - r * sin_phi,
            yaw_part / cos_theta)
