"""``StateMeasurement``: the controllers' 12-state measurement, perfect state feedback (y = x).

The paper feeds the states straight back to the top-level controller, without sensor noise or
an observer (paper section 4; docs/model.md#simulation-framework). This block only converts
between layouts, with :func:`slung_drake.layouts.prediction_state`:

* input ``"plant_state"`` (12, detailed-plant layout :class:`~slung_drake.layouts.PlantState`):
  position (x, y, z) [m] in the inertial frame (z down), Euler angles (phi, theta, psi) [rad]
  (``R = Rz Ry Rx``), inertial velocity (vx, vy, vz) [m/s], body rates [rad/s];
* input ``"load_state"`` (4, ``SlungLoad`` order :class:`~slung_drake.layouts.LoadState`): load
  offset (r, s) [m] from the quad's CoG along inertial x and y, and its rate (r_dot, s_dot)
  [m/s];
* output ``"prediction_state"`` (12, prediction-model layout
  :class:`~slung_drake.layouts.PredictionState`): ``(x, y, z, vx, vy, vz, phi, theta, r, s,
  r_dot, s_dot)``.

Yaw and the body rates are not part of the prediction model's state and are dropped.
The output depends on both inputs (direct feedthrough), and on nothing else.
"""

from __future__ import annotations

from pydrake.systems.framework import BasicVector, Context, LeafSystem

from slung_drake.layouts import (
    NUM_LOAD_STATES,
    NUM_PLANT_STATES,
    NUM_PREDICTION_STATES,
    PlantState,
    PredictionState,
    prediction_state,
)

__all__ = ["StateMeasurement"]


class StateMeasurement(LeafSystem):
    """Assembles the prediction-model state from the plant and load states (module docstring).

    .. pydrake_system::

        name: StateMeasurement
        input_ports:
        - plant_state
        - load_state
        output_ports:
        - prediction_state
    """

    def __init__(self) -> None:
        super().__init__()
        self._plant = self.DeclareVectorInputPort(PlantState.PORT, NUM_PLANT_STATES)
        self._load = self.DeclareVectorInputPort("load_state", NUM_LOAD_STATES)
        self.DeclareVectorOutputPort(PredictionState.PORT, NUM_PREDICTION_STATES,
                                     self._calc_state, {self._plant.ticket(), self._load.ticket()})

    def _calc_state(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(prediction_state(self._plant.Eval(context), self._load.Eval(context)))
