"""The hover LQR: Drake's gain, a stable closed loop, and the damped 0.3 m load offset."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Linearize

from slung_drake.layouts import NUM_PREDICTION_STATES as NX
from slung_drake.layouts import Input, PredictionState
from slung_drake.params import STATE_NAMES
from slung_drake.report.lqr_demo import simulate_lqr_prediction
from slung_drake.systems.lqr import LqrController, design_lqr
from slung_drake.systems.prediction_plant import SlungLoadPredictionPlant

IDX = {name: i for i, name in enumerate(STATE_NAMES)}


def closed_loop(vehicle, load, env, weights, x_ref):
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", SlungLoadPredictionPlant(vehicle, load, env))
    design = design_lqr(vehicle, load, env, weights)
    controller = builder.AddNamedSystem("controller", LqrController(design))
    reference = builder.AddSystem(ConstantVectorSource(x_ref))
    builder.Connect(plant.GetOutputPort("prediction_state"),
                    controller.GetInputPort("prediction_state"))
    builder.Connect(reference.get_output_port(), controller.GetInputPort("reference"))
    builder.Connect(controller.GetOutputPort("u"), plant.GetInputPort("u"))
    return builder.Build(), plant, design


def test_gain_solves_the_riccati_equation(vehicle, load, env, weights, model) -> None:
    design = design_lqr(vehicle, load, env, weights)
    plant = SlungLoadPredictionPlant(vehicle, load, env)
    context = plant.CreateDefaultContext()
    plant.get_input_port(0).FixValue(context, model.hover_input())
    lin = Linearize(plant, context)
    A, B, Q, R, S = lin.A(), lin.B(), weights.Q, weights.R, design.S
    residual = A.T @ S + S @ A - S @ B @ np.linalg.solve(R, B.T @ S) + Q
    assert np.abs(residual).max() < 1e-8 * np.abs(S).max()
    np.testing.assert_allclose(design.K, np.linalg.solve(R, B.T @ S), rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(design.u_hover, model.hover_input())


def test_closed_loop_diagram_is_stable(vehicle, load, env, weights, model) -> None:
    x_ref = model.hover_state(position=(0, 0, -2))
    diagram, _, design = closed_loop(vehicle, load, env, weights, x_ref)
    context = diagram.CreateDefaultContext()
    context.SetContinuousState(x_ref)
    eig = np.linalg.eigvals(Linearize(diagram, context).A())
    # Strictly stable, with a margin: the slowest mode decays faster than e^{-0.05 t}.
    assert eig.real.max() < -0.05
    # The same spectrum as A - B K computed by hand.
    plant = SlungLoadPredictionPlant(vehicle, load, env)
    pc = plant.CreateDefaultContext()
    plant.get_input_port(0).FixValue(pc, model.hover_input())
    lin = Linearize(plant, pc)
    expected = np.linalg.eigvals(lin.A() - lin.B() @ design.K)
    # Match as multisets (the x and y axes give repeated pairs, so sorting is ambiguous).
    distance = np.abs(eig[:, None] - expected[None, :])
    assert distance.min(axis=0).max() < 1e-9 and distance.min(axis=1).max() < 1e-9


def test_controller_output_is_hover_minus_gain_times_error(vehicle, load, env, weights) -> None:
    design = design_lqr(vehicle, load, env, weights)
    controller = LqrController(design)
    context = controller.CreateDefaultContext()
    x = np.linspace(-0.5, 0.5, NX)
    x_ref = np.zeros(NX)
    x_ref[IDX["x"]] = 5.0  # far from the reference: the LQR does not saturate
    controller.GetInputPort("prediction_state").FixValue(context, x)
    controller.GetInputPort("reference").FixValue(context, x_ref)
    u = controller.GetOutputPort("u").Eval(context)
    np.testing.assert_allclose(u, design.u_hover - design.K @ (x - x_ref), rtol=1e-14)
    assert np.abs(u[Input.RATES]).max() > np.pi  # beyond Table 1's rate limit: no clipping
    with pytest.raises(ValueError, match="3x12"):
        LqrController(type(design)(K=np.zeros((3, 11)), S=design.S, u_hover=design.u_hover,
                                   model=design.model))


def test_damps_a_displaced_load_within_ten_seconds() -> None:
    x0 = np.zeros(NX)
    x0[IDX["z"]] = -2.0
    x0[IDX["r"]] = 0.3
    result = simulate_lqr_prediction(x0, duration=10.0)
    swing = result.swing()
    assert swing[0] == pytest.approx(0.3)
    late = result.time >= 8.0
    # The requirement: under 2 cm within 10 s (here: throughout the last 2 s).
    assert swing[late].max() < 0.02
    # And the quad returns to its hover point with the cable taut throughout.
    position = PredictionState.POSITION
    assert np.abs(result.state[-1, position] - x0[position]).max() < 0.05
    assert result.tension.min() > 0.0


def test_offset_free_lqr_holds_the_disturbed_equilibrium(vehicle, load, env, weights) -> None:
    # At the equilibrium a disturbance asks for, the offset-free LQR commands exactly its
    # input: no rate, the thrust that carries weight and disturbance.
    design = design_lqr(vehicle, load, env, weights)
    controller = LqrController(design, True)
    disturbance = np.array([1.2, -0.4, 0.3, 0.4, 0.1, -0.2])
    x_s, u_s = design.model.equilibrium((0.0, 0.0, -2.0), disturbance)
    context = controller.CreateDefaultContext()
    reference = design.model.hover_state((0.0, 0.0, -2.0))
    for port, value in (("prediction_state", x_s), ("reference", reference),
                        ("disturbance", disturbance)):
        controller.GetInputPort(port).FixValue(context, value)
    np.testing.assert_allclose(controller.GetOutputPort("u").Eval(context), u_s, atol=1e-12)
    # It converts to symbolic form (Drake's feedthrough analysis does so at Build).
    assert controller.ToSymbolic().HasDirectFeedthrough(2, 0)
