"""The physics of a team: N vehicles carrying one payload on N hybrid (slack/taut) cables.

Pure functions (numpy and numba kernels, no Drake systems), used by
:class:`slung_drake.systems.payload.Payload`; derivation in
docs/model.md#teams-several-vehicles-one-payload.

Frames, units and signs
-----------------------
Inertial frame I: x forward, y right, **z down**, SI units; gravity is ``+g e3``. The payload's
body frame B has its origin at the payload's centre of mass, z down when level; its attitude is
ZYX roll, pitch, yaw ``(phi, theta, psi)`` with ``R = Rz(psi) Ry(theta) Rx(phi)`` mapping B to I
(as the quad's). Its state is :class:`slung_drake.layouts.PayloadState`: position x, Euler
angles, velocity v in I, angular velocity omega in B. A point payload is the same vector with
the attitude and omega held at 0 and every attachment at the centre.

Cable i joins vehicle i's CoG ``p_i`` to the attachment point ``q_i = x + R a_i`` (``a_i`` in
B). ``d_i = q_i - p_i``, ``n_i = d_i / |d_i|`` (from the vehicle towards the payload). Taut,
``|d_i| = l_i`` and the tension ``t_i >= 0`` pulls the vehicle by ``+t_i n_i`` and the payload
by ``-t_i n_i`` at ``q_i``. The cable's gap function is ``phi_i = |d_i| - l_i`` (<= 0), its
stretch rate ``s_i = n_i . d_i_dot`` (> 0: the ends separate).

The taut tensions solve ``A t = b`` with ``A`` the constraint-space inverse inertia
(symmetric, positive definite since every vehicle has a mass)::

    A_ij = n_i . n_j / m + c_i . J^-1 c_j + delta_ij / M_i,   c_i = a_i x (R' n_i)

and ``b_i`` the gap acceleration without tension, plus the Baumgarte terms; where a tension
would be negative the cables are the LCP ``0 <= t  perp  w = A t - b >= 0`` (``w`` is the gap's
acceleration), solved by Murty's least-index principal pivoting (:func:`solve_lcp`). A snap is
the same LCP on impulses (:func:`snap_impulses`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from slung_drake.params.team import spread_directions
from slung_drake.physics.frames import euler_rates_kernel, rotation_matrix

__all__ = [
    "BAUMGARTE_RATE",
    "SNAP_GRAZING_SPEED",
    "TeamCoupling",
    "TeamSnap",
    "attachment_kinematics",
    "constraint_matrix",
    "solve_lcp",
    "team_coupling",
    "snap_impulses",
    "payload_derivative",
    "rigid_body_derivative",
    "spread_start",
]

#: Baumgarte stabilisation: the gap phi of every taut cable obeys
#: ``phi_ddot + 2 w phi_dot + w^2 phi = 0`` with this w [rad/s] (critically damped): a drift of
#: the holonomic constraint (integration error; the vehicles and the payload are integrated by
#: different blocks, so no one block can project them back) decays in a few 1 / w, while the
#: constrained motion itself is untouched (on the constraint the terms are 0). Measured, a
#: coasting spinning team over 10 s at accuracy 1e-6: max |phi| 3.0e-7 m without, 9.1e-9 m with
#: w = 5 (7.4e-9 m with 10, 3.5e-9 m with 20, but 25 % and 70 % more steps; 5 costs 4 %).
BAUMGARTE_RATE = 5.0
#: A slack cable at its length separating slower than this [m/s] per metre grazes it.
SNAP_GRAZING_SPEED = 1e-9


# Kinematics ----------------------------------------------------------------------------------
def spread_start(position: np.ndarray, rpy: np.ndarray, attachments: np.ndarray,
                 cable_lengths: np.ndarray, spread: float) -> tuple[np.ndarray, np.ndarray]:
    """A team at rest with every cable taut at the spread: the payload's state (12, at
    ``position`` [m] with attitude ``rpy`` [rad], at rest) and the vehicles' positions
    (N, 3) [m] in I. Cable i leaves the attachment ``x + R a_i`` at ``spread`` [rad] from the
    vertical, its vehicle radially outward through the attachment
    (:func:`slung_drake.params.team.spread_directions`: evenly in azimuth where the attachment
    is at the centre)."""
    rotation = rotation_matrix(*rpy)
    attached = np.asarray(position, dtype=float) + attachments @ rotation.T
    outward = spread_directions(attachments, rotation)
    up = np.array([0.0, 0.0, -1.0])
    vehicles = attached + np.asarray(cable_lengths, dtype=float)[:, None] * (
        math.sin(spread) * outward + math.cos(spread) * up)
    payload = np.zeros(12)
    payload[0:3], payload[3:6] = position, rpy
    return payload, vehicles


@njit(cache=True)
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True, error_model="numpy")
def attachment_kinematics(payload, rigid, attachments):
    """The attachment points' positions, velocities and centripetal accelerations in I, each
    (N, 3) [m, m/s, m/s^2], and R (3, 3), of the payload state (12,): ``q = x + R a``,
    ``q_dot = v + R (omega x a)``, ``R (omega x (omega x a))``. A point payload: all at x."""
    n = attachments.shape[0]
    q = np.empty((n, 3))
    q_dot = np.empty((n, 3))
    centripetal = np.zeros((n, 3))
    if rigid:
        R = rotation_matrix(payload[3], payload[4], payload[5])
    else:
        R = np.eye(3)
    omega = payload[9:12]
    wa = np.empty(3)
    wwa = np.empty(3)
    for i in range(n):
        a = attachments[i]
        if rigid:
            _cross(omega, a, wa)
            _cross(omega, wa, wwa)
        for k in range(3):
            if rigid:
                q[i, k] = payload[k] + R[k, 0] * a[0] + R[k, 1] * a[1] + R[k, 2] * a[2]
                q_dot[i, k] = payload[6 + k] + R[k, 0] * wa[0] + R[k, 1] * wa[1] + R[k, 2] * wa[2]
                centripetal[i, k] = R[k, 0] * wwa[0] + R[k, 1] * wwa[1] + R[k, 2] * wwa[2]
            else:
                q[i, k] = payload[k]
                q_dot[i, k] = payload[6 + k]
    return q, q_dot, centripetal, R


@njit(cache=True, error_model="numpy")
def _cable_geometry(payload, rigid, attachments, vehicle_pos, vehicle_vel):
    """Per cable (N,): length |d| [m], direction n (N, 3), stretch rate s [m/s], |d_dot|^2,
    the body-frame lever c = a x R' n (N, 3), the centripetal accelerations (N, 3) and R."""
    q, q_dot, centripetal, R = attachment_kinematics(payload, rigid, attachments)
    n_cables = attachments.shape[0]
    distance = np.empty(n_cables)
    direction = np.empty((n_cables, 3))
    stretch = np.empty(n_cables)
    speed_sq = np.empty(n_cables)
    lever = np.zeros((n_cables, 3))
    nb = np.empty(3)
    c = np.empty(3)
    for i in range(n_cables):
        d0 = q[i, 0] - vehicle_pos[i, 0]
        d1 = q[i, 1] - vehicle_pos[i, 1]
        d2 = q[i, 2] - vehicle_pos[i, 2]
        e0 = q_dot[i, 0] - vehicle_vel[i, 0]
        e1 = q_dot[i, 1] - vehicle_vel[i, 1]
        e2 = q_dot[i, 2] - vehicle_vel[i, 2]
        dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        distance[i] = dist
        direction[i, 0], direction[i, 1], direction[i, 2] = d0 / dist, d1 / dist, d2 / dist
        stretch[i] = (d0 * e0 + d1 * e1 + d2 * e2) / dist
        speed_sq[i] = e0 * e0 + e1 * e1 + e2 * e2
        if rigid:
            for k in range(3):  # R' n
                nb[k] = R[0, k] * direction[i, 0] + R[1, k] * direction[i, 1] + (
                    R[2, k] * direction[i, 2])
            _cross(attachments[i], nb, c)
            lever[i, 0], lever[i, 1], lever[i, 2] = c[0], c[1], c[2]
    return distance, direction, stretch, speed_sq, lever, centripetal, R


@njit(cache=True, error_model="numpy")
def _constraint_matrix(direction, lever, rigid, mass, inertia, vehicle_mass):
    n = direction.shape[0]
    A = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            value = (direction[i, 0] * direction[j, 0] + direction[i, 1] * direction[j, 1]
                     + direction[i, 2] * direction[j, 2]) / mass
            if rigid:
                value += (lever[i, 0] * lever[j, 0] / inertia[0]
                          + lever[i, 1] * lever[j, 1] / inertia[1]
                          + lever[i, 2] * lever[j, 2] / inertia[2])
            if i == j:
                value += 1.0 / vehicle_mass[i]
            A[i, j] = value
            A[j, i] = value
    return A


def constraint_matrix(direction: np.ndarray, lever: np.ndarray, rigid: bool, mass: float,
                      inertia: np.ndarray, vehicle_mass: np.ndarray) -> np.ndarray:
    """The constraint-space inverse inertia A (N, N) [1/kg] (module docstring): the gaps'
    accelerations are ``w = A t - b``. Symmetric positive definite (the vehicles' 1/M_i on the
    diagonal, plus a Gram matrix)."""
    return _constraint_matrix(np.asarray(direction, float), np.asarray(lever, float), rigid,
                              float(mass), np.asarray(inertia, float),
                              np.asarray(vehicle_mass, float))


# The LCP -------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _residual(A, t, b):
    """``A t - b`` (N,) (loops: numba's ``@`` needs scipy's BLAS)."""
    n = b.shape[0]
    w = np.empty(n)
    for i in range(n):
        total = -b[i]
        for j in range(n):
            total += A[i, j] * t[j]
        w[i] = total
    return w


@njit(cache=True, error_model="numpy")
def _solve_subset(A, b, active):
    """``t`` (N,) with ``A_SS t_S = b_S`` on the active set S and 0 elsewhere (Cholesky of the
    SPD principal submatrix)."""
    n = b.shape[0]
    index = np.empty(n, dtype=np.int64)
    k = 0
    for i in range(n):
        if active[i]:
            index[k] = i
            k += 1
    t = np.zeros(n)
    if k == 0:
        return t
    L = np.zeros((k, k))
    for r in range(k):
        for c in range(r + 1):
            total = A[index[r], index[c]]
            for j in range(c):
                total -= L[r, j] * L[c, j]
            if r == c:
                L[r, r] = math.sqrt(total)
            else:
                L[r, c] = total / L[c, c]
    y = np.empty(k)
    for r in range(k):
        total = b[index[r]]
        for j in range(r):
            total -= L[r, j] * y[j]
        y[r] = total / L[r, r]
    for r in range(k - 1, -1, -1):
        total = y[r]
        for j in range(r + 1, k):
            total -= L[j, r] * t[index[j]]
        t[index[r]] = total / L[r, r]
    return t


@njit(cache=True, error_model="numpy")
def _solve_lcp(A, b, candidates):
    """Murty's least-index principal pivoting (see :func:`solve_lcp`): ``(t, w, t_eq,
    pivots)``, t_eq the first iterate (all candidates active: the equality solution)."""
    n = b.shape[0]
    active = candidates.copy()
    scale = 0.0
    for i in range(n):
        if candidates[i]:
            scale = max(scale, abs(b[i]))
    tolerance = 1e-13 * (1.0 + scale)  # round-off of w on the inactive set
    t = _solve_subset(A, b, active)
    t_eq = t.copy()
    w = _residual(A, t, b)
    pivots = 0
    for _ in range(2 ** n + 1):  # Murty: each principal subset at most once
        flip = -1
        for i in range(n):
            if not candidates[i]:
                continue
            if (active[i] and t[i] < 0.0) or (not active[i] and w[i] < -tolerance):
                flip = i
                break
        if flip < 0:
            break
        active[flip] = not active[flip]
        pivots += 1
        t = _solve_subset(A, b, active)
        w = _residual(A, t, b)
    for i in range(n):
        if not candidates[i]:
            t[i] = 0.0
        elif active[i]:
            t[i] = max(t[i], 0.0)  # an active t_i is >= 0 here; -0.0 and round-off removed
    return t, w, t_eq, pivots


def solve_lcp(A: np.ndarray, b: np.ndarray, candidates: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray, int]:
    """``0 <= t  perp  w = A t - b >= 0`` on the candidate indices (t = 0 elsewhere).

    Murty's least-index principal pivoting method (Murty 1974; Cottle, Pang and Stone, "The
    Linear Complementarity Problem", 4.2): start with every candidate active, solve the
    principal system ``A_SS t_S = b_S``, and flip the least index that violates ``t_i >= 0``
    (active) or ``w_i >= 0`` (inactive). For a P-matrix (A here is symmetric positive definite)
    the LCP has exactly one solution and the method reaches it in finitely many pivots, never
    returning to a principal subset, so at most 2^N solves (N <= 6: 64; in practice 0 or 1
    pivot). Returns ``(t, w, pivots)``.
    """
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    if candidates is None:
        candidates = np.ones(b.shape[0], dtype=np.bool_)
    t, w, _, pivots = _solve_lcp(A, b, np.asarray(candidates, dtype=np.bool_))
    return t, w, int(pivots)


# The taut coupling ---------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _coupling(payload, rigid, mass, inertia, attachments, lengths, taut, vehicle_pos,
              vehicle_vel, vehicle_force, vehicle_mass, payload_force, rate):
    """The team's kernel (:func:`team_coupling`)."""
    distance, direction, stretch, speed_sq, lever, centripetal, _ = _cable_geometry(
        payload, rigid, attachments, vehicle_pos, vehicle_vel)
    n = attachments.shape[0]
    omega = payload[9:12]
    alpha0 = np.zeros(3)  # J^-1 (-omega x J omega) in B
    if rigid:
        alpha0[0] = (inertia[1] - inertia[2]) * omega[1] * omega[2] / inertia[0]
        alpha0[1] = (inertia[2] - inertia[0]) * omega[2] * omega[0] / inertia[1]
        alpha0[2] = (inertia[0] - inertia[1]) * omega[0] * omega[1] / inertia[2]
    A = _constraint_matrix(direction, lever, rigid, mass, inertia, vehicle_mass)
    b = np.empty(n)
    gap = np.empty(n)
    for i in range(n):
        gap[i] = distance[i] - lengths[i]
        relative = 0.0  # n . (free payload point acceleration - free vehicle acceleration)
        for k in range(3):
            relative += direction[i, k] * (payload_force[k] / mass + centripetal[i, k]
                                           - vehicle_force[i, k] / vehicle_mass[i])
        if rigid:
            relative += (lever[i, 0] * alpha0[0] + lever[i, 1] * alpha0[1]
                         + lever[i, 2] * alpha0[2])
        b[i] = ((speed_sq[i] - stretch[i] * stretch[i]) / distance[i] + relative
                + 2.0 * rate * stretch[i] + rate * rate * gap[i])
    tension, _, constraint_tension, _ = _solve_lcp(A, b, taut)
    acceleration = np.empty(3)
    angular = alpha0.copy()
    for k in range(3):
        total = payload_force[k]
        for i in range(n):
            total -= tension[i] * direction[i, k]
        acceleration[k] = total / mass
    if rigid:
        for k in range(3):
            for i in range(n):
                angular[k] -= tension[i] * lever[i, k] / inertia[k]
    for i in range(n):
        if not taut[i]:
            constraint_tension[i] = 0.0
    return (tension, constraint_tension, acceleration, angular, direction, gap, stretch,
            distance)


@dataclass(frozen=True)
class TeamCoupling:
    """The team's cable forces at one instant (:func:`team_coupling`)."""

    tension: np.ndarray             #: t (N,) [N], the LCP's solution on the taut cables
    constraint_tension: np.ndarray  #: (N,) the equality solution on the taut set [N] (may be < 0)
    acceleration: np.ndarray        #: the payload's acceleration in I (3,) [m/s^2]
    angular_acceleration: np.ndarray  #: omega_dot in B (3,) [rad/s^2] (0 for a point)
    direction: np.ndarray           #: n_i (N, 3), vehicle towards payload
    gap: np.ndarray                 #: |d_i| - l_i (N,) [m]
    stretch_rate: np.ndarray        #: n_i . d_i_dot (N,) [m/s]

    @property
    def cable_forces(self) -> np.ndarray:
        """The forces on the vehicles, ``t_i n_i`` (N, 3) [N] in I."""
        return self.tension[:, None] * self.direction


def team_coupling(payload: np.ndarray, rigid: bool, mass: float, inertia: np.ndarray,
                  attachments: np.ndarray, lengths: np.ndarray, taut: np.ndarray,
                  vehicle_pos: np.ndarray, vehicle_vel: np.ndarray, vehicle_force: np.ndarray,
                  vehicle_mass: np.ndarray, payload_force: np.ndarray,
                  rate: float = BAUMGARTE_RATE) -> TeamCoupling:
    """The tensions of the taut cables and the payload's accelerations.

    Args:
        payload: the payload state (12,) (:class:`slung_drake.layouts.PayloadState`).
        rigid: False for a point payload (attitude ignored, attachments at the centre).
        mass, inertia: m [kg] and the principal moments (3,) in B [kg m^2].
        attachments: a_i (N, 3) in B [m]; lengths: l_i (N,) [m].
        taut: (N,) bool, the cables that may pull (the others are slack: no force).
        vehicle_pos, vehicle_vel: p_i, v_i (N, 3) in I [m, m/s].
        vehicle_force: every non-cable force on vehicle i (N, 3) in I [N]; vehicle_mass (N,).
        payload_force: the payload's non-cable force (gravity + drag) (3,) in I [N].
        rate: the Baumgarte rate w [rad/s] (0: none).
    """
    result = _coupling(np.asarray(payload, float), bool(rigid), float(mass),
                       np.asarray(inertia, float), np.asarray(attachments, float),
                       np.asarray(lengths, float), np.asarray(taut, np.bool_),
                       np.asarray(vehicle_pos, float), np.asarray(vehicle_vel, float),
                       np.asarray(vehicle_force, float), np.asarray(vehicle_mass, float),
                       np.asarray(payload_force, float), float(rate))
    tension, constraint_tension, acceleration, angular, direction, gap, stretch, _ = result
    return TeamCoupling(tension=tension, constraint_tension=constraint_tension,
                        acceleration=acceleration, angular_acceleration=angular,
                        direction=direction, gap=gap, stretch_rate=stretch)


@njit(cache=True, error_model="numpy")
def payload_derivative(payload, rigid, acceleration, angular_acceleration):
    """The payload state's derivative (12,): ``(v, eta_dot, a, omega_dot)`` with the ZYX rates
    of omega (B) for a rigid payload, the attitude and omega held (0) for a point. The caller
    checks gimbal lock first."""
    xdot = np.zeros(12)
    for k in range(3):
        xdot[k] = payload[6 + k]
        xdot[6 + k] = acceleration[k]
    if rigid:
        phi_dot, theta_dot, psi_dot = euler_rates_kernel(payload[3], payload[4], payload[9],
                                                         payload[10], payload[11])
        xdot[3], xdot[4], xdot[5] = phi_dot, theta_dot, psi_dot
        for k in range(3):
            xdot[9 + k] = angular_acceleration[k]
    return xdot


@njit(cache=True, error_model="numpy")
def rigid_body_derivative(payload, inertia, mass, force, torque):
    """The free rigid payload's derivative (12,) under a force in I (3,) [N] at the centre and
    a torque in B (3,) [N m]: Euler's equations in B, the ZYX angle rates (for tests against
    other integrators of the same body)."""
    omega = payload[9:12]
    acceleration = force / mass
    angular = np.empty(3)
    angular[0] = ((inertia[1] - inertia[2]) * omega[1] * omega[2] + torque[0]) / inertia[0]
    angular[1] = ((inertia[2] - inertia[0]) * omega[2] * omega[0] + torque[1]) / inertia[1]
    angular[2] = ((inertia[0] - inertia[1]) * omega[0] * omega[1] + torque[2]) / inertia[2]
    return payload_derivative(payload, True, acceleration, angular)


# The snap ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TeamSnap:
    """One impulse solve of cables snapping taut (:func:`snap_impulses`)."""

    impulse: np.ndarray          #: Lambda_i (N,) [N s], >= 0, along n_i on vehicle i
    vehicle_dv: np.ndarray       #: vehicles' velocity jumps (N, 3) in I [m/s]
    payload_dv: np.ndarray       #: the payload's velocity jump (3,) in I [m/s]
    payload_domega: np.ndarray   #: its angular velocity jump (3,) in B [rad/s]
    stretch_after: np.ndarray    #: the stretch rates after (N,) [m/s]
    restitution: np.ndarray      #: e_i applied (N,)


@njit(cache=True, error_model="numpy")
def _snap(payload, rigid, mass, inertia, attachments, candidates, restitution, vehicle_pos,
          vehicle_vel, vehicle_mass):
    distance, direction, stretch, _, lever, _, _ = _cable_geometry(
        payload, rigid, attachments, vehicle_pos, vehicle_vel)
    n = attachments.shape[0]
    A = _constraint_matrix(direction, lever, rigid, mass, inertia, vehicle_mass)
    b = np.empty(n)
    for i in range(n):
        b[i] = (1.0 + restitution[i]) * stretch[i]
    impulse, _, _, _ = _solve_lcp(A, b, candidates)
    vehicle_dv = np.empty((n, 3))
    payload_dv = np.zeros(3)
    domega = np.zeros(3)
    for i in range(n):
        for k in range(3):
            vehicle_dv[i, k] = impulse[i] * direction[i, k] / vehicle_mass[i]
            payload_dv[k] -= impulse[i] * direction[i, k] / mass
            if rigid:
                domega[k] -= impulse[i] * lever[i, k] / inertia[k]
    after = -_residual(A, impulse, stretch)
    return impulse, vehicle_dv, payload_dv, domega, after


def snap_impulses(payload: np.ndarray, rigid: bool, mass: float, inertia: np.ndarray,
                  attachments: np.ndarray, candidates: np.ndarray, restitution: np.ndarray,
                  vehicle_pos: np.ndarray, vehicle_vel: np.ndarray, vehicle_mass: np.ndarray
                  ) -> TeamSnap:
    """The cables' impulses when some snap taut at one instant: one LCP.

    ``candidates`` (N,) bool are the cables that can pull at this instant (the snapping ones
    and the taut ones); ``restitution`` (N,) their e_i (0 for the taut ones). With the stretch
    rates s before, the impulses Lambda change them to ``s+ = s - A Lambda``; Newton's law per
    cable with complementarity: ``0 <= Lambda  perp  A Lambda - (1 + e) s >= 0`` (a cable
    pulls only while the rebound ``s+ <= -e s`` is not yet reached), the same P-matrix LCP as
    the tensions. Each impulse acts along its cable's line, ``+Lambda_i n_i`` on vehicle i
    at p_i and ``-Lambda_i n_i`` on the payload at q_i: the team's linear momentum and its
    angular momentum about any point are unchanged.
    """
    impulse, vehicle_dv, payload_dv, domega, after = _snap(
        np.asarray(payload, float), bool(rigid), float(mass), np.asarray(inertia, float),
        np.asarray(attachments, float), np.asarray(candidates, np.bool_),
        np.asarray(restitution, float), np.asarray(vehicle_pos, float),
        np.asarray(vehicle_vel, float), np.asarray(vehicle_mass, float))
    return TeamSnap(impulse=impulse, vehicle_dv=vehicle_dv, payload_dv=payload_dv,
                    payload_domega=domega, stretch_after=after,
                    restitution=np.asarray(restitution, float).copy())
