"""The NMPC's corridor rows (docs/planning.md#the-corridor): the condensed QP carries them as
the sparse Drake QP does, and a flight over a low wall keeps the load and quad in its boxes."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from slung_drake.control.nmpc import SlungLoadOcp, make_solver
from slung_drake.layouts import PredictionState
from slung_drake.params import (
    ControlConstraints,
    CostWeights,
    EnvironmentParams,
    LoadParams,
    NmpcSettings,
    VehicleParams,
)
from slung_drake.physics.dynamics import PredictionModel
from slung_drake.scenario import load_scenario
from slung_drake.simulation.flight import build_controller, build_reference, fly

BOX = np.vstack([np.eye(3), -np.eye(3)])


def _corridor(N: int, load_hi_x: float, quad_hi_x: float):
    """A wall ahead: the load's box x <= load_hi_x, the quad's x <= quad_hi_x, else wide."""
    A = np.tile(np.concatenate([BOX, BOX]), (N, 1, 1))
    b = np.tile(np.concatenate([[load_hi_x, 50, 50, 50, 50, 50],
                                [quad_hi_x, 50, 50, 50, 50, 50]]), (N, 1))
    return A, b


def _ocp(qp: str, horizon: int = 15):
    vehicle, load, env = VehicleParams(), LoadParams(), EnvironmentParams()
    model = PredictionModel.from_params(vehicle, load, env)
    settings = NmpcSettings(solver="rti", qp_solver=qp, horizon=horizon)
    ocp = SlungLoadOcp.from_settings(model, CostWeights(),
                                     ControlConstraints.for_vehicle(vehicle, env), settings)
    ocp.enable_corridor()
    return model, settings, ocp


def test_corridor_jacobian_is_the_load_positions_derivative():
    """Exact in the quad's position, the load's depth differentiated in (r, s): against
    central differences of ``A (p_Q + (r, s, sqrt(l^2 - r^2 - s^2))) - b``."""
    model, _, ocp = _ocp("dense", horizon=3)
    rng = np.random.default_rng(0)
    A = rng.normal(size=(3, 12, 3))
    b = rng.normal(size=(3, 12))
    ocp.set_corridor(A, b)
    X = np.tile(model.hover_state((0.0, 0.0, -2.0)), (3, 1)) + 0.1 * rng.normal(size=(3, 12))
    values, J = ocp.corridor_of_states(X)
    l = model.cable_length
    for k in range(3):
        def f(x, k=k):
            r, s = x[PredictionState.R], x[PredictionState.S]
            load = x[:3] + [r, s, np.sqrt(l**2 - r**2 - s**2)]
            return np.concatenate([A[k, :6] @ load, A[k, 6:] @ x[:3]]) - b[k]
        np.testing.assert_allclose(values[k], f(X[k]), atol=1e-12)
        fd = np.column_stack([(f(X[k] + 1e-6 * e) - f(X[k] - 1e-6 * e)) / 2e-6
                              for e in np.eye(12)])
        np.testing.assert_allclose(J[k], fd, atol=1e-7)


@pytest.mark.parametrize("quad_hi_x", [0.6, 50.0])
def test_condensed_corridor_step_equals_the_sparse_clarabel_qp(quad_hi_x):
    """One to three RTI steps towards a hover 3 m ahead with a wall at x = 0.4 m for the load
    (and, first case, 0.6 m for the quad): the condensed QP (box active set, then the interior
    point with the corridor's general rows) and the sparse QP in a Drake MathematicalProgram
    solved by Clarabel agree, the rows active and met."""
    steps = {}
    for qp in ("dense", "clarabel"):
        model, settings, ocp = _ocp(qp)
        ocp.set_corridor(*_corridor(ocp.N, 0.4, quad_hi_x))
        x0 = model.hover_state((0.0, 0.0, -2.0))
        Xref = np.tile(model.hover_state((3.0, 0.0, -2.0)), (ocp.N + 1, 1))
        X, U = ocp.initial_guess(x0)
        solver = make_solver(ocp, settings)
        for _ in range(3):
            result = solver.solve(x0, Xref, X, U, None)
            assert result.status == 0, result.message
            X, U = result.X, result.U
        steps[qp] = (X, U, result.message, ocp.cost(X, U, Xref))
        values, _ = ocp.corridor_of_states(X[1:])
        assert np.max(values) < 2e-3  # the linearised rows met; the exact ones to 2 mm
        assert np.max(values) > -1e-3  # and active
    assert "interior point" in steps["dense"][2]
    assert abs(steps["dense"][3] - steps["clarabel"][3]) / steps["clarabel"][3] < 1e-7
    np.testing.assert_allclose(steps["dense"][1], steps["clarabel"][1], atol=1e-4)


def test_corridor_needs_a_gauss_newton_solver():
    """ipopt / snopt do not carry the rows: refused when the controller is built."""
    from slung_drake.systems.nmpc import NmpcController

    vehicle, load, env = VehicleParams(), LoadParams(), EnvironmentParams()
    with pytest.raises(ValueError, match="allowed: rti, sqp"):
        NmpcController(vehicle, load, env, NmpcSettings(solver="ipopt"), corridor=True)


HOP = """name = "hop"
description = "a short hop over a low wall"
duration = 5.0
controllers = ["nmpc"]

[initial]
position = [0.0, 0.0, -2.6]

[[obstacles]]
kind = "box"
center = [1.5, 0.0, -0.45]
size = [0.3, 6.0, 0.9]

[plan]
goal = [3.0, 0.0, -1.1]
max_speed = 2.0
max_acceleration = 2.5
clearance = 0.1
start_time = 0.5

[reference]
kind = "plan"
"""


def corridor_violation(reference, t, load, quad):
    """Worst ``A p - b`` [m] of the logged load and quad positions (K, 3) against the plan's
    boxes at the logged times (positive: outside)."""
    worst = -np.inf
    for time, p_l, p_q in zip(t, load, quad, strict=True):
        rows = reference.corridor_at(time)
        worst = max(worst, np.max(rows[:6, :3] @ p_l - rows[:6, 3]),
                    np.max(rows[6:, :3] @ p_q - rows[6:, 3]))
    return float(worst)


def test_nmpc_keeps_load_and_quad_inside_the_corridor(tmp_path: Path):
    """A 5 s hop over a low wall (the load's box 8 cm above its planned path while it
    crosses): every logged load and quad position in its box to 2 cm, the flight's clearance
    at least the plan's less 2 cm, no solver failure; the corridor source is wired."""
    path = tmp_path / "hop.toml"
    path.write_text(HOP)
    scenario = load_scenario(path)
    assert "corridor" in [build_controller("nmpc", scenario).get_input_port(k).get_name()
                          for k in range(build_controller("nmpc", scenario).num_input_ports())]
    run = fly(scenario, "nmpc", progress=False)
    reference = build_reference(scenario)
    result = run.result
    worst = corridor_violation(reference, result.time, result["load_position"],
                               result["quad_state"][:, :3])
    assert worst <= 0.02, worst
    assert run.metrics["min_clearance_m"] >= scenario.plan.clearance - 0.02
    assert run.metrics["solver_failures"] == 0
    # without the rows the controller has no corridor input (and the same flight otherwise)
    plain = dataclasses.replace(scenario, nmpc=dataclasses.replace(scenario.nmpc,
                                                                   corridor=False))
    assert not build_controller("nmpc", plain).HasInputPort("corridor")
