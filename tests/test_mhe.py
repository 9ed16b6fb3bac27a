"""The moving-horizon estimator (slung_drake.estimation.mhe, docs/estimation.md#moving-horizon-
identification): its normal equations against finite differences of its cost, its Gauss-Newton
against the same problem solved by Ipopt, the truth recovered from a synthetic swing, and its
settings validated at load time."""

from __future__ import annotations

import numpy as np
import pytest

from slung_drake.estimation import kalman, mhe
from slung_drake.layouts import PredictionState
from slung_drake.params import EstimatorParams
from slung_drake.params.base import ParameterError
from slung_drake.physics.dynamics import PredictionModel
from slung_drake.physics.frames import to_body
from slung_drake.physics.jacobians import prediction_rates, rk4_steps

_M, _G = 2.5, 9.81
TRUTH = (1.0, 1.8)   # kg, m
BELIEF = (1.5, 1.5)
KINDS = np.array([0, 1], dtype=np.int64)


def _window(nodes: int = 20, per_node: int = 5, h: float = 0.02, rates=(0.0, 0.0),
            ages=(0.0, 0.0), vertical: bool = False) -> tuple[mhe.Window, np.ndarray]:
    """A noise-free swing of the truth under the hover thrust and constant Euler ``rates``
    [rad/s], measured as the EKF would (position every 5th step, attitude and accelerometer
    every step; position and attitude samples ``ages`` [s] old: ``p - age v``,
    ``angles - age rates``; with ``vertical`` the accelerometer's body z too, in the
    window's tenth column), with the EKF's prior at the belief; and the true node states."""
    truth = PredictionModel(_M, *TRUTH, _G)
    x = np.zeros(12)
    x[PredictionState.Z] = -3.0
    x[PredictionState.R], x[PredictionState.S] = 0.5, -0.2
    u = np.array([*rates, -(_M + TRUTH[0]) * _G])
    steps = nodes * per_node
    # the sensors' noises, the accelerometer without the EKF's 1 m/s^2 model error (the data
    # are the model's own)
    variance = np.array([0.019**2] * 3 + [0.003**2] * 2 + [0.1**2] * 2 + [1.0] * 2
                        + ([0.1**2] if vertical else []))
    states, measured = [], np.zeros((steps + 1, 10 if vertical else 9))
    new = np.zeros((steps + 1, 4), dtype=bool)
    age = np.zeros((steps + 1, 4))
    age[:, :2] = ages
    constants = kalman.filter_constants(truth)
    for j in range(steps + 1):
        states.append(x.copy())
        z = np.concatenate([x, np.zeros(6), TRUTH])
        v = x[PredictionState.VX:PredictionState.VZ + 1]
        measured[j, :3] = x[:3] - ages[0] * v
        measured[j, 3:5] = (x[PredictionState.PHI] - ages[1] * u[0],
                            x[PredictionState.THETA] - ages[1] * u[1])
        measured[j, 5:7] = kalman.accelerometer(z, u, KINDS, *constants)[0]
        if vertical:
            f = rk4_rates(truth, x, u)
            measured[j, 9] = to_body((x[PredictionState.PHI], x[PredictionState.THETA], 0.0),
                                     (f[3], f[4], f[5] - _G))[2]
        new[j, :3] = (j % 5 == 0, True, True)
        x = rk4_steps(truth, x[:, None], u[:, None], h, 1)[:, 0]
    states = np.array(states)
    prior = np.concatenate([states[0], np.zeros(6), BELIEF])
    prior[PredictionState.R:PredictionState.S + 1] += (0.1, 0.05)  # a wrong swing too
    sigma = np.r_[[0.05] * 3, [0.1] * 3, [0.02] * 2, [0.3] * 4, [0.5] * 2, [0.0] * 4,
                  0.5, 0.3]
    belief = PredictionModel(_M, *BELIEF, _G)
    guess = np.array([prior[:12]] * (nodes + 1))
    window = mhe.Window(
        nodes=guess, c=prior[12:].copy(), U=np.tile(u, (steps, 1)), measured=measured,
        ages=age, new=new, variance=variance, K=per_node, h=h,
        defect_weight=np.full(12, 1e8), kinds=KINDS, constants=kalman.filter_constants(belief),
        prior=prior, prior_covariance=np.diag(sigma**2),
        bounds=np.array([[0.01, 20.0], [0.1, 10.0]]))
    return window, states[::per_node]


def rk4_rates(model: PredictionModel, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The model's state derivative at x under u (12,)."""
    return prediction_rates(model, x[:, None], u[:, None])[:, 0]


def test_aged_samples_and_the_accelerometer_s_body_z_are_predicted_as_measured() -> None:
    """Position samples 30 ms old and attitude samples 20 ms old under constant rates (0.05,
    -0.03 rad/s), and the accelerometer's body z: noise-free data of the model itself, so the
    truth's nodes fit them: from the belief the answer's nodes are the true ones to 0.5 mm and
    0.01 mrad (measured 0.17 mm, the prior's pull, and 4e-7 rad); a sample's age with the wrong
    sign would leave 2 age v (~30 mm) and 2 age rate (2 mrad). The body z weighs the load: the
    mass's sigma shrinks (measured 0.0087 -> 0.0034 kg) and the fit counts its 101 rows."""
    plain, _ = _window(rates=(0.05, -0.03), ages=(0.03, 0.02))
    window, true_nodes = _window(rates=(0.05, -0.03), ages=(0.03, 0.02), vertical=True)
    for w in (plain, window):
        result = mhe.solve(w, iterations=10, tolerance=1e-12, settled=0.0)
        assert np.max(np.abs(result.nodes[:, :3] - true_nodes[:, :3])) < 5e-4
        assert np.max(np.abs(result.nodes[:, 6:8] - true_nodes[:, 6:8])) < 1e-5
    without = mhe.solve(plain, iterations=10, tolerance=1e-12, settled=0.0)
    assert result.residuals == without.residuals + 101
    assert np.sqrt(result.covariance[-2, -2]) < 0.5 * np.sqrt(without.covariance[-2, -2])


def test_the_normal_equations_are_the_cost_s_derivatives() -> None:
    """g is half the cost's gradient (central differences of the real-valued cost)."""
    window, _ = _window(nodes=3)
    window.defect_weight[:] = 1e4  # a cost of O(1e3): central differences resolve it
    cost, H, g = window.total(window.nodes, window.c, True)
    v = np.concatenate([window.nodes.reshape(-1), window.c])
    rng = np.random.default_rng(0)
    for i in rng.choice(np.flatnonzero(np.diag(H) > 0), 12, replace=False):
        step = 1e-6 * max(1.0, abs(v[i]))
        plus, minus = v.copy(), v.copy()
        plus[i] += step
        minus[i] -= step
        costs = [window.total(w[:-8].reshape(-1, 12), w[-8:], False)[0] for w in (plus, minus)]
        assert (costs[0] - costs[1]) / (2 * step) == pytest.approx(2 * g[i], rel=1e-4, abs=1e-3)


def test_gauss_newton_recovers_the_truth_from_the_belief() -> None:
    """From 1.5 kg on 1.5 m, 2 s of noise-free swing of 1.0 kg on 1.8 m: both within 1 %
    (measured 0.0 % and 0.4 %: the prior's pull remains), the truth inside 1 sigma (measured
    0.009 kg, 0.049 m), the nodes on the true trajectory (measured 0.14 mm)."""
    window, true_nodes = _window()
    result = mhe.solve(window, iterations=10)
    assert result.c[6:] == pytest.approx(TRUTH, rel=0.01)
    assert np.max(np.abs(result.nodes[:, :3] - true_nodes[:, :3])) < 0.001
    sigma = np.sqrt(np.diag(result.covariance)[-2:])
    assert np.all(sigma > 0.0) and np.all(np.abs(result.c[6:] - TRUTH) < sigma)


def test_gauss_newton_matches_ipopt_on_the_same_problem() -> None:
    """The problem as a Drake MathematicalProgram solved by Ipopt: the same cost and
    parameters as our Gauss-Newton (measured: cost 1.4415514 both, the parameters within
    4e-6). Ipopt's quasi-Newton Hessian (Drake's) needs ~3000 iterations (13 s) where the
    Gauss-Newton takes 6 (30 ms); it ends at its iteration limit, so its status is not
    asserted, its optimum is."""
    from pydrake.solvers import IpoptSolver, SolverOptions

    window, _ = _window(nodes=4)
    window.defect_weight[:] = 1e4  # conditioned for Ipopt's quasi-Newton Hessian
    ours = mhe.solve(window, iterations=20, tolerance=1e-9, settled=0.0)
    prog, X, C = mhe.mathematical_program(window)
    solver = IpoptSolver()
    if not solver.available():
        pytest.skip("Ipopt not available")
    options = SolverOptions()
    options.SetOption(solver.solver_id(), "max_iter", 3000)
    options.SetOption(solver.solver_id(), "print_level", 0)
    result = solver.Solve(prog, None, options)
    assert result.get_optimal_cost() == pytest.approx(ours.cost, rel=1e-6)
    assert result.GetSolution(C)[6:] == pytest.approx(ours.c[6:], abs=1e-4)
    assert ours.iterations < 10


@pytest.mark.parametrize("settings, key", [
    ({"identification_method": "mhe"}, "identification_method"),
    ({"identification_method": "mhe", "identify": ("load_mass",), "mhe_node_period": 0.015},
     "mhe_node_period"),
    ({"identification_method": "mhe", "identify": ("load_mass",), "mhe_horizon": 2.05},
     "mhe_horizon"),
    ({"identification_method": "mhe", "identify": ("load_mass",), "mhe_rate": 3.0},
     "mhe_rate"),
])
def test_bad_mhe_settings_are_refused_in_one_line(settings, key) -> None:
    with pytest.raises(ParameterError) as error:
        EstimatorParams(**settings)
    assert key in str(error.value) and "\n" not in str(error.value)


def test_the_mhe_steps() -> None:
    params = EstimatorParams(identification_method="mhe", identify=("cable_length",))
    assert params.mhe_steps() == (10, 10, 20)  # 0.1 s nodes, a 1 s window, 5 Hz


def test_marginalising_the_first_nodes_keeps_the_window_s_answer() -> None:
    """The arrival cost of a window starting later (mhe.marginal_prior: the first nodes
    eliminated from this window's problem at its solution) holds all they knew: solving the
    shorter window with it gives the whole window's answer -- the same problem, split
    exactly for its quadratic model, so only the cost's departure from that model around the
    answer is left (measured: the parameters 5e-7 sigma apart, the end node 4e-10 m, the
    sigmas 4e-8 relative; bounds 1e-4 sigma, 1e-8 m, 1e-6)."""
    window, _ = _window(nodes=12)
    whole = mhe.solve(window, iterations=20, tolerance=1e-12, settled=0.0)
    drop = 4
    mean, covariance = mhe.marginal_prior(window, whole, drop)
    K = window.K
    later = mhe.Window(
        nodes=whole.nodes[drop:].copy(), c=whole.c.copy(), U=window.U[drop * K:],
        measured=window.measured[drop * K:], ages=window.ages[drop * K:],
        new=window.new[drop * K:], variance=window.variance, K=K, h=window.h,
        defect_weight=window.defect_weight, kinds=window.kinds, constants=window.constants,
        prior=mean, prior_covariance=covariance, bounds=window.bounds)
    # from a guess away from the answer: the marginal, not the guess, must bring it back
    later.c[-1] += 0.05
    shorter = mhe.solve(later, iterations=20, tolerance=1e-12, settled=0.0)
    sigma_whole = np.sqrt(np.diag(whole.covariance)[-2:])
    sigma_shorter = np.sqrt(np.diag(shorter.covariance)[-2:])
    assert np.all(np.abs(shorter.c[6:] - whole.c[6:]) <= 1e-4 * sigma_whole)
    np.testing.assert_allclose(shorter.nodes[-1][:3], whole.nodes[-1][:3], rtol=0, atol=1e-8)
    np.testing.assert_allclose(sigma_shorter, sigma_whole, rtol=1e-6)
    # and the held components stay held: zero variance where the EKF's prior had none
    held = np.diag(window.prior_covariance)[12:] == 0.0
    assert np.all(np.diag(covariance)[12:][held] == 0.0)
