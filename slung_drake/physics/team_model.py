"""The team prediction model: N point-mass vehicles with rate-commanded attitude carrying one
payload (a point mass or a rigid body) on N taut cables; the model a team NMPC and a team LQR
are designed on (docs/model.md#the-team-prediction-model).

It is the team counterpart of :class:`slung_drake.physics.dynamics.PredictionModel`: each
vehicle is that model's point mass whose thrust tilts with its roll and pitch (rates are
inputs, yaw is 0), and the cables are the detailed team physics' holonomic constraints
(:mod:`slung_drake.physics.team`), always taut.

Frames, units and signs
-----------------------
* Inertial frame I: x forward, y right, **z down**; gravity ``+g e3``; SI units (m, s, kg, N,
  rad).
* Vehicle i: CoG ``p_i`` and velocity ``v_i`` in I, roll and pitch ``(phi_i, theta_i)``, yaw
  0; thrust ``T_i < 0`` lifts, the thrust force is ``T_i e_i`` with
  ``e_i = (cos phi sin theta, -sin phi, cos phi cos theta)``
  (:func:`~slung_drake.physics.dynamics.thrust_direction`).
* Payload: centre of mass ``x``, velocity ``v`` in I; a rigid payload also has ZYX attitude
  ``(phi, theta, psi)``, ``R = Rz(psi) Ry(theta) Rx(phi)`` from its body frame B to I, and
  angular velocity ``omega`` in B, principal inertia ``J = diag(J1, J2, J3)`` in B.
* Cable i joins ``p_i`` to the attachment ``q_i = x + R a_i`` (``a_i`` in B; 0 for a point
  payload); ``d_i = q_i - p_i``, ``n_i = d_i / |d_i|`` points from the vehicle to the payload;
  the tension ``t_i`` pulls the vehicle by ``+t_i n_i`` and the payload by ``-t_i n_i`` at
  ``q_i``. The gap ``phi_i = |d_i| - l_i`` is 0 on the model's manifold.

State and input (:class:`slung_drake.layouts.TeamPredictionLayout`)
------------------------------------------------------------------
``x = (payload block, vehicle 1 block, ..., vehicle N block)``: the payload's
``(x, y, z, vx, vy, vz)`` (point) or the ``Payload`` block's 12 (rigid: position, ZYX angles,
velocity in I, omega in B), then each vehicle's ``(x, y, z, vx, vy, vz, phi, theta)``;
``u = (phi_dot_1, theta_dot_1, T_1, ..., T_N)``, 3N.

Why this formulation (maximal coordinates with multipliers)
-----------------------------------------------------------
Every state entry is something the detailed plant logs and the controllers measure (the
payload's state, each vehicle's position, velocity, roll and pitch), so a state estimate
needs no conversion and the model's states are the detailed team's, entry for entry. The
dynamics are Newton's law per body with the tensions as multipliers, the same derivation as
the single model (:func:`~slung_drake.physics.dynamics.cable_coupling`), and the tensions come
out of one small symmetric positive definite N x N system, the constraint matrix ``A`` of
:mod:`slung_drake.physics.team`. Minimal coordinates (each cable's direction on the sphere)
would hide the tensions inside a dense ``(3 + 2N)`` (or ``(6 + 2N)``) mass matrix, carry a
chart singularity per cable and leave the vehicles' positions to be reconstructed.

The price is 2N redundant directions (the gaps and their rates). They are driven by a
Baumgarte term, ``phi_ddot + 2 w phi_dot + w^2 phi = 0`` (rate ``w``, default
:data:`slung_drake.physics.team.BAUMGARTE_RATE`): on the manifold it is zero, so the
constrained motion is unchanged, and off it the linearisation's 2N gap modes sit at ``-w``
(twice) instead of at the origin, where they would be uncontrollable and an LQR's Riccati
equation would have no stabilising solution. ``w = 0`` gives the pure index-reduced model.

Equations
---------
::

    M_i p_i_ddot = M_i g e3 + T_i e_i + t_i n_i
    m v_dot      = m g e3 - sum_j t_j n_j
    J omega_dot  = -omega x J omega - sum_j t_j c_j,   c_j = a_j x (R' n_j)     (in B)
    eta_dot      = W(phi, theta) omega                                        (ZYX rates)

and ``A t = b`` with (``s_i = n_i . d_i_dot``, ``alpha_0 = J^-1 (-omega x J omega)``)::

    A_ij = n_i . n_j / m + c_i . J^-1 c_j + delta_ij / M_i
    b_i  = (|d_i_dot|^2 - s_i^2) / |d_i| + n_i . (R (omega x (omega x a_i)) - T_i e_i / M_i)
           + c_i . alpha_0 + 2 w s_i + w^2 phi_i

so that ``phi_ddot = b_0 - A t`` (``b_0`` without the Baumgarte terms) equals
``-2 w s - w^2 phi``. ``A`` is a Gram matrix plus ``diag(1 / M_i)``, hence symmetric positive
definite; it is solved by an LDL' factorisation written for any scalar type
(:func:`solve_spd`). The prediction model assumes the tensions stay positive; it does not
check them (:meth:`TeamPredictionModel.tensions` reports them).

Scalar types
------------
Everything but the hover solve uses only arithmetic and numpy ufuncs on lists of scalars, so
one implementation serves ``float``, ``AutoDiffXd`` and symbolic ``Expression`` (an LQR
linearises it with AutoDiffXd). :meth:`TeamPredictionModel.hover` is float only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from slung_drake.layouts import Input, PayloadState, TeamPredictionLayout
from slung_drake.params import EnvironmentParams, VehicleParams
from slung_drake.params.team import PayloadParams, TeamMember
from slung_drake.physics.dynamics import thrust_direction
from slung_drake.physics.frames import euler_rates_generic, from_body, to_body
from slung_drake.physics.team import BAUMGARTE_RATE, spread_start

__all__ = ["TeamPredictionModel", "CableTerms", "solve_spd", "HOVER_WRENCH_TOLERANCE"]

Vec = list[Any]  # three scalars of any type

#: The largest unbalanced wrench, relative to the payload's weight, that
#: :meth:`TeamPredictionModel.hover` accepts: a file's attachments are rounded (team_plate's
#: 0.34641 m for 0.2 sqrt 3 leaves 3.8e-8), and the hover is then an equilibrium to that
#: fraction of g.
HOVER_WRENCH_TOLERANCE = 1e-6


def _dot(a: Sequence[Any], b: Sequence[Any]) -> Any:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Sequence[Any], b: Sequence[Any]) -> Vec:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _sub(a: Sequence[Any], b: Sequence[Any]) -> Vec:
    return [a[k] - b[k] for k in range(3)]


def solve_spd(A: Sequence[Sequence[Any]], b: Sequence[Any]) -> list[Any]:
    """``x`` with ``A x = b`` for a symmetric positive definite ``A`` (n, n), any scalar type.

    LDL' without pivoting (no square roots, so symbolic ``Expression`` works as well as
    ``float`` and ``AutoDiffXd``; ``np.linalg.solve`` takes neither). Positive definiteness
    makes every pivot ``D_k > 0``, so no pivoting is needed; only the lower triangle is read.
    """
    n = len(b)
    L = [[0.0] * n for _ in range(n)]
    D: list[Any] = [0.0] * n
    for j in range(n):
        D[j] = A[j][j] - sum(L[j][k] * L[j][k] * D[k] for k in range(j))
        for i in range(j + 1, n):
            L[i][j] = (A[i][j] - sum(L[i][k] * L[j][k] * D[k] for k in range(j))) / D[j]
    y: list[Any] = [0.0] * n
    for i in range(n):
        y[i] = b[i] - sum(L[i][k] * y[k] for k in range(i))
    x: list[Any] = [0.0] * n
    for i in reversed(range(n)):
        x[i] = y[i] / D[i] - sum(L[k][i] * x[k] for k in range(i + 1, n))
    return x


@dataclass(frozen=True)
class CableTerms:
    """One cable's kinematics at a state (any scalar type; vectors are lists of 3)."""

    length: Any        #: |d_i| [m]
    direction: Vec     #: n_i in I, vehicle towards payload
    stretch: Any       #: s_i = n_i . d_i_dot [m/s]
    speed_sq: Any      #: |d_i_dot|^2 [m^2/s^2]
    lever: Vec         #: c_i = a_i x R' n_i in B [m] (0 for a point payload)
    centripetal: Vec   #: R (omega x (omega x a_i)) in I [m/s^2]


@dataclass(frozen=True)
class TeamPredictionModel:
    """The team prediction model (module docstring). Construct with :meth:`from_params` or
    from plain numbers; every method but :meth:`hover` accepts any scalar type."""

    vehicle_masses: tuple[float, ...]                      #: M_i [kg]
    payload_mass: float                                    #: m [kg]
    payload_inertia: tuple[float, float, float]            #: (J1, J2, J3) in B [kg m^2]
    attachments: tuple[tuple[float, float, float], ...]    #: a_i in B [m]
    cable_lengths: tuple[float, ...]                       #: l_i [m]
    gravity: float                                         #: g [m/s^2]
    rigid: bool                                            #: False: a point payload
    baumgarte_rate: float = BAUMGARTE_RATE                 #: w [rad/s] (module docstring)

    def __post_init__(self) -> None:
        n = len(self.vehicle_masses)
        if n < 1 or len(self.attachments) != n or len(self.cable_lengths) != n:
            raise ValueError(f"{n} vehicle masses, {len(self.attachments)} attachments and "
                             f"{len(self.cable_lengths)} cable lengths; allowed: N >= 1 of each")
        positive = (*self.vehicle_masses, self.payload_mass, *self.cable_lengths, self.gravity,
                    *(self.payload_inertia if self.rigid else ()))
        if not all(math.isfinite(v) and v > 0.0 for v in positive):
            raise ValueError("masses, inertias, cable lengths and gravity must be finite and > 0")
        if not self.rigid and any(any(c != 0.0 for c in a) for a in self.attachments):
            raise ValueError("a point payload's attachments are all at its centre (0, 0, 0)")

    @classmethod
    def from_params(cls, vehicle: VehicleParams, payload: PayloadParams,
                    members: Sequence[TeamMember], env: EnvironmentParams,
                    baumgarte_rate: float = BAUMGARTE_RATE) -> TeamPredictionModel:
        """Every vehicle is ``vehicle``; a point payload's attachments are its centre (as
        ``TeamScenario.attachments``)."""
        attachments = tuple(tuple(m.attachment) if payload.rigid else (0.0, 0.0, 0.0)
                            for m in members)
        return cls(vehicle_masses=(vehicle.mass,) * len(members), payload_mass=payload.mass,
                   payload_inertia=tuple(payload.inertia), attachments=attachments,
                   cable_lengths=tuple(m.cable_length for m in members), gravity=env.gravity,
                   rigid=payload.rigid, baumgarte_rate=baumgarte_rate)

    # Layout --------------------------------------------------------------------------------
    @property
    def num_vehicles(self) -> int:
        return len(self.vehicle_masses)

    @property
    def layout(self) -> TeamPredictionLayout:
        return TeamPredictionLayout(self.num_vehicles, self.rigid)

    def _euler(self, x: Sequence[Any]) -> Vec:
        return list(x[PayloadState.EULER]) if self.rigid else [0.0, 0.0, 0.0]

    def _omega(self, x: Sequence[Any]) -> Vec:
        return list(x[PayloadState.ANGULAR_VELOCITY]) if self.rigid else [0.0, 0.0, 0.0]

    # Kinematics ----------------------------------------------------------------------------
    def attachment_points(self, x: Sequence[Any]) -> tuple[list[Vec], list[Vec]]:
        """``q_i = x + R a_i`` and ``q_i_dot = v + R (omega x a_i)`` in I, per cable."""
        layout = self.layout
        centre = list(x[layout.payload_position])
        velocity = list(x[layout.payload_velocity])
        if not self.rigid:
            return [centre] * self.num_vehicles, [velocity] * self.num_vehicles
        euler, omega = self._euler(x), self._omega(x)
        q, q_dot = [], []
        for a in self.attachments:
            arm = from_body(euler, a)
            swing = from_body(euler, _cross(omega, a))
            q.append([centre[k] + arm[k] for k in range(3)])
            q_dot.append([velocity[k] + swing[k] for k in range(3)])
        return q, q_dot

    def cables(self, x: Sequence[Any]) -> list[CableTerms]:
        """Every cable's :class:`CableTerms` at ``x``."""
        q, q_dot = self.attachment_points(x)
        euler, omega = self._euler(x), self._omega(x)
        out = []
        for i, a in enumerate(self.attachments):
            block = x[self.layout.vehicle(i)]
            d = _sub(q[i], block[0:3])
            d_dot = _sub(q_dot[i], block[3:6])
            length = np.sqrt(_dot(d, d))
            n = [d[k] / length for k in range(3)]
            if self.rigid:
                lever = _cross(a, to_body(euler, n))
                centripetal = list(from_body(euler, _cross(omega, _cross(omega, a))))
            else:
                lever, centripetal = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
            out.append(CableTerms(length, n, _dot(n, d_dot), _dot(d_dot, d_dot), lever,
                                  centripetal))
        return out

    def gaps(self, x: Sequence[Any]) -> list[Any]:
        """``phi_i = |q_i - p_i| - l_i`` [m] (0 on the model's manifold)."""
        return [c.length - l for c, l in zip(self.cables(x), self.cable_lengths)]

    # Dynamics ------------------------------------------------------------------------------
    def _gyroscopic(self, omega: Vec) -> Vec:
        """``alpha_0 = J^-1 (-omega x J omega)`` in B [rad/s^2]."""
        J = self.payload_inertia
        return [(J[1] - J[2]) * omega[1] * omega[2] / J[0],
                (J[2] - J[0]) * omega[2] * omega[0] / J[1],
                (J[0] - J[1]) * omega[0] * omega[1] / J[2]]

    def constraint_matrix(self, cables: Sequence[CableTerms]) -> list[list[Any]]:
        """``A`` (N, N) [1/kg] (module docstring), any scalar type."""
        m, J = self.payload_mass, self.payload_inertia
        n = len(cables)
        A: list[list[Any]] = [[0.0] * n for _ in range(n)]
        for i in range(n):
            for j in range(i, n):
                value = _dot(cables[i].direction, cables[j].direction) / m
                if self.rigid:
                    value = value + sum(cables[i].lever[k] * cables[j].lever[k] / J[k]
                                        for k in range(3))
                if i == j:
                    value = value + 1.0 / self.vehicle_masses[i]
                A[i][j] = A[j][i] = value
        return A

    def _thrust_forces(self, x: Sequence[Any], u: Sequence[Any]) -> list[Vec]:
        forces = []
        for i in range(self.num_vehicles):
            block, command = x[self.layout.vehicle(i)], u[self.layout.input(i)]
            e = thrust_direction(block[6], block[7])
            forces.append([command[Input.THRUST] * e[k] for k in range(3)])
        return forces

    def solve(self, x: Sequence[Any], u: Sequence[Any]
              ) -> tuple[list[Any], Vec, Vec, list[Vec]]:
        """``(t, a, omega_dot, p_ddot)``: the tensions (N,) [N], the payload's acceleration in
        I and angular acceleration in B, and each vehicle's acceleration in I [m/s^2]."""
        g, m, w = self.gravity, self.payload_mass, self.baumgarte_rate
        cables = self.cables(x)
        thrust = self._thrust_forces(x, u)
        alpha0 = self._gyroscopic(self._omega(x))
        b = []
        for i, c in enumerate(cables):
            Mi = self.vehicle_masses[i]
            free = [c.centripetal[k] - thrust[i][k] / Mi for k in range(3)]  # gravity cancels
            b.append((c.speed_sq - c.stretch * c.stretch) / c.length + _dot(c.direction, free)
                     + _dot(c.lever, alpha0) + 2.0 * w * c.stretch
                     + w * w * (c.length - self.cable_lengths[i]))
        t = solve_spd(self.constraint_matrix(cables), b)
        pull = [sum(t[j] * cables[j].direction[k] for j in range(len(t))) for k in range(3)]
        a = [-pull[0] / m, -pull[1] / m, g - pull[2] / m]
        J = self.payload_inertia
        omega_dot = [alpha0[k] - sum(t[j] * cables[j].lever[k] for j in range(len(t))) / J[k]
                     for k in range(3)]
        p_ddot = [[(thrust[i][k] + t[i] * cables[i].direction[k]) / self.vehicle_masses[i]
                   + (g if k == 2 else 0.0) for k in range(3)] for i in range(len(t))]
        return t, a, omega_dot, p_ddot

    def derivatives(self, x: Sequence[Any], u: Sequence[Any]) -> np.ndarray:
        """``x_dot = f(x, u)`` (:attr:`layout`'s order), any scalar type."""
        layout = self.layout
        _, a, omega_dot, p_ddot = self.solve(x, u)
        xdot: list[Any] = [None] * layout.size
        xdot[layout.payload_position] = list(x[layout.payload_velocity])
        xdot[layout.payload_velocity] = a
        if self.rigid:
            euler, omega = self._euler(x), self._omega(x)
            xdot[PayloadState.EULER] = list(euler_rates_generic(euler[0], euler[1], *omega))
            xdot[PayloadState.ANGULAR_VELOCITY] = omega_dot
        for i in range(self.num_vehicles):
            block, command = x[layout.vehicle(i)], u[layout.input(i)]
            xdot[layout.vehicle(i)] = [*block[3:6], *p_ddot[i], command[Input.PHI_DOT],
                                       command[Input.THETA_DOT]]
        return np.array(xdot)

    def tensions(self, x: Sequence[Any], u: Sequence[Any]) -> np.ndarray:
        """The cable tensions (N,) [N] at (x, u); the model assumes them positive."""
        return np.array(self.solve(x, u)[0])

    def energy(self, x: Sequence[float]) -> float:
        """Kinetic plus gravitational energy [J] (z down: ``-M g z``), for the tests."""
        layout, g = self.layout, self.gravity
        v = np.asarray(x[layout.payload_velocity], float)
        total = 0.5 * self.payload_mass * v @ v - self.payload_mass * g * x[2]
        if self.rigid:
            omega = np.asarray(self._omega(x), float)
            total += 0.5 * omega @ (np.asarray(self.payload_inertia) * omega)
        for i, Mi in enumerate(self.vehicle_masses):
            block = np.asarray(x[layout.vehicle(i)], float)
            total += 0.5 * Mi * block[3:6] @ block[3:6] - Mi * g * block[2]
        return float(total)

    # Hover ---------------------------------------------------------------------------------
    def hover(self, payload_position: Sequence[float], spread_angle: float,
              payload_yaw: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The hover at the spread ``spread_angle`` [rad]: ``(x, u, t)``.

        Hover is a family (any cable directions whose tensions can hold the payload's weight
        without a net moment); the member chosen is a team file's start's
        (:meth:`spread_hover`), the payload level, yawed by ``payload_yaw`` if rigid. Raises
        ``ValueError`` where no tensions balance the payload or one is not positive. Float
        only.
        """
        x, u, t, residual = self.spread_hover(payload_position, spread_angle,
                                              (0.0, 0.0, payload_yaw))
        weight = self.payload_mass * self.gravity
        if residual > HOVER_WRENCH_TOLERANCE * weight or np.any(t <= 0.0):
            raise ValueError(f"no hover with positive tensions at this spread: tensions {t} N, "
                             f"unbalanced wrench {residual:.3g}")
        return x, u, t

    def spread_hover(self, payload_position: Sequence[float], spread_angle: float,
                     payload_rpy: Sequence[float] = (0.0, 0.0, 0.0)
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """The team at rest with every cable taut at the spread, and what holds it there:
        ``(x, u, t, residual)``, whether or not it balances.

        The geometry is :func:`~slung_drake.physics.team.spread_start`'s: the payload at rest
        at ``payload_position`` with attitude ``payload_rpy`` (a point payload's ignored),
        every cable ``spread_angle`` [rad] from the vertical, its vehicle radially outward
        through the attachment. The tensions ``t`` are the least-norm solution of the
        payload's force (and moment) balance, ``m g / (N cos a)`` each for a symmetric team,
        ``residual`` [N, N m] what they leave unbalanced (0 where the spread can hold the
        payload); each vehicle then thrusts against its weight and its cable, ``T_i e_i =
        -(M_i g e3 + t_i n_i)``, at the roll and pitch that point its thrust so (yaw 0).
        Float only.
        """
        layout = self.layout
        rpy = np.asarray(payload_rpy if self.rigid else (0.0, 0.0, 0.0), float)
        x = np.zeros(layout.size)
        x[layout.payload_position] = payload_position
        if self.rigid:
            x[PayloadState.EULER] = rpy
        _, vehicles = spread_start(np.asarray(payload_position, float), rpy,
                                   np.array(self.attachments, float),
                                   np.array(self.cable_lengths), spread_angle)
        for i in range(self.num_vehicles):
            x[layout.vehicle(i)][0:3] = vehicles[i]
        t, residual = self._hover_tensions(x)
        u = np.zeros(layout.num_inputs)
        for i, c in enumerate(self.cables(x)):
            force = -(self.vehicle_masses[i] * self.gravity * np.array([0.0, 0.0, 1.0])
                      + t[i] * np.asarray(c.direction))
            magnitude = float(np.linalg.norm(force))
            x[layout.vehicle(i)][6] = math.asin(force[1] / magnitude)
            x[layout.vehicle(i)][7] = math.atan2(-force[0], -force[2])
            u[layout.input(i)][Input.THRUST] = -magnitude
        return x, u, t, residual

    def _hover_tensions(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        """Least-norm tensions (N,) holding the payload at rest at ``x``'s geometry, and the
        wrench they leave unbalanced [N, N m]."""
        cables = self.cables(x)
        columns = [np.concatenate([c.direction, c.lever]) if self.rigid
                   else np.asarray(c.direction, float) for c in cables]
        G = np.column_stack(columns)  # the cables' wrench on the payload is -G t
        weight = np.zeros(G.shape[0])
        weight[2] = self.payload_mass * self.gravity
        t, *_ = np.linalg.lstsq(G, weight, rcond=None)
        return t, float(np.linalg.norm(G @ t - weight))

    def hover_state(self, payload_position: Sequence[float], spread_angle: float,
                    payload_yaw: float = 0.0) -> np.ndarray:
        """The state of :meth:`hover`."""
        return self.hover(payload_position, spread_angle, payload_yaw)[0]

    def hover_input(self, payload_position: Sequence[float], spread_angle: float,
                    payload_yaw: float = 0.0) -> np.ndarray:
        """The input of :meth:`hover`: zero rates and each vehicle's hover thrust (< 0)."""
        return self.hover(payload_position, spread_angle, payload_yaw)[1]
