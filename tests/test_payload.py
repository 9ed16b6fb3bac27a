"""Known answers for the team's payload: N vehicles carrying one load on hybrid cables.

The math is :mod:`slung_drake.physics.team`, the block :class:`slung_drake.systems.payload.Payload`,
the derivation docs/model.md#teams-several-vehicles-one-payload. Frames: I, z down, gravity ``+g
e3``, SI units.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from plant_and_load import plant_with_load
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import RotationalInertia, SpatialInertia
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import (
    Context,
    ContinuousState,
    DiagramBuilder,
    EventStatus,
    LeafSystem,
)
from team_plant import team_plant

from slung_drake.layouts import PayloadState, PlantState
from slung_drake.params import EnvironmentParams, GustParams, LoadParams, VehicleParams
from slung_drake.physics.cable import snap
from slung_drake.physics.envelope import GimbalLockError
from slung_drake.physics.frames import rotation_matrix
from slung_drake.physics.rotor import SPIN_DIRECTIONS
from slung_drake.physics.team import (
    BAUMGARTE_RATE,
    constraint_matrix,
    rigid_body_derivative,
    snap_impulses,
    solve_lcp,
    team_coupling,
)
from slung_drake.systems.payload import Payload

ENV = EnvironmentParams()
VEHICLE = VehicleParams()
M, g = VEHICLE.mass, ENV.gravity


def _ring(n: int, radius: float, height: float = 0.0, phase: float = 0.0) -> np.ndarray:
    """n points (n, 3) evenly spread in azimuth on a horizontal circle at depth ``height``."""
    azimuth = phase + 2.0 * np.pi * np.arange(n) / n
    return np.stack([radius * np.cos(azimuth), radius * np.sin(azimuth),
                     np.full(n, height)], axis=1)


def _state(position, velocity, euler=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0)) -> np.ndarray:
    x = np.zeros(12)
    x[PlantState.POSITION], x[PlantState.VELOCITY] = position, velocity
    x[PlantState.EULER], x[PlantState.BODY_RATES] = euler, rates
    return x


def _simulator(diagram, accuracy: float) -> Simulator:
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    simulator.get_mutable_context().SetAccuracy(accuracy)
    return simulator


def _rk5(system, accuracy: float) -> Simulator:
    simulator = Simulator(system)
    ResetIntegratorFromFlags(simulator, "runge_kutta5", 0.1)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    return simulator


def _team_states(team, context: Context) -> tuple[list[np.ndarray], np.ndarray]:
    vehicles = [v.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
                for v in team.vehicles]
    payload = team.payload.GetMyContextFromRoot(context).get_continuous_state_vector()
    return vehicles, payload.CopyToVector()


def _momenta(team, context: Context) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Linear momentum, angular momentum about the team's centre of mass (vehicles' spin
    included), kinetic energy and gravity's potential (z down: -m g z) of vehicles + payload."""
    vehicles, x = _team_states(team, context)
    payload = team.payload
    masses = [M] * len(vehicles) + [payload.mass]
    positions = [v[PlantState.POSITION] for v in vehicles] + [x[PayloadState.POSITION]]
    velocities = [v[PlantState.VELOCITY] for v in vehicles] + [x[PayloadState.VELOCITY]]
    total = sum(masses)
    centre = sum(mi * p for mi, p in zip(masses, positions, strict=True)) / total
    linear = sum(mi * v for mi, v in zip(masses, velocities, strict=True))
    angular = sum(mi * np.cross(p - centre, v)
                  for mi, p, v in zip(masses, positions, velocities, strict=True))
    kinetic = sum(0.5 * mi * v @ v for mi, v in zip(masses, velocities, strict=True))
    potential = -g * sum(mi * p[2] for mi, p in zip(masses, positions, strict=True))
    for v in vehicles:  # the vehicles' own spin (rotors stopped: torque free)
        R = rotation_matrix(*v[PlantState.EULER])
        angular = angular + R @ (np.array(VEHICLE.inertia) * v[PlantState.BODY_RATES])
        kinetic += 0.5 * np.dot(VEHICLE.inertia, v[PlantState.BODY_RATES] ** 2)
    if payload.rigid:
        R = rotation_matrix(*x[PayloadState.EULER])
        omega = x[PayloadState.ANGULAR_VELOCITY]
        angular = angular + R @ (payload.inertia * omega)
        kinetic += 0.5 * np.dot(payload.inertia, omega ** 2)
    return linear, angular, kinetic, potential


# Statics ------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["point", "rigid"])
@pytest.mark.parametrize("n", [2, 3, 4, 6])
def test_symmetric_hover_statics(n: int, kind: str):
    # Every cable at `angle` from the vertical, spread evenly in azimuth, each vehicle's
    # non-cable force holding it still: each tension m g / (n cos a), nothing accelerates
    # (rigid: attachments on a ring above the centre of mass of a yawed payload, each cable in
    # the vertical plane through its attachment; the moments cancel by symmetry).
    m, l, angle = 1.5, 1.2, math.radians(35.0)
    attachments = _ring(n, 0.25, -0.1, phase=0.3) if kind == "rigid" else np.zeros((n, 3))
    yaw = 0.7 if kind == "rigid" else 0.0
    euler = (0.0, 0.0, yaw)
    payload = Payload(m, [l] * n, [M] * n, kind=kind, inertia=(0.05, 0.06, 0.08),
                      attachments=attachments, env=ENV)
    context = payload.CreateDefaultContext()
    R = rotation_matrix(*euler)
    x0 = np.array([0.5, -1.0, -0.5])
    offsets = _ring(n, l * math.sin(angle), -l * math.cos(angle), phase=0.3 + yaw)  # p_i - q_i
    expected = m * g / (n * math.cos(angle))
    for i, (offset, a) in enumerate(zip(offsets, attachments, strict=True), start=1):
        payload.GetInputPort(f"vehicle{i}_plant_state").FixValue(
            context, _state(x0 + R @ a + offset, np.zeros(3)))
        # holds vehicle i against its cable, whose pull on it is +t n, n = -offset / l
        payload.GetInputPort(f"vehicle{i}_force").FixValue(context, expected * offset / l)
    state = np.zeros(12)
    state[PayloadState.POSITION], state[PayloadState.EULER] = x0, euler
    payload.set_payload_state(context, state)
    tensions = payload.GetOutputPort("cable_tensions").Eval(context)
    # 1e-6 relative: the brief's; one LCP solve is exact to rounding (~1e-15).
    np.testing.assert_allclose(tensions, expected, rtol=1e-6)
    for i, offset in enumerate(offsets, start=1):
        cable_force = payload.GetOutputPort(f"cable{i}_force").Eval(context)  # on vehicle i
        vehicle_acceleration = (expected * offset / l + cable_force) / M
        np.testing.assert_allclose(vehicle_acceleration, 0.0, atol=1e-9)  # ~1e-15 rounding
    derivatives = payload.EvalTimeDerivatives(context).CopyToVector()
    np.testing.assert_allclose(derivatives, 0.0, atol=1e-9)
    assert not payload.GetOutputPort("slack").Eval(context).any()


# The LCP ------------------------------------------------------------------------------------
def _brute_force_lcp(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The LCP's solution by trying every principal subset (independent of the pivoting)."""
    n = b.size
    for active in itertools.product([False, True], repeat=n):
        index = np.flatnonzero(active)
        t = np.zeros(n)
        if index.size:
            t[index] = np.linalg.solve(A[np.ix_(index, index)], b[index])
        w = A @ t - b
        if np.all(t >= -1e-12) and np.all(w >= -1e-12):
            return t
    raise AssertionError("no solution: A is not a P-matrix")


def test_lcp_matches_enumeration_of_subsets():
    # Random SPD matrices of the form the cables produce (Gram + positive diagonal), with b
    # of both signs: Murty's pivoting agrees with trying all 2^n subsets (unique solution).
    generator = np.random.default_rng(7)
    for _ in range(200):
        n = int(generator.integers(1, 7))
        directions = generator.normal(size=(n, 3))
        A = directions @ directions.T / 1.5 + np.diag(generator.uniform(0.1, 1.0, n))
        b = generator.normal(size=n)
        t, w, pivots = solve_lcp(A, b)
        np.testing.assert_allclose(t, _brute_force_lcp(A, b), atol=1e-10)
        assert np.all(t >= 0.0) and np.all(w >= -1e-12) and abs(t @ w) < 1e-10
        assert pivots <= 2 ** n


def test_one_cable_goes_slack_when_its_vehicle_pushes_down():
    # A point payload under 3 vehicles; vehicle 1's non-cable force pushes it down hard
    # (towards the payload): its cable would have to push, so the LCP gives it exactly 0.
    n, m, l, angle = 3, 1.5, 1.0, math.radians(30.0)
    offsets = _ring(n, l * math.sin(angle), -l * math.cos(angle))
    hold = m * g / (n * math.cos(angle))
    forces = np.array([hold * o / l for o in offsets])
    forces[0] = np.array([0.0, 0.0, 3.0 * M * g])  # rotors pushing down: 3 M g
    payload = Payload(m, [l] * n, [M] * n, env=ENV)
    context = payload.CreateDefaultContext()
    for i in range(n):
        payload.GetInputPort(f"vehicle{i + 1}_plant_state").FixValue(
            context, _state(offsets[i], np.zeros(3)))
        payload.GetInputPort(f"vehicle{i + 1}_force").FixValue(context, forces[i])
    tensions = payload.GetOutputPort("cable_tensions").Eval(context)
    directions = -offsets / l
    A = constraint_matrix(directions, np.zeros((n, 3)), False, m, np.ones(3), np.full(n, M))
    # the gap accelerations without tension (at rest, on the constraint: no Baumgarte part)
    b = directions @ np.array([0.0, 0.0, g]) - np.einsum("ij,ij->i", directions, forces) / M
    equality = np.linalg.solve(A, b)
    assert equality[0] < -1.0  # the equality solve would push with more than 1 N
    assert tensions[0] == 0.0  # exactly: the LCP's inactive set
    assert np.all(tensions[1:] > 0.0)
    w = A @ tensions - b  # the gaps' accelerations [m/s^2]
    assert w[0] > 0.0 and np.all(np.abs(w[1:]) < 1e-12)  # complementarity, to rounding
    np.testing.assert_allclose(tensions, _brute_force_lcp(A, b), atol=1e-12)
    # The block's step check makes cable 1 slack and keeps the other two taut.
    simulator = Simulator(payload, context)
    simulator.AdvanceTo(1e-4)
    np.testing.assert_array_equal(payload.GetOutputPort("slack").Eval(context), [1.0, 0.0, 0.0])
    assert payload.GetOutputPort("slack_events").Eval(context)[0] == 1.0


# The rigid body -----------------------------------------------------------------------------
_TRIANGLE = _ring(3, 0.4, -0.05)            # attachments in B [m]
_INERTIA = np.array([0.06, 0.09, 0.13])     # principal, about B's axes [kg m^2]
_MASS = 2.0


def _cable_forces(time: float) -> np.ndarray:
    """Given time-varying forces (3, 3) at the triangle's attachments, in I [N]."""
    k = np.arange(3)[:, None]
    return (np.array([[1.0, -2.0, -7.0], [-3.0, 1.5, -6.0], [2.0, 0.5, -8.0]])
            + np.stack([np.sin(1.3 * time + k), np.cos(2.1 * time - k),
                        0.5 * np.sin(3.0 * time + 2.0 * k)], axis=-1)[:, 0, :] * 4.0)


class _ForcedPayload(LeafSystem):
    """The payload's rigid-body kernel (the one Payload integrates) under given forces."""

    def __init__(self) -> None:
        super().__init__()
        self.DeclareContinuousState(12)

    def DoCalcTimeDerivatives(self, context: Context, derivatives: ContinuousState) -> None:
        x = context.get_continuous_state_vector().CopyToVector()
        forces = _cable_forces(context.get_time())
        R = rotation_matrix(*x[PayloadState.EULER])
        torque = sum(np.cross(a, R.T @ f) for a, f in zip(_TRIANGLE, forces, strict=True))
        force = forces.sum(axis=0) + np.array([0.0, 0.0, _MASS * g])
        derivatives.get_mutable_vector().SetFromVector(
            rigid_body_derivative(x, _INERTIA, _MASS, force, torque))


class _AppliedForces(LeafSystem):
    """The same forces for a MultibodyPlant body, at the same body-fixed points."""

    def __init__(self, body_index) -> None:
        super().__init__()
        self._body = body_index
        self.DeclareAbstractOutputPort(
            "forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]), self._calc)

    def _calc(self, context: Context, output: AbstractValue) -> None:
        applied = []
        for a, f in zip(_TRIANGLE, _cable_forces(context.get_time()), strict=True):
            force = ExternallyAppliedSpatialForce()
            force.body_index, force.p_BoBq_B = self._body, a
            force.F_Bq_W = SpatialForce(np.zeros(3), f)
            applied.append(force)
        output.set_value(applied)


def test_rigid_payload_matches_multibody_free_body():
    euler0 = np.array([0.2, -0.3, 0.5])
    omega0 = np.array([1.0, -2.0, 3.0])  # in B [rad/s]
    x0, v0 = np.array([0.1, 0.2, -3.0]), np.array([0.5, -0.2, 0.1])
    # Both with Drake's error-controlled RK5 at accuracy 1e-12: measured 5e-10 m and 5e-10 in
    # R over 2 s (4e-11 at 1e-13, 5e-9 at 1e-11: the integrators' own error), so 1e-8 m holds
    # a margin of 20. (The default RK3 needs 1e-10 and 10 s for the same.)
    accuracy = 1e-12
    times = np.linspace(0.1, 2.0, 20)

    ours = _ForcedPayload()
    simulator = _rk5(ours, accuracy)
    state = np.zeros(12)
    state[PayloadState.POSITION], state[PayloadState.EULER] = x0, euler0
    state[PayloadState.VELOCITY], state[PayloadState.ANGULAR_VELOCITY] = v0, omega0
    simulator.get_mutable_context().SetContinuousState(state)
    trace = []
    for t in times:
        simulator.AdvanceTo(t)
        x = simulator.get_context().get_continuous_state_vector().CopyToVector()
        trace.append((x[PayloadState.POSITION].copy(), rotation_matrix(*x[PayloadState.EULER])))

    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(0.0))
    body = plant.AddRigidBody("payload", SpatialInertia.MakeFromCentralInertia(
        _MASS, np.zeros(3), RotationalInertia(*_INERTIA)))
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, g])  # z down
    plant.Finalize()
    forces = builder.AddSystem(_AppliedForces(body.index()))
    builder.Connect(forces.get_output_port(), plant.get_applied_spatial_force_input_port())
    diagram = builder.Build()
    simulator = _rk5(diagram, accuracy)
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    rotation = RollPitchYaw(*euler0).ToRotationMatrix()  # Rz Ry Rx: the same ZYX convention
    plant.SetFreeBodyPose(context, body, RigidTransform(rotation, x0))
    plant.SetFreeBodySpatialVelocity(context, body,
                                     SpatialVelocity(rotation.matrix() @ omega0, v0))
    for t, (position, R) in zip(times, trace, strict=True):
        simulator.AdvanceTo(t)
        pose = plant.EvalBodyPoseInWorld(context, body)
        np.testing.assert_allclose(position, pose.translation(), rtol=0, atol=1e-8)
        np.testing.assert_allclose(R, pose.rotation().matrix(), rtol=0, atol=1e-8)
    assert np.linalg.norm(trace[-1][0] - x0) > 1.0  # it went somewhere


# Energy, momentum, snaps --------------------------------------------------------------------
def _spinning_team(kind: str, spin: float, n: int = 3, rate: float = BAUMGARTE_RATE):
    """n coasting vehicles (rotors stopped, no drag) spinning at ``spin`` [rad/s] about the
    vertical with the payload, every cable horizontal and taut (the centripetal load), all
    falling freely; vehicle 1 starts with 0.3 m/s down, so the team wobbles."""
    l, reach = 1.0, (0.3 if kind == "rigid" else 0.0)
    payload = Payload(1.5, [l] * n, [M] * n, kind=kind, inertia=(0.05, 0.05, 0.09),
                      attachments=_ring(n, reach), env=ENV, baumgarte_rate=rate)
    team = team_plant([VEHICLE] * n, payload, ENV, [0.0] * n, body_drag=False)
    return team, _ring(n, reach + l), l


@pytest.mark.parametrize(("kind", "rate"), [("rigid", BAUMGARTE_RATE), ("point", BAUMGARTE_RATE),
                                            ("rigid", 0.0)])
def test_coasting_spinning_team_conserves_energy(kind: str, rate: float):
    # Without stabilisation (rate 0) the gaps show any error of the constraint accelerations
    # b (centripetal, gyroscopic, relative-velocity terms): a wrong term drifts them
    # quadratically in time; with it, the drift is held.
    spin = 2.0
    team, positions, l = _spinning_team(kind, spin, rate=rate)
    accuracy = 1e-8
    simulator = _simulator(team.diagram, accuracy)
    context = simulator.get_mutable_context()
    for i, (vehicle, p) in enumerate(zip(team.vehicles, positions, strict=True)):
        v = spin * np.array([-p[1], p[0], 0.0]) + (np.array([0.0, 0.0, 0.3]) if i == 0 else 0)
        vehicle.GetMyMutableContextFromRoot(context).SetContinuousState(_state(p, v))
    state = np.zeros(12)
    state[PayloadState.OMEGA_Z] = spin
    payload_context = team.payload.GetMyMutableContextFromRoot(context)
    team.payload.set_payload_state(payload_context, state)
    _, _, kinetic0, potential0 = _momenta(team, context)
    energy0 = kinetic0 + potential0
    worst_gap, worst_energy = 0.0, 0.0
    for t in np.linspace(0.1, 3.0, 30):
        simulator.AdvanceTo(t)
        _, _, kinetic, potential = _momenta(team, context)
        worst_energy = max(worst_energy, abs(kinetic + potential - energy0) / kinetic0)
        vehicles, x = _team_states(team, context)
        R = rotation_matrix(*x[PayloadState.EULER]) if kind == "rigid" else np.eye(3)
        for v, a in zip(vehicles, team.payload.attachments, strict=True):
            worst_gap = max(worst_gap, abs(np.linalg.norm(
                x[PayloadState.POSITION] + R @ a - v[PlantState.POSITION]) - l))
    # Measured at accuracy 1e-8: ~1e-9 of the ~40 J of kinetic energy; 1e-6 allows the
    # integrator's error to grow 1000-fold before failing.
    assert worst_energy < 1e-6
    # The holonomic constraints: measured 8e-11 (rigid) and 2e-10 m (point) stabilised,
    # 7e-10 m without (accuracy 1e-8).
    assert worst_gap < (2e-9 if rate > 0.0 else 1e-7)
    tensions = team.payload.GetOutputPort("cable_tensions").Eval(payload_context)
    assert np.all(tensions > 5.0)  # taut all along (no slack events either)
    assert team.payload.GetOutputPort("slack_events").Eval(payload_context)[0] == 0.0


def test_double_snap_conserves_momentum():
    # Vehicles 1 and 2 fly apart from a rigid bar (rotating about x) on slack cables, all
    # falling freely: mirror images in x, so both cables reach their length at the same
    # instant. Vehicle 3 swings on a taut cable in the mirror plane (its centripetal pull keeps
    # it taut): the double snap jerks it through that cable too. One impulse LCP; every
    # vehicle's share arrives on its cable{i}_snap.
    l = 1.0
    attachments = np.array([[0.3, 0.1, 0.0], [-0.3, 0.1, 0.0], [0.0, -0.2, 0.0]])
    payload = Payload(1.5, [l] * 3, [M] * 3, kind="rigid", inertia=(0.05, 0.07, 0.09),
                      attachments=attachments, env=ENV)
    team = team_plant([VEHICLE] * 3, payload, ENV, [0.0] * 3, body_drag=False)
    simulator = _simulator(team.diagram, 1e-9)
    context = simulator.get_mutable_context()
    spin = 1.0  # the bar's rate about x [rad/s]
    for sign, vehicle in zip((1.0, -1.0), team.vehicles[:2], strict=True):
        p = np.array([sign * 0.8, 0.2, -0.4])
        v = np.array([sign * 1.5, 0.4, -0.3])
        vehicle.GetMyMutableContextFromRoot(context).SetContinuousState(_state(p, v))
    p3 = attachments[2] + np.array([0.0, -l, 0.0])
    v3 = np.cross([spin, 0.0, 0.0], attachments[2]) + np.array([0.0, 0.0, 2.0])
    team.vehicles[2].GetMyMutableContextFromRoot(context).SetContinuousState(_state(p3, v3))
    state = np.zeros(12)
    state[PayloadState.OMEGA_X] = spin
    payload_context = payload.GetMyMutableContextFromRoot(context)
    payload.set_payload_state(payload_context, state, slack=[True, True, False])
    total_mass = 3 * M + payload.mass
    linear0, angular0, kinetic0, potential0 = _momenta(team, context)
    seen = set()  # (snap count, cable 3 slack) after every step

    def monitor(root: Context) -> EventStatus:
        seen.add((float(payload.GetOutputPort("snaps").Eval(payload_context)[0]),
                  float(payload.GetOutputPort("slack").Eval(payload_context)[2])))
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    simulator.AdvanceTo(0.5)
    assert seen == {(0.0, 0.0), (2.0, 0.0)}  # one double snap, never one; cable 3 taut
    linear, angular, kinetic, potential = _momenta(team, context)
    # Free fall: P - (sum m) g t e3 is constant; gravity has no moment about the centre of
    # mass. 1e-9 relative: the snap is exact to rounding, the flight to the integrator's error
    # (measured: 3e-13 of |P| = 5.8 N s, 2e-12 of |L| = 7.4 N m s; without vehicle 3's
    # share of the jerk, 0.2 of |P|).
    gravity = total_mass * g * 0.5 * np.array([0.0, 0.0, 1.0])
    scale = np.linalg.norm(linear0)
    np.testing.assert_allclose(linear - gravity, linear0, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(angular, angular0, rtol=0, atol=1e-9 * np.linalg.norm(angular0))
    lost = kinetic0 + potential0 - kinetic - potential
    assert lost > 1.0  # plastic: the snap took energy (measured 4.06 J)
    assert not payload.GetOutputPort("slack").Eval(payload_context).any()


def test_snap_impulses_with_a_taut_cable_conserve_momentum():
    # Function level, no symmetry: two cables snapping (one with restitution), one taut,
    # a spinning rigid payload. The impulses act on the team's internal lines.
    rng = np.random.default_rng(3)
    attachments = rng.normal(scale=0.3, size=(3, 3))
    inertia, mass, masses = np.array([0.05, 0.08, 0.1]), 1.2, np.array([3.0, 4.0, 5.0])
    payload = np.zeros(12)
    payload[PayloadState.EULER] = (0.2, -0.1, 0.4)
    payload[PayloadState.VELOCITY] = (0.1, 0.0, -0.2)
    payload[PayloadState.ANGULAR_VELOCITY] = (0.5, -0.3, 0.8)
    R = rotation_matrix(0.2, -0.1, 0.4)
    q = payload[:3] + attachments @ R.T
    directions = rng.normal(size=(3, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    positions = q - directions  # unit cables, n from vehicle to payload
    velocities = rng.normal(size=(3, 3))
    restitution = np.array([0.0, 0.5, 0.0])
    jerk = snap_impulses(payload, True, mass, inertia, attachments, np.ones(3, bool),
                         restitution, positions, velocities, masses)

    def momenta(v_vehicles, v_payload, omega):
        linear = masses @ v_vehicles + mass * v_payload
        angular = (np.cross(positions, masses[:, None] * v_vehicles).sum(axis=0)
                   + np.cross(payload[:3], mass * v_payload) + R @ (inertia * omega))
        return linear, angular

    before = momenta(velocities, payload[6:9], payload[9:12])
    after = momenta(velocities + jerk.vehicle_dv, payload[6:9] + jerk.payload_dv,
                    payload[9:12] + jerk.payload_domega)
    np.testing.assert_allclose(after[0], before[0], rtol=0, atol=1e-12)  # rounding
    np.testing.assert_allclose(after[1], before[1], rtol=0, atol=1e-12)
    stretch = team_coupling(payload, True, mass, inertia, attachments, np.ones(3),
                            np.ones(3, bool), positions, velocities, np.zeros((3, 3)), masses,
                            np.zeros(3)).stretch_rate
    z = -jerk.stretch_after - restitution * stretch  # >= 0, perp the impulses
    assert np.all(jerk.impulse >= 0.0) and np.all(z >= -1e-12)
    assert abs(jerk.impulse @ z) < 1e-12
    assert np.count_nonzero(jerk.impulse) >= 1


# A team of one is the single-vehicle model ----------------------------------------------------
@pytest.mark.parametrize("restitution", [0.0, 0.5, 1.0])
def test_one_cable_snap_is_slung_loads_snap(restitution: float):
    # N = 1, point payload: the impulse LCP is cable.snap's closed form mu (1 + e) v_r.
    M1, m, l = 4.0, 1.5, 1.5
    rho = np.array([0.3, -0.4, 1.0])
    rho *= l / np.linalg.norm(rho)
    rho_dot = np.array([0.5, 0.2, 2.0])
    quad_velocity = np.array([0.1, -0.3, 0.2])
    payload = np.zeros(12)
    payload[PayloadState.POSITION] = rho
    payload[PayloadState.VELOCITY] = quad_velocity + rho_dot
    jerk = snap_impulses(payload, False, m, np.ones(3), np.zeros((1, 3)), np.ones(1, bool),
                         np.array([restitution]), np.zeros((1, 3)), quad_velocity[None, :],
                         np.array([M1]))
    single = snap(rho, rho_dot, M1, m, restitution)
    assert single.restitution == restitution  # 2 m/s: no rebound absorbed
    np.testing.assert_allclose(jerk.impulse[0], single.impulse, rtol=1e-14)
    np.testing.assert_allclose(jerk.vehicle_dv[0], single.quad_velocity_change, atol=1e-15)
    np.testing.assert_allclose(rho_dot + jerk.payload_dv - jerk.vehicle_dv[0], single.rho_dot,
                               atol=1e-15)


def test_team_of_one_equals_slung_load():
    load = LoadParams()
    m, l = load.mass, load.cable_length
    speed = 1.01 * math.sqrt((M + m) * g / (4.0 * VEHICLE.thrust_constant(ENV)))  # climbing
    rho = np.array([0.5, 0.2, 0.0])
    rho[2] = math.sqrt(l * l - rho[0] ** 2 - rho[1] ** 2)
    rho_dot = np.array([0.3, -0.4, 0.0])
    rho_dot[2] = -(rho[0] * rho_dot[0] + rho[1] * rho_dot[1]) / rho[2]
    quad0 = _state(np.array([0.0, 0.0, -2.0]), np.array([1.0, 0.0, 0.0]))
    accuracy = 1e-8
    times = np.linspace(0.1, 2.0, 20)
    # a 4 m/s gust from the side, rising over 0.6 s from t = 0.3 s: both drags in play
    gust = GustParams(start_time=0.3, amplitude=(1.0, -4.0, 0.5), rise_time=0.6)

    diagram, quad, single = plant_with_load(VEHICLE, load, ENV, speed, gust=gust)
    simulator = _simulator(diagram, accuracy)
    context = simulator.get_mutable_context()
    quad.GetMyMutableContextFromRoot(context).SetContinuousState(quad0)
    single_context = single.GetMyMutableContextFromRoot(context)
    single.set_load_state(single_context, rho, rho_dot)
    expected = []
    for t in times:
        simulator.AdvanceTo(t)
        expected.append(single.GetOutputPort("load_position").Eval(single_context).copy())

    payload = Payload(m, [l], [M], restitution=load.restitution, drag_coeff=load.drag_coeff,
                      drag_area=load.drag_area, env=ENV)
    team = team_plant([VEHICLE], payload, ENV, [speed], gust=gust)
    simulator = _simulator(team.diagram, accuracy)
    context = simulator.get_mutable_context()
    team.vehicles[0].GetMyMutableContextFromRoot(context).SetContinuousState(quad0)
    payload_context = payload.GetMyMutableContextFromRoot(context)
    state = np.zeros(12)
    state[PayloadState.POSITION] = quad0[PlantState.POSITION] + rho
    state[PayloadState.VELOCITY] = quad0[PlantState.VELOCITY] + rho_dot
    payload.set_payload_state(payload_context, state)
    for t, position in zip(times, expected, strict=True):
        simulator.AdvanceTo(t)
        ours = payload.GetOutputPort("payload_state").Eval(payload_context)
        # Other states, other integration errors: measured 1.3e-9 m at accuracy 1e-8.
        np.testing.assert_allclose(ours[PayloadState.POSITION], position, rtol=0, atol=1e-6)
    assert np.linalg.norm(expected[-1] - expected[0]) > 1.0


@pytest.mark.parametrize("restitution", [0.0, 0.5])
def test_team_of_one_equals_slung_load_through_slack_and_snaps(restitution: float):
    # The load tossed up and out on a slack cable under a hovering quad: free flight, snaps
    # (seven with e = 0.5, the rebounds absorbed below REBOUND_SPEED_MIN), then taut.
    load = LoadParams(restitution=restitution)
    m, l = load.mass, load.cable_length
    speed = math.sqrt((M + m) * g / (4.0 * VEHICLE.thrust_constant(ENV)))
    rho, rho_dot = np.array([0.4, 0.2, 0.6]), np.array([1.0, 0.5, 2.5])  # |rho| = 0.75 < l
    quad0 = _state(np.array([0.0, 0.0, -2.0]), np.array([0.5, 0.0, 0.0]))
    accuracy = 1e-8  # witness isolation window 1e-10 s
    times = np.linspace(0.05, 2.0, 40)
    record = ("snaps", "slack_events", "slack", "slack_time")

    diagram, quad, single = plant_with_load(VEHICLE, load, ENV, speed)
    simulator = _simulator(diagram, accuracy)
    context = simulator.get_mutable_context()
    quad.GetMyMutableContextFromRoot(context).SetContinuousState(quad0)
    single_context = single.GetMyMutableContextFromRoot(context)
    single.set_load_state(single_context, rho, rho_dot)
    expected = []
    for t in times:
        simulator.AdvanceTo(t)
        expected.append([single.GetOutputPort("load_position").Eval(single_context).copy(),
                         [single.GetOutputPort(name).Eval(single_context)[0]
                          for name in record]])

    payload = Payload(m, [l], [M], restitution=restitution, drag_coeff=load.drag_coeff,
                      drag_area=load.drag_area, env=ENV)
    team = team_plant([VEHICLE], payload, ENV, [speed])
    simulator = _simulator(team.diagram, accuracy)
    context = simulator.get_mutable_context()
    team.vehicles[0].GetMyMutableContextFromRoot(context).SetContinuousState(quad0)
    payload_context = payload.GetMyMutableContextFromRoot(context)
    state = np.zeros(12)
    state[PayloadState.POSITION] = quad0[PlantState.POSITION] + rho
    state[PayloadState.VELOCITY] = quad0[PlantState.VELOCITY] + rho_dot
    payload.set_payload_state(payload_context, state, slack=[True])
    for t, (position, counts) in zip(times, expected, strict=True):
        simulator.AdvanceTo(t)
        ours = payload.GetOutputPort("payload_state").Eval(payload_context)
        # measured 8e-10 m (e = 0) and 9e-9 m (e = 0.5) at accuracy 1e-8
        np.testing.assert_allclose(ours[PayloadState.POSITION], position, rtol=0, atol=1e-6)
        # the records agree; times within the isolation windows (1e-10 s each)
        np.testing.assert_allclose([payload.GetOutputPort(name).Eval(payload_context)[0]
                                    for name in record], counts, rtol=0, atol=1e-8)
    assert expected[-1][1][0] == (1.0 if restitution == 0.0 else 7.0)  # snaps


def test_rigid_payload_refuses_gimbal_lock():
    payload = Payload(1.0, [1.0], [M], kind="rigid", attachments=[[0.0, 0.0, -0.1]], env=ENV)
    context = payload.CreateDefaultContext()
    payload.GetInputPort("vehicle1_plant_state").FixValue(
        context, _state(np.array([0.0, 0.0, -1.0]), np.zeros(3)))
    payload.GetInputPort("vehicle1_force").FixValue(context, np.zeros(3))
    state = np.zeros(12)
    state[PayloadState.THETA] = math.pi / 2 - 1e-4
    payload.set_payload_state(context, state, slack=[True])
    with pytest.raises(GimbalLockError) as caught:
        payload.EvalTimeDerivatives(context)
    assert caught.value.block == payload.get_name()
    assert str(caught.value).startswith("Payload: pitch")


def test_three_vehicle_hybrid_flight_converges():
    # Open loop: three vehicles hover a rigid triangle (cables 30 deg out), vehicle 1's rotors
    # drop to 40 % for 0.2 s (its cable goes slack), then run at 120 %: it snaps taut and
    # climbs, lifting the payload until the other two cables go slack. The same flight at two
    # accuracies: the hybrid events (witnesses, LCP, one snap) converge with the integrator.
    n, m, l, angle = 3, 1.5, 1.0, math.radians(30.0)
    attachments = _ring(n, 0.25, -0.3)
    hold = m * g / (n * math.cos(angle))
    hover = math.sqrt((M * g + hold * math.cos(angle)) / (4.0 * VEHICLE.thrust_constant(ENV)))
    spins = SPIN_DIRECTIONS * hover

    def dropping(time: float) -> np.ndarray:
        return spins * (1.0 if time < 0.3 else 0.4 if time < 0.5 else 1.2)

    def fly(accuracy: float) -> tuple[np.ndarray, list]:
        payload = Payload(m, [l] * n, [M] * n, kind="rigid", inertia=(0.04, 0.04, 0.07),
                          attachments=attachments, env=ENV)
        team = team_plant([VEHICLE] * n, payload, ENV, [dropping, hover, hover])
        simulator = _simulator(team.diagram, accuracy)
        context = simulator.get_mutable_context()
        offsets = _ring(n, l * math.sin(angle), -l * math.cos(angle))
        for vehicle, a, offset in zip(team.vehicles, attachments, offsets, strict=True):
            vehicle.GetMyMutableContextFromRoot(context).SetContinuousState(
                _state(a + offset, np.zeros(3)))
        payload_context = payload.GetMyMutableContextFromRoot(context)
        payload.set_payload_state(payload_context, np.zeros(12))
        trace, record = [], []
        for t in np.linspace(0.1, 1.5, 15):
            simulator.AdvanceTo(t)
            trace.append(payload.GetOutputPort("payload_state").Eval(payload_context).copy())
            record.append([*payload.GetOutputPort("slack").Eval(payload_context),
                           payload.GetOutputPort("snaps").Eval(payload_context)[0],
                           payload.GetOutputPort("slack_events").Eval(payload_context)[0]])
        vehicles, x = _team_states(team, context)
        R = rotation_matrix(*x[PayloadState.EULER])
        gap = np.linalg.norm(x[PayloadState.POSITION] + R @ attachments[0]
                             - vehicles[0][PlantState.POSITION]) - l
        return np.array(trace), record, gap

    coarse, coarse_record, coarse_gap = fly(1e-6)
    fine, fine_record, fine_gap = fly(1e-8)
    assert coarse_record == fine_record
    # slack at 0.3 s, taut again (one snap), then cables 2 and 3 slack: three slack events
    assert fine_record[3] == [1.0, 0.0, 0.0, 0.0, 1.0]
    assert fine_record[-1] == [0.0, 1.0, 1.0, 1.0, 3.0]
    # measured 9e-9 m between accuracies 1e-6 and 1e-9 (the 1 ms command steps bound the
    # steps); 1e-6 m leaves a margin of 100
    np.testing.assert_allclose(coarse[:, PayloadState.POSITION], fine[:, PayloadState.POSITION],
                               rtol=0, atol=1e-6)
    assert abs(coarse_gap) < 1e-6 and abs(fine_gap) < 1e-8  # cable 1, taut at the end
    assert abs(fine[-1, PayloadState.THETA]) > 0.5  # the payload pitched: a real excursion
