"""``CableBelief``: the measured or estimated state seen on the cable the controllers believe in.

A controller designed on a believed cable length (a scenario's ``[model]``, or the length the
estimator identifies, docs/estimation.md#wrong-models) is fed a state whose load offset lies on
another cable: the true one (perfect feedback) or the estimator's identified one. This block
keeps what is measured, the cable's direction and its angular rate, and puts the load on the
controllers' cable: (r, s, r_dot, s_dot) scaled by ``l_target / l_source``
(:func:`slung_drake.physics.dynamics.rescaled_cable`). An offset the believed cable could not hold
(``r^2 + s^2 >= l_target^2``) never arises: a direction is always a point of the sphere.

Ports (prediction-model layout :class:`~slung_drake.layouts.PredictionState`, inertial frame z
down, SI units):

* input ``"prediction_state"`` (12): the state with its load on the source cable;
* input ``"source_parameters"`` (2: m [kg], l [m]), only when the source length is not fixed
  (the estimator identifies it): the source cable is its l;
* input ``"target_parameters"`` (2), only when the target length is not fixed (an adaptive
  controller flies on the identified length): the target cable is its l;
* output ``"prediction_state"`` (12): the same state with the load on the target cable.

Direct feedthrough from every input; no state.
"""

from __future__ import annotations

from pydrake.systems.framework import BasicVector, Context, LeafSystem

from slung_drake.layouts import NUM_PREDICTION_STATES, PredictionState
from slung_drake.physics.dynamics import rescaled_cable

__all__ = ["CableBelief"]

_LENGTH = 1  # index of l in a (m, l) parameter vector


class CableBelief(LeafSystem):
    """Rescales the load offset from a source cable to a target cable (module docstring).

    .. pydrake_system::

        name: CableBelief
        input_ports:
        - prediction_state
        - source_parameters
        - target_parameters
        output_ports:
        - prediction_state

    ``source_length`` / ``target_length`` [m]: the fixed cable lengths, or None for one read
    from the ``source_parameters`` / ``target_parameters`` input (which then exists).
    """

    def __init__(self, source_length: float | None, target_length: float | None) -> None:
        super().__init__()
        for name, length in (("source_length", source_length),
                             ("target_length", target_length)):
            if length is not None and not length > 0.0:
                raise ValueError(f"{name} = {length!r} m is invalid; allowed: > 0 or None")
        self.source_length, self.target_length = source_length, target_length
        self._state = self.DeclareVectorInputPort(PredictionState.PORT, NUM_PREDICTION_STATES)
        self._source = (None if source_length is not None
                        else self.DeclareVectorInputPort("source_parameters", 2))
        self._target = (None if target_length is not None
                        else self.DeclareVectorInputPort("target_parameters", 2))
        inputs = [p for p in (self._state, self._source, self._target) if p is not None]
        self.DeclareVectorOutputPort(PredictionState.PORT, NUM_PREDICTION_STATES, self._calc,
                                     {p.ticket() for p in inputs})

    def _length(self, context: Context, fixed: float | None, port) -> float:
        return fixed if fixed is not None else float(port.Eval(context)[_LENGTH])

    def _calc(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(rescaled_cable(
            self._state.Eval(context),
            self._length(context, self.source_length, self._source),
            self._length(context, self.target_length, self._target)))
