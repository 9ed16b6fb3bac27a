"""The team prediction model (slung_drake/physics/team_model.py): hover, the cable constraints,
energy and momentum, AutoDiffXd Jacobians, an LQR on its linearisation, and the detailed team
plant's flights (docs/model.md#the-team-prediction-model).

Frames: the paper's inertial frame (z down), SI units. The two detailed flights (2 s each)
are flown once per module.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff
from pydrake.symbolic import Expression, Variable
from pydrake.systems.controllers import LinearQuadraticRegulator

from slung_drake.layouts import PayloadState, PredictionState
from slung_drake.physics.aero import drag_force
from slung_drake.physics.dynamics import (
    PredictionModel,
    cable_coupling,
    load_offset,
    thrust_direction,
)
from slung_drake.physics.frames import euler_rates_kernel, from_body, rotation_matrix, to_body
from slung_drake.physics.team_model import TeamPredictionModel, solve_spd
from slung_drake.scenario import load_scenario, resolve_scenario
from slung_drake.simulation.team_flight import fly_team

SPREAD = math.radians(30.0)
VEHICLE_MASS, PAYLOAD_MASS, GRAVITY = 4.0, 3.0, 9.81
INERTIA = (0.08, 0.08, 0.15)
TEAMS = [(n, rigid) for n in (2, 3, 4) for rigid in (False, True)]


def _model(n: int, rigid: bool, rate: float | None = None) -> TeamPredictionModel:
    """n X-4-sized vehicles on 1.2 m cables; a rigid payload's attachments on a ring of
    0.3 m, 0.1 m above its centre of mass (test_payload's hover geometry)."""
    ring = [(0.3 * math.cos(2 * math.pi * i / n), 0.3 * math.sin(2 * math.pi * i / n), -0.1)
            for i in range(n)]
    attachments = tuple(ring) if rigid else ((0.0, 0.0, 0.0),) * n
    options = {} if rate is None else {"baumgarte_rate": rate}
    return TeamPredictionModel((VEHICLE_MASS,) * n, PAYLOAD_MASS, INERTIA, attachments,
                               tuple(1.2 + 0.1 * i for i in range(n)) if rigid else (1.2,) * n,
                               GRAVITY, rigid, **options)


def _attachment_motion(model: TeamPredictionModel, x, i: int):
    """q_i and q_i_dot in I (the test's own kinematics; ``from_body`` is checked against the
    compiled ``rotation_matrix`` below)."""
    lay = model.layout
    a = np.array(model.attachments[i])
    if not model.rigid:
        return np.array(x[lay.payload_position]), np.array(x[lay.payload_velocity])
    euler, omega = x[PayloadState.EULER], x[PayloadState.ANGULAR_VELOCITY]
    return (np.array(x[lay.payload_position]) + from_body(euler, a),
            np.array(x[lay.payload_velocity]) + from_body(euler, np.cross(omega, a)))


def _random_state(model: TeamPredictionModel, rng: np.random.Generator) -> np.ndarray:
    """A random state on the constraint manifold: the payload anywhere, tilted and turning,
    each cable at a random direction below its vehicle, each vehicle's velocity random
    except along its cable, where it matches the attachment's."""
    lay = model.layout
    x = np.zeros(lay.size)
    x[lay.payload_position] = rng.normal(0.0, 1.0, 3)
    x[lay.payload_velocity] = rng.normal(0.0, 1.0, 3)
    if model.rigid:
        x[PayloadState.EULER] = rng.uniform(-0.5, 0.5, 3)
        x[PayloadState.ANGULAR_VELOCITY] = rng.normal(0.0, 1.0, 3)
    for i, length in enumerate(model.cable_lengths):
        q, q_dot = _attachment_motion(model, x, i)
        n = rng.normal(0.0, 1.0, 3)
        n[2] = abs(n[2]) + 0.5
        n /= np.linalg.norm(n)
        w = rng.normal(0.0, 1.0, 3)
        block = x[lay.vehicle(i)]
        block[0:3] = q - length * n
        block[3:6] = w + n * (n @ (q_dot - w))
        block[6:8] = rng.uniform(-0.3, 0.3, 2)
    return x


def _random_input(model: TeamPredictionModel, rng: np.random.Generator) -> np.ndarray:
    u = rng.uniform(-1.0, 1.0, model.layout.num_inputs)
    u[2::3] = rng.uniform(-60.0, -35.0, model.num_vehicles)
    return u


def _gap_rates(model: TeamPredictionModel, x) -> list:
    """``phi_i_dot = n_i . (q_i_dot - p_i_dot)``, any scalar type."""
    rates = []
    for i in range(model.num_vehicles):
        q, q_dot = _attachment_motion(model, x, i)
        block = x[model.layout.vehicle(i)]
        d, d_dot = q - block[0:3], q_dot - block[3:6]
        rates.append(d @ d_dot / np.sqrt(d @ d))
    return rates


def _along_flow(model: TeamPredictionModel, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The gaps' second derivatives along the model's flow, ``grad(phi_dot) . f(x, u)``,
    exactly (AutoDiffXd seeded with the one direction f)."""
    f = model.derivatives(x, u)
    seeded = np.array([AutoDiffXd(v, [d]) for v, d in zip(x, f)])
    return np.array([r.derivatives()[0] for r in _gap_rates(model, seeded)])


def _jacobian(model: TeamPredictionModel, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """d f / d (x, u) by AutoDiffXd."""
    ad = InitializeAutoDiff(np.concatenate([x, u]))[:, 0]
    f = model.derivatives(ad[:len(x)], ad[len(x):])
    return np.vstack([v.derivatives() for v in f])


# Helpers -------------------------------------------------------------------------------------
def test_generic_rotation_and_solver_match_the_compiled_and_numpy_ones() -> None:
    """``from_body`` is ``rotation_matrix`` applied, ``to_body`` its transpose; the generic
    LDL' solve is numpy's on random SPD systems (N = 1..6), both to round-off."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        euler, v = rng.uniform(-1.5, 1.5, 3), rng.normal(size=3)
        R = rotation_matrix(*euler)
        assert np.allclose(from_body(euler, v), R @ v, atol=1e-14)
        assert np.allclose(to_body(euler, from_body(euler, v)), v, atol=1e-14)
    for n in range(1, 7):
        G = rng.normal(size=(n, n))
        A, b = G @ G.T + 0.1 * np.eye(n), rng.normal(size=n)
        x = solve_spd(A.tolist(), b.tolist())
        assert np.allclose(x, np.linalg.solve(A, b), rtol=1e-10, atol=1e-12)


# (a) Hover -----------------------------------------------------------------------------------
@pytest.mark.parametrize("n, rigid", TEAMS)
def test_hover_is_an_equilibrium_with_the_statics_tensions(n: int, rigid: bool) -> None:
    """Every derivative 0 to 1e-12 (measured 4e-15 to 1.1e-14: round-off of sums of ~10
    forces of ~50 N over 4 kg) at the hover state and input, the cables at the spread, and
    the tensions ``m g / (N cos a)`` (the statics of N symmetric cables), in the model's
    dynamics as well as in the hover's own solve, to 1e-12 relative. A rigid payload is yawed
    0.4 rad (the hover family's member turns with it)."""
    model = _model(n, rigid)
    x, u, t = model.hover((0.5, -0.2, -2.0), SPREAD, payload_yaw=0.4)
    assert np.max(np.abs(model.derivatives(x, u))) < 1e-12
    expected = PAYLOAD_MASS * GRAVITY / (n * math.cos(SPREAD))
    assert np.allclose(model.tensions(x, u), expected, rtol=1e-12)
    assert np.allclose(t, expected, rtol=1e-12)
    for c in model.cables(x):
        assert math.acos(c.direction[2]) == pytest.approx(SPREAD, abs=1e-12)
    assert np.max(np.abs(model.gaps(x))) < 1e-14
    assert np.all(u[2::3] < -VEHICLE_MASS * GRAVITY)  # each vehicle lifts its share too


def test_hover_refuses_a_payload_the_cables_cannot_balance() -> None:
    """Two cables at 30 deg from attachments that are not opposite cannot hold the payload
    without a net horizontal force: no hover, a ValueError (not a state that drifts)."""
    model = TeamPredictionModel((4.0, 4.0), 3.0, INERTIA, ((0.3, 0.0, 0.0), (0.0, 0.3, 0.0)),
                                (1.2, 1.2), GRAVITY, rigid=True)
    with pytest.raises(ValueError, match="no hover"):
        model.hover((0.0, 0.0, -2.0), SPREAD)


# (b) The constraints -------------------------------------------------------------------------
@pytest.mark.parametrize("n, rigid", TEAMS)
def test_cables_keep_their_length_along_the_model(n: int, rigid: bool) -> None:
    """At 10 random states on the manifold (random payload pose and twist, cable directions,
    vehicle velocities, attitudes and inputs), the gaps' second derivative along the model's
    flow, computed exactly by AutoDiffXd from the test's own kinematics, is 0 to 1e-10
    m/s^2 (measured up to 2.5e-14: the tension solve's round-off); off the manifold it is the
    Baumgarte law ``-2 w phi_dot - w^2 phi`` to the same tolerance."""
    model = _model(n, rigid)
    w = model.baumgarte_rate
    rng = np.random.default_rng(10 * n + rigid)
    for _ in range(10):
        x, u = _random_state(model, rng), _random_input(model, rng)
        assert np.max(np.abs(model.gaps(x))) < 1e-12
        assert np.max(np.abs(_gap_rates(model, x))) < 1e-12
        assert np.max(np.abs(_along_flow(model, x, u))) < 1e-10
        off = x + rng.normal(0.0, 0.01, x.size)
        expected = -2.0 * w * np.array(_gap_rates(model, off)) - w * w * np.array(
            model.gaps(off))
        assert np.max(np.abs(_along_flow(model, off, u) - expected)) < 1e-10


# (c) Energy and momentum ---------------------------------------------------------------------
def _rk4(model: TeamPredictionModel, x: np.ndarray, u: np.ndarray, dt: float, steps: int
         ) -> list[np.ndarray]:
    path = [x]
    for _ in range(steps):
        k1 = model.derivatives(x, u)
        k2 = model.derivatives(x + 0.5 * dt * k1, u)
        k3 = model.derivatives(x + 0.5 * dt * k2, u)
        k4 = model.derivatives(x + dt * k3, u)
        x = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        path.append(x)
    return path


def _momenta(model: TeamPredictionModel, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The team's linear momentum and its angular momentum about the team's centre of mass."""
    lay = model.layout
    masses = [model.payload_mass, *model.vehicle_masses]
    points = [x[lay.payload_position]] + [x[lay.vehicle(i)][0:3] for i in range(len(masses) - 1)]
    speeds = [x[lay.payload_velocity]] + [x[lay.vehicle(i)][3:6] for i in range(len(masses) - 1)]
    total = sum(masses)
    centre = sum(m * p for m, p in zip(masses, points)) / total
    centre_speed = sum(m * v for m, v in zip(masses, speeds)) / total
    angular = sum(m * np.cross(p - centre, v - centre_speed)
                  for m, p, v in zip(masses, points, speeds))
    if model.rigid:
        R = rotation_matrix(*x[PayloadState.EULER])
        angular = angular + R @ (np.array(model.payload_inertia)
                                 * x[PayloadState.ANGULAR_VELOCITY])
    return total * centre_speed, angular


@pytest.mark.parametrize("rigid, rate", [(False, None), (True, None), (True, 0.0)])
def test_falling_team_conserves_energy_and_momentum(rigid: bool, rate: float | None) -> None:
    """Three vehicles with zero thrust tumble with the payload under gravity alone for 1 s
    (RK4, 1 ms steps): the cables' forces are internal and do no work, so the energy stays
    constant (tolerance 1e-10 of the kinetic energy, measured 4e-13 to 8e-13: RK4's error at
    1 ms), the linear momentum gains exactly ``(sum m) g t e3`` (RK4 keeps linear invariants:
    1e-12 relative, measured 4e-16), the angular momentum about the team's centre of mass is
    constant (1e-10 relative, measured 5e-14 to 4e-13) and the gaps stay below 1e-10 m
    (measured 1.8e-12). With the Baumgarte term (default) and without it (0): on the manifold
    it does nothing. The cables here are the model's bilateral constraints: some tensions go
    negative (to -2.2 N) as the team tumbles, which the model allows (it assumes taut
    cables) and which is still work-free."""
    model = _model(3, rigid, rate)
    rng = np.random.default_rng(7)
    x0 = _random_state(model, rng)
    u = _random_input(model, rng)
    u[2::3] = 0.0
    dt, steps = 1e-3, 1000
    path = _rk4(model, x0, u, dt, steps)
    e0, kinetic = model.energy(x0), model.energy(x0) - model.energy(np.where(
        np.isin(np.arange(x0.size), _velocity_indices(model)), 0.0, x0))
    drift = max(abs(model.energy(x) - e0) for x in path)
    assert drift < 1e-10 * kinetic
    p0, l0 = _momenta(model, x0)
    p1, l1 = _momenta(model, path[-1])
    weight = (model.payload_mass + sum(model.vehicle_masses)) * GRAVITY * np.array([0, 0, 1.0])
    assert np.allclose(p1, p0 + weight * dt * steps, rtol=0.0, atol=1e-12 * np.linalg.norm(p1))
    assert np.allclose(l1, l0, rtol=0.0, atol=1e-10 * np.linalg.norm(l0))
    assert np.max(np.abs(model.gaps(path[-1]))) < 1e-10


def _velocity_indices(model: TeamPredictionModel) -> list[int]:
    lay = model.layout
    out = list(range(lay.payload_velocity.start, lay.payload_velocity.stop))
    if model.rigid:
        out += list(range(PayloadState.ANGULAR_VELOCITY.start,
                          PayloadState.ANGULAR_VELOCITY.stop))
    for i in range(model.num_vehicles):
        out += list(range(lay.vehicle(i).start + 3, lay.vehicle(i).start + 6))
    return out


# (d) AutoDiffXd ------------------------------------------------------------------------------
@pytest.mark.parametrize("n, rigid", [(2, False), (3, True), (4, True)])
def test_autodiff_jacobian_matches_central_differences(n: int, rigid: bool) -> None:
    """At random states and inputs, the AutoDiffXd Jacobian d f / d (x, u) equals central
    differences (step 1e-6: truncation ~1e-12 f''', round-off ~1e-10 f) to 1e-6 of its
    largest entry (measured 1.7e-10 to 3.3e-10)."""
    model = _model(n, rigid)
    rng = np.random.default_rng(3)
    x, u = _random_state(model, rng), _random_input(model, rng)
    J = _jacobian(model, x, u)
    z, h = np.concatenate([x, u]), 1e-6
    fd = np.empty_like(J)
    for k in range(z.size):
        dz = np.zeros(z.size)
        dz[k] = h
        plus, minus = z + dz, z - dz
        fd[:, k] = (model.derivatives(plus[:x.size], plus[x.size:])
                    - model.derivatives(minus[:x.size], minus[x.size:])) / (2 * h)
    assert np.max(np.abs(J - fd)) < 1e-6 * np.max(np.abs(J))
    assert np.allclose(np.array([v.value() for v in model.derivatives(
        *np.split(InitializeAutoDiff(z)[:, 0], [x.size]))]), model.derivatives(x, u),
        rtol=0, atol=1e-14)


@pytest.mark.parametrize("rigid", [False, True])
def test_lqr_designs_on_the_hover_linearisation_only_with_the_baumgarte_term(rigid: bool
                                                                             ) -> None:
    """Drake's LinearQuadraticRegulator on the AutoDiffXd linearisation at hover (3 vehicles):
    with the Baumgarte term the 2N gap modes are at ``-w`` (to 1e-6) and the Riccati equation
    solves, every closed-loop pole in the left half-plane; without it (w = 0) the gap modes
    sit at the origin where no input reaches them, and Drake refuses the design."""
    for rate in (None, 0.0):
        model = _model(3, rigid, rate)
        x, u, _ = model.hover((0.0, 0.0, -2.0), SPREAD)
        J = _jacobian(model, x, u)
        A, B = J[:, :x.size], J[:, x.size:]
        Q, R = np.eye(x.size), np.eye(u.size)
        if rate is None:
            w = model.baumgarte_rate
            eig = np.linalg.eigvals(A)
            assert np.sum(np.abs(eig + w) < 1e-6) == 2 * model.num_vehicles
            K, _ = LinearQuadraticRegulator(A, B, Q, R)
            assert np.max(np.linalg.eigvals(A - B @ K).real) < -1e-3
        else:
            with pytest.raises(RuntimeError, match="stabilizable"):
                LinearQuadraticRegulator(A, B, Q, R)


# (e) Against the detailed team plant ---------------------------------------------------------
FLOWN = ("team_lift", "team_plate")


@pytest.fixture(scope="module")
def flights() -> dict[str, tuple]:
    out = {}
    for name in FLOWN:
        scenario = load_scenario(resolve_scenario(name))
        out[name] = (scenario, fly_team(scenario, "geometric", duration=2.0, progress=False))
    return out


def _logged(scenario, run, model: TeamPredictionModel) -> tuple[np.ndarray, np.ndarray]:
    """The model's states (K, n) and inputs (K, 3N) from the detailed flight's logs."""
    result, lay = run.result, model.layout
    payload = result["payload_state"]
    X = np.zeros((len(result.time), lay.size))
    X[:, lay.payload] = payload if model.rigid else np.hstack(
        [payload[:, PayloadState.POSITION], payload[:, PayloadState.VELOCITY]])
    for i in range(scenario.num_vehicles):
        quad = result[f"vehicle{i + 1}.quad_state"]  # position, Euler, velocity, body rates
        X[:, lay.vehicle(i)] = np.hstack([quad[:, 0:3], quad[:, 6:9], quad[:, 3:5]])
    U = np.hstack([result[f"vehicle{i + 1}.u"] for i in range(scenario.num_vehicles)])
    return X, U


@pytest.mark.parametrize("name", FLOWN)
def test_payload_acceleration_matches_the_detailed_plant(flights, name: str) -> None:
    """The model's payload acceleration at the logged states and commands against the
    detailed plant's (central differences of the 10 ms velocity log), over 2 s of flight.

    What the model leaves out and what it costs here: the payload's drag (team_plate's
    0.15 m^2 plate at 1.6 m/s: up to 0.15 m/s^2; team_lift's 25 cm ball below 0.3 m/s:
    below 1e-3 m/s^2); the rotors' flapping and the attitude loop's lag do not enter the
    acceleration at a logged state (the logged roll and pitch set the thrust's direction),
    only through the thrust the mixer realises against the command and the vehicles' yaw
    (not exactly 0) and drag, which reach the payload through the tensions. So: the error
    must be within the payload's drag plus 0.02 m/s^2 (the residual below, the differences'
    own truncation, h^2 / 6 |jerk| ~ 1e-4, included), and with the drag added to the model
    the rest is below 0.02 m/s^2 (0.2 % of g). Measured: team_lift max 2.0e-3 m/s^2 (drag
    included: 2.0e-3), team_plate 0.146 (drag included 0.011). The tensions match the
    payload block's logged ones within 0.02 N (measured 2.7e-4, 0.014)."""
    scenario, run = flights[name]
    assert run.stopped is None
    model = TeamPredictionModel.from_params(scenario.vehicle, scenario.payload,
                                            scenario.members, scenario.environment)
    X, U = _logged(scenario, run, model)
    t, lay = run.result.time, model.layout
    assert np.max(np.abs([model.gaps(x) for x in X])) < 1e-6  # the detailed cables are taut
    predicted = np.array([model.derivatives(x, u)[lay.payload_velocity] for x, u in zip(X, U)])
    v = X[:, lay.payload_velocity]
    measured = (v[2:] - v[:-2]) / (t[2:] - t[:-2])[:, None]
    error = np.linalg.norm(predicted[1:-1] - measured, axis=1)
    p = scenario.payload
    drag = drag_force(v, np.zeros(3), p.drag_coeff, p.drag_area,
                      scenario.environment.air_density) / p.mass
    with_drag = np.linalg.norm(predicted[1:-1] + drag[1:-1] - measured, axis=1)
    assert np.all(error <= np.linalg.norm(drag[1:-1], axis=1) + 0.02)
    assert np.max(with_drag) < 0.02
    logged_tension = np.column_stack([run.result[f"cable{i + 1}"][:, 0]
                                      for i in range(scenario.num_vehicles)])
    tensions = np.array([model.tensions(x, u) for x, u in zip(X, U)])
    assert np.max(np.abs(tensions - logged_tension)) < 0.02
    print(f"{name}: acceleration error max {error.max():.3g} m/s^2, with drag "
          f"{with_drag.max():.3g}; tension error max "
          f"{np.max(np.abs(tensions - logged_tension)):.3g} N")


@pytest.mark.parametrize("name", FLOWN)
def test_hover_matches_the_flown_start(flights, name: str) -> None:
    """The detailed flight starts at the model's hover state (``TeamScenario.start`` and the
    hover attitudes: the same family member, to 1e-12), and the geometric controller's
    commands while it holds the start (the payload slower than 5 mm/s: the first 0.81 s of
    team_lift, 0.43 s of team_plate, before the reference's ramp-in moves it) are the hover
    input within 1 % in thrust (measured: team_lift 0.35 %, team_plate 0.13 %, both the
    controller starting the climb), and team_lift's rates within 1e-3 rad/s of the hover's 0
    (measured 8e-6: the climb is vertical).
    team_plate's rates are not steady (up to 0.2 rad/s: its controller already tilts the
    vehicles into the figure-eight's ramp-in), so only its thrust is compared."""
    scenario, run = flights[name]
    model = TeamPredictionModel.from_params(scenario.vehicle, scenario.payload,
                                            scenario.members, scenario.environment)
    x, u, _ = model.hover(scenario.initial.payload_position, scenario.team.cable_angle)
    X, U = _logged(scenario, run, model)
    assert np.max(np.abs(X[0] - x)) < 1e-12
    speed = np.linalg.norm(X[:, model.layout.payload_velocity], axis=1)
    held = U[: np.argmax(speed >= 5e-3)]
    assert len(held) >= 30  # 0.3 s of 10 ms samples
    thrust, flown = u[2::3], held[:, 2::3]
    worst = np.max(np.abs(flown / thrust - 1.0))
    rates = np.delete(held, np.s_[2::3], axis=1)
    print(f"{name}: held {len(held) * 0.01:.2f} s, hover thrust {thrust} N, flown mean "
          f"{flown.mean(axis=0)} N, worst {worst:.3%}, rates max {np.max(np.abs(rates)):.3g}")
    assert worst < 0.01
    if name == "team_lift":
        assert np.max(np.abs(rates)) < 1e-3


@pytest.mark.parametrize("name", FLOWN)
def test_short_prediction_follows_the_detailed_flight(flights, name: str) -> None:
    """The model integrated open loop for 0.2 s (RK4, 1 ms) from logged states under the
    logged commands (held over each 10 ms sample), from every 0.2 s of 0.5 to 1.8 s, against
    the detailed flight 0.2 s later. Here the attitude loop's lag enters (the model turns at
    the commanded rates at once): with the loop's 20 rad/s bandwidth (docs/attitude_loop.md)
    and commanded rates up to 0.33 rad/s (team_plate's largest in these 2 s) the attitude
    lags by up to 0.33 / 20 = 0.017 rad: bound 0.02 rad on the vehicles' roll and pitch. The
    payload's position may be off by its drag's 0.15 m/s^2 over 0.2 s, 0.5 a t^2 = 3 mm, plus
    what the attitude error tilts (0.017 rad of the thrust's 11 m/s^2 for ~0.1 s at the
    vehicle, less at the payload: ~1 mm): bound 5 mm. Measured: team_lift 7.5e-5 m and
    9e-8 rad (a vertical climb: no rates), team_plate 2.8e-3 m and 2.7e-3 rad."""
    scenario, run = flights[name]
    model = TeamPredictionModel.from_params(scenario.vehicle, scenario.payload,
                                            scenario.members, scenario.environment)
    X, U = _logged(scenario, run, model)
    lay, horizon, substeps = model.layout, 20, 10
    position, attitude = [], []
    for k0 in range(50, 181, 20):
        x = X[k0]
        for k in range(k0, k0 + horizon):
            x = _rk4(model, x, U[k], 0.01 / substeps, substeps)[-1]
        later = X[k0 + horizon]
        position.append(np.linalg.norm(x[lay.payload_position] - later[lay.payload_position]))
        attitude.append(max(np.max(np.abs(x[lay.vehicle(i)][6:8] - later[lay.vehicle(i)][6:8]))
                            for i in range(model.num_vehicles)))
    print(f"{name}: 0.2 s prediction, payload position error max {max(position):.3g} m, "
          f"vehicle roll/pitch error max {max(attitude):.3g} rad")
    assert max(position) < 5e-3
    assert max(attitude) < 0.02


def test_derivatives_are_symbolic_too() -> None:
    """Drake's symbolic ``Expression`` goes through the same code (the LDL' solve has no
    square root): the expressions evaluated at a random point are the float derivatives."""
    model = _model(2, True)
    rng = np.random.default_rng(2)
    x, u = _random_state(model, rng), _random_input(model, rng)
    xv = [Variable(f"x{i}") for i in range(x.size)]
    uv = [Variable(f"u{i}") for i in range(u.size)]
    env = {**dict(zip(xv, x)), **dict(zip(uv, u))}
    # numpy reports a floating-point "invalid" flag left raised inside Drake's symbolic
    # library during object-dtype ufuncs (as tests/test_dynamics.py's symbolic test says)
    with np.errstate(invalid="ignore"):
        f = model.derivatives(np.array([Expression(v) for v in xv]),
                              np.array([Expression(v) for v in uv]))
    values = [v.Evaluate(env) for v in f]
    assert np.allclose(values, model.derivatives(x, u), rtol=0, atol=1e-12)


def test_euler_rates_kernel_is_the_generic_one() -> None:
    """The rigid payload's angle rates use the generic twin of the compiled kernel."""
    from slung_drake.physics.frames import euler_rates_generic
    args = (0.3, -0.7, 1.0, -2.0, 0.5)
    assert np.allclose(euler_rates_generic(*args), euler_rates_kernel(*args), atol=1e-15)


def test_team_of_one_is_the_single_prediction_model() -> None:
    """N = 1 with a point payload is the paper's model (``PredictionModel``, its closed-form
    tension ``cable_coupling``): at 20 random swinging states and inputs the quad's and the
    load's accelerations and the tension agree to 1e-12 (relative to g and to the tension)."""
    single = PredictionModel(4.0, 1.5, 1.5, GRAVITY)
    team = TeamPredictionModel((4.0,), 1.5, INERTIA, ((0.0, 0.0, 0.0),), (1.5,), GRAVITY,
                               rigid=False)
    lay, at = team.layout, PredictionState
    rng = np.random.default_rng(5)
    for _ in range(20):
        xs = single.hover_state(rng.normal(size=3))
        xs[at.VELOCITY] = rng.normal(size=3)
        xs[[at.PHI, at.THETA]] = rng.uniform(-0.4, 0.4, 2)
        xs[at.LOAD_OFFSET] = rng.uniform(-0.7, 0.7, 2)
        xs[at.LOAD_RATE] = rng.normal(size=2)
        u = np.array([*rng.uniform(-1, 1, 2), rng.uniform(-70.0, -40.0)])
        rho, rho_dot = load_offset(*xs[at.LOAD_OFFSET], *xs[at.LOAD_RATE], 1.5)
        xt = np.zeros(lay.size)
        xt[lay.payload_position] = xs[at.POSITION] + np.array(rho)
        xt[lay.payload_velocity] = xs[at.VELOCITY] + np.array(rho_dot)
        xt[lay.vehicle(0)] = xs[:8]
        fs, ft = single.derivatives(xs, u), team.derivatives(xt, u)
        quad = fs[at.VELOCITY]
        thrust = u[2] * np.array(thrust_direction(xs[at.PHI], xs[at.THETA]))
        a_quad = list(thrust / 4.0 + np.array([0.0, 0.0, GRAVITY]))
        _, rho_ddot, tension = cable_coupling(rho, rho_dot, a_quad, [0.0, 0.0, GRAVITY],
                                              4.0, 1.5, 1.5)
        assert np.allclose(rho_ddot[:2], fs[at.LOAD_RATE], rtol=0, atol=1e-12 * GRAVITY)
        assert np.allclose(ft[lay.vehicle(0)][3:6], quad, rtol=0, atol=1e-12 * GRAVITY)
        assert np.allclose(ft[lay.payload_velocity], quad + np.array(rho_ddot), rtol=0,
                           atol=1e-12 * GRAVITY)
        assert team.tensions(xt, u)[0] == pytest.approx(tension, rel=1e-12)
        assert tension == pytest.approx(single.tension(xs, u), rel=1e-12)
