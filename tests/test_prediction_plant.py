"""SlungLoadPredictionPlant as a Drake system, checked against an independent MultibodyPlant.

The MultibodyPlant is built in the paper's frame directly: its gravity vector is set to
(0, 0, +g), so Drake's world frame *is* the z-down inertial frame I and no axis flip is needed.
Quad: a point mass on three prismatic joints. Pivot: two revolute joints at the quad's CoG
(about x, then about the rotated y) carrying a massless link of length l with a point load at
its end. The thrust vector F(t) = T R(phi, theta) e3 is applied to the quad body as an
ExternallyAppliedSpatialForce by a small LeafSystem; the prediction plant is fed the rates and
thrust of the same (phi, theta, T) history.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import (
    PrismaticJoint,
    RevoluteJoint,
    SpatialInertia,
    UnitInertia,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Integrator, Linearize, LogVectorOutput

from slung_drake.layouts import NUM_PREDICTION_STATES as NX
from slung_drake.layouts import Input, PredictionState
from slung_drake.params import STATE_NAMES, EnvironmentParams, LoadParams, VehicleParams
from slung_drake.physics.dynamics import PredictionModel, thrust_direction
from slung_drake.systems.prediction_plant import SlungLoadPredictionPlant

IDX = {name: i for i, name in enumerate(STATE_NAMES)}


class InputHistory:
    """A smooth, manoeuvring (phi, theta, T) history and its rates (u of the prediction model)."""

    def __init__(self, model: PredictionModel) -> None:
        self.T0 = model.hover_thrust

    def angles(self, t: float) -> tuple[float, float]:
        return 0.15 * np.sin(1.3 * t), 0.2 * np.sin(0.9 * t + 0.5)

    def u(self, t: float) -> np.ndarray:
        return np.array([0.15 * 1.3 * np.cos(1.3 * t), 0.2 * 0.9 * np.cos(0.9 * t + 0.5),
                         self.T0 * (1.0 + 0.15 * np.sin(2.1 * t))])

    def thrust_vector(self, t: float) -> np.ndarray:
        phi, theta = self.angles(t)
        return self.u(t)[Input.THRUST] * np.array(thrust_direction(phi, theta))


class TimedInput(LeafSystem):
    """Outputs ``history.u(t)``: the prediction plant's open-loop input."""

    def __init__(self, history: InputHistory) -> None:
        super().__init__()
        self.history = history
        self.DeclareVectorOutputPort("u", 3, self._calc)

    def _calc(self, context, output: BasicVector) -> None:
        output.SetFromVector(self.history.u(context.get_time()))


class ThrustOnBody(LeafSystem):
    """Applies the history's thrust vector to one body at its origin (world frame)."""

    def __init__(self, history: InputHistory, body_index) -> None:
        super().__init__()
        self.history, self.body_index = history, body_index
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc)

    def _calc(self, context, output) -> None:
        force = ExternallyAppliedSpatialForce()
        force.body_index = self.body_index
        force.p_BoBq_B = np.zeros(3)
        force.F_Bq_W = SpatialForce(np.zeros(3), self.history.thrust_vector(context.get_time()))
        output.set_value([force])


def point_mass(mass: float, position: np.ndarray) -> SpatialInertia:
    """Spatial inertia of a point mass at ``position`` in the body frame, about the origin."""
    return SpatialInertia(mass, position, UnitInertia.PointMass(position))


def build_multibody(vehicle: VehicleParams, load: LoadParams, env: EnvironmentParams):
    """The quad + pendulum as a MultibodyPlant in the z-down frame; returns (plant, quad body).

    The carriers and the gimbal are massless frames between joints: every joint still moves
    mass (the quad or the load), so the mass matrix stays positive definite.
    """
    plant = MultibodyPlant(time_step=0.0)
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, env.gravity])
    massless = SpatialInertia.Zero()
    carriers = [plant.AddRigidBody(name, massless) for name in ("carrier_x", "carrier_y")]
    quad = plant.AddRigidBody("quad", point_mass(vehicle.mass, np.zeros(3)))
    gimbal = plant.AddRigidBody("gimbal", massless)
    # Link + load as one body: a point mass at distance l along the link's +z.
    pendulum = plant.AddRigidBody(
        "pendulum", point_mass(load.mass, np.array([0.0, 0.0, load.cable_length])))
    chain = [plant.world_body(), *carriers, quad]
    for i, axis in enumerate(np.eye(3)):
        plant.AddJoint(PrismaticJoint(f"slide_{'xyz'[i]}", chain[i].body_frame(),
                                      chain[i + 1].body_frame(), axis))
    plant.AddJoint(RevoluteJoint("pivot_a", quad.body_frame(), gimbal.body_frame(), [1, 0, 0]))
    plant.AddJoint(RevoluteJoint("pivot_b", gimbal.body_frame(), pendulum.body_frame(),
                                 [0, 1, 0]))
    plant.Finalize()
    return plant, quad


def pivot_angles(r: float, s: float, r_dot: float, s_dot: float, l: float) -> np.ndarray:
    """(a, b, a_dot, b_dot) with rho = l Rx(a) Ry(b) e3 = l (sin b, -sin a cos b, cos a cos b)."""
    b = np.arcsin(r / l)
    a = np.arcsin(-s / (l * np.cos(b)))
    b_dot = r_dot / (l * np.cos(b))
    # s = -l sin a cos b  =>  s_dot = -l (cos a cos b a_dot - sin a sin b b_dot)
    a_dot = (-s_dot / l + np.sin(a) * np.sin(b) * b_dot) / (np.cos(a) * np.cos(b))
    return np.array([a, b, a_dot, b_dot])


def test_agrees_with_an_independent_multibody_plant(vehicle, load, env, model) -> None:
    history = InputHistory(model)
    duration, period = 6.0, 0.05

    # Prediction plant, driven open loop.
    builder = DiagramBuilder()
    plant = builder.AddSystem(SlungLoadPredictionPlant(vehicle, load, env))
    source = builder.AddSystem(TimedInput(history))
    builder.Connect(source.get_output_port(), plant.GetInputPort("u"))
    log = LogVectorOutput(plant.GetOutputPort("prediction_state"), builder, period)
    pred = builder.Build()

    # MultibodyPlant with the same thrust vector.
    builder = DiagramBuilder()
    mbp, quad = build_multibody(vehicle, load, env)
    builder.AddSystem(mbp)
    thrust = builder.AddSystem(ThrustOnBody(history, quad.index()))
    builder.Connect(thrust.get_output_port(), mbp.get_applied_spatial_force_input_port())
    mb_log = LogVectorOutput(mbp.get_state_output_port(), builder, period)
    mb = builder.Build()

    # Same initial state: hovering at 2 m, load displaced r = 1 m and swinging sideways.
    x0 = model.hover_state(position=(0.0, 0.0, -2.0))
    phi0, theta0 = history.angles(0.0)
    x0[IDX["phi"]], x0[IDX["theta"]] = phi0, theta0
    x0[IDX["vx"]], x0[IDX["vz"]] = 0.3, -0.2
    x0[IDX["r"]], x0[IDX["s_dot"]] = 1.0, 0.6
    q0 = np.concatenate([x0[PredictionState.POSITION],
                         pivot_angles(1.0, 0.0, 0.0, 0.6, load.cable_length)[:2]])
    v0 = np.concatenate([x0[PredictionState.VELOCITY],
                         pivot_angles(1.0, 0.0, 0.0, 0.6, load.cable_length)[2:]])

    results = []
    for diagram, logger, state in ((pred, log, x0), (mb, mb_log, np.concatenate([q0, v0]))):
        simulator = Simulator(diagram)
        simulator.get_mutable_integrator().set_target_accuracy(1e-11)
        context = simulator.get_mutable_context()
        context.SetContinuousState(state)
        simulator.AdvanceTo(duration)
        results.append(logger.FindLog(context).data().T)
    pred_states, mb_states = results

    # Positions from the MultibodyPlant's own kinematics, independently of (r, s).
    mb_context = mbp.CreateDefaultContext()
    pendulum = mbp.GetBodyByName("pendulum")
    mb_quad, mb_load = [], []
    for x in mb_states:
        mbp.SetPositionsAndVelocities(mb_context, x)
        mb_quad.append(mbp.EvalBodyPoseInWorld(mb_context, quad).translation())
        X_WP = mbp.EvalBodyPoseInWorld(mb_context, pendulum)
        mb_load.append(X_WP.multiply([0.0, 0.0, load.cable_length]))
    pred_quad = pred_states[:, PredictionState.POSITION]
    r, s = pred_states[:, IDX["r"]], pred_states[:, IDX["s"]]
    pred_load = pred_quad + np.column_stack([r, s, np.sqrt(load.cable_length**2 - r**2 - s**2)])

    # The load swings through a metre and the quad moves: the comparison is not trivial.
    assert np.ptp(pred_load[:, 0]) > 1.0 and np.ptp(pred_quad[:, 0]) > 0.3
    # Two exact models of the same physics differ only by integration error; at a target
    # accuracy of 1e-11 over 6 s we measured ~1e-11 m. 1e-8 m leaves a 1000x margin for other
    # platforms' round-off and is five orders of magnitude below the 1 mm the issue allows.
    print("max quad/load position difference [m]:",
          np.abs(np.array(mb_quad) - pred_quad).max(),
          np.abs(np.array(mb_load) - pred_load).max())
    np.testing.assert_allclose(np.array(mb_quad), pred_quad, rtol=0, atol=1e-8)
    np.testing.assert_allclose(np.array(mb_load), pred_load, rtol=0, atol=1e-8)


class MechanicalPower(LeafSystem):
    """Power delivered by thrust, F . v_quad [W], with F = T R(phi, theta) e3 from the state."""

    def __init__(self) -> None:
        super().__init__()
        self.DeclareVectorInputPort("prediction_state", NX)
        self.DeclareVectorInputPort("u", Input.SIZE)
        self.DeclareVectorOutputPort("power", 1, self._calc)

    def _calc(self, context, output: BasicVector) -> None:
        x, u = self.get_input_port(0).Eval(context), self.get_input_port(1).Eval(context)
        direction = thrust_direction(*x[PredictionState.ANGLES])
        output.SetAtIndex(0, u[Input.THRUST] * np.dot(direction, x[PredictionState.VELOCITY]))


def mechanical_energy(model: PredictionModel, x: np.ndarray) -> float:
    """Kinetic + potential energy of quad and load [J]; z down, so potential = -m g z."""
    M, m, l, g = model.quad_mass, model.load_mass, model.cable_length, model.gravity
    r, s = x[PredictionState.LOAD_OFFSET]
    rd, sd = x[PredictionState.LOAD_RATE]
    v, z = x[PredictionState.VELOCITY], x[PredictionState.Z]
    zeta = np.sqrt(l**2 - r**2 - s**2)
    load_velocity = v + np.array([rd, sd, -(r * rd + s * sd) / zeta])
    kinetic = 0.5 * M * v @ v + 0.5 * m * load_velocity @ load_velocity
    return kinetic - M * g * z - m * g * (z + zeta)


def test_energy_change_equals_thrust_work(vehicle, load, env, model) -> None:
    history = InputHistory(model)
    builder = DiagramBuilder()
    plant = builder.AddSystem(SlungLoadPredictionPlant(vehicle, load, env))
    source = builder.AddSystem(TimedInput(history))
    power = builder.AddSystem(MechanicalPower())
    work = builder.AddSystem(Integrator(1))
    builder.Connect(source.get_output_port(), plant.GetInputPort("u"))
    builder.Connect(plant.GetOutputPort("prediction_state"), power.get_input_port(0))
    builder.Connect(source.get_output_port(), power.get_input_port(1))
    builder.Connect(power.get_output_port(), work.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    context = simulator.get_mutable_context()
    x0 = model.hover_state(position=(0, 0, -2.0))
    x0[IDX["r"]], x0[IDX["s_dot"]] = 0.8, -0.5
    x0[PredictionState.ANGLES] = history.angles(0.0)
    plant.GetMyMutableContextFromRoot(context).SetContinuousState(x0)
    simulator.AdvanceTo(5.0)
    x5 = plant.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
    thrust_work = work.GetMyContextFromRoot(context).get_continuous_state_vector()[0]
    delta_energy = mechanical_energy(model, x5) - mechanical_energy(model, x0)
    # Thrust does ~90 J of net work; the books balance to integrator accuracy (measured to
    # 1e-11 relative at a target accuracy of 1e-10), so 1e-8 relative is a 1000x margin and
    # any modelling error (a missing term in the tension, say) is orders of magnitude larger.
    assert abs(thrust_work) > 50.0
    print(f"energy change {delta_energy:.9f} J, thrust work {thrust_work:.9f} J")
    assert delta_energy == pytest.approx(thrust_work, rel=1e-8)


def test_linearize_matches_the_model_jacobian(vehicle, load, env, model) -> None:
    plant = SlungLoadPredictionPlant(vehicle, load, env)
    context = plant.CreateDefaultContext()
    x, u = model.hover_state(), model.hover_input()
    context.SetContinuousState(x)
    plant.get_input_port(0).FixValue(context, u)
    linear = Linearize(plant, context)
    jac = ExtractGradient(model.derivatives(*np.split(
        InitializeAutoDiff(np.concatenate([x, u]))[:, 0], [NX])))
    np.testing.assert_allclose(linear.A(), jac[:, :NX], atol=1e-12)
    np.testing.assert_allclose(linear.B(), jac[:, NX:], atol=1e-12)
    # Pendulum modes: two pairs at +-i sqrt((M+m) g / (M l)); every other eigenvalue is zero.
    eig = np.linalg.eigvals(linear.A())
    wp = np.sqrt((vehicle.mass + load.mass) * env.gravity / (vehicle.mass * load.cable_length))
    np.testing.assert_allclose(np.sort(np.abs(eig.imag))[-4:], [wp] * 4, rtol=1e-9)
    np.testing.assert_allclose(eig.real, 0.0, atol=1e-9)


def test_hover_is_an_equilibrium_of_the_system(vehicle, load, env, model) -> None:
    plant = SlungLoadPredictionPlant(vehicle, load, env)
    context = plant.CreateDefaultContext()
    context.SetContinuousState(model.hover_state(position=(0, 0, -2)))
    plant.get_input_port(0).FixValue(context, model.hover_input())
    xdot = plant.EvalTimeDerivatives(context).CopyToVector()
    np.testing.assert_allclose(xdot, 0.0, atol=4 * np.finfo(float).eps * env.gravity)
    tension = plant.GetOutputPort("cable_tension").Eval(context)[0]
    assert tension == pytest.approx(load.mass * env.gravity, rel=1e-14)
    np.testing.assert_array_equal(plant.GetOutputPort("prediction_state").Eval(context),
                                  model.hover_state(position=(0, 0, -2)))


def test_autodiff_conversion_gives_the_same_derivatives(vehicle, load, env, model) -> None:
    plant = SlungLoadPredictionPlant(vehicle, load, env)
    plant_ad = plant.ToAutoDiffXd()
    assert plant_ad.GetInputPort("u").size() == 3
    rng = np.random.default_rng(3)
    x = model.hover_state() + 0.2 * rng.standard_normal(NX)
    u = model.hover_input() + np.array([0.3, -0.2, 4.0])
    context, context_ad = plant.CreateDefaultContext(), plant_ad.CreateDefaultContext()
    context.SetContinuousState(x)
    plant.get_input_port(0).FixValue(context, u)
    xu_ad = InitializeAutoDiff(np.concatenate([x, u]))[:, 0]
    context_ad.SetContinuousState(xu_ad[:NX])
    plant_ad.get_input_port(0).FixValue(context_ad, xu_ad[NX:])
    f = plant.EvalTimeDerivatives(context).CopyToVector()
    f_ad = plant_ad.EvalTimeDerivatives(context_ad).CopyToVector()
    np.testing.assert_allclose([v.value() for v in f_ad], f, rtol=1e-15, atol=1e-15)
    jac = ExtractGradient(model.derivatives(xu_ad[:NX], xu_ad[NX:]))
    np.testing.assert_allclose(ExtractGradient(f_ad), jac, rtol=1e-15, atol=1e-15)
    assert isinstance(f_ad[0], AutoDiffXd)
    plant.ToSymbolic()  # the Expression instantiation also exists
