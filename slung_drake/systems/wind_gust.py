"""``WindGust``: the MIL-F-8785C discrete gust (docs/model.md#wind-gust) as a Drake source block.

Frames, units and signs
-----------------------
The output ``"wind"`` (3) is the air's velocity in the inertial frame I (x forward, y right,
**z down**) in m/s; a positive x component blows towards +x. It is what the drag model
:func:`slung_drake.physics.aero.drag_force` takes as ``wind``.

Profile, per axis i with amplitude ``V_m,i``::

    V_i(t) = 0                                    t < t0
    V_i(t) = (V_m,i / 2) (1 - cos(pi x / d_m))    0 <= x <= d_m
    V_i(t) = V_m,i                                x > d_m

where ``x`` is the distance flown into the gust since ``t0``. A hovering vehicle flies no
distance, so the rise must be given in time: either directly as ``rise_time`` ``T_r`` (then
``x / d_m = (t - t0) / T_r``), or as the gust length ``d_m`` with a nominal airspeed ``V_a``
(``x = V_a (t - t0)``, the gust front advected past the vehicle at ``V_a``; a frozen-gust
reading). The defaults are the common ones, ``t0 = 5 s``, ``d_m = 120 m``,
``V_m = (3.5, 0, 0) m/s``, with a nominal airspeed of 40 m/s chosen here (the paper gives none)
so that the rise lasts 3 s, which fits the 10 s window of the paper's Figure 7.

Smoothness: the profile is C1 everywhere (its slope ``pi V_m / (2 T_r) sin(pi (t - t0) / T_r)``
is zero at both ends of the rise); only its second derivative jumps, at ``t0`` and
``t0 + T_r``. Error-controlled integrators handle that without special treatment, so the block
declares no events (a Drake witness function would also force every user to call
``Context.SetAccuracy``).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from slung_drake.params import GustParams

__all__ = ["WindGust", "gust_wind"]

def gust_wind(params: GustParams, t: float) -> np.ndarray:
    """The gust's wind velocity in I at time ``t`` [s] -> (3,) [m/s] (module docstring)."""
    fraction = (t - params.start_time) / params.rise_duration  # x / d_m
    if fraction <= 0.0:
        shape = 0.0
    elif fraction >= 1.0:
        shape = 1.0
    else:
        shape = 0.5 * (1.0 - math.cos(math.pi * fraction))
    return shape * np.asarray(params.amplitude, dtype=float)


class WindGust(LeafSystem):
    """Source with output ``"wind"`` (3, inertial, m/s) = :func:`gust_wind` at the context time.

    .. pydrake_system::

        name: WindGust
        output_ports:
        - wind
    """

    def __init__(self, params: GustParams) -> None:
        super().__init__()
        if not isinstance(params, GustParams):
            raise TypeError(f"WindGust: params must be a GustParams, got {type(params).__name__}")
        self.params = params
        self.DeclareVectorOutputPort("wind", 3, self._calc_wind, {self.time_ticket()})

    def _calc_wind(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(gust_wind(self.params, context.get_time()))
