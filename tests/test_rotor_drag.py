"""The estimator's rotor drag (slung_drake.physics.rotor_drag) against the detailed plant's
rotor model it is derived from (slung_drake.physics.rotor, the rotors at the hover's equal
speeds): the same horizontal force to first order in airspeed and body rate."""

from __future__ import annotations

import numpy as np
import pytest

from slung_drake.layouts import PredictionState as AT
from slung_drake.params import EnvironmentParams, VehicleParams
from slung_drake.physics.frames import from_body
from slung_drake.physics.rotor import SPIN_DIRECTIONS, RotorModel
from slung_drake.physics.rotor_drag import NO_ROTOR_DRAG, add_rotor_drag, rotor_drag_gains

VEHICLE, ENV = VehicleParams(), EnvironmentParams()
THRUST = 5.5 * ENV.gravity  # N: the hover of the X-4 with the paper's 1.5 kg load


def _both(air: tuple[float, float, float], rates: tuple[float, float], attitude=(0.0, 0.0),
          vehicle: VehicleParams = VEHICLE) -> tuple[np.ndarray, np.ndarray]:
    """The horizontal rotor force in I [N] from the rotor model at equal speeds and from
    add_rotor_drag, at body air velocity ``air`` [m/s], roll and pitch rates [rad/s]."""
    rotors = RotorModel.from_params(vehicle, ENV)
    speed = np.sqrt(THRUST / (4.0 * vehicle.thrust_constant(ENV)))
    wrench = rotors.evaluate(SPIN_DIRECTIONS * speed, np.array(air, float),
                             np.array([*rates, 0.0]))
    euler = (*attitude, 0.0)
    # the rotors' force with its z part from the tilt removed: only the flapping's body x, y
    reference = from_body(euler, np.array([wrench.force[0], wrench.force[1], 0.0]))
    X = np.zeros((AT.SIZE, 1))
    X[AT.PHI, 0], X[AT.THETA, 0] = attitude
    X[AT.VX:AT.VZ + 1, 0] = from_body(euler, np.array(air, float))
    # Euler rates whose body rates (yaw rate 0) are ``rates``
    U = np.array([[rates[0]], [rates[1] / np.cos(attitude[0])], [-THRUST]])
    model = add_rotor_drag(X, U, np.zeros((6, 1)), rotor_drag_gains(vehicle, ENV))
    return reference, model[:3, 0]


@pytest.mark.parametrize("air, rates", [
    ((1.0, 0.0, 0.0), (0.0, 0.0)), ((0.0, -0.5, 0.0), (0.0, 0.0)),
    ((0.0, 0.0, 0.0), (0.2, 0.0)), ((0.0, 0.0, 0.0), (0.0, -0.3)),
    ((0.6, 0.4, 0.0), (0.1, 0.2))])
def test_first_order_flapping_force_matches_the_rotor_model(air, rates) -> None:
    """Level, no climb: the rotor model's force is the formula's to first order; what is
    left is the second-order part (the 1 - mu^2/2 denominator and the tilt's cosines, with
    mu < 0.01 and angles below 0.01 rad here: below 1e-3 relative; measured 2e-5)."""
    reference, model = _both(air, rates)
    assert np.linalg.norm(reference) > 0.01  # N: a force worth comparing
    np.testing.assert_allclose(model, reference, rtol=0, atol=1e-3 * np.linalg.norm(reference))


def test_the_force_is_turned_with_the_attitude() -> None:
    """Tilted 0.1 rad in roll and -0.2 in pitch, the body-frame force turned into I: the
    same to first order (a climb component appears with the tilt; 2e-3 relative bounds the
    climb ratio's and tilt's second-order terms, measured 4e-5)."""
    reference, model = _both((1.0, -0.5, 0.0), (0.1, 0.2), attitude=(0.1, -0.2))
    np.testing.assert_allclose(model, reference, rtol=0, atol=2e-3 * np.linalg.norm(reference))


def test_the_drag_opposes_the_airspeed_and_scales_with_the_root_of_thrust() -> None:
    """The velocity term is a drag (against the air velocity) whose gain is
    sqrt(4 b T) beta_gain / r: doubling the thrust multiplies it by sqrt(2) exactly; no
    gains, no force."""
    X = np.zeros((AT.SIZE, 2))
    X[AT.VX, :] = 1.0
    U = np.array([[0.0, 0.0], [0.0, 0.0], [-THRUST, -2.0 * THRUST]])
    gains = rotor_drag_gains(VEHICLE, ENV)
    D = add_rotor_drag(X, U, np.zeros((6, 1)), gains)
    assert D[0, 0] < 0.0 and D[1, 0] == 0.0
    assert D[0, 1] / D[0, 0] == pytest.approx(np.sqrt(2.0), rel=1e-14)
    b = VEHICLE.thrust_constant(ENV)
    beta_gain = 8.0 / 3.0 * VEHICLE.root_angle + 2.0 * (VEHICLE.tip_angle - VEHICLE.root_angle)
    assert D[0, 0] == pytest.approx(-np.sqrt(4.0 * b * THRUST) * beta_gain
                                    / VEHICLE.rotor_radius, rel=1e-14)
    np.testing.assert_array_equal(add_rotor_drag(X, U, np.ones((6, 1)), NO_ROTOR_DRAG),
                                  np.ones((6, 2)))
