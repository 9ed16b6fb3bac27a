"""The cable as it is: slack flight, the snap's jerk, taut swings over the top, no Zeno.

Analytic cases, flown with the real ``QuadrotorPlant`` *coasting* (rotors stopped, no flapping,
no body drag: its only force is its weight) joined to ``SlungLoad`` (load drag off) through
both the cable force and the snap port. Then quad and load both fall at g, so their relative
motion is force-free while slack (a straight line) and a uniform great circle while taut, and
the total momentum changes only by ``(M + m) g t``. Tolerances name the integrator accuracy
they need (docs/slung_load.md#the-cable-as-it-is).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from plant_and_load import plant_with_load
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus

from slung_drake.layouts import PlantState
from slung_drake.params import EnvironmentParams, LoadParams, VehicleParams
from slung_drake.physics.cable import (
    REBOUND_SPEED_MIN,
    VIEW_RADIUS,
    controller_view,
    project_onto_sphere,
    snap,
)
from slung_drake.systems.slung_load import CableMode

VEHICLE = VehicleParams()
ENV = EnvironmentParams()
M, g = VEHICLE.mass, ENV.gravity
E3 = np.array([0.0, 0.0, 1.0])


# The pure functions --------------------------------------------------------------------------
@pytest.mark.parametrize("e", [0.0, 0.3, 1.0])
def test_snap_conserves_momentum_and_loses_the_restitution_energy(e):
    rng = np.random.default_rng(7)
    m = 1.3
    mu = M * m / (M + m)
    for _ in range(20):
        rho = rng.normal(size=3)
        rho_dot = rng.normal(size=3) + 2.0 * rho / np.linalg.norm(rho)  # outward
        n = rho / np.linalg.norm(rho)
        v_r = float(n @ rho_dot)
        assert v_r > 0.0
        v_quad = rng.normal(size=3)
        jerk = snap(rho, rho_dot, M, m, e)
        v_quad_after = v_quad + jerk.quad_velocity_change
        v_load, v_load_after = v_quad + rho_dot, v_quad_after + jerk.rho_dot
        momentum = M * v_quad + m * v_load
        np.testing.assert_allclose(M * v_quad_after + m * v_load_after, momentum,
                                   rtol=1e-13, atol=1e-13)
        energy = 0.5 * (M * v_quad @ v_quad + m * v_load @ v_load)
        after = 0.5 * (M * v_quad_after @ v_quad_after + m * v_load_after @ v_load_after)
        used = e if e * v_r >= REBOUND_SPEED_MIN else 0.0
        # an impulse: the loss is exact up to rounding of the ~10 J involved
        assert energy - after == pytest.approx((1.0 - used**2) * 0.5 * mu * v_r**2,
                                               rel=1e-10, abs=1e-12)
        assert float(n @ jerk.rho_dot) == pytest.approx(-used * v_r, abs=1e-12)
        np.testing.assert_allclose(np.cross(jerk.quad_velocity_change, n), 0.0, atol=1e-14)
        assert jerk.impulse == pytest.approx(mu * (1.0 + used) * v_r, rel=1e-14)


def test_slow_rebounds_are_absorbed():
    rho, rho_dot = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.9 * REBOUND_SPEED_MIN])
    assert snap(rho, rho_dot, M, 1.0, 1.0).restitution == 0.0
    assert snap(rho, 2.0 * rho_dot, M, 1.0, 1.0).restitution == 1.0


def test_projection_puts_the_load_on_the_sphere_with_a_tangent_rate():
    rho, rho_dot = np.array([0.3, -1.1, 0.9]), np.array([0.5, 0.2, -0.4])
    on, tangent = project_onto_sphere(rho, rho_dot, 1.5)
    assert np.linalg.norm(on) == pytest.approx(1.5, rel=1e-15)
    np.testing.assert_allclose(np.cross(on, rho), 0.0, atol=1e-15)  # radially
    assert float(on @ tangent) == pytest.approx(0.0, abs=1e-15)


def test_controller_view_is_exact_below_and_the_mirror_above():
    l = 1.5
    rho, rho_dot = np.array([0.4, -0.3, math.sqrt(l**2 - 0.25)]), np.array([0.2, 0.1, -0.02])
    assert controller_view(rho, rho_dot, l) == (0.4, -0.3, 0.2, 0.1)
    mirror = rho * [1.0, 1.0, -1.0]
    assert controller_view(mirror, rho_dot, l) == (0.4, -0.3, 0.2, 0.1)
    # at the quad's plane the offset is cut to VIEW_RADIUS l and its outward rate removed
    r, s, r_dot, s_dot = controller_view(np.array([l, 0.0, 0.0]), np.array([0.5, 0.3, 1.0]), l)
    assert (r, s, r_dot, s_dot) == pytest.approx((VIEW_RADIUS * l, 0.0, 0.0, 0.3), abs=1e-15)
    # an inward rate is kept
    assert controller_view(np.array([l, 0.0, 0.0]), np.array([-0.5, 0.0, 0.0]), l)[2] == -0.5


# The coasting pair ---------------------------------------------------------------------------
def _coasting(load: LoadParams, accuracy: float, rotor_speed: float = 0.0):
    """Simulator, quad and load of the coasting pair (module docstring), context accuracy set
    (the witnesses' isolation window is 0.01 accuracy seconds). ``rotor_speed`` [rad/s] for
    every rotor instead of stopped ones."""
    diagram, quad, cable = plant_with_load(VEHICLE, load, ENV, rotor_speed, flapping=False,
                                           body_drag=False, load_drag=False)
    context = diagram.CreateDefaultContext()
    context.SetAccuracy(accuracy)
    simulator = Simulator(diagram, context)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    return simulator, quad, cable


def _start(simulator, quad, cable, quad_velocity, rho, rho_dot) -> None:
    context = simulator.get_mutable_context()
    x = np.zeros(PlantState.SIZE)
    x[PlantState.POSITION] = (0.0, 0.0, -20.0)
    x[PlantState.VELOCITY] = quad_velocity
    quad.GetMyMutableContextFromRoot(context).SetContinuousState(x)
    cable.set_load_state(cable.GetMyMutableContextFromRoot(context), rho, rho_dot)


def _motion(simulator, quad, cable) -> dict[str, np.ndarray]:
    context = simulator.get_context()
    x = quad.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
    sub = cable.GetMyContextFromRoot(context)
    return {"quad_position": x[PlantState.POSITION], "quad_velocity": x[PlantState.VELOCITY],
            "load_position": cable.GetOutputPort("load_position").Eval(sub),
            "load_velocity": cable.GetOutputPort("load_velocity").Eval(sub),
            "snaps": cable.GetOutputPort("snaps").Eval(sub)[0],
            "slack": cable.GetOutputPort("slack").Eval(sub)[0]}


def _first_snap_time(simulator, cable) -> list[float]:
    """Installs a monitor recording the simulated time at which ``snaps`` first reads 1."""
    times: list[float] = []

    def monitor(context):
        sub = cable.GetMyContextFromRoot(context)
        if not times and cable.GetOutputPort("snaps").Eval(sub)[0] >= 1.0:
            times.append(context.get_time())
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    return times


LOAD = LoadParams(mass=1.2, cable_length=1.5)
RHO0, RHO_DOT0 = np.array([0.3, -0.2, 0.5]), np.array([2.0, 1.0, 1.5])
QUAD_V0 = np.array([0.5, 0.0, -1.0])


def _analytic_snap_time(l: float) -> float:
    """Root of |rho0 + rho_dot0 t| = l (relative motion force-free while slack)."""
    a, b, c = RHO_DOT0 @ RHO_DOT0, 2.0 * RHO0 @ RHO_DOT0, RHO0 @ RHO0 - l * l
    return (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)


def test_slack_load_flies_the_parabola_and_snaps_at_the_analytic_root():
    simulator, quad, cable = _coasting(LOAD, accuracy=1e-6)
    _start(simulator, quad, cable, QUAD_V0, RHO0, RHO_DOT0)
    times = _first_snap_time(simulator, cable)
    p0, v0 = np.array([0.0, 0.0, -20.0]) + RHO0, QUAD_V0 + RHO_DOT0
    t_snap = _analytic_snap_time(LOAD.cable_length)
    worst = 0.0
    for t in np.linspace(0.05, t_snap - 1e-3, 6):
        simulator.AdvanceTo(t)
        motion = _motion(simulator, quad, cable)
        assert motion["slack"] == 1.0
        worst = max(worst, np.max(np.abs(motion["load_position"]
                                         - (p0 + v0 * t + 0.5 * g * t * t * E3))))
    # Constant accelerations are integrated exactly by RK3: only rounding is left.
    assert worst < 1e-9
    simulator.AdvanceTo(t_snap + 0.05)
    # The witness isolates the crossing within 0.01 accuracy s = 1e-8 s.
    assert times and abs(times[0] - t_snap) < 1e-6
    assert _motion(simulator, quad, cable)["slack"] == 0.0  # taut after a plastic snap


@pytest.mark.parametrize("e", [0.0, 0.5, 1.0])
def test_the_jerk_conserves_momentum_and_loses_the_predicted_energy(e):
    load = LoadParams(mass=LOAD.mass, cable_length=LOAD.cable_length, restitution=e)
    simulator, quad, cable = _coasting(load, accuracy=1e-10)
    _start(simulator, quad, cable, QUAD_V0, RHO0, RHO_DOT0)
    m, l = load.mass, load.cable_length
    mu = M * m / (M + m)
    t_snap = _analytic_snap_time(l)
    rho_snap = RHO0 + RHO_DOT0 * t_snap
    v_r = float(rho_snap @ RHO_DOT0) / l

    def momentum_and_relative_energy(motion) -> tuple[np.ndarray, float]:
        rho_dot = motion["load_velocity"] - motion["quad_velocity"]
        return (M * motion["quad_velocity"] + m * motion["load_velocity"],
                0.5 * mu * float(rho_dot @ rho_dot))

    t1, t2 = t_snap - 1e-3, t_snap + 1e-3
    simulator.AdvanceTo(t1)
    p1, e1 = momentum_and_relative_energy(_motion(simulator, quad, cable))
    simulator.AdvanceTo(t2)
    after = _motion(simulator, quad, cable)
    p2, e2 = momentum_and_relative_energy(after)
    assert after["snaps"] == 1.0
    # Gravity is the only external force: the momentum changes by (M + m) g (t2 - t1) and
    # the snap itself changes it by nothing (rounding of the impulse, ~1e-15 relative).
    np.testing.assert_allclose(p2 - p1, (M + m) * g * (t2 - t1) * E3,
                               atol=1e-9 * np.linalg.norm(p1))
    # In the centre-of-mass frame only the relative motion has energy, 0.5 mu |rho_dot|^2:
    # constant while slack (straight line) and while taut (uniform circle; integrated at
    # accuracy 1e-10 over 1 ms), so what changes is the snap's loss.
    assert e1 - e2 == pytest.approx((1.0 - e * e) * 0.5 * mu * v_r**2, rel=1e-6, abs=1e-9)
    assert after["slack"] == (1.0 if e > 0.0 else 0.0)  # a rebound stays slack


def test_taut_swing_over_the_top_conserves_energy():
    # Taut at 30 degrees from the vertical, 3 m/s along the great circle in the x-z plane:
    # coasting, the load circles the quad at 2 rad/s, over the quad's plane twice a turn.
    l, m = LOAD.cable_length, LOAD.mass
    angle = math.radians(30.0)
    rho = l * np.array([math.sin(angle), 0.0, math.cos(angle)])
    rho_dot = 3.0 * np.array([math.cos(angle), 0.0, -math.sin(angle)])
    simulator, quad, cable = _coasting(LOAD, accuracy=1e-8)
    _start(simulator, quad, cable, QUAD_V0, rho, rho_dot)
    modes, depth = set(), []

    def monitor(context):
        sub = cable.GetMyContextFromRoot(context)
        modes.add(cable.mode(sub))
        x = quad.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
        offset = cable.GetOutputPort("load_position").Eval(sub) - x[PlantState.POSITION]
        depth.append((offset[2], np.linalg.norm(offset)))
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)

    def energy(motion) -> float:
        kinetic = 0.5 * (M * motion["quad_velocity"] @ motion["quad_velocity"]
                         + m * motion["load_velocity"] @ motion["load_velocity"])
        return kinetic - g * (M * motion["quad_position"][2] + m * motion["load_position"][2])

    e0 = energy(_motion(simulator, quad, cable))
    relative = 0.5 * M * m / (M + m) * 9.0  # the relative motion's kinetic energy [J]
    worst = 0.0
    for t in np.linspace(0.5, 5.0, 10):
        simulator.AdvanceTo(t)
        worst = max(worst, abs(energy(_motion(simulator, quad, cable)) - e0))
    # 5 s (1.6 turns). 1e-6 of the swing's own energy (the total grows to ~8 kJ of kinetic
    # energy as the pair falls 120 m; measured against the swing's 4.4 J the check is four
    # orders stricter), at accuracy 1e-8 (measured: 4.6e-8 of it).
    assert worst < 1e-6 * relative
    depth = np.array(depth)
    assert np.min(depth[:, 0]) < -0.9 * l                       # went over the top
    np.testing.assert_allclose(depth[:, 1], l, rtol=1e-9)       # on the sphere throughout
    assert modes == {CableMode.CHART, CableMode.SPHERE}         # never slack
    assert _motion(simulator, quad, cable)["snaps"] == 0.0


@pytest.mark.parametrize("e", [0.0, 0.8])
def test_a_bouncing_load_comes_to_rest_against_its_cable(e):
    # Rotors at the speed that holds quad and load: the quad climbs while the load falls
    # freely from 0.5 l below it, so the cable snaps taut; with restitution the load
    # rebounds and snaps again, each rebound slower, and one below REBOUND_SPEED_MIN is
    # absorbed: a finite number of snaps (a bouncing ball would be Zeno), then taut. Slack,
    # the relative acceleration is g (1 + m / M) = 12.8 m/s^2 outward: the first snap at
    # 4.4 m/s, rebounds 0.8^k of it, each lasting 2 v / a; they sum to ~3.1 s, and the 21st
    # (0.05 m/s) is absorbed (measured: 21 snaps, the last at 3.055 s).
    load = LoadParams(mass=LOAD.mass, cable_length=LOAD.cable_length, restitution=e)
    hover = math.sqrt((M + load.mass) * g / (4.0 * VEHICLE.thrust_constant(ENV)))
    simulator, quad, cable = _coasting(load, accuracy=1e-6, rotor_speed=hover)
    _start(simulator, quad, cable, np.zeros(3), np.array([0.0, 0.0, 0.5 * load.cable_length]),
           np.zeros(3))
    simulator.AdvanceTo(5.0)
    motion = _motion(simulator, quad, cable)
    assert motion["slack"] == 0.0
    assert (motion["snaps"] == 1.0) if e == 0.0 else (10.0 <= motion["snaps"] <= 25.0)
