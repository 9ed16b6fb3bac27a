"""The one flight record: built from a simulation result, finite even for a diverged plan."""

from __future__ import annotations

import numpy as np
import pytest

from slung_drake.control.reference import ConstantReference
from slung_drake.params import ParameterError
from slung_drake.scenario import bundled_scenarios, load_scenario
from slung_drake.simulation.closed_loop import SimulationResult
from slung_drake.simulation.flight import flight_record
from slung_drake.simulation.record import reference_record

SCENARIO = load_scenario(bundled_scenarios()["load_displacement"])


def _result(plans: np.ndarray) -> SimulationResult:
    """Two samples of a hovering flight whose logged NMPC plans are ``plans`` (2, N + 1, 12)."""
    k = plans.shape[0]
    quad = np.zeros((k, 12))
    quad[:, 2] = -2.0
    quad[:, 3:6] = [0.1, -0.2, 0.0]  # Euler angles
    signals = {"quad_state": quad, "load_position": quad[:, :3] + [0.0, 0.0, 1.5],
               "load_velocity": np.zeros((k, 3)), "u": np.tile([0.0, 0.0, -54.0], (k, 1)),
               "wind": np.zeros((k, 3)), "predicted_states": plans.reshape(k, -1),
               "slack": np.zeros((k, 1))}
    return SimulationResult(time=np.arange(k) * 0.01, signals=signals, columns={},
                            num_steps=0, wall_time=0.0)


def test_flight_record_holds_what_plots_and_replay_draw():
    plans = np.zeros((2, 4, 12))
    plans[:, :, 2] = -2.0
    plans[:, :, 8] = [0.0, 0.3, 0.9, 1.6]  # the last node is beyond the 1.5 m cable's sphere
    plans[:, :, 9] = [0.0, 0.4, 1.2, 0.0]
    record = flight_record(SCENARIO, _result(plans), horizon=3)
    np.testing.assert_array_equal(record.quad_euler, [[0.1, -0.2, 0.0]] * 2)
    np.testing.assert_array_equal(record.inputs[:, 2], [-54.0, -54.0])
    np.testing.assert_array_equal(record.predicted_quad, plans[:, :, :3])
    # Load = quad + (r, s, zeta): hanging 1.5 m below, then 1.25 m, then level (zeta = 0) on
    # the sphere's edge, and, beyond it where no load position exists, level with the quad.
    np.testing.assert_allclose(record.predicted_load[0],
                               [[0.0, 0.0, -0.5], [0.3, 0.4, -2.0 + np.sqrt(2.0)],
                                [0.9, 1.2, -2.0], [1.6, 0.0, -2.0]])
    assert record.quad_drag.shape == record.load_drag.shape == (2, 3)


def test_reference_record_rejects_a_load_beyond_the_cable():
    state = np.zeros(12)
    state[2], state[8] = -2.0, 1.6
    with pytest.raises(ParameterError, match=r"r\^2 \+ s\^2 > l\^2"):
        reference_record(ConstantReference(state), np.linspace(0.0, 1.0, 3))
