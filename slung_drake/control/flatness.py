"""Differential flatness of the prediction model in the load position (yaw held at 0).

Sreenath, Lee and Kumar (IEEE CDC 2013, section III) show that a quadrotor carrying a point
load on a taut massless cable is differentially flat in the load position ``p_L`` and the
quad's yaw. Written in our frames (docs/model.md: inertial z **down**, gravity ``+g e3``, the
thrust force ``F = T (cos phi sin theta, -sin phi, cos phi cos theta)`` with ``T < 0``
lifting) and for the prediction model (:class:`slung_drake.physics.dynamics.PredictionModel`), the
map from ``p_L`` and its derivatives to the state and input is (docs/controllers.md):

* the load: ``m p_L'' = m g e3 - t q`` with ``q = rho / l`` the unit cable vector from quad
  to load and ``t > 0`` the tension, so ``q = (g e3 - p_L'') / |g e3 - p_L''|`` and
  ``t = m |g e3 - p_L''|`` (needs ``p_L''``; q' needs ``p_L'''`` ...);
* the quad: ``p_Q = p_L - l q`` (``p_Q''`` needs ``p_L^(4)``);
* its thrust: ``M p_Q'' = M g e3 + F + t q``, so ``F = M (p_Q'' - g e3) - t q``,
  ``T = -|F|``, ``phi = asin(F_y / |F|)``, ``theta = atan2(-F_x, -F_z)`` (as
  :meth:`PredictionModel.equilibrium`);
* the commanded rates ``phi'``, ``theta'``: one more derivative, ``p_L^(5)``.

The derivatives are propagated exactly (to round-off) as truncated Taylor series ("jets"):
a jet of order K holds ``f^(k)(t) / k!`` for k = 0..K, and products, quotients, square roots,
asin and atan2 of jets follow the usual recurrences. No finite differences.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slung_drake.control.reference import FLAT_ORDER
from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, Input, PredictionState
from slung_drake.physics.dynamics import PredictionModel

__all__ = ["FlatPoint", "flat_point", "Jet"]


class Jet:
    """A truncated Taylor series ``c_k = f^(k) / k!``, k = 0..order, of one scalar function."""

    __slots__ = ("c",)

    def __init__(self, coefficients: np.ndarray) -> None:
        self.c = np.asarray(coefficients, dtype=float)

    @classmethod
    def of_derivatives(cls, derivatives: np.ndarray) -> Jet:
        """The jet of a function whose derivatives 0..K at the point are ``derivatives``."""
        d = np.asarray(derivatives, dtype=float)
        return cls(d / np.array([math.factorial(k) for k in range(len(d))]))

    @property
    def order(self) -> int:
        return len(self.c) - 1

    def derivative(self, k: int = 0) -> float:
        """``f^(k)`` at the point."""
        return float(self.c[k] * math.factorial(k))

    def truncated(self, order: int) -> Jet:
        return Jet(self.c[:order + 1])

    def diff(self) -> Jet:
        """The jet of ``f'`` (one order less)."""
        return Jet(self.c[1:] * np.arange(1, len(self.c)))

    def integral(self, value: float) -> Jet:
        """The jet of the antiderivative equal to ``value`` at the point (one order more)."""
        return Jet(np.concatenate([[value], self.c / np.arange(1, len(self.c) + 1)]))

    def _pair(self, other: Jet | float) -> tuple[np.ndarray, np.ndarray]:
        if isinstance(other, Jet):
            n = min(len(self.c), len(other.c))
            return self.c[:n], other.c[:n]
        b = np.zeros_like(self.c)
        b[0] = other
        return self.c, b

    def __add__(self, other: Jet | float) -> Jet:
        a, b = self._pair(other)
        return Jet(a + b)

    __radd__ = __add__

    def __neg__(self) -> Jet:
        return Jet(-self.c)

    def __sub__(self, other: Jet | float) -> Jet:
        return self + (-other)

    def __rsub__(self, other: float) -> Jet:
        return (-self) + other

    def __mul__(self, other: Jet | float) -> Jet:
        if not isinstance(other, Jet):
            return Jet(self.c * other)
        a, b = self._pair(other)
        return Jet(np.array([a[:k + 1] @ b[k::-1] for k in range(len(a))]))

    __rmul__ = __mul__

    def __truediv__(self, other: Jet | float) -> Jet:
        if not isinstance(other, Jet):
            return Jet(self.c / other)
        a, b = self._pair(other)
        q = np.zeros_like(a)
        for k in range(len(a)):
            q[k] = (a[k] - b[1:k + 1] @ q[k - 1::-1][:k]) / b[0] if k else a[0] / b[0]
        return Jet(q)

    def sqrt(self) -> Jet:
        a = self.c
        s = np.zeros_like(a)
        s[0] = math.sqrt(a[0])
        for k in range(1, len(a)):
            s[k] = (a[k] - s[1:k] @ s[k - 1:0:-1]) / (2.0 * s[0])
        return Jet(s)

    def asin(self) -> Jet:
        """``asin(f)``: the antiderivative of ``f' / sqrt(1 - f^2)``."""
        root = (1.0 - self * self).sqrt().truncated(self.order - 1)
        return (self.diff() / root).integral(math.asin(self.c[0]))

    @staticmethod
    def atan2(y: Jet, x: Jet) -> Jet:
        """``atan2(y, x)``: the antiderivative of ``(x y' - y x') / (x^2 + y^2)``."""
        n = min(y.order, x.order)
        y, x = y.truncated(n), x.truncated(n)
        rate = (x.truncated(n - 1) * y.diff() - y.truncated(n - 1) * x.diff()) / (
            x * x + y * y).truncated(n - 1)
        return rate.integral(math.atan2(y.c[0], x.c[0]))


def _norm(v: list[Jet]) -> Jet:
    return (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()


@dataclass(frozen=True)
class FlatPoint:
    """What the load's flat output gives at one instant (module docstring)."""

    state: np.ndarray       #: (12,) prediction-model state
    input: np.ndarray       #: (3,) (phi_dot, theta_dot, T) [rad/s, rad/s, N]
    state_rate: np.ndarray  #: (12,) the state's time derivative along the trajectory
    cable: np.ndarray       #: (3, 3) q, q', q'' (unit cable vector quad -> load and rates)
    tension: float          #: t [N]


def flat_point(model: PredictionModel, load: np.ndarray) -> FlatPoint:
    """The state, input and state derivative of ``model`` whose load follows ``load``
    ((6, 3): the load position in I [m] and its derivatives 1..5 [m/s^k]), yaw 0.

    ``state_rate`` is computed from the trajectory alone (the quad's position, velocity,
    attitude and load offset differentiated along it), so ``model.derivatives(state,
    input)`` equals it exactly when the map is right (``tests/test_geometric.py``).
    """
    M, m, l, g = model.quad_mass, model.load_mass, model.cable_length, model.gravity
    load = np.asarray(load, dtype=float)
    if load.shape != (FLAT_ORDER + 1, 3):
        raise ValueError(f"load must be ({FLAT_ORDER + 1}, 3): position and derivatives "
                         f"1..{FLAT_ORDER}; got {load.shape}")
    p_load = [Jet.of_derivatives(load[:, i]) for i in range(3)]
    accel = [p.diff().diff() for p in p_load]                      # order 3
    v = [-accel[0], -accel[1], g - accel[2]]                      # g e3 - p_L''
    n = _norm(v)
    q = [vi / n for vi in v]                                      # order 3
    tension = m * n
    p_quad = [p_load[i].truncated(3) - l * q[i] for i in range(3)]  # order 3
    a_quad = [p.diff().diff() for p in p_quad]                    # order 1
    force = [M * a_quad[i] - (M * g if i == 2 else 0.0) - (tension * q[i]).truncated(1)
             for i in range(3)]
    magnitude = _norm(force)
    phi = (force[1] / magnitude).asin()
    theta = Jet.atan2(-force[0], -force[2])
    P = PredictionState
    x, xdot = np.zeros(NUM_PREDICTION_STATES), np.zeros(NUM_PREDICTION_STATES)
    for i, (pos, vel) in enumerate(((P.X, P.VX), (P.Y, P.VY), (P.Z, P.VZ))):
        x[pos], x[vel] = p_quad[i].derivative(0), p_quad[i].derivative(1)
        xdot[pos], xdot[vel] = p_quad[i].derivative(1), p_quad[i].derivative(2)
    for i, (off, rate) in enumerate(((P.R, P.R_DOT), (P.S, P.S_DOT))):
        x[off], x[rate] = l * q[i].derivative(0), l * q[i].derivative(1)
        xdot[off], xdot[rate] = l * q[i].derivative(1), l * q[i].derivative(2)
    x[P.PHI], x[P.THETA] = phi.derivative(0), theta.derivative(0)
    xdot[P.PHI], xdot[P.THETA] = phi.derivative(1), theta.derivative(1)
    u = np.zeros(NUM_INPUTS)
    u[Input.PHI_DOT], u[Input.THETA_DOT] = xdot[P.PHI], xdot[P.THETA]
    u[Input.THRUST] = -magnitude.derivative(0)
    cable = np.array([[qi.derivative(k) for qi in q] for k in range(3)])
    return FlatPoint(state=x, input=u, state_rate=xdot, cable=cable,
                     tension=tension.derivative(0))
