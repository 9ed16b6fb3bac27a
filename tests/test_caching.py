"""Each expensive quantity of the detailed loop is computed once per context and shared.

The rotor wrench (plant), the attitude law, the mixer's allocation and the cable coupling
(load) each feed the derivatives and several outputs; they are Drake cache entries, so at one
context every consumer reads one computation, and a change of what they depend on (time,
state) makes exactly one new computation.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from slung_drake.control.reference import ConstantReference
from slung_drake.simulation.wiring import build_closed_loop
from slung_drake.systems.attitude import AttitudeController
from slung_drake.systems.lqr import LqrController, design_lqr
from slung_drake.systems.mixer import ControlMixer
from slung_drake.systems.quadrotor import QuadrotorPlant
from slung_drake.systems.slung_load import SlungLoad

#: (class, cache calc method) of every shared computation.
CACHED = ((QuadrotorPlant, "_calc_wrench"), (AttitudeController, "_calc_law"),
          (ControlMixer, "_calc_allocation"), (SlungLoad, "_calc_coupling"))


@pytest.fixture
def counted(monkeypatch) -> Counter:
    """Counts each cache computation (patched before the blocks bind their calc methods)."""
    calls: Counter = Counter()
    for cls, name in CACHED:
        original = getattr(cls, name)

        def wrapper(self, context, value, original=original, key=cls.__name__):
            calls[key] += 1
            original(self, context, value)

        monkeypatch.setattr(cls, name, wrapper)
    return calls


def _every_output(closed, context) -> None:
    """Evaluate every output port of the plant, load, mixer and attitude blocks."""
    for key in ("plant", "load", "mixer", "attitude"):
        system = closed.systems[key]
        sub = system.GetMyContextFromRoot(context)
        for k in range(system.num_output_ports()):
            system.get_output_port(k).Eval(sub)


def test_each_shared_quantity_is_computed_once_per_context(counted, vehicle, load, env, model,
                                                           weights) -> None:
    hover = model.hover_state((0.0, 0.0, -2.0))
    start = hover.copy()
    start[8] = 0.6  # load offset r [m]: the LQR and the attitude loop both act
    controller = LqrController(design_lqr(vehicle, load, env, weights))
    closed = build_closed_loop(vehicle, load, env, controller, ConstantReference(hover),
                               initial_state=start)
    context = closed.create_context()
    closed.diagram.EvalTimeDerivatives(context)
    _every_output(closed, context)
    closed.diagram.EvalTimeDerivatives(context)
    assert counted == {cls.__name__: 1 for cls, _ in CACHED}
    # New time, same state: the reference (a source of time) could have changed, so each
    # is recomputed, once.
    context.SetTime(0.01)
    _every_output(closed, context)
    closed.diagram.EvalTimeDerivatives(context)
    assert counted == {cls.__name__: 2 for cls, _ in CACHED}
    # A new plant state reaches every block: one more computation each.
    plant = closed.systems["plant"].GetMyMutableContextFromRoot(context)
    state = plant.get_continuous_state_vector().CopyToVector()
    plant.SetContinuousState(state + np.r_[np.zeros(6), 0.1, np.zeros(5)])
    closed.diagram.EvalTimeDerivatives(context)
    _every_output(closed, context)
    assert counted == {cls.__name__: 3 for cls, _ in CACHED}
