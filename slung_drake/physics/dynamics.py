"""The coupled quadrotor + slung-load prediction model (paper section 2).

The model, its assumptions and its sources: docs/model.md#prediction-model.

Frames, units and signs
-----------------------
* Inertial frame I: x north/forward, y east/right, **z down**. Altitude is ``-z``; gravity is
  ``+g e3``. Units SI (m, s, kg, N, rad).
* Euler angles yaw-pitch-roll, ``R = Rz(psi) Ry(theta) Rx(phi)`` maps body to inertial. The
  prediction model assumes ``psi = 0`` (a separate loop holds yaw at zero).
* Thrust ``T`` acts along body +z, so a lifting thrust is **negative**; the thrust force in I is
  ``F = T R e3 = T (cos(phi) sin(theta), -sin(phi), cos(phi) cos(theta))``.
* Load offset ``rho = (r, s, zeta)`` from the quad's centre of gravity to the load, expressed in
  I, with ``zeta = +sqrt(l^2 - r^2 - s^2) > 0`` (the load hangs below the quad).

State ``x = (x, y, z, vx, vy, vz, phi, theta, r, s, r_dot, s_dot)`` with (vx, vy, vz) the
quad's inertial velocity (the paper's u, v, w); input ``u = (phi_dot, theta_dot, T)``. The
orders are :mod:`slung_drake.layouts`' ``PredictionState`` and ``Input``.

Disturbance (offset-free control, docs/estimation.md): an optional constant external force
``d = (f_q, f_l)`` [N] in I, ``f_q`` on the quad and ``f_l`` on the load (e.g. wind drag), adds
``f_q / M`` to ``a_q`` and ``f_l / m`` to ``a_l``; its order is :data:`DISTURBANCE_NAMES`.
Without it (``None``) the model is the paper's.

Derivation (Newton with a Lagrange multiplier, equivalent to Euler-Lagrange in x, y, z, r, s)
------------------------------------------------------------------------------------------
Let ``a_q = F_q / M`` be the quad's acceleration from every force except the cable (gravity,
thrust, drag) and ``a_l = F_l / m`` the load's (gravity, drag). With cable tension ``t`` pulling
the quad towards the load and the load towards the quad::

    M p_ddot             = F_q + t rho / l
    m (p_ddot + rho_ddot) = F_l - t rho / l

so ``rho_ddot = a_l - a_q - t rho (M + m) / (M m l)``. The cable is inextensible,
``|rho|^2 = l^2``, hence ``rho . rho_ddot = -|rho_dot|^2`` and::

    t = M m (|rho_dot|^2 + rho . (a_l - a_q)) / ((M + m) l)

For the prediction model (``a_q = g e3 + F/M``, ``a_l = g e3``) this is the closed form of
docs/model.md#equations-of-motion,
``t = m (M |rho_dot|^2 - rho . F) / ((M + m) l)`` and
``rho_ddot = -F/M - (rho / l^2)(|rho_dot|^2 - rho . F / M)``. At hover (rho = l e3,
T = -(M + m) g) the tension is m g and every acceleration vanishes.

The general form (:func:`cable_coupling`) is shared with the detailed simulation's
``SlungLoad`` block, which feeds it the detailed plant's non-cable force and load drag.

Scalar types
------------
:func:`cable_coupling` and :func:`prediction_rhs_components` use only arithmetic and
``numpy`` ufuncs (sin, cos, sqrt), so one implementation serves ``float``, ``AutoDiffXd``,
symbolic ``Expression`` and numpy arrays of many (x, u) pairs at once (the NMPC evaluates a
whole horizon per call through :meth:`PredictionModel.derivatives_batch`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba.extending import register_jitable

from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, Input, PredictionState
from slung_drake.params import EnvironmentParams, LoadParams, VehicleParams

#: Disturbance force order: on the quad (f_qx, f_qy, f_qz), then on the load, in I [N].
DISTURBANCE_NAMES: tuple[str, ...] = ("f_qx", "f_qy", "f_qz", "f_lx", "f_ly", "f_lz")
NUM_DISTURBANCES = len(DISTURBANCE_NAMES)

__all__ = ["PredictionModel", "DISTURBANCE_NAMES", "NUM_DISTURBANCES", "cable_coupling",
           "thrust_direction", "load_depth", "load_offset",
           "load_positions", "rescaled_cable"]


def thrust_direction(phi: Any, theta: Any) -> tuple[Any, Any, Any]:
    """Body z axis in I for yaw 0: ``R e3 = (cos phi sin theta, -sin phi, cos phi cos theta)``."""
    cphi = np.cos(phi)
    return cphi * np.sin(theta), -np.sin(phi), cphi * np.cos(theta)


@register_jitable  # also compiled where a numba kernel calls it
def load_depth(r: Any, s: Any, cable_length: float) -> Any:
    """How far the load hangs below the quad's CoG: ``zeta = +sqrt(l^2 - r^2 - s^2)`` [m].

    The one place ``zeta`` is computed from the horizontal offsets (r, s) [m]: the prediction
    model, the ``SlungLoad`` block, the metrics, the plots and the replay's predicted paths
    all get it here. Any scalar type numpy ufuncs accept (float, arrays, AutoDiffXd,
    symbolic Expression).

    At the edge of the sphere, ``r^2 + s^2 = l^2`` (the load level with the quad), zeta is 0.
    Beyond it no load position exists and the float result is NaN (numpy warns "invalid value
    in sqrt"): an impossible state is never clamped into one that looks real. Callers that can
    meet such a state deal with it themselves: ``SlungLoad`` leaves this chart for the whole
    offset before it gets there, :func:`slung_drake.simulation.record.reference_record` raises a
    ``ParameterError``, and
    :func:`slung_drake.simulation.flight.flight_record` draws a diverged plan's node level with the
    quad.
    """
    return np.sqrt(cable_length**2 - r * r - s * s)


@register_jitable  # also compiled where a numba kernel calls it
def load_offset(r: Any, s: Any, r_dot: Any, s_dot: Any, cable_length: float
                ) -> tuple[tuple[Any, Any, Any], tuple[Any, Any, Any]]:
    """``rho = (r, s, zeta)`` and its rate [m, m/s], zeta from :func:`load_depth`.

    ``zeta_dot = -(r r_dot + s s_dot) / zeta`` divides by zero at the sphere's edge.
    """
    zeta = load_depth(r, s, cable_length)
    zeta_dot = -(r * r_dot + s * s_dot) / zeta
    return (r, s, zeta), (r_dot, s_dot, zeta_dot)


def load_positions(states: np.ndarray, cable_length: float) -> np.ndarray:
    """Load positions in I (K, 3) [m] of K prediction-model states (K, 12).

    The quad position plus ``(r, s, zeta)``; zeta from :func:`load_depth` (NaN beyond the
    sphere). For a reference, an NMPC plan's nodes, or a measured history.
    """
    states = np.asarray(states, dtype=float)
    r, s = states[:, PredictionState.R], states[:, PredictionState.S]
    return states[:, PredictionState.POSITION] + np.column_stack(
        [r, s, load_depth(r, s, cable_length)])


def rescaled_cable(state: np.ndarray, from_length: float, to_length: float) -> np.ndarray:
    """A prediction-model state (12,) whose load offset lies on a cable of ``from_length``
    [m], seen on a cable of ``to_length`` [m]: the cable's direction and angular rate kept,
    so (r, s, r_dot, s_dot) scale by ``to_length / from_length`` (the measured cable angles on
    the believed length, docs/estimation.md#wrong-models). Any offset the first cable holds
    maps inside the second's sphere, so a belief never refuses a measurement."""
    x = np.array(state, dtype=float)
    x[PredictionState.LOAD_OFFSET] *= to_length / from_length
    x[PredictionState.LOAD_RATE] *= to_length / from_length
    return x


@register_jitable  # also compiled where a numba kernel calls it
def cable_coupling(rho: Sequence[Any], rho_dot: Sequence[Any],
                   a_quad: Sequence[Any], a_load: Sequence[Any],
                   quad_mass: float, load_mass: float, cable_length: float
                   ) -> tuple[list[Any], list[Any], Any]:
    """Exact accelerations of a quad and a point load joined by a taut massless cable.

    Args:
        rho, rho_dot: load offset from the quad's CoG and its rate, in I [m, m/s].
        a_quad: the quad's acceleration from every non-cable force, ``F_q / M`` [m/s^2].
        a_load: the load's acceleration from every non-cable force, ``F_l / m`` [m/s^2].
        quad_mass, load_mass: M, m [kg]; cable_length: l [m].

    Returns:
        ``(p_ddot, rho_ddot, tension)``: the quad's acceleration, the offset's acceleration
        (both in I, m/s^2) and the cable tension [N] (positive when taut; the model is only
        valid while it is).
    """
    M, m, l = quad_mass, load_mass, cable_length
    rel = [a_load[i] - a_quad[i] for i in range(3)]
    speed_sq = rho_dot[0] * rho_dot[0] + rho_dot[1] * rho_dot[1] + rho_dot[2] * rho_dot[2]
    rho_dot_rel = rho[0] * rel[0] + rho[1] * rel[1] + rho[2] * rel[2]
    tension = M * m * (speed_sq + rho_dot_rel) / ((M + m) * l)
    pull = tension / l  # cable force on the quad is pull * rho
    p_ddot = [a_quad[i] + pull * rho[i] / M for i in range(3)]
    rho_ddot = [rel[i] - pull * rho[i] * (M + m) / (M * m) for i in range(3)]
    return p_ddot, rho_ddot, tension


@dataclass(frozen=True)
class PredictionModel:
    """The controllers' 12-state model: point-mass quad, rate-commanded attitude, slung load.

    Construct with :meth:`from_params`. All methods accept any scalar type supported by numpy
    ufuncs (float, AutoDiffXd, Expression).
    """

    quad_mass: float
    load_mass: float
    cable_length: float
    gravity: float

    @classmethod
    def from_params(cls, vehicle: VehicleParams, load: LoadParams,
                    env: EnvironmentParams) -> PredictionModel:
        return cls(vehicle.mass, load.mass, load.cable_length, env.gravity)

    # Reference points ----------------------------------------------------------------------
    @property
    def hover_thrust(self) -> float:
        """Collective thrust that holds quad and load at rest: ``-(M + m) g`` [N]."""
        return -(self.quad_mass + self.load_mass) * self.gravity

    def hover_input(self) -> np.ndarray:
        """``u`` at hover: zero rates and the hover thrust."""
        return np.array([0.0, 0.0, self.hover_thrust])

    def pendulum_frequency(self) -> float:
        """Small-swing frequency at hover, ``sqrt((M + m) g / (M l))`` [rad/s]."""
        return float(np.sqrt((self.quad_mass + self.load_mass) * self.gravity
                             / (self.quad_mass * self.cable_length)))

    # Core ----------------------------------------------------------------------------------
    def rhs_components(self, x: Sequence[Any], u: Sequence[Any],
                       disturbance: Sequence[Any] | None = None) -> tuple[list[Any], Any]:
        """State derivative as a list of 12 components, and the cable tension.

        ``x[i]``/``u[j]`` may be scalars or equally shaped arrays (one entry per sample);
        ``disturbance`` (6, :data:`DISTURBANCE_NAMES`) the constant forces [N] on quad and load
        in I, or None for none.
        """
        at = PredictionState  # index constants
        vx, vy, vz = x[at.VX], x[at.VY], x[at.VZ]
        phi, theta = x[at.PHI], x[at.THETA]
        r, s, r_dot, s_dot = x[at.R], x[at.S], x[at.R_DOT], x[at.S_DOT]
        phi_dot, theta_dot, thrust = u[Input.PHI_DOT], u[Input.THETA_DOT], u[Input.THRUST]
        g = self.gravity
        rho, rho_dot = load_offset(r, s, r_dot, s_dot, self.cable_length)
        e = thrust_direction(phi, theta)
        a_quad = [thrust * e[0] / self.quad_mass,
                  thrust * e[1] / self.quad_mass,
                  g + thrust * e[2] / self.quad_mass]
        a_load = [0.0, 0.0, g]
        if disturbance is not None:
            M, m = self.quad_mass, self.load_mass
            a_quad = [a_quad[i] + disturbance[i] / M for i in range(3)]
            a_load = [a_load[i] + disturbance[3 + i] / m for i in range(3)]
        p_ddot, rho_ddot, tension = cable_coupling(
            rho, rho_dot, a_quad, a_load, self.quad_mass, self.load_mass, self.cable_length)
        xdot: list[Any] = [None] * NUM_PREDICTION_STATES
        xdot[at.X], xdot[at.Y], xdot[at.Z] = vx, vy, vz
        xdot[at.VX], xdot[at.VY], xdot[at.VZ] = p_ddot
        xdot[at.PHI], xdot[at.THETA] = phi_dot, theta_dot
        xdot[at.R], xdot[at.S] = r_dot, s_dot
        xdot[at.R_DOT], xdot[at.S_DOT] = rho_ddot[0], rho_ddot[1]
        return xdot, tension

    def derivatives(self, x: Sequence[Any], u: Sequence[Any],
                    disturbance: Sequence[Any] | None = None) -> np.ndarray:
        """``x_dot = f(x, u[, d])`` for one state (12,), input (3,) and optional disturbance
        (6,) [N], any scalar type."""
        xdot, _ = self.rhs_components(x, u, disturbance)
        return np.array(xdot)

    def tension(self, x: Sequence[Any], u: Sequence[Any]) -> Any:
        """Cable tension [N] at (x, u); the model requires it to stay positive."""
        return self.rhs_components(x, u)[1]

    def derivatives_batch(self, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised ``f`` over K pairs: X (K, 12), U (K, 3) -> (X_dot (K, 12), tension (K,))."""
        X = np.asarray(X, dtype=float)
        U = np.asarray(U, dtype=float)
        if (X.ndim != 2 or X.shape[1] != NUM_PREDICTION_STATES
                or U.shape != (X.shape[0], NUM_INPUTS)):
            raise ValueError(f"expected X (K, {NUM_PREDICTION_STATES}) and U (K, {NUM_INPUTS}); "
                             f"got {X.shape} and {U.shape}")
        xdot, tension = self.rhs_components(X.T, U.T)
        return np.stack(np.broadcast_arrays(*xdot), axis=1), np.asarray(tension)

    def equilibrium(self, position: Sequence[float], disturbance: Sequence[float]
                    ) -> tuple[np.ndarray, np.ndarray]:
        """The state and input that hold the quad at rest at ``position`` under a constant
        disturbance ``(f_q, f_l)`` [N] (docs/estimation.md#steady-state-target).

        The load at rest relative to the quad hangs along ``m g e3 + f_l``, so
        ``rho = l (m g e3 + f_l) / |m g e3 + f_l|`` and the tension is ``|m g e3 + f_l|``; the
        quad at rest needs the thrust force ``F = -((M + m) g e3 + f_q + f_l)``, hence
        ``T = -|F|`` (negative lifts), ``phi = asin(F_y / |F|)``,
        ``theta = atan2(-F_x, -F_z)`` for ``F = T (cphi sth, -sphi, cphi cth)``. Returns
        ``(x_s (12,), u_s (3,))``; with zero disturbance they are :meth:`hover_state` and
        :meth:`hover_input`.
        """
        d = list(disturbance)  # any scalar type (the LQR is scalar-convertible)
        M, m, l, g = self.quad_mass, self.load_mass, self.cable_length, self.gravity
        hang = [d[3], d[4], m * g + d[5]]
        if isinstance(hang[2], float) and hang[2] <= 0.0:
            raise ValueError(f"load disturbance {d[3:]} N lifts the load above the quad; no "
                             f"equilibrium with the load below")
        hang_norm = np.sqrt(hang[0] * hang[0] + hang[1] * hang[1] + hang[2] * hang[2])
        force = [-(d[0] + d[3]), -(d[1] + d[4]), -((M + m) * g + d[2] + d[5])]
        magnitude = np.sqrt(force[0] * force[0] + force[1] * force[1] + force[2] * force[2])
        numeric = all(isinstance(v, (int, float, np.number)) for v in d)
        x = np.array(self.hover_state(position), dtype=float if numeric else object)
        x[PredictionState.PHI] = np.arcsin(force[1] / magnitude)
        x[PredictionState.THETA] = np.arctan2(-force[0], -force[2])
        x[PredictionState.R] = l * hang[0] / hang_norm
        x[PredictionState.S] = l * hang[1] / hang_norm
        return x, np.array([0.0 * magnitude, 0.0 * magnitude, -magnitude])

    def hover_state(self, position: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
        """State at rest at ``position`` (in I, z down) with the load straight below."""
        x = np.zeros(NUM_PREDICTION_STATES)
        x[PredictionState.POSITION] = position
        return x
