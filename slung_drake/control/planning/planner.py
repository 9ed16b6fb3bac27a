"""Planning the load's path through a course (docs/planning.md): free boxes, Graph of Convex
Sets for the route, a convex program for the smooth, bounded trajectory, and a sample-based
check of the whole vehicle and of Table 1 along it.

Frames and units: inertial I (x forward, y right, **z down**), SI. The plan is the load's
position (a team: the payload's) from ``start`` to ``goal``, both at rest, starting at time 0
(:class:`~slung_drake.control.planning.reference.PlanReference` delays it by ``start_time``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry.optimization import (
    GraphOfConvexSetsOptions,
    HPolyhedron,
    Point,
)
from pydrake.planning import GcsTrajectoryOptimization

from slung_drake.control.flatness import flat_point
from slung_drake.control.planning.regions import (
    Box,
    Footprint,
    box_of,
    corridor_regions,
    course_bounds,
    free_boxes,
    inflate,
    obstacle_box,
    region_graph,
    tilt_bound,
)
from slung_drake.control.planning.trajectory import (
    CONTINUITY,
    BezierProgram,
    PiecewiseBezier,
)
from slung_drake.control.reference import FLAT_ORDER
from slung_drake.layouts import Input, PredictionState
from slung_drake.params.control import ControlConstraints
from slung_drake.params.course import ObstacleParams, PlanParams
from slung_drake.physics.dynamics import PredictionModel

__all__ = ["PlanningError", "Plan", "plan_course", "vertical_acceleration_bound",
           "vehicle_footprint", "trapezoid_time", "clearances", "SAMPLE_STEP", "CONTINUITY"]

#: Spacing of the samples the plan is checked on [s].
SAMPLE_STEP = 0.05
#: The smooth trajectory's pieces last about this long [s] (a route's box is split in as
#: many pieces): more pieces, more freedom to approach the bounds.
PIECE_TIME = 0.8
#: At least this many pieces in all (each order-7 piece has 8 control points, 6 of which the
#: C^5 joints and the rest at the ends take).
MIN_PIECES = 8
#: Share of the thrust cap's margin over the load's weight the derived vertical acceleration
#: bound may take (the rest: the swing's share of the quad's acceleration, which the load's
#: bounds do not see).
VERTICAL_SHARE = 0.5
#: Re-solves after a failed sample check before giving up.
MAX_RESOLVES = 20
#: A plan that still breaks Table 1 on a sample is slowed down by this factor and solved again.
RETIME = 1.05
#: Where Table 1 fails on samples, the pieces holding them are stretched by this factor, at
#: most MAX_LOCAL_RETIMES times, before the whole plan is slowed by RETIME: the attitude-rate
#: bound binds at turns, and slowing only there kept forest's plan at 1.0x instead of 1.55x
#: the fastest one keeping the load's bounds.
LOCAL_RETIME = 1.2
MAX_LOCAL_RETIMES = 12
_CABLE_SAMPLES = 12
#: The Bezier order of GCS's route (docs/planning.md: the route's shape only).
GCS_ORDER = 3
#: The ground as a box (for shrinking a region away from it).
_GROUND = ObstacleParams(kind="box", center=(0.0, 0.0, 500.0), size=(999.0, 999.0, 999.0))


class PlanningError(ValueError):
    """No plan: the start or goal is not in the free space, or no route or trajectory keeps
    the bounds. One line naming the field (``plan.goal``, ``initial.position``, ...)."""

    def __init__(self, field_name: str, problem: str) -> None:
        super().__init__(f"{field_name}: {problem}")
        self.field = field_name


@dataclass(frozen=True)
class Plan:
    """A planned trajectory and what was checked on it."""

    trajectory: PiecewiseBezier  #: the load's path from t = 0 [s]
    piece_boxes: tuple[Box, ...]  #: the box each piece stays in (its control points do)
    regions: tuple[Box, ...]      #: every free box of the decomposition [m]
    corridor: tuple[Box, ...]     #: the boxes handed to GCS [m]
    obstacles: tuple[ObstacleParams, ...]
    inflated: tuple[Box, ...]     #: the obstacles inflated for the vehicle [m]
    footprint: Footprint
    params: PlanParams
    max_vertical_acceleration: float  #: the vertical bound used [m/s^2]
    plan_s: float                 #: planning wall time [s]
    gcs_duration: float           #: GCS's route time, velocity bounds only [s]
    bounds_duration: float        #: the fastest trajectory keeping the load's bounds [s]
    resolves: int                 #: convex re-solves after a failed sample check
    checks: dict[str, float] = field(default_factory=dict)  #: extremes on the samples

    @property
    def duration(self) -> float:
        """The plan's duration [s]."""
        return self.trajectory.duration

    @property
    def start(self) -> np.ndarray:
        return self.trajectory.points[0, 0]

    @property
    def goal(self) -> np.ndarray:
        return self.trajectory.points[-1, -1]

    def region_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The halfspaces ``A p <= b`` (6 of them) of the box the load is in at ``t`` [s]
        from the plan's start (the first / last box outside the plan)."""
        lo, hi = self.piece_boxes[self.trajectory.piece_at(t)]
        return np.vstack([np.eye(3), -np.eye(3)]), np.concatenate([hi, -lo])

    def path_length(self, step: float = SAMPLE_STEP) -> float:
        """The load's path length [m] (on the samples)."""
        points = self.trajectory.positions(np.arange(0.0, self.duration + step, step))
        return float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))

    def minimum_time(self) -> float:
        """A lower bound on the time along this path [s]: rest to rest with ``|v| <=
        max_speed`` and ``|a| <= max(max_acceleration, vertical bound)`` (bang-coast-bang)."""
        return trapezoid_time(self.path_length(), self.params.max_speed,
                              max(self.params.max_acceleration, self.max_vertical_acceleration))


def trapezoid_time(length: float, speed: float, acceleration: float) -> float:
    """Rest-to-rest time [s] over ``length`` [m] at most ``speed`` [m/s] and
    ``acceleration`` [m/s^2]: accelerate, cruise, brake."""
    if length >= speed**2 / acceleration:
        return length / speed + speed / acceleration
    return 2.0 * math.sqrt(length / acceleration)


def _trapezoid_clock(distance: np.ndarray, length: float, speed: float,
                     acceleration: float) -> np.ndarray:
    """The times [s] a bang-coast-bang profile over ``length`` reaches ``distance`` [m]."""
    peak = min(speed, math.sqrt(acceleration * length))
    ramp = peak**2 / (2.0 * acceleration)
    total = length / peak + peak / acceleration
    d = np.asarray(distance, dtype=float)
    return np.where(d <= ramp, np.sqrt(2.0 * np.maximum(d, 0.0) / acceleration),
                    np.where(d <= length - ramp, peak / acceleration + (d - ramp) / peak,
                             total - np.sqrt(2.0 * np.maximum(length - d, 0.0) / acceleration)))


def vertical_acceleration_bound(plan: PlanParams, total_mass: float, gravity: float,
                                thrust_cap: float, weakest_thrust: float) -> float:
    """The load's vertical acceleration bound [m/s^2]: ``plan.max_vertical_acceleration``, or
    (None) :data:`VERTICAL_SHARE` of what the thrust cap ``thrust_cap`` [N, negative] leaves
    over the weight ``total_mass g`` at the horizontal bound (climbing), and at most what the
    weakest thrust ``weakest_thrust`` [N, negative] allows descending."""
    if plan.max_vertical_acceleration is not None:
        return plan.max_vertical_acceleration
    strongest = abs(thrust_cap) / total_mass
    room = strongest**2 - plan.max_acceleration**2
    climb = math.sqrt(room) - gravity if room > 0 else 0.0
    descend = gravity - abs(weakest_thrust) / total_mass
    bound = VERTICAL_SHARE * min(climb, descend)
    if bound <= 1e-3:
        raise PlanningError("plan.max_acceleration", f"{plan.max_acceleration:g} m/s^2 leaves "
                            f"the thrust cap {thrust_cap:.1f} N no room to climb; allowed: "
                            f"below {math.sqrt(max(strongest**2 - gravity**2, 0.0)):.2f} m/s^2,"
                            " or set plan.max_vertical_acceleration")
    return bound


def _distance(points: np.ndarray, obstacle: ObstacleParams) -> np.ndarray:
    """Distances (K,) [m] of ``points`` (K, 3) to a real obstacle (0 inside)."""
    centre = np.asarray(obstacle.center, dtype=float)
    if obstacle.kind == "box":
        half = 0.5 * np.asarray(obstacle.size, dtype=float)
        gap = np.maximum(np.abs(points - centre) - half, 0.0)
        return np.linalg.norm(gap, axis=1)
    radial = np.maximum(np.hypot(points[:, 0] - centre[0], points[:, 1] - centre[1])
                        - obstacle.radius, 0.0)
    vertical = np.maximum(np.abs(points[:, 2] - centre[2]) - 0.5 * obstacle.height, 0.0)
    return np.hypot(radial, vertical)


def clearances(load: np.ndarray, quads: np.ndarray, obstacles: Sequence[ObstacleParams],
               footprint: Footprint) -> dict[str, np.ndarray]:
    """The surface-to-surface clearances [m] per sample of the load's sphere, the cables and
    the quads' spheres to the nearest obstacle, the ground (z = 0) included: ``load`` (K, 3),
    ``quads`` (K, V, 3) [m]. Cables are sampled at :data:`_CABLE_SAMPLES` points."""
    fractions = np.linspace(0.0, 1.0, _CABLE_SAMPLES)
    cable = load[:, None, None, :] + fractions[None, None, :, None] * (
        quads[:, :, None, :] - load[:, None, None, :])
    cable = cable.reshape(len(load), -1, 3)
    flat_quads = quads.reshape(-1, 3)

    def nearest(points: np.ndarray) -> np.ndarray:
        d = -points[:, 2]
        for obstacle in obstacles:
            d = np.minimum(d, _distance(points, obstacle))
        return d

    return {"load": nearest(load) - footprint.load_radius,
            "cable": nearest(cable.reshape(-1, 3)).reshape(len(load), -1).min(axis=1),
            "quad": (nearest(flat_quads) - footprint.quad_radius).reshape(len(load), -1)
            .min(axis=1)}


def _vehicle_positions(flat: np.ndarray, footprint: Footprint, gravity: float) -> np.ndarray:
    """The quads' positions (V, 3) [m] for the load's flat output ``flat`` (>= 3 rows): along
    the cable direction ``(g e3 - a) / |g e3 - a|`` (quad to load) ``cable_height`` above,
    out by ``spread_radius`` at each azimuth (the formation held, tilted with the cable)."""
    axis = np.array([0.0, 0.0, gravity]) - flat[2]
    axis /= np.linalg.norm(axis)
    out = []
    for azimuth in footprint.azimuths:
        radial = footprint.spread_radius * np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
        out.append(flat[0] - footprint.cable_height * axis + radial)
    return np.array(out)


def _check(trajectory: PiecewiseBezier, obstacles: Sequence[ObstacleParams],
           footprint: Footprint, clearance: float, gravity: float,
           model: PredictionModel | None, constraints: ControlConstraints | None,
           thrust_cap: float | None) -> tuple[dict[str, float], int | None, np.ndarray]:
    """Sample the plan: its extremes, the first sample time index whose clearance fails
    (None: all clear) and the sample times [s] where Table 1 (with the thrust cap) fails
    (empty: nowhere)."""
    times = np.arange(0.0, trajectory.duration + 1e-9, SAMPLE_STEP)
    flats = np.array([trajectory.derivatives(float(t), FLAT_ORDER + 1) for t in times])
    if model is not None:
        points = [flat_point(model, f) for f in flats]
        quads = np.array([p.state[PredictionState.POSITION] for p in points])[:, None, :]
    else:
        points = []
        quads = np.array([_vehicle_positions(f, footprint, gravity) for f in flats])
    gaps = clearances(flats[:, 0], quads, obstacles, footprint)
    checks = {f"min_clearance_{k}": float(v.min()) for k, v in gaps.items()}
    speed = np.linalg.norm(flats[:, 1], axis=1)
    checks.update(max_speed=float(speed.max()),
                  max_horizontal_acceleration=float(np.hypot(flats[:, 2, 0], flats[:, 2, 1])
                                                    .max()),
                  max_vertical_acceleration=float(np.abs(flats[:, 2, 2]).max()))
    table_fails = np.zeros(0)
    if points:
        phi = np.array([p.state[PredictionState.PHI] for p in points])
        theta = np.array([p.state[PredictionState.THETA] for p in points])
        thrust = np.array([p.input[Input.THRUST] for p in points])
        rates = np.array([[p.input[Input.PHI_DOT], p.input[Input.THETA_DOT]] for p in points])
        checks.update(max_roll=float(np.abs(phi).max()), max_pitch=float(np.abs(theta).max()),
                      strongest_thrust=float(thrust.min()), weakest_thrust=float(thrust.max()),
                      max_roll_rate=float(np.abs(rates[:, 0]).max()),
                      max_pitch_rate=float(np.abs(rates[:, 1]).max()))
        c = constraints
        strongest = c.thrust_min if thrust_cap is None else max(c.thrust_min, thrust_cap)
        bad = ((np.abs(phi) > c.roll_max) | (np.abs(theta) > c.pitch_max)
               | (thrust < strongest) | (thrust > c.thrust_max)
               | (np.abs(rates[:, 0]) > c.roll_rate_max)
               | (np.abs(rates[:, 1]) > c.pitch_rate_max))
        table_fails = times[bad]
    worst = np.minimum(np.minimum(gaps["load"], gaps["cable"]), gaps["quad"])
    failing = np.nonzero(worst < clearance - 1e-6)[0]
    return checks, (int(failing[0]) if len(failing) else None), table_fails


def _route(corridor: list[Box], edges: list[tuple[int, int]], start: np.ndarray,
           goal: np.ndarray, speed: float, order: int = GCS_ORDER
           ) -> tuple[list[int], list[float], float]:
    """GCS over the corridor: the boxes the route visits, the arc length in each [m] and the
    route's time [s] (velocity bounds only; Marcucci et al. 2023)."""
    gcs = GcsTrajectoryOptimization(3)
    sets = [HPolyhedron.MakeBox(lo, hi) for lo, hi in corridor]
    main = gcs.AddRegions(sets, edges, order=order, h_min=1e-3, h_max=60.0, name="free")
    source = gcs.AddRegions([Point(start)], order=0, name="start")
    target = gcs.AddRegions([Point(goal)], order=0, name="goal")
    gcs.AddEdges(source, main)
    gcs.AddEdges(main, target)
    main.AddVelocityBounds(-speed * np.ones(3), speed * np.ones(3))
    gcs.AddTimeCost(1.0)
    gcs.AddPathLengthCost(1.0 / speed)
    options = GraphOfConvexSetsOptions()
    options.convex_relaxation = True
    options.preprocessing = False
    options.max_rounded_paths = 5
    trajectory, result = gcs.SolvePath(source, target, options)
    if not result.is_success():
        raise PlanningError("plan.goal", "no route joins the start to the goal (GCS found "
                            "none); allowed: a goal the vehicle can reach")
    visited, lengths = [], []
    for i in range(trajectory.get_number_of_segments()):
        segment = trajectory.segment(i)
        if segment.end_time() - segment.start_time() < 1e-6:
            continue
        cps = segment.control_points().T
        margins = [float(np.min(np.concatenate([cps - lo, hi - cps]))) for lo, hi in corridor]
        visited.append(int(np.argmax(margins)))
        samples = np.array([segment.value(t).ravel() for t in
                            np.linspace(segment.start_time(), segment.end_time(), 25)])
        lengths.append(float(np.sum(np.linalg.norm(np.diff(samples, axis=0), axis=1))))
    return visited, lengths, trajectory.end_time() - trajectory.start_time()


def _pieces(visited: list[int], lengths: list[float], speed: float,
            acceleration: float) -> tuple[list[int], list[float]]:
    """Split the route's boxes into pieces: each box's time from a bang-coast-bang profile
    over the route's length, cut into pieces of about :data:`PIECE_TIME` (at least
    :data:`MIN_PIECES` in all)."""
    total = max(sum(lengths), 1e-6)
    edges = np.concatenate([[0.0], np.cumsum(lengths)])
    clock = _trapezoid_clock(edges, total, speed, acceleration)
    times = np.maximum(np.diff(clock), 0.05)
    piece_time = min(PIECE_TIME, float(times.sum()) / MIN_PIECES)
    counts = np.maximum(1, np.round(times / piece_time)).astype(int)
    while counts.sum() < MIN_PIECES:
        counts[int(np.argmax(times / counts))] += 1
    boxes = [b for b, c in zip(visited, counts) for _ in range(c)]
    durations = [t / c for t, c in zip(times, counts) for _ in range(c)]
    return boxes, durations


def _fastest(program: BezierProgram, lo: float = 1.0, tolerance: float = 1.02
             ) -> tuple[PiecewiseBezier, float]:
    """The smallest time scale at which the program is feasible (to ``tolerance``): time
    dilation keeps every constraint, so feasibility is monotone in the scale; grow by 1.3
    until feasible, then bisect."""
    hi, best = lo, program.solve(lo)
    while best is None:
        lo, hi = hi, hi * 1.3
        if hi > 200.0:
            raise PlanningError("plan", "no trajectory through the route keeps the speed and "
                                "acceleration bounds; allowed: larger max_speed / "
                                "max_acceleration, or wider passages")
        best = program.solve(hi)
    if hi == lo:
        return best, hi
    while hi / lo > tolerance:
        mid = math.sqrt(lo * hi)
        trial = program.solve(mid)
        if trial is None:
            lo = mid
        else:
            hi, best = mid, trial
    return best, hi


def _shrink(box: Box, load: np.ndarray, obstacles: Sequence[ObstacleParams],
            depth: float) -> Box:
    """``box`` with its face towards the real obstacle nearest ``load`` [m] moved ``depth``
    [m] back, on the axis along which the load is farthest outside that obstacle."""
    nearest = min(obstacles, key=lambda o: float(_distance(load[None], o)[0]))
    o_lo, o_hi = obstacle_box(nearest)
    lo, hi = box[0].copy(), box[1].copy()
    below, above = o_lo - load, load - o_hi
    axis = int(np.argmax(np.maximum(below, above)))
    if below[axis] > above[axis]:
        hi[axis] -= depth
    else:
        lo[axis] += depth
    return lo, hi


def plan_course(start: Sequence[float], obstacles: Sequence[ObstacleParams],
                plan: PlanParams, footprint: Footprint, gravity: float,
                max_vertical_acceleration: float, model: PredictionModel | None = None,
                constraints: ControlConstraints | None = None,
                thrust_cap: float | None = None, start_field: str = "initial.position"
                ) -> Plan:
    """Plan the load from ``start`` to ``plan.goal`` (both at rest) [m] around ``obstacles``.

    ``footprint``'s ``tilt_max`` must be the cable's tilt bound under the acceleration bounds
    (:func:`~slung_drake.control.planning.regions.tilt_bound`); ``model`` (one vehicle: its
    prediction model) maps each sample to the quad's state by flatness for the clearance and
    Table 1 (``constraints``, and the NMPC's ``thrust_cap`` [N], negative) checks; without it
    (a team) the vehicles are placed by the footprint. ``start_field`` names the start in
    errors. Raises :class:`PlanningError` (one line naming the field)."""
    clock = time.perf_counter()
    start, goal = np.asarray(start, dtype=float), np.asarray(plan.goal, dtype=float)
    clearance = plan.clearance
    inflated = [inflate(obstacle_box(o), footprint, clearance) for o in obstacles]
    bounds = course_bounds(start, goal, inflated, footprint, clearance)
    for name, point in ((start_field, start), ("plan.goal", goal)):
        if point[2] > bounds[1][2] + 1e-9:
            raise PlanningError(name, f"z = {point[2]:g} m puts the load within its radius "
                                f"and the clearance of the ground; allowed: z <= "
                                f"{bounds[1][2]:.3f} m (z down)")
        for i, (lo, hi) in enumerate(inflated):
            if np.all(point > lo) and np.all(point < hi):
                raise PlanningError(name, f"{[round(float(v), 3) for v in point]} m is within the "
                                    f"vehicle's reach and the clearance of obstacles[{i}]; "
                                    "allowed: a point the whole vehicle clears from")
    regions = free_boxes(bounds, inflated)
    edges = region_graph(regions)
    starts, goals = box_of(start, regions), box_of(goal, regions)
    chosen = corridor_regions(regions, edges, starts, goals) if starts and goals else None
    if chosen is None:
        raise PlanningError("plan.goal", f"{[float(v) for v in goal]} m cannot be reached "
                            "from the start: the inflated obstacles wall it in; allowed: a "
                            "goal joined to the start by passages the vehicle fits through")
    local = {g: k for k, g in enumerate(chosen)}
    corridor = [regions[i] for i in chosen]
    corridor_edges = [(local[i], local[j]) for i, j in edges if i in local and j in local]
    visited, lengths, gcs_duration = _route(corridor, corridor_edges, start, goal,
                                            plan.max_speed)
    piece_boxes, durations = _pieces(visited, lengths, plan.max_speed, plan.max_acceleration)
    boxes = [corridor[i] for i in piece_boxes]
    resolves, scale_floor, local = 0, 1.0, 0
    program = BezierProgram(boxes, durations, start, goal, plan.max_speed,
                            plan.max_acceleration, max_vertical_acceleration)
    bounds_duration = None
    for _ in range(MAX_RESOLVES + 1):
        trajectory, scale = _fastest(program, scale_floor)
        bounds_duration = bounds_duration or trajectory.duration
        checks, failing, table_fails = _check(trajectory, obstacles, footprint, clearance,
                                              gravity, model, constraints, thrust_cap)
        if failing is None and not table_fails.size:
            break
        resolves += 1
        if failing is not None:  # shrink the offending piece's box, solve again
            t = failing * SAMPLE_STEP
            i = trajectory.piece_at(t)
            depth = clearance - min(v for k, v in checks.items() if k.startswith("min_"))
            shrunk = _shrink(boxes[i], trajectory.derivatives(t, 1)[0],
                             [*obstacles, _GROUND], depth + 0.02)
            boxes = [shrunk if b is boxes[i] else b for b in boxes]
            program = BezierProgram(boxes, durations, start, goal, plan.max_speed,
                                    plan.max_acceleration, max_vertical_acceleration)
        elif local < MAX_LOCAL_RETIMES:  # Table 1 fails: slow down the pieces where it does
            local += 1
            slow = {trajectory.piece_at(float(t)) for t in table_fails}
            durations = [d * LOCAL_RETIME if i in slow else d for i, d in enumerate(durations)]
            program = BezierProgram(boxes, durations, start, goal, plan.max_speed,
                                    plan.max_acceleration, max_vertical_acceleration)
            scale_floor = scale  # stretching pieces only relaxes: feasible at this scale
        else:  # still failing: slow the whole plan down
            scale_floor = scale * RETIME
    else:
        raise PlanningError("plan", f"no plan keeps the clearance and Table 1 after "
                            f"{MAX_RESOLVES} re-solves; allowed: lower max_speed / "
                            "max_acceleration or wider passages")
    return Plan(trajectory=trajectory, piece_boxes=tuple(boxes), regions=tuple(regions),
                corridor=tuple(corridor), obstacles=tuple(obstacles), inflated=tuple(inflated),
                footprint=footprint, params=plan,
                max_vertical_acceleration=max_vertical_acceleration,
                plan_s=time.perf_counter() - clock, gcs_duration=gcs_duration,
                bounds_duration=bounds_duration,
                resolves=resolves, checks=checks)


def vehicle_footprint(load_radius: float, cable_length: float, quad_radius: float,
                      plan: PlanParams, max_vertical_acceleration: float,
                      gravity: float) -> Footprint:
    """One vehicle's footprint: the quad ``cable_length`` [m] above its load, tilted by at
    most the acceleration bounds' :func:`tilt_bound`."""
    return Footprint(load_radius=load_radius, cable_height=cable_length,
                     quad_radius=quad_radius,
                     tilt_max=tilt_bound(plan.max_acceleration, max_vertical_acceleration,
                                         gravity))

