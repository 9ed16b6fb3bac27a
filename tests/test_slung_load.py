"""Physics checks of the SlungLoad block and of the drag law it uses.

The detailed ``QuadrotorPlant`` is someone else's block; here the quad is a small point-mass
stand-in with the same port contract (``"plant_state"`` 12 in the detailed-plant layout,
``"non_cable_force"`` 3 with no feedthrough from ``"external_force"``), flown by the prediction
model's input ``u = (phi_dot, theta_dot, T)``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from plant_and_load import plant_with_load
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import (
    BasicVector,
    Context,
    ContinuousState,
    DiagramBuilder,
    LeafSystem,
)
from pydrake.systems.primitives import Adder, ConstantVectorSource, Sine

from slung_drake.layouts import CableState, Input, LoadState, PlantState, prediction_state
from slung_drake.params import EnvironmentParams, GustParams, LoadParams, VehicleParams
from slung_drake.physics.aero import drag_force
from slung_drake.physics.dynamics import thrust_direction
from slung_drake.systems.prediction_plant import SlungLoadPredictionPlant
from slung_drake.systems.slung_load import CableMode, SlungLoad

VEHICLE = VehicleParams()
LOAD = LoadParams()
ENV = EnvironmentParams()
M, m, l, g = VEHICLE.mass, LOAD.mass, LOAD.cable_length, ENV.gravity
HOVER_THRUST = -(M + m) * g


# The stand-in quad's own state (9): position (3) and inertial velocity (3) in I, (phi, theta),
# and the work its thrust has done W [J].
_POS, _VEL, _ANG, _WORK = slice(0, 3), slice(3, 6), slice(6, 8), 8


class PointMassQuad(LeafSystem):
    """Test stand-in: point mass M with thrust T along (phi, theta) body z, yaw 0.

    State (9): ``_POS``, ``_VEL``, ``_ANG`` and ``_WORK`` above (the work for the energy
    check). ``leak_external_force`` makes ``non_cable_force`` include the external force, i.e.
    gives it the feedthrough the real plant must not have.
    """

    def __init__(self, leak_external_force: bool = False) -> None:
        super().__init__()
        self.leak = leak_external_force
        self.DeclareContinuousState(_WORK + 1)
        self.u = self.DeclareVectorInputPort("u", Input.SIZE)
        self.external = self.DeclareVectorInputPort("external_force", 3)
        self.DeclareVectorOutputPort("plant_state", PlantState.SIZE, self._calc_state,
                                     {self.xc_ticket()})
        force_tickets = ({self.all_input_ports_ticket(), self.xc_ticket()} if self.leak
                         else {self.u.ticket(), self.xc_ticket()})
        self.DeclareVectorOutputPort("non_cable_force", 3, self._calc_force, force_tickets)

    def _thrust_force(self, context: Context) -> np.ndarray:
        x = context.get_continuous_state_vector().CopyToVector()
        return self.u.Eval(context)[Input.THRUST] * np.array(thrust_direction(*x[_ANG]))

    def _non_cable_force(self, context: Context) -> np.ndarray:
        force = self._thrust_force(context) + np.array([0.0, 0.0, M * g])
        return force + self.external.Eval(context) if self.leak else force

    def _calc_state(self, context: Context, output: BasicVector) -> None:
        x = context.get_continuous_state_vector().CopyToVector()
        plant = np.zeros(PlantState.SIZE)  # yaw and body rates 0
        plant[PlantState.POSITION] = x[_POS]
        plant[PlantState.VELOCITY] = x[_VEL]
        plant[[PlantState.PHI, PlantState.THETA]] = x[_ANG]
        output.SetFromVector(plant)

    def _calc_force(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._non_cable_force(context))

    def DoCalcTimeDerivatives(self, context: Context, derivatives: ContinuousState) -> None:
        x = context.get_continuous_state_vector().CopyToVector()
        u = self.u.Eval(context)
        total = self._non_cable_force(context) + (0.0 if self.leak else self.external.Eval(context))
        xdot = np.empty(_WORK + 1)
        xdot[_POS], xdot[_VEL], xdot[_ANG] = x[_VEL], total / M, u[Input.RATES]
        xdot[_WORK] = float(x[_VEL] @ self._thrust_force(context))  # power
        derivatives.get_mutable_vector().SetFromVector(xdot)


def _u_source(builder: DiagramBuilder, amplitudes, frequencies, phases, offset):
    """u(t) = offset + amplitudes sin(frequencies t + phases), from Drake primitives."""
    sine = builder.AddSystem(Sine(np.asarray(amplitudes, float), np.asarray(frequencies, float),
                                  np.asarray(phases, float)))
    const = builder.AddSystem(ConstantVectorSource(np.asarray(offset, float)))
    adder = builder.AddSystem(Adder(2, 3))
    builder.Connect(sine.get_output_port(0), adder.get_input_port(0))
    builder.Connect(const.get_output_port(), adder.get_input_port(1))
    return adder.get_output_port()


def _closed_loop(u_port_maker, load_drag: bool = False, leak: bool = False,
                 with_prediction: bool = False):
    """Stand-in quad + SlungLoad (+ the prediction plant on the same u), wired as in the paper.

    The load's wind input is left unconnected (still air).
    """
    builder = DiagramBuilder()
    u = u_port_maker(builder)
    quad = builder.AddSystem(PointMassQuad(leak_external_force=leak))
    load = builder.AddSystem(SlungLoad(VEHICLE, LOAD, ENV, load_drag=load_drag))
    builder.Connect(u, quad.GetInputPort("u"))
    builder.Connect(quad.GetOutputPort("plant_state"), load.GetInputPort("plant_state"))
    builder.Connect(quad.GetOutputPort("non_cable_force"), load.GetInputPort("quad_force"))
    builder.Connect(load.GetOutputPort("cable_force"), quad.GetInputPort("external_force"))
    prediction = None
    if with_prediction:
        prediction = builder.AddSystem(SlungLoadPredictionPlant(VEHICLE, LOAD, ENV))
        builder.Connect(u, prediction.GetInputPort("u"))
    diagram = builder.Build()
    return diagram, quad, load, prediction


def _smooth_u(builder: DiagramBuilder):
    """A swinging manoeuvre that keeps the cable taut (tension stays near m g)."""
    return _u_source(builder, [0.3, 0.25, 6.0], [2.0, 3.0, 1.5], [0.0, 1.0, 0.5],
                     [0.0, 0.0, HOVER_THRUST])


MOVING_QUAD = np.array([0.0, 0.0, -2.0, 0.2, -0.1, 0.0, 0.05, -0.05, 0.0])  # _POS _VEL _ANG
RESTING_QUAD = np.array([0.0, 0.0, -2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])      # _WORK 0


def _quad_plant_state(quad: PointMassQuad, context: Context) -> np.ndarray:
    """The stand-in's ``plant_state`` output (12, detailed-plant layout)."""
    return quad.GetOutputPort("plant_state").Eval(quad.GetMyContextFromRoot(context))


def _set_initial(simulator, quad, load, prediction=None, quad_x=MOVING_QUAD,
                 offset=(0.3, -0.2, 0.4, 0.1)):
    """Initial quad (zero work), load offset (r, s, r_dot, s_dot) and the prediction plant's
    state, the same motion in the prediction-model layout."""
    context = simulator.get_mutable_context()
    quad.GetMyMutableContextFromRoot(context).SetContinuousState(quad_x)
    load.set_offset(load.GetMyMutableContextFromRoot(context), np.asarray(offset))
    if prediction is not None:
        prediction.GetMyMutableContextFromRoot(context).SetContinuousState(
            prediction_state(_quad_plant_state(quad, context), np.asarray(offset)))


def _load_ports(load: SlungLoad, context: Context, names) -> dict[str, np.ndarray]:
    sub = load.GetMyContextFromRoot(context)
    return {name: load.GetOutputPort(name).Eval(sub) for name in names}


# Drag law ------------------------------------------------------------------------------------
def test_drag_is_along_relative_wind_and_quadratic():
    cd, area, rho = 1.2, 0.05, ENV.air_density
    wind, velocity = np.array([3.0, -1.0, 0.5]), np.array([0.5, 0.5, -0.5])
    force = drag_force(velocity, wind, cd, area, rho)
    v_rel = wind - velocity
    # Direction: parallel to the relative wind (cross product zero, positive projection).
    np.testing.assert_allclose(np.cross(force, v_rel), 0.0, atol=1e-12)
    assert force @ v_rel > 0.0
    # Magnitude 0.5 rho Cd A |v_rel|^2, and scaling the relative wind by k scales it by k^2.
    expected = 0.5 * rho * cd * area * (v_rel @ v_rel)
    assert np.linalg.norm(force) == pytest.approx(expected, rel=1e-12)
    doubled = drag_force(2.0 * velocity, 2.0 * wind, cd, area, rho)
    np.testing.assert_allclose(doubled, 4.0 * force, rtol=1e-12)
    # Moving with the air: no drag.
    np.testing.assert_allclose(drag_force(wind, wind, cd, area, rho), 0.0, atol=0.0)


# Single-context facts -----------------------------------------------------------------------
def _fixed_load(load_drag: bool, quad_velocity=(0.0, 0.0, 0.0), wind=(0.0, 0.0, 0.0),
                quad_force=(0.0, 0.0, -m * g), offset=(0.0, 0.0, 0.0, 0.0)):
    load = SlungLoad(VEHICLE, LOAD, ENV, load_drag=load_drag)
    context = load.CreateDefaultContext()
    plant_state = np.zeros(PlantState.SIZE)
    plant_state[PlantState.POSITION] = (1.0, -0.5, -2.0)
    plant_state[PlantState.VELOCITY] = quad_velocity
    load.GetInputPort("plant_state").FixValue(context, plant_state)
    load.GetInputPort("quad_force").FixValue(context, np.asarray(quad_force, float))
    load.GetInputPort("wind").FixValue(context, np.asarray(wind, float))
    load.set_offset(context, np.asarray(offset, float))
    return load, context


def test_hover_tension_is_load_weight_and_nothing_moves():
    # At hover the quad's non-cable force is thrust -(M + m) g plus its weight M g = -m g e3.
    load, context = _fixed_load(load_drag=True)
    out = {name: load.GetOutputPort(name).Eval(context) for name in
           ("cable_force", "cable_tension", "load_position", "load_velocity", "slack",
            "slack_events", "slack_time")}
    # Tolerances: a few ulp of the 15-22 N involved.
    assert out["cable_tension"][0] == pytest.approx(m * g, rel=1e-14)
    np.testing.assert_allclose(out["cable_force"], [0.0, 0.0, m * g], rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(out["load_position"], [1.0, -0.5, -2.0 + l], atol=1e-15)
    np.testing.assert_allclose(out["load_velocity"], 0.0, atol=0.0)
    np.testing.assert_allclose(load.EvalTimeDerivatives(context).CopyToVector(), 0.0, atol=1e-14)
    assert (out["slack"][0], out["slack_events"][0], out["slack_time"][0]) == (0.0, 0.0, 0.0)


def test_load_drag_uses_absolute_velocity_relative_to_wind():
    wind = np.array([3.5, 0.0, 0.0])
    drag = 0.5 * ENV.air_density * LOAD.drag_coeff * LOAD.drag_area * 3.5**2
    # Load straight below at rest, quad at rest: horizontal drag does not change the tension
    # (rho is vertical), so r_ddot = D / m exactly.
    load, context = _fixed_load(load_drag=True, wind=wind)
    xdot = load.EvalTimeDerivatives(context).CopyToVector()
    assert xdot[CableState.R_DOT] == pytest.approx(drag / m, rel=1e-13)
    assert xdot[CableState.S_DOT] == 0.0
    assert load.GetOutputPort("cable_tension").Eval(context)[0] == pytest.approx(m * g, rel=1e-14)
    # The same wind with drag switched off, or a quad (and load) moving with the wind: no drag.
    for kwargs in (dict(load_drag=False, wind=wind), dict(load_drag=True, wind=wind,
                                                          quad_velocity=wind)):
        load, context = _fixed_load(**kwargs)
        np.testing.assert_allclose(load.EvalTimeDerivatives(context).CopyToVector(), 0.0,
                                   atol=1e-14)


def test_load_at_the_quads_plane_is_on_the_sphere():
    # r^2 + s^2 = l^2: the chart (r, s) is singular there, the sphere is not.
    load, context = _fixed_load(load_drag=False)
    rho = np.array([1.2, 0.9, 0.0])
    load.set_load_state(context, rho, np.array([0.0, 0.0, -2.0]))
    assert load.mode(context) == CableMode.SPHERE
    xdot = load.EvalTimeDerivatives(context).CopyToVector()
    assert np.all(np.isfinite(xdot))
    np.testing.assert_array_equal(xdot[CableState.RHO], [0.0, 0.0, -2.0])
    np.testing.assert_allclose(load.GetOutputPort("load_position").Eval(context),
                               np.array([1.0, -0.5, -2.0]) + rho, atol=1e-15)
    # Moving up at 2 m/s on the quad's plane, rho is horizontal and every non-cable force
    # vertical: the tension is the centripetal mu v^2 / l alone (mu = M m / (M + m)).
    tension = load.GetOutputPort("cable_tension").Eval(context)[0]
    mu = M * m / (M + m)
    assert tension == pytest.approx(mu * 4.0 / l, rel=1e-12)
    # a load the cable cannot reach is refused
    with pytest.raises(ValueError, match="outside the cable's reach"):
        load.set_load_state(context, 1.01 * rho, np.zeros(3))
    with pytest.raises(ValueError, match="outside the cable's reach"):
        load.set_offset(context, np.array([1.2, 0.9, 0.0, 0.0]))


def test_bad_construction_arguments_name_the_argument():
    with pytest.raises(TypeError, match="load must be a LoadParams"):
        SlungLoad(VEHICLE, VEHICLE, ENV)
    with pytest.raises(TypeError, match="load_drag must be True or False"):
        SlungLoad(VEHICLE, LOAD, ENV, load_drag=1)


# Diagram structure ---------------------------------------------------------------------------
def test_feedthrough_and_no_algebraic_loop():
    load = SlungLoad(VEHICLE, LOAD, ENV)
    port = {name: load.GetInputPort(name).get_index() for name in ("plant_state", "quad_force",
                                                                   "wind")}
    out = {name: load.GetOutputPort(name).get_index() for name in
           ("cable_force", "load_position", "load_velocity", "load_state")}
    assert load.HasDirectFeedthrough(port["quad_force"], out["cable_force"])
    assert load.HasDirectFeedthrough(port["wind"], out["cable_force"])
    for name in ("load_position", "load_velocity", "load_state"):
        assert not load.HasDirectFeedthrough(port["quad_force"], out[name])
        assert not load.HasDirectFeedthrough(port["wind"], out[name])

    diagram, quad, load, _ = _closed_loop(_smooth_u)
    assert not quad.HasDirectFeedthrough(quad.GetInputPort("external_force").get_index(),
                                         quad.GetOutputPort("non_cable_force").get_index())
    simulator = Simulator(diagram)
    _set_initial(simulator, quad, load)
    simulator.AdvanceTo(0.2)  # evaluates the loop many times; Drake would throw on a cycle
    # The control experiment: with feedthrough from external_force, the same wiring is a
    # zero-delay cycle and Drake refuses to build it.
    with pytest.raises(RuntimeError, match="algebraic loop"):
        _closed_loop(_smooth_u, leak=True)


# Trajectories --------------------------------------------------------------------------------
# The load on the chart, and swung 64 degrees out: on the sphere (all six states integrated),
# back on the chart once deeper than 0.7 l. Tolerance: the same ODE in one simulator differs
# only by rounding on the chart (observed ~1e-15); on the sphere the states are others, so
# the two integrations differ by the integrator's error (observed 3e-9 at accuracy 1e-8).
@pytest.mark.parametrize("offset, tolerance", [((0.3, -0.2, 0.4, 0.1), 1e-9),
                                               ((1.35, 0.0, 0.4, 0.1), 1e-7)])
def test_matches_prediction_model_flown_with_same_inputs(offset, tolerance):
    diagram, quad, load, prediction = _closed_loop(_smooth_u, with_prediction=True)
    simulator = Simulator(diagram)
    _set_initial(simulator, quad, load, prediction, offset=offset)
    simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    context = simulator.get_mutable_context()
    context.SetAccuracy(1e-8)
    modes = {load.mode(load.GetMyContextFromRoot(context))}
    worst = 0.0
    for t in np.linspace(0.5, 3.0, 6):
        simulator.AdvanceTo(t)
        xq = quad.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
        xl = load.GetOutputPort("load_state").Eval(load.GetMyContextFromRoot(context))
        xp = prediction.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
        worst = max(worst, np.max(np.abs(prediction_state(_quad_plant_state(quad, context), xl)
                                          - xp)))
        modes.add(load.mode(load.GetMyContextFromRoot(context)))
    # Any wiring error (sign, factor 2, port order) gives errors of cm.
    assert worst < tolerance
    assert CableMode.CHART in modes and (CableMode.SPHERE in modes) == (offset[0] > 1.0)
    # The manoeuvre really swings the load and moves the quad (the test is not vacuous).
    assert (np.max(np.abs(xl[LoadState.OFFSET])) > 0.1
            and np.linalg.norm(xq[_POS] - [0, 0, -2]) > 0.1)
    ports = _load_ports(load, context, ["cable_tension", "load_position"])
    tension = prediction.GetOutputPort("cable_tension").Eval(
        prediction.GetMyContextFromRoot(context))[0]
    assert ports["cable_tension"][0] == pytest.approx(tension, rel=1e-9)
    r, s = xl[LoadState.OFFSET]
    zeta = math.sqrt(l**2 - r**2 - s**2)
    np.testing.assert_allclose(ports["load_position"], xq[_POS] + [r, s, zeta], atol=1e-15)


def _mechanical_energy(quad_x: np.ndarray, load_velocity: np.ndarray,
                       load_position: np.ndarray) -> float:
    """Kinetic + potential energy of quad and load [J]; z down, so potential = -mass g z."""
    kinetic = 0.5 * M * quad_x[_VEL] @ quad_x[_VEL] + 0.5 * m * load_velocity @ load_velocity
    return kinetic - g * (M * quad_x[_POS][2] + m * load_position[2])


def test_energy_changes_only_by_thrust_work():
    diagram, quad, load, _ = _closed_loop(_smooth_u, load_drag=False)
    simulator = Simulator(diagram)
    _set_initial(simulator, quad, load)
    simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    context = simulator.get_mutable_context()

    def energy_and_work() -> tuple[float, float]:
        xq = quad.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
        ports = _load_ports(load, context, ["load_velocity", "load_position"])
        return _mechanical_energy(xq, ports["load_velocity"], ports["load_position"]), xq[_WORK]

    e0, _ = energy_and_work()
    worst, total_work = 0.0, 0.0
    for t in np.linspace(0.5, 3.0, 6):
        simulator.AdvanceTo(t)
        energy, work = energy_and_work()
        worst = max(worst, abs(energy - e0 - work))
        total_work = max(total_work, abs(work))
    # The cable is internal and inextensible: its work on quad and load cancels exactly, so
    # E - E0 equals the thrust's work up to integration error. Measured residuals scale with
    # the integrator's target accuracy (1.8e-3 J at 1e-3, 2.2e-6 J at 1e-6, 2.3e-8 J at 1e-8,
    # against ~100 J of work), i.e. they are integration error; 1e-6 J is ~40x the residual at
    # 1e-8, while a wrong cable force (not along rho, wrong magnitude) leaves joules.
    assert total_work > 10.0
    assert worst < 1e-6


@pytest.mark.parametrize("witnessed", [True, False])
def test_slack_is_detected_counted_and_never_pushes(witnessed):
    # T(t) = -20 + 30 sin(2 pi t) N: T > 0 (thrust pointing down, quad accelerated down faster
    # than g) for sin(2 pi t) > 2/3. With the load straight below at rest the taut-cable
    # tension is -m T / (M + m), so the cable goes slack exactly when T reaches 0.
    def u(builder):
        return _u_source(builder, [0.0, 0.0, 30.0], [0.0, 0.0, 2 * math.pi], [0.0, 0.0, 0.0],
                         [0.0, 0.0, -20.0])

    diagram, quad, load, _ = _closed_loop(u)
    simulator = Simulator(diagram)
    _set_initial(simulator, quad, load, quad_x=RESTING_QUAD, offset=(0.0, 0.0, 0.0, 0.0))
    simulator.get_mutable_integrator().set_target_accuracy(1e-6)
    context = simulator.get_mutable_context()
    if witnessed:
        context.SetAccuracy(1e-6)
    names = ["slack", "slack_events", "slack_time", "cable_tension", "cable_force", "snaps"]
    start = math.asin(2.0 / 3.0) / (2 * math.pi)

    simulator.AdvanceTo(0.25)
    mid = _load_ports(load, context, names)
    assert mid["slack"][0] == 1.0 and mid["slack_events"][0] == 1.0
    assert mid["cable_tension"][0] == 0.0
    np.testing.assert_array_equal(mid["cable_force"], 0.0)  # the cable never pushes
    # The witness isolates the crossing within 0.01 accuracy s (1e-8 s); without a context
    # accuracy the step check places it by linear interpolation of the tension within one
    # step (measured 3e-6 s at integrator accuracy 1e-6).
    assert mid["slack_time"][0] == pytest.approx(0.25 - start, abs=1e-6 if witnessed else 1e-4)
    # Slack, the quad is pushed down past the load; when the thrust lifts it again the cable
    # snaps taut (the stand-in quad has no snap port: only the load's share of the jerk).
    simulator.AdvanceTo(1.0)
    end = _load_ports(load, context, names)
    assert end["snaps"][0] >= 1.0


def test_context_starting_slack_counts_one_event():
    def u(builder):  # T = +10 N constant: slack from the start
        return _u_source(builder, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0],
                         [0.0, 0.0, 10.0])

    diagram, quad, load, _ = _closed_loop(u)
    simulator = Simulator(diagram)
    _set_initial(simulator, quad, load, quad_x=RESTING_QUAD, offset=(0.0, 0.0, 0.0, 0.0))
    simulator.AdvanceTo(0.5)
    ports = _load_ports(load, simulator.get_context(), ["slack", "slack_events", "slack_time"])
    assert (ports["slack"][0], ports["slack_events"][0]) == (1.0, 1.0)
    assert ports["slack_time"][0] == pytest.approx(0.5, abs=1e-12)


# With the real detailed plant ------------------------------------------------------------
def _real_plant_diagram(gust: GustParams | None, flapping: bool = True):
    hover_speed = math.sqrt((M + m) * g / (4.0 * VEHICLE.thrust_constant(ENV)))
    diagram, quad, load = plant_with_load(VEHICLE, LOAD, ENV, hover_speed, flapping=flapping,
                                          gust=gust)
    simulator = Simulator(diagram)
    quad.GetMyMutableContextFromRoot(simulator.get_mutable_context()).SetContinuousState(
        np.r_[0.0, 0.0, -2.0, np.zeros(9)])
    return simulator, quad, load


def test_real_plant_hovers_with_load_weight_on_cable():
    # Rotor speeds for thrust (M + m) g with the load straight below: an exact equilibrium of
    # the detailed plant too (no airspeed, so no flapping; rotor moments cancel pairwise).
    # Both wind inputs are left unconnected: they read as still air.
    simulator, quad, load = _real_plant_diagram(gust=None)
    simulator.AdvanceTo(1.0)
    context = simulator.get_context()
    xq = quad.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
    ports = _load_ports(load, context, ["cable_tension", "load_position", "load_state"])
    # Tolerances: rounding of b w^2 sums (~1e-15 relative) integrated over 1 s.
    np.testing.assert_allclose(xq, np.r_[0.0, 0.0, -2.0, np.zeros(9)], atol=1e-9)
    assert ports["cable_tension"][0] == pytest.approx(m * g, rel=1e-9)
    np.testing.assert_allclose(ports["load_position"], [0.0, 0.0, -2.0 + l], atol=1e-9)


def test_real_plant_gust_blows_load_downwind_without_slack():
    # Open-loop hover rotor speeds under a 3.5 m/s +x gust (rise 1 s from t = 0.2 s), flapping
    # off so that drag is the only horizontal force (with flapping the rotors' blow-back
    # pitches the quad and dominates). Drag per unit mass is larger on the load
    # (Cd A / m = 0.033 m^2/kg) than on the quad (0.025 m^2/kg), so the load swings downwind
    # relative to the quad: r > 0 during the first swing.
    gust = GustParams(start_time=0.2, rise_time=1.0)
    simulator, quad, load = _real_plant_diagram(gust, flapping=False)
    simulator.AdvanceTo(1.2)
    context = simulator.get_context()
    xq = quad.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
    ports = _load_ports(load, context, ["load_state", "slack_events", "load_velocity"])
    assert xq[PlantState.VX] > 0.0 and ports["load_velocity"][0] > 0.0  # both carried downwind
    assert ports["load_state"][LoadState.R] > 0.0
    assert ports["slack_events"][0] == 0.0
