"""Cooperative geometric control of N vehicles carrying one payload on N cables (the math).

After T. Lee, "Geometric control of quadrotor UAVs transporting a cable-suspended rigid
body", IEEE TCST 2018, and RotorTM's cooperative controller (NYU, T-RO 2024); the derivation,
the gains and what is measured: docs/controllers.md#teams. The Drake block is
:class:`slung_drake.systems.team_geometric.TeamGeometricController`.

Frames and units (docs/model.md#frames-units-and-signs): inertial I with **z down**, gravity
``+g e3``, thrust ``T < 0`` lifting, SI. The payload's attitude ``R = Rz(psi) Ry(theta)
Rx(phi)`` (ZYX, body to I), its angular velocity ``Omega`` in its body frame. Cable i joins
vehicle i's CoG ``p_i`` to the payload point ``q_i = x + R a_i``; ``u_i = (p_i - q_i) / l_i``
is the unit vector from the payload up the cable, and the cable's force on the payload is
``f_i = t_i u_i`` (tension ``t_i >= 0``; on the vehicle ``-f_i``).

Three steps, each a function here:

1. :func:`payload_wrench`: the force and moment the cables must apply to the payload:
   ``F = m (a_c - g e3)`` with ``a_c = x_d'' - k_x e_x - k_v e_v``, and for a rigid payload
   Lee's attitude PD on SO(3) with feed-forward, ``M = -k_R e_R - k_W e_W + W x J W
   - J (hat(W) R' R_d W_d - R' R_d W_d')`` (body frame; the cables' moment in I is ``R M``).
2. :func:`distribute_tensions`: the cable forces ``f_i`` with ``sum f_i = F`` and ``sum
   (R a_i) x f_i = R M``, from a QP (Drake ``MathematicalProgram``) that keeps each cable
   near its nominal spread direction ``n_i`` (linear cone constraints) with the tension
   bounds.
3. :func:`vehicle_force` and :func:`vehicle_command`: each vehicle flies to ``p_i^d = q_i +
   l_i f_i / |f_i|`` as a point of the formation (the payload's translation and rotation fed
   forward) with a PD, the cable force it must hold added, and the force is turned into
   ``u = (phi_dot, theta_dot, T)`` by the single-vehicle
   geometric controller's own functions (:func:`~slung_drake.control.geometric.force_command`,
   :func:`~slung_drake.control.geometric.rate_command`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram, OsqpSolver

from slung_drake.control.geometric import GeometricGains, force_command, rate_command
from slung_drake.control.reference import FLAT_ORDER, FLAT_REFERENCE_SIZE
from slung_drake.layouts import (
    NUM_INPUTS,
    NUM_PLANT_STATES,
    Input,
    PayloadState,
    PlantState,
    prediction_state,
)
from slung_drake.params import (
    ControlConstraints,
    ParameterError,
    TeamGains,
    checked_array,
)
from slung_drake.params import team as team_params
from slung_drake.physics.frames import euler_rates_kernel, rotation_matrix

__all__ = [
    "YAW_OFFSET", "TeamModel", "PayloadDemand", "Distribution",
    "spread_directions", "payload_wrench", "wrench_matrix",
    "tension_problem", "TensionProblem", "program_distribution", "closed_form_distribution",
    "distribute_tensions", "vehicle_force", "vehicle_command", "cone_separation",
]

#: Where the yaw reference starts in the team's flat reference: after the payload position
#: and its derivatives 1..FLAT_ORDER (Reference.flat_output, row-major), psi, psi', psi''.
YAW_OFFSET = FLAT_REFERENCE_SIZE

_E3 = np.array([0.0, 0.0, 1.0])
_CONE_FACES = 8  # faces of the polyhedral cone inscribed in each cable's circular cone


def _hat(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _vee(m: np.ndarray) -> np.ndarray:
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


def _rz(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class TeamModel:
    """What the controller believes about the team (physical, not a control choice).

    ``attachments`` (N, 3) are the cable points ``a_i`` in the payload body frame [m] (zeros
    for a point payload); ``payload_inertia`` (3, 3) about the payload's CoM in its body frame
    [kg m^2], ``None`` for a point payload (then the moment rows of the distribution vanish).
    """

    vehicle_masses: tuple[float, ...]    #: M_i [kg]
    cable_lengths: tuple[float, ...]     #: l_i [m]
    payload_mass: float                  #: m [kg]
    attachments: np.ndarray              #: a_i (N, 3), payload body frame [m]
    payload_inertia: np.ndarray | None = None  #: J (3, 3) [kg m^2]; None: point payload
    gravity: float = 9.81                #: g [m/s^2]

    def __post_init__(self) -> None:
        n = len(self.vehicle_masses)
        if n < 2 or len(self.cable_lengths) != n:
            raise ParameterError(f"TeamModel needs N >= 2 vehicles with one cable each; got "
                                 f"{n} masses and {len(self.cable_lengths)} cable lengths",
                                 "vehicle_masses")
        for name, values in (("vehicle_masses", self.vehicle_masses),
                             ("cable_lengths", self.cable_lengths),
                             ("payload_mass", (self.payload_mass,)),
                             ("gravity", (self.gravity,))):
            if not all(math.isfinite(v) and v > 0.0 for v in values):
                raise ParameterError(f"TeamModel.{name} = {values!r} is invalid; allowed: "
                                     "finite numbers in (0, inf)", name)
        object.__setattr__(self, "attachments",
                           checked_array("TeamModel", "attachments", self.attachments, (n, 3)))
        if self.payload_inertia is not None:
            inertia = checked_array("TeamModel", "payload_inertia", self.payload_inertia, (3, 3))
            if not np.allclose(inertia, inertia.T) or np.linalg.eigvalsh(inertia).min() <= 0:
                raise ParameterError("TeamModel.payload_inertia is invalid; allowed: a "
                                     "symmetric positive definite (3, 3)", "payload_inertia")
            object.__setattr__(self, "payload_inertia", inertia)
        elif np.any(self.attachments != 0.0):
            raise ParameterError("TeamModel.attachments must be zero for a point payload "
                                 "(payload_inertia None)", "attachments")

    @property
    def count(self) -> int:
        """N, the number of vehicles."""
        return len(self.vehicle_masses)

    @property
    def rigid(self) -> bool:
        """Whether the payload is a rigid body (has an inertia)."""
        return self.payload_inertia is not None

    @classmethod
    def point(cls, count: int, vehicle_mass: float, cable_length: float, payload_mass: float,
              gravity: float = 9.81) -> TeamModel:
        """``count`` equal vehicles on equal cables carrying a point payload."""
        return cls((vehicle_mass,) * count, (cable_length,) * count, payload_mass,
                   np.zeros((count, 3)), None, gravity)


def spread_directions(model: TeamModel, gains: TeamGains, yaw: float = 0.0) -> np.ndarray:
    """The nominal cable directions ``n_i`` (N, 3), unit, in I, from the payload up to the
    vehicle: ``spread_angle`` from the vertical ``-e3``, outward through the attachment as the
    start geometry has it (:func:`slung_drake.params.team.spread_directions`, with the payload
    level at yaw ``yaw`` [rad]; a point payload's evenly in azimuth)."""
    a = gains.spread_angle
    outward = team_params.spread_directions(model.attachments, _rz(yaw))
    return math.sin(a) * outward - math.cos(a) * _E3


def cone_separation(model: TeamModel, gains: TeamGains) -> float:
    """A lower bound [m] on the distance between two vehicles of a point payload while every
    cable lies inside its cone: ``min_ij |l_i u_i - l_j u_j|`` over cables within
    ``cone_half_angle`` of ``n_i``, ``n_j``, taken as ``2 l sin((gamma_ij - 2 c) / 2)`` for
    the shorter cable ``l`` (gamma_ij the angle between nominal directions). 0 if two cones
    overlap."""
    n = spread_directions(model, gains)
    c, best = gains.cone_half_angle, math.inf
    for i in range(model.count):
        for j in range(i + 1, model.count):
            gamma = math.acos(float(np.clip(n[i] @ n[j], -1.0, 1.0)))
            length = min(model.cable_lengths[i], model.cable_lengths[j])
            best = min(best, 2.0 * length * math.sin(max(0.0, gamma - 2.0 * c) / 2.0))
    return best


@dataclass(frozen=True)
class PayloadDemand:
    """What the payload loop asks of the cables at one instant (:func:`payload_wrench`)."""

    force: np.ndarray          #: F (3, I) [N], the cables' total force on the payload
    moment: np.ndarray         #: R M (3, I) [N m] about the CoM; zeros for a point payload
    acceleration: np.ndarray   #: a_c (3, I) [m/s^2], the commanded payload acceleration
    rotation: np.ndarray       #: the payload's R (3, 3)
    position_error: np.ndarray  #: e_x (3) [m]
    attitude_error: np.ndarray  #: e_R (3) [rad]; zeros for a point payload
    #: the commanded angular acceleration in I, ``R J^-1 (M - W x J W)`` [rad/s^2]: what the
    #: moment gives the payload alone; zeros for a point payload
    angular_acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))


def payload_wrench(model: TeamModel, gains: TeamGains, payload: np.ndarray,
                   reference: np.ndarray) -> PayloadDemand:
    """The desired wrench of the cables on the payload (module docstring, step 1) at the
    payload state ``payload`` (12) for the team's flat reference ``reference`` (21,
    :func:`~slung_drake.control.reference.team_flat_reference`). The desired attitude of a
    rigid payload is level at the reference yaw, ``R_d = Rz(psi_d)``, so ``W_d = psi_d' e3``,
    ``W_d' = psi_d'' e3``."""
    S = PayloadState
    payload = np.asarray(payload, dtype=float)
    ref = np.asarray(reference, dtype=float)
    flat = ref[:FLAT_REFERENCE_SIZE].reshape(FLAT_ORDER + 1, 3)
    e_x = payload[S.POSITION] - flat[0]
    e_v = payload[S.VELOCITY] - flat[1]
    w, zeta = gains.payload_frequency, gains.payload_damping
    a_c = flat[2] - w * w * e_x - 2.0 * zeta * w * e_v
    force = model.payload_mass * (a_c - model.gravity * _E3)
    if not model.rigid:
        return PayloadDemand(force, np.zeros(3), a_c, np.eye(3), e_x, np.zeros(3))
    rot = rotation_matrix(*payload[S.EULER])
    omega = payload[S.ANGULAR_VELOCITY]
    psi, psi_dot, psi_ddot = ref[YAW_OFFSET:YAW_OFFSET + 3]
    rot_d = _rz(psi)
    omega_d, omega_d_dot = psi_dot * _E3, psi_ddot * _E3
    e_r = 0.5 * _vee(rot_d.T @ rot - rot.T @ rot_d)
    relative = rot.T @ rot_d
    e_w = omega - relative @ omega_d
    inertia = model.payload_inertia
    w_r, zeta_r = gains.attitude_frequency, gains.attitude_damping
    moment = (-(w_r * w_r) * inertia @ e_r - 2.0 * zeta_r * w_r * inertia @ e_w
              + np.cross(omega, inertia @ omega)
              - inertia @ (_hat(omega) @ relative @ omega_d - relative @ omega_d_dot))
    alpha = np.linalg.solve(inertia, moment - np.cross(omega, inertia @ omega))
    return PayloadDemand(force, rot @ moment, a_c, rot, e_x, e_r, rot @ alpha)


def wrench_matrix(model: TeamModel, rotation: np.ndarray) -> np.ndarray:
    """``A`` (3 or 6, 3N) with ``A f = (sum f_i, sum (R a_i) x f_i)``: the force rows, and
    for a rigid payload the moment rows in I about its CoM."""
    force_rows = np.tile(np.eye(3), model.count)
    if not model.rigid:
        return force_rows
    arms = model.attachments @ np.asarray(rotation).T
    return np.vstack([force_rows, np.hstack([_hat(r) for r in arms])])


@dataclass(frozen=True)
class TensionProblem:
    """The tension QP (docs/controllers.md#2-the-tension-distribution): minimise
    ``f' H f`` subject to ``A f = b`` and ``G f <= h``; ``f`` stacks the N cable forces."""

    hessian: np.ndarray      #: H (3N, 3N), positive semidefinite, definite on A's null space
    equality: np.ndarray     #: A (3 or 6, 3N)
    target: np.ndarray       #: b: the desired force (and moment in I)
    inequality: np.ndarray   #: G (10 N, 3N): per cable t_min, t_max, then the cone faces
    bound: np.ndarray        #: h
    directions: np.ndarray   #: the nominal directions n_i (N, 3)


def tension_problem(model: TeamModel, gains: TeamGains, demand: PayloadDemand,
                    yaw: float = 0.0) -> TensionProblem:
    """The QP for ``demand`` with the nominal directions at payload yaw ``yaw`` [rad].

    Cost ``sum_i |(I - n_i n_i') f_i|^2 + w sum_i (n_i . f_i - mean_j n_j . f_j)^2``: each
    cable force's part across its nominal direction (zero when the cable hangs at its spread)
    and, weighted by ``share_weight``, unequal sharing along them (which fixes the internal
    forces the first term leaves free, e.g. N = 4 on a point payload). Constraints per cable:
    ``n_i . f_i >= t_min``, ``n_i . f_i <= t_max cos c`` and the 8 faces ``e_ik . f_i <=
    tan(c) cos(pi / 8) (n_i . f_i)`` (unit ``e_ik`` across ``n_i``), an 8-sided pyramid
    inscribed in the circular cone of half-angle ``c`` = ``cone_half_angle`` around ``n_i``:
    inside it ``|f_i| <= (n_i . f_i) / cos c <= t_max`` and ``|f_i| >= n_i . f_i >= t_min``.
    """
    count = model.count
    dirs = spread_directions(model, gains, yaw)
    size = 3 * count
    along = np.zeros((count, size))
    hessian = np.zeros((size, size))
    rows, bounds = [], []
    c = gains.cone_half_angle
    apothem = math.tan(c) * math.cos(math.pi / _CONE_FACES)
    for i, n in enumerate(dirs):
        block = slice(3 * i, 3 * i + 3)
        along[i, block] = n
        hessian[block, block] = np.eye(3) - np.outer(n, n)
        first = np.cross(n, _E3 if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0]))
        first /= np.linalg.norm(first)
        second = np.cross(n, first)
        row = np.zeros(size)
        row[block] = -n
        rows.append(row.copy())
        bounds.append(-gains.tension_min)
        row[block] = n
        rows.append(row.copy())
        bounds.append(gains.tension_max * math.cos(c))
        for k in range(_CONE_FACES):
            angle = 2.0 * math.pi * k / _CONE_FACES
            row[block] = math.cos(angle) * first + math.sin(angle) * second - apothem * n
            rows.append(row.copy())
            bounds.append(0.0)
    centre = np.eye(count) - np.full((count, count), 1.0 / count)
    hessian += gains.share_weight * along.T @ centre @ along
    target = (demand.force if not model.rigid
              else np.concatenate([demand.force, demand.moment]))
    equality, target = _reachable(wrench_matrix(model, demand.rotation), target)
    return TensionProblem(hessian, equality, target, np.array(rows), np.array(bounds), dirs)


def _reachable(equality: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A f = b`` on the wrenches the cables can apply at all: where ``A`` is rank-deficient
    (a bar: two attachments on a line through the centre cannot twist it about that line)
    the rows ``U_r' A f = U_r' b`` of its range, ``U_r`` the left singular vectors of the
    nonzero singular values, so that the unreachable part of ``b`` is dropped instead of
    making the QP infeasible; a full-rank ``A`` is returned as it is."""
    left, singular, _ = np.linalg.svd(equality, full_matrices=False)
    rank = int(np.sum(singular > 1e-9 * singular[0]))
    if rank == len(target):
        return equality, target
    basis = left[:, :rank]
    return basis.T @ equality, basis.T @ target


def _kkt(hessian: np.ndarray, equality: np.ndarray, target: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray]:
    """Minimiser of ``f' H f`` subject to ``E f = target`` and its multipliers (of ``2 H f
    + E' lam = 0``), by the KKT system (least squares, so a redundant row does no harm)."""
    size, rows = hessian.shape[0], equality.shape[0]
    kkt = np.zeros((size + rows, size + rows))
    kkt[:size, :size] = 2.0 * hessian
    kkt[:size, size:] = equality.T
    kkt[size:, :size] = equality
    rhs = np.concatenate([np.zeros(size), target])
    solution = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
    return solution[:size], solution[size:]


def closed_form_distribution(problem: TensionProblem) -> np.ndarray:
    """The QP's minimiser without its inequalities (N, 3), in closed form (the KKT system):
    the QP's answer whenever no bound or cone face is active."""
    forces, _ = _kkt(problem.hessian, problem.equality, problem.target)
    return forces.reshape(-1, 3)


def program_distribution(problem: TensionProblem, solver: str = "clarabel"
                         ) -> tuple[np.ndarray | None, bool]:
    """The QP solved as a Drake ``MathematicalProgram`` (the documented method): the cable
    forces (N, 3), or None, and whether the solver reports success. Never raises: an
    exception from the solver counts as a failure."""
    size = problem.hessian.shape[0]
    data = (problem.hessian, problem.equality, problem.target, problem.inequality,
            problem.bound)
    if not all(np.all(np.isfinite(a)) for a in data):
        return None, False  # Drake refuses NaN bounds with an abort (below), so check first
    try:
        prog = MathematicalProgram()
        f = prog.NewContinuousVariables(size, "f")
        prog.AddQuadraticCost(2.0 * problem.hessian, np.zeros(size), f, is_convex=True)
        prog.AddLinearEqualityConstraint(problem.equality, problem.target, f)
        prog.AddLinearConstraint(problem.inequality, np.full(problem.bound.size, -np.inf),
                                 problem.bound, f)
        backend = ClarabelSolver() if solver == "clarabel" else OsqpSolver()
        result = backend.Solve(prog, None, None)
        if not result.is_success():
            return None, False
        forces = np.asarray(result.GetSolution(f), dtype=float)
        if not np.all(np.isfinite(forces)):
            return None, False
        return forces.reshape(-1, 3), True
    # a controller's solve must never raise; Drake's failed DRAKE_DEMANDs reach Python as
    # SystemExit, which is no request to exit here
    except (Exception, SystemExit):  # noqa: BLE001
        return None, False


def _polish(problem: TensionProblem, forces: np.ndarray) -> np.ndarray | None:
    """The exact minimiser on the active set the solver found: the KKT system with the
    equalities and the inequalities active at ``forces`` (slack below 1e-6 of the bound's
    scale) as equalities, accepted if feasible (1e-9) with non-negative multipliers; else the
    set is corrected (an inequality the polished point breaks is added, the most negative
    multiplier's row dropped) and solved again, up to 10 times; None if no set passes.
    Interior-point and ADMM solvers stop at ~1e-8 / ~1e-4 of the optimum, and a constraint
    within ~1e-6 of active is ambiguous to them; this restores round-off."""
    f = forces.reshape(-1)
    scale = max(1.0, float(np.abs(problem.target).max()))
    active = problem.bound - problem.inequality @ f < 1e-6 * scale
    rows = problem.equality.shape[0]
    for _ in range(10):
        equality = np.vstack([problem.equality, problem.inequality[active]])
        target = np.concatenate([problem.target, problem.bound[active]])
        polished, multipliers = _kkt(problem.hessian, equality, target)
        broken = problem.inequality @ polished > problem.bound + 1e-9 * scale
        exact = np.allclose(equality @ polished, target, rtol=0.0, atol=1e-9 * scale)
        signs = multipliers[rows:]
        if not broken.any() and exact and np.all(signs >= -1e-6 * scale):
            return polished.reshape(-1, 3)
        if broken.any():
            active |= broken
        elif signs.size and signs.min() < -1e-6 * scale:
            active[np.flatnonzero(active)[np.argmin(signs)]] = False
        else:
            return None
    return None


def _clamped(problem: TensionProblem, forces: np.ndarray, gains: TeamGains) -> np.ndarray:
    """``forces`` (N, 3) with each cable brought inside its bounds and its cone: the part
    along ``n_i`` clipped to ``[t_min, t_max cos c]``, the part across it scaled to at most
    ``tan(c) cos(pi / 8)`` of that (inside the pyramid). The fallback's safety net: a cable
    force never points down its cable."""
    out = np.empty_like(forces)
    limit = math.tan(gains.cone_half_angle) * math.cos(math.pi / _CONE_FACES)
    for i, (f, n) in enumerate(zip(forces, problem.directions)):
        along = float(np.clip(f @ n, gains.tension_min,
                              gains.tension_max * math.cos(gains.cone_half_angle)))
        across = f - (f @ n) * n
        size = float(np.linalg.norm(across))
        if size > limit * along:
            across *= limit * along / size
        out[i] = along * n + across
    return out


@dataclass(frozen=True)
class Distribution:
    """The cable forces for one wrench (:func:`distribute_tensions`)."""

    forces: np.ndarray       #: f_i (N, 3) in I [N], the cables' forces on the payload
    tensions: np.ndarray     #: |f_i| (N,) [N]
    directions: np.ndarray   #: f_i / |f_i| (N, 3), payload to vehicle
    method: str              #: "qp" (solved and polished), "qp-raw" (solver's answer), or
                             #: "fallback" (solver failed: the clamped closed form)
    failed: bool             #: whether the QP failed (the controller counts these)


def distribute_tensions(model: TeamModel, gains: TeamGains, demand: PayloadDemand,
                        yaw: float = 0.0) -> Distribution:
    """The cable forces for ``demand`` (module docstring, step 2): the QP of
    :func:`tension_problem` solved by :func:`program_distribution`, polished on its active
    set. On failure (infeasible wrench, solver error, non-finite input) it never raises: it
    returns the closed-form equality-constrained minimiser clamped into the bounds and cones
    (:func:`closed_form_distribution`; the wrench is then only approximately met) with
    ``failed`` set."""
    problem = tension_problem(model, gains, demand, yaw)
    forces, ok = program_distribution(problem, gains.solver)
    method = "qp"
    if ok:
        polished = _polish(problem, forces)
        if polished is None:
            method = "qp-raw"
        else:
            forces = polished
    else:
        method = "fallback"
        try:
            forces = _clamped(problem, closed_form_distribution(problem), gains)
        except (np.linalg.LinAlgError, ValueError):
            forces = np.full((model.count, 3), np.nan)
        if not np.all(np.isfinite(forces)):  # nothing to go on: hang at the spread, t_min
            forces = spread_directions(model, gains) * max(gains.tension_min, 1e-3)
    tensions = np.linalg.norm(forces, axis=1)
    return Distribution(forces, tensions, forces / tensions[:, None], method, not ok)


def vehicle_force(model: TeamModel, gains: TeamGains, index: int, payload: np.ndarray,
                  vehicle: np.ndarray, cable_force: np.ndarray, demand: PayloadDemand
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Vehicle ``index``'s desired thrust force (3, I) [N] and desired position (3) [m]
    (module docstring, step 3, docs/controllers.md#3-each-vehicle).

    The vehicle flies to ``p_d = q_i + c_i``, ``q_i = x + R a_i`` and ``c_i = l_i f_i /
    |f_i|``, as a point of the **formation**: the payload's translation, its rotation
    (``w = R W`` in I) carrying the attachment, and the payload's yaw rate ``psi'`` turning
    the cable with the nominal directions. Its reference velocity and feed-forward
    acceleration are that point's:

        v_d = x' + w x (R a_i) + psi' e3 x c_i
        a_d = a_c + alpha x (R a_i) + w x (w x R a_i) + psi'' e3 x c_i
              + psi'^2 e3 x (e3 x c_i)

    with ``a_c`` and ``alpha`` the payload's commanded linear and angular accelerations
    (``psi''`` taken as ``e3 . alpha``). Then the PD and Newton for the vehicle (``M_i p'' =
    M_i g e3 + F - f_i``): ``F = M_i (a_d - g e3 - w_v^2 (p - p_d) - 2 zeta_v w_v (p' - v_d))
    + f_i`` (diagonal gains: ``w_v`` horizontally, ``w_vz`` vertically), the cable force it
    must hold added. Each vehicle so carries its own part of the
    formation's motion, and the payload's loops see only the payload's inertia. A point
    payload has ``R = I``, ``W = 0``: ``v_d = x'``, ``a_d = a_c``."""
    S, V = PayloadState, PlantState
    payload, vehicle = np.asarray(payload, dtype=float), np.asarray(vehicle, dtype=float)
    cable_force = np.asarray(cable_force, dtype=float)
    cable = model.cable_lengths[index] * cable_force / np.linalg.norm(cable_force)
    p_d = payload[S.POSITION] + cable
    v_d = payload[S.VELOCITY].copy()
    a_d = np.array(demand.acceleration, dtype=float)
    if model.rigid:
        phi, theta, _ = payload[S.EULER]
        rot = rotation_matrix(*payload[S.EULER])
        arm = rot @ model.attachments[index]
        omega = rot @ payload[S.ANGULAR_VELOCITY]
        yaw_rate = euler_rates_kernel(phi, theta, *payload[S.ANGULAR_VELOCITY])[2]
        alpha = np.asarray(demand.angular_acceleration, dtype=float)
        turn = np.cross(_E3, cable)
        p_d += arm
        v_d += np.cross(omega, arm) + yaw_rate * turn
        a_d += (np.cross(alpha, arm) + np.cross(omega, np.cross(omega, arm))
                + alpha[2] * turn + yaw_rate * yaw_rate * np.cross(_E3, turn))
    e_p, e_v = vehicle[V.POSITION] - p_d, vehicle[V.VELOCITY] - v_d
    w = np.array([gains.vehicle_frequency, gains.vehicle_frequency,
                  gains.vehicle_vertical_frequency])
    zeta = np.array([gains.vehicle_damping, gains.vehicle_damping,
                     gains.vehicle_vertical_damping])
    mass = model.vehicle_masses[index]
    accel = a_d - w * w * e_p - 2.0 * zeta * w * e_v
    return mass * (accel - model.gravity * _E3) + cable_force, p_d


def vehicle_command(gains: TeamGains, constraints: ControlConstraints, vehicle: np.ndarray,
                    force: np.ndarray, last_angles: np.ndarray | None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The command ``u = (phi_dot, theta_dot, T)`` (3) for a desired thrust force ``force``
    at the vehicle's plant state ``vehicle`` (12, :class:`~slung_drake.layouts.PlantState`),
    and the desired angles (2), exactly as the single-vehicle geometric controller does:
    :func:`~slung_drake.control.geometric.force_command` (attitude of ``F``, tilt-limited;
    ``T = F . R e3``, Table 1-clipped) and :func:`~slung_drake.control.geometric.rate_command`
    (``k_R`` times the attitude error plus the desired angles' rate, here their backward
    difference over one update from ``last_angles``; none at the first update)."""
    vehicle = np.asarray(vehicle, dtype=float)
    if vehicle.shape != (NUM_PLANT_STATES,):
        raise ValueError(f"vehicle state must be ({NUM_PLANT_STATES},), got {vehicle.shape}")
    angles, thrust = force_command(np.asarray(force, dtype=float), vehicle[PlantState.PHI],
                                   vehicle[PlantState.THETA], gains.tilt_max, constraints)
    feed = (np.zeros(2) if last_angles is None or np.isnan(last_angles[0])
            else (angles - last_angles) / gains.control_period)
    x = prediction_state(vehicle, np.zeros(4))
    u = np.empty(NUM_INPUTS)
    u[Input.RATES] = rate_command(GeometricGains(attitude_rate=gains.vehicle_attitude_rate),
                                  constraints, x,
                                  angles, feed)
    u[Input.THRUST] = thrust
    return u, angles

