"""The cable as it is: taut on its sphere or slack inside it, and the jerk when it snaps taut.

Pure functions of the load's offset, used by :class:`slung_drake.systems.slung_load.SlungLoad`
for its modes and transitions, and tested alone (derivation: docs/slung_load.md#the-cable-as-it-is).

Frames, units and signs: the inertial frame I (x forward, y right, **z down**), SI units.
``rho = p_load - p_quad`` is the load's offset from the quad's CoG in I, ``rho_dot`` its rate;
the cable of length l is taut on the sphere ``|rho| = l`` and slack inside it. ``zeta`` (the
third component of rho) is the load's depth below the quad: positive below its horizontal
plane, negative above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["CHART_EXIT_DEPTH", "CHART_ENTRY_DEPTH", "VIEW_RADIUS", "REBOUND_SPEED_MIN",
           "Snap", "snap", "project_onto_sphere", "controller_view", "inside_view"]

#: The taut load leaves the lower-hemisphere chart (r, s) for the whole offset when its depth
#: falls below this fraction of l (60 degrees from the vertical): far from the chart's
#: singularity at the quad's plane, where zeta_dot = -(r r_dot + s s_dot) / zeta diverges.
CHART_EXIT_DEPTH = 0.5
#: ... and returns to the chart when taut and deeper than this fraction of l (45.6 degrees):
#: the gap between the two is the hysteresis that keeps a load near 60 degrees from switching
#: back and forth every step.
CHART_ENTRY_DEPTH = 0.7
#: The controllers' view keeps the horizontal offset within this fraction of l
#: (:func:`controller_view`): 78.5 degrees of swing, where the prediction model's zeta_dot is
#: still finite (about 5 times the horizontal rate).
VIEW_RADIUS = 0.98
#: A rebound slower than this [m/s] is absorbed (the snap is made plastic), as physics engines
#: cut bounces below a threshold speed: without it a load resting against its cable with
#: restitution > 0 bounces infinitely often in finite time (Zeno).
REBOUND_SPEED_MIN = 0.05


@dataclass(frozen=True)
class Snap:
    """The cable snapping taut: the impulse that removes the outward relative velocity."""

    rho_dot: np.ndarray         #: the offset's rate after the snap, in I [m/s]
    quad_velocity_change: np.ndarray  #: the quad's velocity jump, in I [m/s]
    radial_speed: float         #: v_r, the outward relative speed before the snap [m/s]
    restitution: float          #: the coefficient applied (0 when the rebound was absorbed)
    impulse: float              #: the cable's impulse on each body [N s], mu (1 + e) v_r


def snap(rho: np.ndarray, rho_dot: np.ndarray, quad_mass: float, load_mass: float,
         restitution: float) -> Snap:
    """The jerk of an inextensible cable snapping taut, as an impulse along it.

    With ``n = rho / |rho|`` and ``v_r = n . rho_dot > 0`` the outward relative speed, the
    cable's impulse ``J n`` on the quad (and ``-J n`` on the load) takes the relative velocity
    along the cable from ``v_r`` to ``-e v_r``: ``J = mu (1 + e) v_r`` with
    ``mu = M m / (M + m)``. Linear momentum is conserved (the impulses are equal and opposite)
    and the kinetic energy lost is ``(1 - e^2) mu v_r^2 / 2``. ``e`` is ``restitution``, or 0
    when ``e v_r`` is below :data:`REBOUND_SPEED_MIN`.
    """
    distance = math.sqrt(float(rho @ rho))
    n = rho / distance
    radial_speed = float(n @ rho_dot)
    e = restitution if restitution * radial_speed >= REBOUND_SPEED_MIN else 0.0
    mu = quad_mass * load_mass / (quad_mass + load_mass)
    impulse = mu * (1.0 + e) * radial_speed
    return Snap(rho_dot=rho_dot - (1.0 + e) * radial_speed * n,
                quad_velocity_change=(impulse / quad_mass) * n,
                radial_speed=radial_speed, restitution=e, impulse=impulse)


def project_onto_sphere(rho: np.ndarray, rho_dot: np.ndarray, cable_length: float
                        ) -> tuple[np.ndarray, np.ndarray]:
    """``rho`` moved radially onto ``|rho| = l`` and ``rho_dot`` made tangent to it: the
    taut cable's constraint, restored after integration drift (a step's worth, ~1e-9 m)."""
    distance = math.sqrt(float(rho @ rho))
    n = rho / distance
    return n * cable_length, rho_dot - float(n @ rho_dot) * n


def controller_view(rho: np.ndarray, rho_dot: np.ndarray, cable_length: float
                    ) -> tuple[float, float, float, float]:
    """The load as the controllers' layout ``(r, s, r_dot, s_dot)`` shows it [m, m/s].

    The layout is the offset's horizontal part and its rate, the load assumed on the lower
    half of the sphere. On the lower half and taut that is exact. Elsewhere (above the quad's
    plane, or slack inside the sphere) the horizontal part is still the measured one, so the
    controllers see the load where it is seen from above: its mirror image below the plane, or
    the taut load with that horizontal offset, kept inside the view (:func:`inside_view`).
    """
    return inside_view(float(rho[0]), float(rho[1]), float(rho_dot[0]), float(rho_dot[1]),
                       cable_length)


def inside_view(r: float, s: float, r_dot: float, s_dot: float, cable_length: float
                ) -> tuple[float, float, float, float]:
    """``(r, s, r_dot, s_dot)`` [m, m/s] with the horizontal offset kept within
    :data:`VIEW_RADIUS` l (a horizontal offset at the sphere's edge has no chart) and, where it
    is cut there, the outward part of its rate removed."""
    radius = math.hypot(r, s)
    limit = VIEW_RADIUS * cable_length
    if radius > limit:
        hr, hs = r / radius, s / radius
        r, s = hr * limit, hs * limit
        outward = hr * r_dot + hs * s_dot
        if outward > 0.0:
            r_dot, s_dot = r_dot - outward * hr, s_dot - outward * hs
    return r, s, r_dot, s_dot
