"""A team of vehicles carrying one payload: the payload, each vehicle's cable, the team's
spacing and tension bounds, and where the flight starts
(docs/model.md#teams-several-vehicles-one-payload).

Frames and units: the paper's inertial frame I (x forward, y right, **z down**), SI units;
the payload's body frame B has its origin at the payload's centre of mass and is level (z
down) at zero roll, pitch and yaw (ZYX, ``R = Rz(psi) Ry(theta) Rx(phi)`` from B to I, as
the quad's). Attachments are in B. Angles in files are in the units their names say
(``cable_angle_deg`` in degrees, everything else in radians). :class:`TeamGains` are the
cooperative team controller's gains and bounds (docs/controllers.md#teams), read by
:mod:`slung_drake.control.team` and
:class:`slung_drake.systems.team_geometric.TeamGeometricController`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from slung_drake.params.base import NON_NEGATIVE, POSITIVE, ParamSet, Range, choice_field, ranged
from slung_drake.params.physical import COORDINATE, EnvironmentParams, VehicleParams

__all__ = ["PAYLOAD_KINDS", "PAYLOAD_SHAPES", "PayloadParams", "TeamMember", "TeamParams",
           "TeamInitial", "rotor_span", "default_max_tension", "TENSION_SOLVERS", "TeamGains",
           "TeamWeights", "TEAM_NMPC_DEFAULTS", "TEAM_NMPC_KEYS", "even_team"]

#: ``"point"``: every cable at the payload's one point, no attitude; ``"rigid"``: a 6-DoF body.
PAYLOAD_KINDS: tuple[str, ...] = ("point", "rigid")
#: How the payload is drawn (and what its drag area and clearance are computed from).
PAYLOAD_SHAPES: tuple[str, ...] = ("point", "bar", "triangle", "box")
_ATTACHMENT = Range(-10.0, 10.0)
_TILT = Range(-math.pi / 2, math.pi / 2, lo_open=True, hi_open=True)


@dataclass(frozen=True)
class PayloadParams(ParamSet):
    """The payload a team carries (a scenario's ``[payload]``).

    ``size`` is the shape's extent along the body axes [m]: a ``"box"``'s edges, a
    ``"bar"``'s length along x with its thickness in y and z, a ``"triangle"``'s plate (the
    circumscribed box of an equilateral triangle, one corner along +x), a ``"point"``'s sphere
    diameter (``size[0]``). The drag area is the mean of the three face areas of that box (a
    sphere's disc for a point): the paper's drag is isotropic, ``Cd A |v| v / 2``, so one
    area stands for every direction; a plate is over-estimated edge-on and under-estimated
    face-on by at most a factor of three.
    """

    kind: str = choice_field("point", PAYLOAD_KINDS, "point mass or rigid body")
    mass: float = ranged(3.0, POSITIVE, "payload mass m [kg]")
    inertia: tuple[float, float, float] = ranged(
        (0.08, 0.08, 0.15), POSITIVE,
        "principal moments of inertia about the body axes [kg m^2] (rigid payloads only)")
    shape: str = choice_field("point", PAYLOAD_SHAPES, "how it is drawn")
    size: tuple[float, float, float] = ranged(
        (0.2, 0.2, 0.2), Range(0.0, 20.0, lo_open=True), "extent along the body axes [m]")
    drag_coeff: float = ranged(1.0, NON_NEGATIVE, "payload drag coefficient Cd [-]")

    @property
    def drag_area(self) -> float:
        """The isotropic drag area [m^2] (class docstring)."""
        a, b, c = self.size
        if self.shape == "point":
            return math.pi * a * a / 4.0
        return (a * b + b * c + a * c) / 3.0

    @property
    def rigid(self) -> bool:
        return self.kind == "rigid"

    @property
    def reach(self) -> float:
        """The radius of its bounding sphere about the centre [m], in any attitude: half the
        box's diagonal (a point's: its radius). Ground contact and clearance use it."""
        if self.shape == "point":
            return 0.5 * self.size[0]
        return 0.5 * float(np.linalg.norm(self.size))


@dataclass(frozen=True)
class TeamMember(ParamSet):
    """One vehicle of a team (a ``[[vehicles]]`` table): where its cable holds the payload.

    Every vehicle is the scenario's ``[vehicle]`` with its low-level loop; only the cable is
    its own."""

    attachment: tuple[float, float, float] = ranged(
        (0.0, 0.0, 0.0), _ATTACHMENT, "cable attachment in the payload body frame [m] (z down)")
    cable_length: float = ranged(1.0, Range(0.0, 100.0, lo_open=True), "cable length l [m]")
    restitution: float = ranged(
        0.0, Range(0.0, 1.0),
        "coefficient of restitution e [-] of this cable snapping taut (docs/slung_load.md)")


def even_team(members: Sequence[TeamMember], count: int) -> tuple[TeamMember, ...]:
    """A team of ``count`` vehicles made from ``members``' (a sweep's ``vehicles.count``).

    ``count`` equal to ``len(members)`` gives ``members`` themselves. Otherwise every new
    vehicle gets the mean cable length and the mean restitution of ``members``, and its
    attachment [m, body frame] on the circle of the mean horizontal radius of ``members``'
    attachments at their mean height (body z), evenly in azimuth: vehicle k (0-based) at
    ``psi_0 + 2 pi k / count``, where ``psi_0`` is the azimuth of the first member's attachment
    (0 when it is within 1 mm of the centre's vertical, as :func:`spread_directions`). A point
    payload's attachments are all ``[0, 0, 0]`` (the scenario reader's rule), so are the new.
    """
    if count == len(members):
        return tuple(members)
    attachments = np.array([m.attachment for m in members], dtype=float)
    radius = float(np.mean(np.hypot(attachments[:, 0], attachments[:, 1])))
    height = float(np.mean(attachments[:, 2]))
    first = attachments[0, :2]
    phase = math.atan2(first[1], first[0]) if np.hypot(*first) > 1e-3 else 0.0
    length = float(np.mean([m.cable_length for m in members]))
    restitution = float(np.mean([m.restitution for m in members]))
    team = []
    for k in range(count):
        azimuth = phase + 2.0 * math.pi * k / count
        team.append(TeamMember(
            attachment=(radius * math.cos(azimuth), radius * math.sin(azimuth), height),
            cable_length=length, restitution=restitution))
    return tuple(team)


def rotor_span(vehicle: VehicleParams) -> float:
    """The vehicle's rotor span [m]: tip to tip across two opposite rotors, ``2 (d + R)``
    (0.96 m for the X-4). Two vehicles closer than this between centres would cross blades."""
    return 2.0 * (vehicle.arm_length + vehicle.rotor_radius)


def default_max_tension(vehicle: VehicleParams, env: EnvironmentParams, thrust_limit: float,
                        spread: float) -> float:
    """The default ceiling of a cable's tension [N]: the tension at which a vehicle holding
    its cable at the spread ``spread`` [rad] needs ``thrust_limit`` [N] (Table 1's strongest,
    ``1.6 M g``): ``|M g e3 + t (cos a e3 - sin a o)| = T`` gives ``t = -M g cos a + sqrt(T^2
    - (M g sin a)^2)`` (25.7 N for the X-4 at 30 deg). A vehicle's thrust above the weight it
    carries on the cable is then what Table 1 allows."""
    weight = vehicle.mass * env.gravity
    return -weight * math.cos(spread) + math.sqrt(
        max(thrust_limit ** 2 - (weight * math.sin(spread)) ** 2, 0.0))


@dataclass(frozen=True)
class TeamParams(ParamSet):
    """How the team holds the payload (a scenario's ``[team]``).

    ``cable_angle_deg`` is the start's spread, and the spread the controllers hold: each cable
    this far from vertical, its vehicle radially outward from the payload's centre through
    the attachment (a point payload, or an attachment at the centre: evenly in azimuth,
    vehicle 1 along +x). ``min_vehicle_distance`` is checked against the rotor span and the
    start geometry when the file is read. The tension bounds [N] are what the controllers
    distribute within: taut with ``min_tension``'s margin, never more than ``max_tension``
    (default :func:`default_max_tension`; 0 in a file means that default).
    """

    cable_angle_deg: float = ranged(30.0, Range(0.0, 75.0), "cable angle from vertical [deg]")
    min_vehicle_distance: float = ranged(
        1.2, Range(0.0, 1e3, lo_open=True), "least distance between vehicle centres [m]")
    min_tension: float = ranged(1.0, NON_NEGATIVE, "least tension a controller plans [N]")
    max_tension: float = ranged(0.0, NON_NEGATIVE,
                                "most tension a controller plans [N] (0: the default)")
    #: 30 deg: a plate tilted more than this spills what it carries; the NMPC plans within it
    max_payload_tilt_deg: float = ranged(30.0, Range(0.0, 89.0, lo_open=True),
                                         "largest payload roll or pitch a controller plans "
                                         "[deg] (rigid payloads)")

    @property
    def cable_angle(self) -> float:
        """The spread [rad]."""
        return math.radians(self.cable_angle_deg)

    @property
    def max_payload_tilt(self) -> float:
        """The payload's roll and pitch bound [rad]."""
        return math.radians(self.max_payload_tilt_deg)


@dataclass(frozen=True)
class TeamInitial(ParamSet):
    """Where a team's flight starts (a team scenario's ``[initial]``): the payload at rest at
    ``payload_position`` with attitude ``payload_rpy``, every cable taut at the spread of
    :class:`TeamParams`, every vehicle level and at rest."""

    payload_position: tuple[float, float, float] = ranged(
        (0.0, 0.0, -2.0), COORDINATE, "payload position [m] (z down)")
    payload_rpy: tuple[float, float, float] = ranged(
        (0.0, 0.0, 0.0), _TILT, "payload roll, pitch, yaw [rad] (ZYX)")


def spread_directions(attachments: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Unit horizontal directions (N, 3) in I from the payload's centre through each
    attachment, ``R a_i`` projected on the horizontal plane; evenly in azimuth (vehicle 1
    along +x) where an attachment is within 1 mm of the vertical through the centre."""
    count = len(attachments)
    out = np.zeros((count, 3))
    for i, a in enumerate(attachments):
        radial = (rotation @ a)[:2]
        norm = float(np.hypot(*radial))
        angle = math.atan2(radial[1], radial[0]) if norm > 1e-3 else 2.0 * math.pi * i / count
        out[i, :2] = math.cos(angle), math.sin(angle)
    return out


#: A team file's ``[nmpc]`` defaults where they differ from one vehicle's (NmpcSettings): a
#: 2 s horizon of 20 intervals (the payload's pendulum period on 1 m cables is 2 s), updates
#: at 50 Hz as for one vehicle, and no rate-change weight: the team OCP weighs only its
#: first input's change (a penalty between later inputs would couple the Riccati stages),
#: and that alone made team_plate's flight oscillate into motor clipping (rates alternating
#: +-3 rad/s within 3 s at 10; payload RMSD 0.05 m over 6 s without it, no clipping). The
#: team NMPC's QP is always the Riccati interior point and its integrator RK4, so a team
#: file's ``[nmpc]`` takes only TEAM_NMPC_KEYS.
TEAM_NMPC_DEFAULTS: dict[str, float | int | str] = {"horizon": 20, "step": 0.1,
                                                    "control_period": 0.02,
                                                    "rate_change_weight": 0.0}
#: The ``[nmpc]`` keys a team file may set.
TEAM_NMPC_KEYS: tuple[str, ...] = (
    "solver", "horizon", "step", "substeps", "control_period", "max_iterations", "time_budget",
    "tolerance", "constraint_tolerance", "nlp_cost_scale", "nlp_chunk", "rate_change_weight")

#: Solvers the tension QP may use through Drake's ``MathematicalProgram``.
TENSION_SOLVERS = ("clarabel", "osqp")


@dataclass(frozen=True)
class TeamGains(ParamSet):
    """The cooperative controller's gains and bounds (docs/controllers.md#team-gains).

    Time-scale separation from the inside out: the vehicles' attitude loop at 20 rad/s
    (docs/attitude_loop.md), the vehicle position loop at 4 rad/s horizontally and 2 rad/s
    vertically, the payload loops at 1 rad/s, critically damped; checked on the sampled closed
    loop's poles for point and rigid payloads.
    """

    payload_frequency: float = ranged(1.0, POSITIVE, "payload position loop w_x [rad/s]")
    payload_damping: float = ranged(1.0, POSITIVE, "its damping ratio (1: critical)")
    #: 1.5 rad/s, not the first analysis's 1: on the detailed plant team_plate's attitude RMSD
    #: is 0.082 rad against 0.113 at 1 rad/s (0.061 at 2, where the sampled loop's least
    #: damping falls from 0.33 to 0.20; docs/controllers.md#teams)
    attitude_frequency: float = ranged(1.5, POSITIVE,
                                       "payload attitude loop w_R [rad/s] (rigid payload)")
    attitude_damping: float = ranged(1.0, POSITIVE, "its damping ratio")
    vehicle_frequency: float = ranged(4.0, POSITIVE,
                                      "vehicle position loop w_v [rad/s], horizontally")
    vehicle_damping: float = ranged(1.0, POSITIVE, "its damping ratio")
    #: the vehicle loop vertically (through the thrust alone): softer than horizontally, since
    #: a stiff vertical loop fights a rigid payload's roll and pitch (docs/controllers.md#teams)
    vehicle_vertical_frequency: float = ranged(2.0, POSITIVE,
                                               "vehicle position loop w_vz [rad/s], vertically")
    vehicle_vertical_damping: float = ranged(1.0, POSITIVE, "its damping ratio")
    vehicle_attitude_rate: float = ranged(2.0, POSITIVE,
                                          "k_R [1/s]: vehicle attitude error to rate command")
    tilt_max: float = ranged(0.6, Range(0.0, math.pi / 2, lo_open=True),
                             "largest commanded vehicle roll or pitch [rad]")
    spread_angle: float = ranged(math.radians(30.0), Range(0.0, math.pi / 2, hi_open=True),
                                 "nominal cable angle from the vertical [rad]")
    #: 17 deg, not 10: at 10 the figure-eight's wrenches left the QP infeasible at 24 of its
    #: 1,500 updates (each flown on the clamped fallback); at 17, none
    cone_half_angle: float = ranged(math.radians(17.0), Range(0.0, math.pi / 2, lo_open=True,
                                                              hi_open=True),
                                    "largest cable-force angle from its nominal direction "
                                    "[rad]")
    tension_min: float = ranged(1.0, NON_NEGATIVE, "least cable tension t_min [N]")
    #: an X-4 (4 kg) holding a cable at 30 deg reaches Table 1's 1.6 M g at t = 25.7 N
    tension_max: float = ranged(25.0, POSITIVE, "largest cable tension t_max [N]")
    share_weight: float = ranged(0.01, POSITIVE, "weight of equal sharing in the QP [-]")
    solver: str = choice_field("clarabel", TENSION_SOLVERS, "the tension QP's solver")
    control_period: float = ranged(0.01, POSITIVE, "update period [s]")

    def _check_relations(self) -> None:
        if self.spread_angle + self.cone_half_angle >= math.pi / 2:
            self._fail("cone_half_angle", self.cone_half_angle,
                       "less than pi/2 - spread_angle (cables stay below the payload's plane)")
        if self.tension_min >= self.tension_max * math.cos(self.cone_half_angle):
            self._fail("tension_min", self.tension_min,
                       "less than tension_max cos(cone_half_angle)")


@dataclass(frozen=True)
class TeamWeights(ParamSet):
    """The team LQR's diagonal weights (docs/controllers.md#team-lqr), by Bryson's rule: each
    weight is ``1 / e^2`` for the error ``e`` (in the field's unit) the team accepts, so the
    defaults read as 5 cm of payload position, 0.5 m/s of its velocity, 0.05 rad of its
    attitude, 0.5 rad/s of its body rates, 0.3 m of each vehicle's position, 1 m/s of its
    velocity, 0.3 rad of its roll and pitch, 2 rad/s of commanded rate and 10 N of thrust;
    the team NMPC also weighs 2 N of each cable's tension off its hover share.
    The payload's 5 cm and 0.05 rad, not the first analysis's 0.1 m and 0.1 rad: the figure-
    eight's RMSD falls from 0.187 m and 0.119 rad to 0.141 m and 0.089 rad, while the sampled
    loop with the attitude loop's lag keeps a least damping of 0.15 (3 cm and 0.03 rad: 0.09).

    Q is laid out as :class:`slung_drake.layouts.TeamPredictionLayout` (the attitude weights
    only for a rigid payload), R as each vehicle's ``(phi_dot, theta_dot, T)``.
    """

    payload_position: float = ranged(400.0, POSITIVE, "payload position [1/m^2]")
    payload_velocity: float = ranged(4.0, POSITIVE, "payload velocity [s^2/m^2]")
    payload_attitude: float = ranged(400.0, POSITIVE, "payload roll, pitch, yaw [1/rad^2]")
    payload_rate: float = ranged(4.0, POSITIVE, "payload body rates [s^2/rad^2]")
    vehicle_position: float = ranged(11.0, POSITIVE, "each vehicle's position [1/m^2]")
    vehicle_velocity: float = ranged(1.0, POSITIVE, "each vehicle's velocity [s^2/m^2]")
    vehicle_angle: float = ranged(11.0, POSITIVE, "each vehicle's roll and pitch [1/rad^2]")
    rate_input: float = ranged(0.25, POSITIVE, "commanded roll and pitch rates [s^2/rad^2]")
    thrust_input: float = ranged(0.01, POSITIVE, "commanded thrust [1/N^2]")
    #: the team NMPC only (the LQR's state has no tensions): a cable's tension against its
    #: hover share, 2 N accepted. Without it a team with more cables than the payload needs
    #: (six on a box) is free to shift its weight between them, and the NMPC's plans ran
    #: cables at their planned floor, which the plant then pulled 0.7 N below
    tension_share: float = ranged(0.25, NON_NEGATIVE,
                                  "each cable's tension against its hover share [1/N^2] "
                                  "(team NMPC)")

    def Q(self, num_vehicles: int, rigid: bool) -> np.ndarray:
        """The state weight (n, n) for a team of ``num_vehicles`` on a point or rigid payload."""
        payload = [self.payload_position] * 3 + (
            [self.payload_attitude] * 3 + [self.payload_velocity] * 3
            + [self.payload_rate] * 3 if rigid else [self.payload_velocity] * 3)
        vehicle = ([self.vehicle_position] * 3 + [self.vehicle_velocity] * 3
                   + [self.vehicle_angle] * 2)
        return np.diag(payload + vehicle * num_vehicles)

    def R(self, num_vehicles: int) -> np.ndarray:
        """The input weight (3N, 3N)."""
        return np.diag([self.rate_input, self.rate_input, self.thrust_input] * num_vehicles)
