"""Rotor drag: the first-order blade-flapping force on the quad, for the estimator's model
(docs/estimation.md#rotor-drag-in-the-estimators-model).

The prediction model (:class:`slung_drake.physics.dynamics.PredictionModel`) puts the
thrust along the body's -z axis. The detailed plant's rotors flap
(:mod:`slung_drake.physics.rotor`, docs/model.md#rotor-thrust-and-blade-flapping): a rotor
moving through the air, or a rotating body, tilts its disc and with it the thrust. To first
order in the advance ratio and the flapping angles, with the four rotors at equal speed
``w = sqrt(T / (4 b))`` (hover: collective thrust ``T`` [N], thrust constant ``b``), the hub
of rotor i moving at ``V_r = v_air + omega x D_i`` in the body frame A, the flapping law
gives ``a1s = beta_gain V_r,x / (w r) - (16 / gamma) q / w`` and
``b1s = -beta_gain V_r,y / (w r) - (16 / gamma) p / w``; the thrust's body x and y are
``-T_i a1s`` and ``T_i b1s``. Summed over the rotors (their ``-r d`` arm terms cancel in
pairs, the rotor plane's height ``h`` does not) and with ``T / w = sqrt(4 b T)``:

    F_x = -sqrt(4 b T) (beta_gain / r (v_x + q h) - (16 / gamma) q)
    F_y = -sqrt(4 b T) (beta_gain / r (v_y - p h) + (16 / gamma) p)

in A [N] (z down; ``v`` the body-frame air velocity [m/s], ``p, q`` the body roll and pitch
rates [rad/s], ``beta_gain = 8/3 theta0 + 2 theta1``). It opposes the air velocity: a drag
linear in speed whose gain grows with the square root of the thrust, which is why multirotor
estimators (PX4's EKF2 "rotor drag" fusion among them) model it to read the accelerometer's
body x and y. Terms of second order (the climb ratio's ``2 lambda_c mu``, the
``1 - mu^2 / 2`` denominator, the thrust lost to the tilt) are dropped; so is the still air
(wind is a constant force the estimator's disturbance takes up).

:func:`add_rotor_drag` adds it, in I, to the quad's disturbance force of every column of a
complex-step seed, so that the estimator's Jacobians carry its derivatives; it is evaluated
at the start of each filter step and held over the step's RK4 stages.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from slung_drake.layouts import PredictionState
from slung_drake.params import EnvironmentParams, VehicleParams
from slung_drake.physics.frames import to_body

__all__ = ["rotor_drag_gains", "add_rotor_drag", "NO_ROTOR_DRAG"]

_PHI, _THETA = int(PredictionState.PHI), int(PredictionState.THETA)
_VX = int(PredictionState.VX)
_THRUST = 2  # slung_drake.layouts.Input.THRUST
#: The gains of a model without rotor drag (:func:`add_rotor_drag` returns D unchanged).
NO_ROTOR_DRAG = np.zeros(3)
NO_ROTOR_DRAG.setflags(write=False)


def rotor_drag_gains(vehicle: VehicleParams, env: EnvironmentParams) -> np.ndarray:
    """``(c_v, c_w, h)``: ``c_v = sqrt(4 b) beta_gain / r`` [sqrt(N) s/m], ``c_w = sqrt(4 b)
    16 / gamma`` [sqrt(N) s] and the rotor plane's height ``h`` [m] (z down) of the module's
    formula, from the vehicle's rotor parameters."""
    root = math.sqrt(4.0 * vehicle.thrust_constant(env))
    beta_gain = (8.0 / 3.0) * vehicle.root_angle + 2.0 * (vehicle.tip_angle - vehicle.root_angle)
    return np.array([root * beta_gain / vehicle.rotor_radius,
                     root * 16.0 / vehicle.lock_number(env), vehicle.rotor_height])


@njit(cache=True, error_model="numpy")
def add_rotor_drag(X, U, D, gains):
    """The forces D (6, 1 or K) with the rotor drag on the quad added at every column of the
    states X (12, K) under the inputs U (3, K) (Euler roll and pitch rates [rad/s], thrust
    [N], negative up): (6, K), of X's dtype (real, or complex-step seeds). ``gains``: from
    :func:`rotor_drag_gains`; all zero returns a copy of D widened to K columns."""
    columns = X.shape[1]
    out = np.empty((D.shape[0], columns), X.dtype)
    cv, cw, h = gains[0], gains[1], gains[2]
    for c in range(columns):
        for i in range(D.shape[0]):
            out[i, c] = D[i, c if D.shape[1] > 1 else 0]
        thrust = -U[_THRUST, c]
        if cv == 0.0 and cw == 0.0 or thrust.real <= 0.0:
            continue
        phi, theta = X[_PHI, c], X[_THETA, c]
        # body rates at yaw rate 0: p = phi_dot, q = cos(phi) theta_dot
        p, q = U[0, c], np.cos(phi) * U[1, c]
        v = to_body((phi, theta, 0.0 * phi), (X[_VX, c], X[_VX + 1, c], X[_VX + 2, c]))
        root = np.sqrt(thrust)
        fx = -root * (cv * (v[0] + q * h) - cw * q)
        fy = -root * (cv * (v[1] - p * h) + cw * p)
        # R(phi, theta, 0) (fx, fy, 0): Rx(phi) first, then Ry(theta)
        cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
        out[0, c] += ct * fx + st * sf * fy
        out[1, c] += cf * fy
        out[2, c] += -st * fx + ct * sf * fy
    return out
