"""Aerodynamic drag shared by the quad body and the load.

``F = 0.5 rho Cd A |v_rel| v_rel`` with ``v_rel = wind - velocity`` (the air's velocity relative
to the body, both in the inertial frame, m/s), so drag pushes the body along the relative wind.
Units: rho [kg/m^3], Cd [-], A [m^2], F [N].
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import register_jitable

__all__ = ["STILL_AIR", "drag_force", "drag_gain", "gained_drag"]

#: Wind of still air (3,) [m/s], read-only: what a block reads from an unconnected wind input.
STILL_AIR = np.zeros(3)
STILL_AIR.setflags(write=False)


def drag_gain(drag_coeff: float, area: float, air_density: float) -> float:
    """``0.5 rho Cd A`` [kg/m]: the drag force is this times ``|v_rel| v_rel``."""
    return 0.5 * air_density * drag_coeff * area


@register_jitable  # also compiled where a numba kernel calls it
def gained_drag(gain: float, v_rel: np.ndarray) -> np.ndarray:
    """``gain |v_rel| v_rel`` [N]: one body's drag for the air's velocity relative to it (3,)
    [m/s] and its :func:`drag_gain` (0 for no drag)."""
    return gain * math.sqrt(v_rel[0] ** 2 + v_rel[1] ** 2 + v_rel[2] ** 2) * v_rel


def drag_force(velocity: np.ndarray, wind: np.ndarray, drag_coeff: float, area: float,
               air_density: float) -> np.ndarray:
    """Quadratic drag on a body moving at ``velocity`` through air moving at ``wind`` [N].

    ``velocity`` and ``wind`` are (3,) or (K, 3) (one row per sample); the result has their
    broadcast shape.
    """
    v_rel = np.asarray(wind, dtype=float) - np.asarray(velocity, dtype=float)
    speed = np.linalg.norm(v_rel, axis=-1, keepdims=True)
    return drag_gain(drag_coeff, area, air_density) * speed * v_rel
