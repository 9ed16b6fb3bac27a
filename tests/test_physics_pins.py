"""Known answers that pin single tokens of the models (physics/, control/allocation.py)
which the rest of the suite left free or never ran: each test names the mutant of
benchmarks/mutation_score.py it kills."""

from __future__ import annotations

import numpy as np
import pytest

from slung_drake.layouts import PredictionState
from slung_drake.params import EnvironmentParams, LoadParams, VehicleParams
from slung_drake.physics.cable import REBOUND_SPEED_MIN, VIEW_RADIUS, inside_view, snap
from slung_drake.physics.dynamics import PredictionModel
from slung_drake.physics.team import team_coupling
from slung_drake.physics.team_model import TeamPredictionModel
from slung_drake.systems.mixer import ControlMixer


def test_the_envelope_names_the_allowed_modes_for_an_unknown_one() -> None:
    """allocate(mode='fast') is a ValueError listing the modes (the message's ``+`` made
    ``-`` would be a TypeError)."""
    envelope = ControlMixer(VehicleParams(), EnvironmentParams()).envelope
    with pytest.raises(ValueError, match="mixer mode 'fast' is unknown; allowed: 'priority'"):
        envelope.allocate(np.array([-40.0, 0.0, 0.0, 0.0]), mode="fast")


def test_cable_forces_are_tension_times_direction() -> None:
    """Two vehicles 1 m above a 1 kg point payload on taut 1 m cables: each cable pulls its
    vehicle straight down with ``t_i n_i`` (``*`` made ``/`` would divide)."""
    payload = np.zeros(12)
    vehicles = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])
    coupling = team_coupling(payload, False, 1.0, np.ones(3), np.zeros((2, 3)), np.ones(2),
                             np.ones(2, bool), vehicles, np.zeros((2, 3)), np.zeros((2, 3)),
                             np.ones(2), np.array([0.0, 0.0, 9.81]))
    assert np.all(coupling.tension > 0.1)
    np.testing.assert_allclose(coupling.cable_forces,
                               coupling.tension[:, None] * coupling.direction, rtol=1e-15)
    np.testing.assert_allclose(coupling.cable_forces[:, :2], 0.0, atol=1e-12)


def test_hover_state_and_input_are_the_hovers_first_two() -> None:
    """hover_state / hover_input are hover()'s x and u (an index made 1 or 2 is another)."""
    model = TeamPredictionModel((2.0,) * 3, 1.0, (0.1, 0.1, 0.2), ((0.0, 0.0, 0.0),) * 3,
                                (1.2,) * 3, 9.81, False)
    x, u, _ = model.hover((0.0, 0.0, -2.0), 0.4)
    np.testing.assert_array_equal(model.hover_state((0.0, 0.0, -2.0), 0.4), x)
    np.testing.assert_array_equal(model.hover_input((0.0, 0.0, -2.0), 0.4), u)


def test_a_snap_at_exactly_the_rebound_speed_rebounds() -> None:
    """e v_r equal to REBOUND_SPEED_MIN keeps the restitution (kills ``>=`` made ``>``)."""
    rho_dot = np.array([0.0, 0.0, REBOUND_SPEED_MIN])
    jerk = snap(np.array([0.0, 0.0, 1.5]), rho_dot, 4.0, 1.5, 1.0)
    assert jerk.restitution == 1.0
    np.testing.assert_allclose(jerk.rho_dot, -rho_dot, rtol=1e-15)


def test_inside_view_cuts_the_offset_and_its_outward_rate_only() -> None:
    """An offset (3, 4) m on a 1.5 m cable is cut to the view's edge along (0.6, 0.8) and its
    rate (1, 2) m/s loses its outward 2.2 m/s; an inward rate is kept, and so is everything
    at exactly the edge (kills the cut's ``*``, ``/``, ``+``, ``-`` and ``>`` swaps)."""
    limit = VIEW_RADIUS * 1.5
    r, s, r_dot, s_dot = inside_view(3.0, 4.0, 1.0, 2.0, 1.5)
    np.testing.assert_allclose([r, s, r_dot, s_dot],
                               [0.6 * limit, 0.8 * limit, 1.0 - 2.2 * 0.6, 2.0 - 2.2 * 0.8],
                               rtol=1e-14)
    np.testing.assert_allclose(inside_view(3.0, 4.0, -1.0, 0.0, 1.5)[2:], [-1.0, 0.0])
    assert inside_view(limit, 0.0, 1.0, 0.5, 1.5) == (limit, 0.0, 1.0, 0.5)


def test_an_equilibrium_exists_until_the_load_disturbance_cancels_its_weight() -> None:
    """A load disturbance of exactly -m g leaves no hanging direction and is refused; 0.5 N
    less lift still hangs the load straight down (kills ``hang[2] <= 0.0`` made ``< 0.0`` or
    ``<= 1.0``)."""
    model = PredictionModel.from_params(VehicleParams(), LoadParams(), EnvironmentParams())
    weight = model.load_mass * model.gravity
    with pytest.raises(ValueError, match="lifts the load above the quad"):
        model.equilibrium((0.0, 0.0, -2.0), (0.0, 0.0, 0.0, 0.0, 0.0, -weight))
    x, u = model.equilibrium((0.0, 0.0, -2.0), (0.0, 0.0, 0.0, 0.0, 0.0, 0.5 - weight))
    assert x[PredictionState.R] == 0.0 and x[PredictionState.S] == 0.0
    assert u[2] == pytest.approx(-(model.quad_mass * model.gravity + 0.5))
