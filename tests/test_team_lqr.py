"""The team LQR (:mod:`slung_drake.systems.team_lqr`): the gain and its closed loop on the team
prediction model, the block's output at the hover, and short detailed-plant flights.

Frames: the paper's inertial frame (z down), SI.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from pydrake.systems.controllers import LinearQuadraticRegulator
from team_plant import team_block_context

from slung_drake import controllers
from slung_drake.control.reference import team_flat_reference
from slung_drake.control.team_reference import team_reference_state as reference_state
from slung_drake.layouts import PayloadState
from slung_drake.params import EnvironmentParams, PayloadParams, TeamMember, VehicleParams
from slung_drake.params.team import TeamWeights
from slung_drake.physics.team_model import TeamPredictionModel
from slung_drake.scenario import (
    ScenarioError,
    load_scenario,
    read_toml,
    resolve_scenario,
    scenario_from_data,
)
from slung_drake.simulation.team_flight import fly_team
from slung_drake.systems.team_lqr import TeamLqrController, design_team_lqr, hover_jacobians

SPREAD = math.radians(30.0)
#: team_plate's triangle: attachments 0.4 m from the centre, 1 m cables
TRIANGLE = ((0.4, 0.0, 0.0), (-0.2, 0.34641, 0.0), (-0.2, -0.34641, 0.0))


def _model(n: int, rigid: bool) -> TeamPredictionModel:
    payload = PayloadParams(kind="rigid", mass=1.5, inertia=(0.03, 0.03, 0.06),
                            shape="triangle", size=(0.6, 0.7, 0.03)) if rigid else PayloadParams()
    members = [TeamMember(attachment=TRIANGLE[i] if rigid else (0.0, 0.0, 0.0),
                          cable_length=1.0 if rigid else 1.2) for i in range(n)]
    return TeamPredictionModel.from_params(VehicleParams(), payload, members,
                                           EnvironmentParams())


TEAMS = [(2, False), (3, False), (3, True)]


def _closed_loop_poles(model: TeamPredictionModel, yaw: float, K: np.ndarray) -> np.ndarray:
    x, u, _ = model.hover((0.0, 0.0, -2.0), SPREAD, yaw)
    A, B = hover_jacobians(model, x, u)
    return np.linalg.eigvals(A - B @ K)


@pytest.mark.parametrize("n, rigid", TEAMS)
def test_gain_stabilises_the_model_at_hover(n: int, rigid: bool) -> None:
    """K is (3N, n) and A - B K's slowest pole decays faster than 0.5 /s (measured -1.63 for
    two vehicles, -2.84 for three, -1.33 for the triangle)."""
    model = _model(n, rigid)
    x, u, _ = model.hover((0.0, 0.0, -2.0), SPREAD)
    K = design_team_lqr(model, x, u, TeamWeights())
    assert K.shape == (3 * n, model.layout.size)
    assert _closed_loop_poles(model, 0.0, K).real.max() < -0.5


def _expm(M: np.ndarray) -> np.ndarray:
    """The matrix exponential (scaling and squaring of a 24-term Taylor series)."""
    k = max(0, int(np.ceil(np.log2(max(np.abs(M).sum(axis=1).max(), 1e-16)))) + 1)
    X, E, term = M / 2 ** k, np.eye(len(M)), np.eye(len(M))
    for j in range(1, 25):
        term = term @ X / j
        E = E + term
    for _ in range(k):
        E = E @ E
    return E


def _sampled_with_attitude_lag(model: TeamPredictionModel, K: np.ndarray,
                               bandwidth: float = 20.0, period: float = 0.01) -> np.ndarray:
    """The closed loop's poles [1/s] with the commands held for ``period`` and each vehicle's
    roll and pitch following the integrated rate command through a first-order lag of
    ``bandwidth`` (the attitude loop, docs/attitude_loop.md), which the model leaves out."""
    x, u, _ = model.hover((0.0, 0.0, -2.0), SPREAD)
    A, B = hover_jacobians(model, x, u)
    n, m = A.shape[0], B.shape[1]
    angles = [model.layout.vehicle(i).start + k for i in range(model.num_vehicles)
              for k in (6, 7)]
    size = n + len(angles)  # the model's state, then the commanded angles
    Aa, Ba = np.zeros((size, size)), np.zeros((size, m))
    Aa[:n, :n], Ba[:n] = A, B
    for j, row in enumerate(angles):
        Ba[n + j], Ba[row] = B[row], 0.0
        Aa[row] = 0.0
        Aa[row, row], Aa[row, n + j] = -bandwidth, bandwidth
    M = _expm(np.block([[Aa, Ba], [np.zeros((m, size + m))]]) * period)
    Ad, Bd = M[:size, :size], M[:size, size:]
    z = np.linalg.eigvals(Ad - Bd @ np.hstack([K, np.zeros((m, len(angles)))]))
    return np.log(z.astype(complex)) / period


@pytest.mark.parametrize("n, rigid", TEAMS)
def test_gain_keeps_its_damping_with_the_attitude_lag_and_the_hold(n: int, rigid: bool
                                                                     ) -> None:
    """The default weights' analysis (docs/controllers.md#team-lqr): with the 100 Hz hold
    and the 20 rad/s attitude loop the closed loop stays stable with a least damping ratio
    above 0.1 (measured 0.27, 0.50 and 0.146 for the triangle's payload tilt with the
    vehicles; 3 cm and 0.03 rad of accepted payload error would leave it 0.09)."""
    model = _model(n, rigid)
    x, u, _ = model.hover((0.0, 0.0, -2.0), SPREAD)
    s = _sampled_with_attitude_lag(model, design_team_lqr(model, x, u, TeamWeights()))
    assert s.real.max() < -0.5
    assert (-s.real / np.abs(s)).min() > 0.1


def test_a_rigid_payloads_gain_follows_the_yaw() -> None:
    """The block's gain at 90 deg of yaw stabilises the model there (measured -1.33), and it is
    not the gain at 0 (the hover is not yaw-invariant: the vehicles' angles are about I; the
    gain at 0 leaves a pole at +0.014 there)."""
    model = _model(3, True)
    block = TeamLqrController(model, SPREAD)
    turned = block.law.gain(math.pi / 2)
    assert _closed_loop_poles(model, math.pi / 2, turned).real.max() < -0.5
    assert np.abs(turned - block.law.gain(0.0)).max() > 0.1


def test_no_baumgarte_term_the_gaps_are_left_alone() -> None:
    """Without the Baumgarte term the gaps' 2N modes sit at 0 uncontrollable: Drake's Riccati
    refuses the model, and the design on its controllable part leaves exactly those at 0 (to
    1e-6: double eigenvalues) and stabilises every other pole (below -0.5 /s)."""
    model = dataclasses.replace(_model(2, False), baumgarte_rate=0.0)
    x, u, _ = model.hover((0.0, 0.0, -2.0), SPREAD)
    A, B = hover_jacobians(model, x, u)
    weights = TeamWeights()
    with pytest.raises((RuntimeError, SystemExit)):
        LinearQuadraticRegulator(A, B, weights.Q(2, False), weights.R(2))
    poles = np.linalg.eigvals(A - B @ design_team_lqr(model, x, u, weights))
    assert np.sum(np.abs(poles) < 1e-6) == 2 * 2
    assert np.all(poles[np.abs(poles) >= 1e-6].real < -0.5)


def _fix_inputs(block: TeamLqrController, x: np.ndarray, flat: np.ndarray):
    """A context with the detailed layouts of the model state ``x`` on the ports (the
    vehicles yawed 0.3 rad: the attitude loop's, which the model ignores)."""
    return team_block_context(block, x, flat, vehicle_yaw=0.3)


def _updated_u(block: TeamLqrController, context) -> np.ndarray:
    values = block.EvalUniquePeriodicDiscreteUpdate(context)
    return np.concatenate([values.get_vector(k).value()
                           for k in range(values.num_groups())])


@pytest.mark.parametrize("n, rigid", TEAMS)
def test_block_outputs_the_hover_input_on_the_reference(n: int, rigid: bool) -> None:
    """On the reference (moved to (1, -0.5, -3), moving at (0.4, 0.2, -0.1) m/s, a rigid
    payload yawed 2.5 rad and turning at 0.3 rad/s), the update's commands are the hover
    input to 1e-9; the held output before the first update is the hover input too."""
    model = _model(n, rigid)
    block = TeamLqrController(model, SPREAD)
    yaw = 2.5 if rigid else 0.0
    flat = np.zeros((6, 3))
    flat[0], flat[1] = (1.0, -0.5, -3.0), (0.4, 0.2, -0.1)
    flat = team_flat_reference(flat, (yaw, 0.3, 0.0))
    hover_x, hover_u, _ = model.hover((0.0, 0.0, 0.0), SPREAD, yaw)
    x = reference_state(hover_x, model, flat)
    context = _fix_inputs(block, x, flat)
    assert np.abs(_updated_u(block, context) - hover_u).max() < 1e-9
    held = np.concatenate([block.GetOutputPort(f"vehicle{i + 1}_u").Eval(context)
                           for i in range(n)])
    assert np.abs(held - model.hover((0.0, 0.0, 0.0), SPREAD)[1]).max() < 1e-9


def test_block_wraps_the_yaw_error_and_corrects_against_it() -> None:
    """A plate 0.1 rad past the reference's yaw across +-pi gets the command of a 0.1 rad
    error, not of 2 pi - 0.1, and that command is ``u_hover - K e``."""
    model = _model(3, True)
    block = TeamLqrController(model, SPREAD)
    yaw = math.pi - 0.05
    flat = team_flat_reference(np.zeros((6, 3)), (yaw, 0.0, 0.0))
    hover_x, hover_u, _ = model.hover((0.0, 0.0, 0.0), SPREAD, yaw)
    x = reference_state(hover_x, model, flat)
    x[PayloadState.PSI] = -math.pi + 0.05  # yaw + 0.1, wrapped
    u = _updated_u(block, _fix_inputs(block, x, flat))
    expected = hover_u - block.law.gain(yaw)[:, PayloadState.PSI] * 0.1
    assert np.abs(u - expected).max() < 1e-9


@pytest.fixture(scope="module")
def flights() -> dict[str, object]:
    return {name: fly_team(load_scenario(resolve_scenario(name)), "lqr", duration=6.0,
                           progress=False) for name in ("team_lift", "team_plate")}


#: the first 6 s's payload RMSD bounds [m] (measured 0.0077 and 0.150: the plate's
#: figure-eight is tracked without its acceleration feed-forward) and attitude [rad]
#: (measured 0.021)
BOUNDS = {"team_lift": (0.015, None), "team_plate": (0.22, 0.04)}


@pytest.mark.parametrize("name", BOUNDS)
def test_short_detailed_flights_track_without_contact_or_slack(flights, name: str) -> None:
    """6 s on the detailed plants: to the end, no ground contact, no slack, the vehicles
    apart, the payload within the bounds of :data:`BOUNDS`."""
    run = flights[name]
    metrics, (position, attitude) = run.metrics, BOUNDS[name]
    assert run.stopped is None and run.result.time[-1] == pytest.approx(6.0)
    assert metrics["ground_contact_s"] is None
    assert metrics["slack_events"] == 0 and metrics["slack_time_s"] == 0.0
    assert metrics["min_vehicle_distance_m"] > 1.0
    assert metrics["rmsd_payload_m"] < position
    if attitude is not None:
        assert metrics["rmsd_payload_attitude_rad"] < attitude


def test_lqr_flies_teams() -> None:
    """The registry's ``lqr`` has the team capability."""
    assert "lqr" in controllers.team_names()


def test_a_team_file_asks_lqr_and_may_set_its_weights() -> None:
    """``controllers = ["geometric", "lqr"]`` and a ``[weights]`` table read; an unknown weight
    is a one-line error naming it."""
    data = read_toml(resolve_scenario("team_plate"))
    data["controllers"] = ["geometric", "lqr"]
    data["weights"] = {"payload_position": 100.0}
    scenario = scenario_from_data(data, "plate.toml")
    assert scenario.controllers == ("geometric", "lqr")
    assert scenario.weights == TeamWeights(payload_position=100.0)
    block = controllers.entry("lqr").team(scenario)
    assert block.law.weights.payload_position == 100.0 and block.num_output_ports() == 3
    data["weights"] = {"payload_mass": 1.0}
    with pytest.raises(ScenarioError) as caught:
        scenario_from_data(data, "plate.toml")
    assert "payload_mass" in str(caught.value) and "\n" not in str(caught.value)
