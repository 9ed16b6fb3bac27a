"""The cooperative team controller's gains and bounds (docs/team_control.md#gains).

:class:`TeamGains` is read by :mod:`slung_drake.team_control` and
:class:`slung_drake.systems.team_geometric.TeamGeometricController`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from slung_drake.params.base import (
    NON_NEGATIVE,
    POSITIVE,
    ParamSet,
    Range,
    choice_field,
    ranged,
)

__all__ = ["TENSION_SOLVERS", "TeamGains"]

#: Solvers the tension QP may use through Drake's ``MathematicalProgram``.
TENSION_SOLVERS = ("clarabel", "osqp")


@dataclass(frozen=True)
class TeamGains(ParamSet):
    """The cooperative controller's gains and bounds (docs/team_control.md#gains).

    Time-scale separation from the inside out: the vehicles' attitude loop at 20 rad/s
    (docs/attitude_loop.md), the vehicle position loop at 4 rad/s horizontally and 2 rad/s
    vertically, the payload loops at 1 rad/s, critically damped; checked on the sampled closed
    loop's poles for point and rigid payloads.
    """

    payload_frequency: float = ranged(1.0, POSITIVE, "payload position loop w_x [rad/s]")
    payload_damping: float = ranged(1.0, POSITIVE, "its damping ratio (1: critical)")
    attitude_frequency: float = ranged(1.0, POSITIVE,
                                       "payload attitude loop w_R [rad/s] (rigid payload)")
    attitude_damping: float = ranged(1.0, POSITIVE, "its damping ratio")
    vehicle_frequency: float = ranged(4.0, POSITIVE,
                                      "vehicle position loop w_v [rad/s], horizontally")
    vehicle_damping: float = ranged(1.0, POSITIVE, "its damping ratio")
    #: the vehicle loop vertically (through the thrust alone): softer than horizontally, since
    #: a stiff vertical loop fights a rigid payload's roll and pitch (docs/team_control.md)
    vehicle_vertical_frequency: float = ranged(2.0, POSITIVE,
                                               "vehicle position loop w_vz [rad/s], vertically")
    vehicle_vertical_damping: float = ranged(1.0, POSITIVE, "its damping ratio")
    vehicle_attitude_rate: float = ranged(2.0, POSITIVE,
                                          "k_R [1/s]: vehicle attitude error to rate command")
    tilt_max: float = ranged(0.6, Range(0.0, math.pi / 2, lo_open=True),
                             "largest commanded vehicle roll or pitch [rad]")
    spread_angle: float = ranged(math.radians(30.0), Range(0.0, math.pi / 2, hi_open=True),
                                 "nominal cable angle from the vertical [rad]")
    cone_half_angle: float = ranged(math.radians(10.0), Range(0.0, math.pi / 2, lo_open=True,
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
