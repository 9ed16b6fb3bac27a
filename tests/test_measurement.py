"""StateMeasurement: exact reordering of the quad and load states into STATE_NAMES order."""

import numpy as np
import pytest

from slung_drake.params import STATE_NAMES
from slung_drake.systems.measurement import StateMeasurement

# QuadrotorPlant state order (position, Euler angles, inertial velocity, body rates) and
# SlungLoad state order, by name, so the expected measurement is built from names.
QUAD_NAMES = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r_body")
LOAD_NAMES = ("r", "s", "r_dot", "s_dot")


def _measure(quad: np.ndarray, load: np.ndarray) -> np.ndarray:
    system = StateMeasurement()
    context = system.CreateDefaultContext()
    system.GetInputPort("quad_state").FixValue(context, quad)
    system.GetInputPort("load_state").FixValue(context, load)
    return system.GetOutputPort("state").Eval(context)


def test_assembles_state_names_order_exactly() -> None:
    rng = np.random.default_rng(3)
    quad = rng.normal(size=12)
    load = rng.normal(size=4)
    by_name = dict(zip(QUAD_NAMES, quad)) | dict(zip(LOAD_NAMES, load))
    expected = np.array([by_name[name] for name in STATE_NAMES])
    # A pure copy: equality is exact, no tolerance.
    np.testing.assert_array_equal(_measure(quad, load), expected)


def test_yaw_and_body_rates_do_not_reach_the_measurement() -> None:
    quad = np.zeros(12)
    load = np.zeros(4)
    quad[[5, 9, 10, 11]] = (0.3, 1.0, -2.0, 0.5)  # psi, p, q, r
    np.testing.assert_array_equal(_measure(quad, load), np.zeros(12))


def test_ports_and_feedthrough() -> None:
    system = StateMeasurement()
    assert system.num_continuous_states() == 0
    assert system.GetInputPort("quad_state").size() == 12
    assert system.GetInputPort("load_state").size() == 4
    assert system.GetOutputPort("state").size() == len(STATE_NAMES)
    assert system.HasDirectFeedthrough(0, 0) and system.HasDirectFeedthrough(1, 0)


def test_wrong_input_size_is_rejected() -> None:
    system = StateMeasurement()
    context = system.CreateDefaultContext()
    with pytest.raises(Exception, match="size"):
        system.GetInputPort("quad_state").FixValue(context, np.zeros(11))
