"""The steady-state target a constant disturbance asks for: offset-free control's correction.

Both controllers regulate towards a reference whose angles and load offset assume still air
(the quad level, the load straight below) and towards the hover input. Under a constant
disturbance ``d = (f_q, f_l)`` [N] (forces in I on quad and load, z down) that state is not
an equilibrium: holding the quad at the reference position needs the tilt, thrust and load
angle of :meth:`slung_drake.physics.dynamics.PredictionModel.equilibrium`. A controller that still
drives the angles and the load towards zero settles where the cost of the position error
balances theirs: the steady offset of the paper's scenario 2. Moving the target to the
disturbed equilibrium removes it (docs/estimation.md#offset-free-control).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from slung_drake.physics.dynamics import PredictionModel

__all__ = ["target_correction"]


def target_correction(model: PredictionModel, disturbance: Sequence[float]
                      ) -> tuple[np.ndarray, np.ndarray]:
    """``(dx (12,), u_s (3,))``: what to add to a still-air reference state, and the input
    to regulate towards, under the constant disturbance forces ``disturbance`` (6,) [N].

    ``dx`` is nonzero only in roll, pitch and the load offset (r, s): the equilibrium's minus
    still air's. Exact for a hover reference; for a moving reference it is the correction of
    the hover it passes through (the disturbance is small next to the manoeuvre's forces).
    """
    origin = (0.0, 0.0, 0.0)
    disturbed, u_s = model.equilibrium(origin, disturbance)
    return disturbed - model.hover_state(origin), u_s
