"""The prediction model: hover equilibrium, the closed form of docs/model.md#equations-of-motion,
linear structure, scalar types."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.symbolic import Evaluate, Expression, Variable

from slung_drake.layouts import NUM_PREDICTION_STATES as NX
from slung_drake.layouts import Input
from slung_drake.params import STATE_NAMES
from slung_drake.physics.dynamics import PredictionModel, load_depth, load_positions

IDX = {name: i for i, name in enumerate(STATE_NAMES)}
RNG = np.random.default_rng(7)


def random_states(model: PredictionModel, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Swinging, tilted, moving states well inside the sphere, and lifting inputs."""
    X = RNG.uniform(-1.0, 1.0, (count, NX))
    X[:, IDX["phi"]] *= 0.4
    X[:, IDX["theta"]] *= 0.4
    X[:, IDX["r"]] *= 0.6 * model.cable_length
    X[:, IDX["s"]] *= 0.6 * model.cable_length
    U = np.column_stack([RNG.uniform(-1, 1, count), RNG.uniform(-1, 1, count),
                         model.hover_thrust * RNG.uniform(0.6, 1.4, count)])
    return X, U


def spec2_closed_form(model: PredictionModel, x: np.ndarray, u: np.ndarray
                      ) -> tuple[np.ndarray, float]:
    """The closed form of docs/model.md#equations-of-motion, written out independently of
    dynamics.py: the state derivative and the cable tension."""
    M, m, l, g = model.quad_mass, model.load_mass, model.cable_length, model.gravity
    phi, theta = x[IDX["phi"]], x[IDX["theta"]]
    r, s, rd, sd = x[IDX["r"]], x[IDX["s"]], x[IDX["r_dot"]], x[IDX["s_dot"]]
    T = u[Input.THRUST]
    zeta = np.sqrt(l**2 - r**2 - s**2)
    rho = np.array([r, s, zeta])
    rho_dot = np.array([rd, sd, -(r * rd + s * sd) / zeta])
    F = T * np.array([np.cos(phi) * np.sin(theta), -np.sin(phi), np.cos(phi) * np.cos(theta)])
    t_c = m * (M * rho_dot @ rho_dot - rho @ F) / ((M + m) * l)
    p_ddot = g * np.array([0, 0, 1.0]) + F / M + t_c / (M * l) * rho
    rho_ddot = -F / M - rho / l**2 * (rho_dot @ rho_dot - rho @ F / M)
    xdot = np.empty(NX)
    xdot[[IDX["x"], IDX["y"], IDX["z"]]] = x[[IDX["vx"], IDX["vy"], IDX["vz"]]]
    xdot[[IDX["vx"], IDX["vy"], IDX["vz"]]] = p_ddot
    xdot[[IDX["phi"], IDX["theta"]]] = u[[Input.PHI_DOT, Input.THETA_DOT]]
    xdot[[IDX["r"], IDX["s"]]] = rd, sd
    xdot[[IDX["r_dot"], IDX["s_dot"]]] = rho_ddot[:2]  # the x and y components
    return xdot, t_c


def test_hover_is_an_exact_equilibrium(model: PredictionModel) -> None:
    x = model.hover_state(position=(1.0, -2.0, -2.0))
    u = model.hover_input()
    # Zero up to the round-off of summing g, T/M and t_c/M (a few ulps of g).
    np.testing.assert_allclose(model.derivatives(x, u), np.zeros(NX), rtol=0,
                               atol=4 * np.finfo(float).eps * model.gravity)
    assert model.tension(x, u) == pytest.approx(model.load_mass * model.gravity, rel=1e-15)


def test_matches_spec2_closed_form(model: PredictionModel) -> None:
    X, U = random_states(model, 50)
    for x, u in zip(X, U):
        xdot, tension = spec2_closed_form(model, x, u)
        np.testing.assert_allclose(model.derivatives(x, u), xdot, rtol=1e-12, atol=1e-12)
        assert model.tension(x, u) == pytest.approx(tension, rel=1e-12)


def test_cable_stays_on_the_sphere(model: PredictionModel) -> None:
    # d^2/dt^2 |rho|^2 = 2 (|rho_dot|^2 + rho . rho_ddot) must vanish (inextensible cable);
    # zeta_ddot follows from the r, s accelerations by differentiating zeta = sqrt(l^2-r^2-s^2).
    from slung_drake.physics.dynamics import cable_coupling, load_offset, thrust_direction
    X, U = random_states(model, 20)
    for x, u in zip(X, U):
        rho, rho_dot = load_offset(x[IDX["r"]], x[IDX["s"]], x[IDX["r_dot"]], x[IDX["s_dot"]],
                                   model.cable_length)
        e = thrust_direction(x[IDX["phi"]], x[IDX["theta"]])
        a_q = [u[Input.THRUST] * e[i] / model.quad_mass + (model.gravity if i == 2 else 0)
               for i in range(3)]
        _, rho_ddot, _ = cable_coupling(rho, rho_dot, a_q, [0, 0, model.gravity],
                                        model.quad_mass, model.load_mass, model.cable_length)
        assert np.dot(rho_dot, rho_dot) + np.dot(rho, rho_ddot) == pytest.approx(0, abs=1e-11)


def test_batch_matches_pointwise(model: PredictionModel) -> None:
    X, U = random_states(model, 64)
    Xdot, tension = model.derivatives_batch(X, U)
    assert Xdot.shape == (64, NX) and tension.shape == (64,)
    for k in range(64):
        np.testing.assert_allclose(Xdot[k], model.derivatives(X[k], U[k]), rtol=1e-14, atol=1e-14)
        assert tension[k] == pytest.approx(model.tension(X[k], U[k]), rel=1e-14)
    with pytest.raises(ValueError, match="expected X"):
        model.derivatives_batch(X[:, :NX - 1], U)


def test_autodiff_gradient_matches_finite_differences(model: PredictionModel) -> None:
    X, U = random_states(model, 3)
    for x, u in zip(X, U):
        xu = InitializeAutoDiff(np.concatenate([x, u]))[:, 0]
        f_ad = model.derivatives(xu[:NX], xu[NX:])
        np.testing.assert_allclose(ExtractValue(f_ad)[:, 0], model.derivatives(x, u), rtol=1e-14)
        jac = ExtractGradient(f_ad)
        # Central differences: truncation ~h^2 f''' and round-off ~eps/h, so 1e-5 relative.
        h = 1e-6
        z = np.concatenate([x, u])
        fd = np.column_stack([
            (model.derivatives(*np.split(z + h * e, [NX])) -
             model.derivatives(*np.split(z - h * e, [NX]))) / (2 * h)
            for e in np.eye(NX + Input.SIZE)])
        np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-6)


def test_symbolic_expression_evaluates_to_float(model: PredictionModel) -> None:
    xs = [Variable(n) for n in STATE_NAMES]
    us = [Variable(n) for n in ("p", "q", "T")]
    # numpy reports a floating-point "invalid" flag left raised inside Drake's symbolic
    # library during object-dtype ufuncs; the expressions themselves are checked below.
    with np.errstate(invalid="ignore"):
        f_sym = model.derivatives(np.array([Expression(v) for v in xs]),
                                  np.array([Expression(v) for v in us]))
    x, u = (a[0] for a in random_states(model, 1))
    env = dict(zip(xs + us, np.concatenate([x, u])))
    np.testing.assert_allclose(Evaluate(f_sym, env)[:, 0], model.derivatives(x, u), rtol=1e-12)


def test_hover_linearisation_has_the_analytic_structure(model: PredictionModel) -> None:
    """Jacobian at hover against docs/model.md#hover-and-pendulum-frequency, by hand.

    Small angles: F = T (theta, -phi, 1), T = -(M+m) g, rho = (r, s, l):
      r_ddot = (M+m) g theta / M - w_p^2 r,   s_ddot = -(M+m) g phi / M - w_p^2 s,
      vx_dot = -(M+m) g theta / M + m g r / (M l),  vy_dot = (M+m) g phi / M + m g s / (M l),
      vz_dot = g + (T + t_c)/M with dt_c/dT = -m/(M+m)  =>  dvz_dot/dT = 1/(M+m).
    """
    M, m, l, g = model.quad_mass, model.load_mass, model.cable_length, model.gravity
    xu = InitializeAutoDiff(np.concatenate([model.hover_state(), model.hover_input()]))[:, 0]
    jac = ExtractGradient(model.derivatives(xu[:NX], xu[NX:]))
    A, B = jac[:, :NX], jac[:, NX:]
    wp2 = model.pendulum_frequency() ** 2
    assert wp2 == pytest.approx((M + m) * g / (M * l))
    expected_A = np.zeros((NX, NX))
    for position, velocity in (("x", "vx"), ("y", "vy"), ("z", "vz")):
        expected_A[IDX[position], IDX[velocity]] = 1.0
    expected_A[IDX["r"], IDX["r_dot"]] = expected_A[IDX["s"], IDX["s_dot"]] = 1.0
    expected_A[IDX["r_dot"], IDX["theta"]] = (M + m) * g / M
    expected_A[IDX["r_dot"], IDX["r"]] = -wp2
    expected_A[IDX["s_dot"], IDX["phi"]] = -(M + m) * g / M
    expected_A[IDX["s_dot"], IDX["s"]] = -wp2
    expected_A[IDX["vx"], IDX["theta"]] = -(M + m) * g / M
    expected_A[IDX["vx"], IDX["r"]] = m * g / (M * l)
    expected_A[IDX["vy"], IDX["phi"]] = (M + m) * g / M
    expected_A[IDX["vy"], IDX["s"]] = m * g / (M * l)
    expected_B = np.zeros((NX, Input.SIZE))
    expected_B[IDX["phi"], Input.PHI_DOT] = expected_B[IDX["theta"], Input.THETA_DOT] = 1.0
    expected_B[IDX["vz"], Input.THRUST] = 1.0 / (M + m)
    np.testing.assert_allclose(A, expected_A, atol=1e-12)
    np.testing.assert_allclose(B, expected_B, atol=1e-12)
    # The swing sub-block (r, r_dot) oscillates at the pendulum frequency.
    sub = A[np.ix_([IDX["r"], IDX["r_dot"]], [IDX["r"], IDX["r_dot"]])]
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(sub).imag),
                               [-np.sqrt(wp2), np.sqrt(wp2)], rtol=1e-12)


def test_load_depth_has_one_edge_behaviour_for_every_caller():
    """zeta = sqrt(l^2 - r^2 - s^2): 0 on the sphere's edge, NaN beyond (never clamped), and
    load_positions hangs the load that far below the quad."""
    l = 1.5
    assert load_depth(0.0, 0.0, l) == l
    assert load_depth(0.9, 1.2, l) == 0.0  # r^2 + s^2 = l^2: level with the quad
    with np.errstate(invalid="ignore"):
        assert np.isnan(load_depth(1.5, 0.1, l))
    states = np.zeros((3, 12))
    states[:, :3] = [1.0, 2.0, -2.0]
    states[:, IDX["r"]], states[:, IDX["s"]] = [0.0, 0.9, 1.6], [0.0, 1.2, 0.0]
    with np.errstate(invalid="ignore"):
        positions = load_positions(states, l)
    np.testing.assert_array_equal(positions[:2], [[1.0, 2.0, -2.0 + l], [1.9, 3.2, -2.0]])
    assert np.all(np.isnan(positions[2, 2])) and np.all(positions[2, :2] == [2.6, 2.0])
    # The model's scalar types go through the same function.
    r = AutoDiffXd(0.3, np.array([1.0]))
    depth = load_depth(r, 0.4, l)
    assert depth.value() == pytest.approx(np.sqrt(l**2 - 0.25))
    assert depth.derivatives()[0] == pytest.approx(-0.3 / depth.value())
