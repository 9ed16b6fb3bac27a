"""Meshcat 3-D scene of the quadrotor and its slung load: what a live frame or a replay draws.

Everything is drawn with Drake's own :class:`pydrake.geometry.Meshcat`.

Frames, units and signs
-----------------------
* The data are in the paper's inertial frame I: x forward/north, y right/east, **z down**
  [m]; altitude is ``-z``; the ground is the plane ``z = 0``.
* Drake's (and so Meshcat's) world frame W is z **up**. The whole scene hangs under one
  Meshcat path, ``/<prefix>``, whose pose is the single fixed transform
  :data:`X_WI` = a rotation by pi about the x axis, ``(x, y, z)_I -> (x, -y, -z)_W``. Every
  object below that path is posed in paper coordinates, so the load (``z_load > z_quad`` in I)
  hangs below the quad on screen and altitude points up.
* Body frame B of the quad: x forward, y right, z down; ``R_IB = Rz(psi) Ry(theta) Rx(phi)``
  from the Euler angles (phi, theta, psi) [rad]. Rotors in the "+" layout at
  ``(d, 0, h), (0, d, h), (-d, 0, h), (0, -d, h)`` (1 front, 2 right, 3 back, 4 left) with
  ``h = VehicleParams.rotor_height`` (negative: rotor plane above the CoG).

What is drawn (paths relative to ``/<prefix>``)
-----------------------------------------------
``ground`` (plane z = 0), ``reference`` (static line strip), ``quad`` (body, two arms, four rotor
discs; rotor 1 in red so the nose is visible), ``cable`` (thin cylinder, quad CoG to load;
while the cable is slack it is hidden and ``slack_cable``, a thin amber line, is shown),
``load`` (sphere), ``prediction/quad`` and ``prediction/load`` (the NMPC's predicted paths),
``obstacles/obstacle_<i>`` (a scenario's ``[[obstacles]]``, translucent boxes and vertical
cylinders: Drake's ``Cylinder`` is along its local z, which is I's vertical) and ``plan``
(a planned path, a static line strip, :func:`add_obstacles`, :func:`add_planned_path`).
The ground is translucent: the simulation has no ground contact, so a vehicle or load that
flies through it stays visible. Rotor speeds are not drawn.

Meshcat animations can only record transforms and properties, not new line geometry, so every
straight piece that moves (the cable and each piece of a predicted path) is a fixed unit-length
object along its local +z, posed per frame by a rigid transform and stretched by the ``scale``
property (:func:`segment_pose`). The same code draws a live frame and a recorded frame.

Where it is used
----------------
* Live: :meth:`SlungLoadVisualizer.draw_frame` draws one instant from arrays, as often as a
  caller likes; :class:`slung_drake.view.live.SlungLoadMeshcatPublisher` (a ``LeafSystem``)
  calls it on a periodic publish event while a diagram simulates.
* Replay: :func:`slung_drake.report.replay.record_replay` calls it once per recorded frame
  inside a Meshcat recording, and ``save_replay_html`` keeps the page.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
from pydrake.geometry import Box, Cylinder, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from slung_drake.params import (
    LoadParams,
    ParameterError,
    SceneStyle,
    VehicleParams,
    checked_array,
)
from slung_drake.params.course import ObstacleParams
from slung_drake.physics.rotor import rotor_positions

__all__ = ["X_WI", "SlungLoadVisualizer", "start_meshcat", "quad_pose", "segment_pose",
           "add_scene_root", "add_quad", "add_unit_piece", "set_piece", "aim_camera",
           "add_obstacles", "add_planned_path"]

#: Pose of the paper's z-down inertial frame I in Drake's z-up world W: rotation by pi about x.
X_WI = RigidTransform(RotationMatrix.MakeXRotation(np.pi))

#: Colours (RGBA in [0, 1]); the browser test looks for the load and rotor colours on screen.
LOAD_RGBA = Rgba(1.0, 0.5, 0.0, 1.0)
ROTOR_RGBA = Rgba(0.1, 0.3, 0.95, 0.85)
FRONT_ROTOR_RGBA = Rgba(0.9, 0.1, 0.1, 0.85)
BODY_RGBA = Rgba(0.2, 0.2, 0.2, 1.0)
CABLE_RGBA = Rgba(0.05, 0.05, 0.05, 1.0)
#: A slack cable: a thin amber line instead of the taut cable's black cylinder.
SLACK_CABLE_RGBA = Rgba(0.95, 0.7, 0.0, 1.0)
GROUND_RGBA = Rgba(0.75, 0.85, 0.7, 0.6)
REFERENCE_RGBA = Rgba(0.0, 0.6, 0.0, 1.0)
PREDICTED_QUAD_RGBA = Rgba(0.6, 0.0, 0.8, 1.0)
PREDICTED_LOAD_RGBA = Rgba(0.9, 0.4, 0.6, 1.0)
#: Obstacles: translucent brick, so that what flies behind or through one stays visible.
OBSTACLE_RGBA = Rgba(0.7, 0.35, 0.2, 0.35)
PLAN_RGBA = Rgba(0.0, 0.45, 0.95, 1.0)

# Length below which a segment is drawn with the length floor, so that its scale matrix stays
# invertible (three.js inverts it for normals) [m].
_MIN_SEGMENT_LENGTH = 1e-6


def start_meshcat(port: int | None = None, announce: bool = True) -> Meshcat:
    """A Drake Meshcat server on ``port``.

    ``None`` takes the first free port from 7000 to 7999, ``0`` an arbitrary free ("ephemeral")
    port (use it in tests so that parallel runs never collide); otherwise 1024..65535.
    ``announce=False`` keeps Drake's "Meshcat listening for connections at ..." log line quiet:
    for a private server that only records a replay page, which nobody is meant to open.
    """
    if port is not None and port != 0 and not 1024 <= port <= 65535:
        raise ParameterError(
            f"start_meshcat.port = {port!r} is invalid; allowed: None, 0 or an integer in "
            "[1024, 65535]")
    if announce:
        return Meshcat(port)
    # Drake's C++ log goes to Python's "drake" logger (pydrake.common); the line is an INFO
    # record, so the logger is raised to WARNING while the server starts, then restored.
    log = logging.getLogger("drake")
    level = log.level
    log.setLevel(max(level, logging.WARNING))
    try:
        return Meshcat(port)
    finally:
        log.setLevel(level)


def quad_pose(position: Sequence[float], euler: Sequence[float]) -> RigidTransform:
    """``X_IB``: the quad body pose in I from its CoG position [m] and (phi, theta, psi) [rad]."""
    phi, theta, psi = (float(a) for a in euler)
    return RigidTransform(RollPitchYaw(phi, theta, psi).ToRotationMatrix(),
                          np.asarray(position, dtype=float))


def segment_pose(start: Sequence[float], end: Sequence[float]) -> tuple[RigidTransform, float]:
    """Pose and length of a straight piece from ``start`` to ``end`` (same frame) [m].

    The pose puts the origin at ``start`` with its +z axis along ``end - start``; an object
    spanning local z in [0, 1], scaled by the returned length along z, then spans the segment.
    A (near) zero-length segment gets the identity rotation and the length floor 1e-6 m.
    """
    start = np.asarray(start, dtype=float)
    delta = np.asarray(end, dtype=float) - start
    length = float(np.linalg.norm(delta))
    if length < _MIN_SEGMENT_LENGTH:
        return RigidTransform(start), _MIN_SEGMENT_LENGTH
    return RigidTransform(RotationMatrix.MakeFromOneVector(delta, 2), start), length


#: Thickness of the ground slab below the plane z = 0 [m].
_GROUND_SLAB = 0.01
#: Where the camera stands relative to the scene's centre, in W (z up): behind (-x in I),
#: right (+y in I, -y in W) and above.
_CAMERA_DIRECTION = np.array([-1.0, -1.3, 0.8]) / np.linalg.norm([-1.0, -1.3, 0.8])


def add_scene_root(meshcat: Meshcat, root: str, style: SceneStyle) -> None:
    """Start the scene under ``root``: anything drawn there before deleted, the paper's frame
    I placed by :data:`X_WI`, the ground a thin slab whose top face is the plane z = 0 (z
    down: the slab is at z > 0)."""
    meshcat.Delete(root)
    meshcat.SetTransform(root, X_WI)
    meshcat.SetObject(f"{root}/ground", Box(style.ground_size, style.ground_size, _GROUND_SLAB),
                      GROUND_RGBA)
    meshcat.SetTransform(f"{root}/ground", RigidTransform([0.0, 0.0, _GROUND_SLAB / 2.0]))


def add_obstacles(meshcat: Meshcat, root: str, obstacles: Sequence[ObstacleParams]) -> None:
    """Draw ``obstacles`` under ``root`` (a scene root, frame I) as translucent static
    geometry, ``{root}/obstacles/obstacle_<i>`` (0-based): a box of edges ``size`` or a
    vertical cylinder of ``radius`` and ``height``, centred on ``center`` [m]. Obstacles drawn
    there before are deleted first."""
    meshcat.Delete(f"{root}/obstacles")
    for i, obstacle in enumerate(obstacles):
        path = f"{root}/obstacles/obstacle_{i}"
        shape = (Box(*obstacle.size) if obstacle.kind == "box"
                 else Cylinder(obstacle.radius, obstacle.height))
        meshcat.SetObject(path, shape, OBSTACLE_RGBA)
        meshcat.SetTransform(path, RigidTransform(np.asarray(obstacle.center, dtype=float)))


def add_planned_path(meshcat: Meshcat, root: str, points: np.ndarray, line_width: float,
                     owner: str = "add_planned_path") -> None:
    """Draw a planned path, ``points`` (P, 3) in I [m], P >= 2, as a static line strip at
    ``{root}/plan`` (``line_width`` pixels); a wrong array raises ParameterError naming
    ``owner``."""
    points = checked_array(owner, "points", points, (None, 3))
    if points.shape[0] < 2:
        raise ParameterError(f"{owner}.points has {points.shape[0]} point(s); allowed: at "
                             "least 2 (P, 3) points in I [m]", "points")
    meshcat.SetLine(f"{root}/plan", points.T.copy(), line_width, PLAN_RGBA)


def add_quad(meshcat: Meshcat, path: str, vehicle: VehicleParams, style: SceneStyle,
             rgba: Rgba) -> None:
    """A quad at ``path`` in its body frame: a cubic body at the CoG, two arms in the rotor
    plane (``rotor_height``, negative: above the CoG, z down), four rotor discs, rotor 1 red."""
    meshcat.SetObject(f"{path}/body", Box(style.body_size, style.body_size, style.body_size),
                      rgba)
    span = 2.0 * vehicle.arm_length
    meshcat.SetObject(f"{path}/arm_x", Box(span, style.arm_width, style.arm_width), rgba)
    meshcat.SetObject(f"{path}/arm_y", Box(style.arm_width, span, style.arm_width), rgba)
    for arm in ("arm_x", "arm_y"):
        meshcat.SetTransform(f"{path}/{arm}", RigidTransform([0.0, 0.0, vehicle.rotor_height]))
    disc = Cylinder(vehicle.rotor_radius, style.rotor_thickness)
    for i, offset in enumerate(rotor_positions(vehicle), start=1):
        meshcat.SetObject(f"{path}/rotor_{i}", disc, FRONT_ROTOR_RGBA if i == 1 else ROTOR_RGBA)
        meshcat.SetTransform(f"{path}/rotor_{i}", RigidTransform(offset))


def add_unit_piece(meshcat: Meshcat, path: str, cylinder: Cylinder | None, rgba: Rgba,
                   line_width: float) -> None:
    """A unit-length straight piece along local +z in [0, 1] at ``path`` (see
    :func:`segment_pose`): ``cylinder``, or with None a line of ``line_width`` pixels."""
    if cylinder is None:
        unit = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 1.0]])  # columns (0,0,0), (0,0,1)
        meshcat.SetLine(f"{path}/geometry", unit, line_width, rgba)
    else:
        meshcat.SetObject(f"{path}/geometry", cylinder, rgba)
        meshcat.SetTransform(f"{path}/geometry", RigidTransform([0.0, 0.0, 0.5]))


def set_piece(meshcat: Meshcat, path: str, start: np.ndarray, end: np.ndarray,
              time: float | None) -> None:
    """Pose the unit piece at ``path`` from ``start`` to ``end`` (in I) [m] at ``time``."""
    pose, length = segment_pose(start, end)
    meshcat.SetTransform(path, pose, time)
    meshcat.SetProperty(path, "scale", [1.0, 1.0, length], time)


def aim_camera(meshcat: Meshcat, points: np.ndarray, distance: float,
               min_extent: float) -> None:
    """Aim the camera at the centre of ``points`` (M, 3) in I [m], from behind, right and
    above, ``distance`` times the points' extent away (the extent at least ``min_extent``
    [m]), in Drake's world frame (z up)."""
    points_w = X_WI.multiply(np.asarray(points, dtype=float).T).T
    centre = 0.5 * (points_w.min(axis=0) + points_w.max(axis=0))
    extent = max(float(np.ptp(points_w, axis=0).max()), min_extent)
    meshcat.SetCameraPose(centre + distance * extent * _CAMERA_DIRECTION, centre)


class SlungLoadVisualizer:
    """Draws the quad, rotors, cable, load, ground, reference and predictions in a Meshcat.

    The static scene is set up on construction; :meth:`draw_frame` then poses the moving parts
    for one instant. Several visualizers can share one Meshcat under different ``prefix`` es
    (``body_rgba`` and ``load_rgba`` then tell them apart).
    """

    def __init__(self, meshcat: Meshcat, vehicle: VehicleParams = VehicleParams(),
                 load: LoadParams = LoadParams(), style: SceneStyle = SceneStyle(),
                 prefix: str = "slung_load", body_rgba: Rgba = BODY_RGBA,
                 load_rgba: Rgba = LOAD_RGBA) -> None:
        if not prefix or "/" in prefix:
            raise ParameterError(
                f"SlungLoadVisualizer.prefix = {prefix!r} is invalid; allowed: a non-empty "
                "name without '/'")
        self.meshcat = meshcat
        self.vehicle = vehicle
        self.load = load
        self.style = style
        self.root = f"/{prefix}"
        self.body_rgba = body_rgba
        self.load_rgba = load_rgba
        self._prediction_pieces = {"quad": 0, "load": 0}
        self._build()

    # Scene set-up -----------------------------------------------------------------------
    def _build(self) -> None:
        mc, st, root = self.meshcat, self.style, self.root
        add_scene_root(mc, root, st)
        add_quad(mc, f"{root}/quad", self.vehicle, st, self.body_rgba)
        add_unit_piece(mc, f"{root}/cable", Cylinder(st.cable_radius, 1.0), CABLE_RGBA,
                       st.line_width)
        add_unit_piece(mc, f"{root}/slack_cable", None, SLACK_CABLE_RGBA, st.line_width)
        mc.SetProperty(f"{root}/slack_cable", "visible", False)
        mc.SetObject(f"{root}/load", Sphere(st.load_radius), self.load_rgba)

    def set_reference_path(self, points: np.ndarray) -> None:
        """Draw the reference path, (P, 3) points in I [m], as a static line strip."""
        points = checked_array("set_reference_path", "points", points, (None, 3))
        self.meshcat.SetLine(f"{self.root}/reference", points.T.copy(), self.style.line_width,
                             REFERENCE_RGBA)

    def set_obstacles(self, obstacles: Sequence[ObstacleParams]) -> None:
        """Draw ``obstacles`` (translucent boxes and cylinders, :func:`add_obstacles`)."""
        add_obstacles(self.meshcat, self.root, obstacles)

    def set_planned_path(self, points: np.ndarray) -> None:
        """Draw a planned path, (P, 3) points in I [m], as a static line strip."""
        add_planned_path(self.meshcat, self.root, points, self.style.line_width,
                         "SlungLoadVisualizer.set_planned_path")

    def set_camera(self, points: np.ndarray) -> None:
        """Aim the camera at the centre of ``points`` (M, 3) in I [m], from behind, right, above.

        "Behind, right" is -x and +y in I (the camera looks forward and to the left).

        The camera stands back ``style.camera_distance`` times the points' extent (at least
        twice the cable length), in Drake's world frame (z up).
        """
        aim_camera(self.meshcat, points, self.style.camera_distance,
                   2.0 * self.load.cable_length)

    # One instant ------------------------------------------------------------------------
    def _draw_prediction(self, which: str, points: np.ndarray | None, rgba: Rgba,
                         time: float | None) -> None:
        """Pose the pieces of one predicted path; pieces are created on first use."""
        if points is None:
            return
        base = f"{self.root}/prediction/{which}"
        points = checked_array("draw_frame", f"predicted_{which}", points, (None, 3))
        pieces = points.shape[0] - 1
        for j in range(self._prediction_pieces[which], pieces):
            add_unit_piece(self.meshcat, f"{base}/piece_{j}", None, rgba, self.style.line_width)
        self._prediction_pieces[which] = max(self._prediction_pieces[which], pieces)
        for j in range(pieces):
            set_piece(self.meshcat, f"{base}/piece_{j}", points[j], points[j + 1], time)
        # Pieces beyond this horizon (a shorter prediction than before) collapse to its end.
        for j in range(pieces, self._prediction_pieces[which]):
            set_piece(self.meshcat, f"{base}/piece_{j}", points[-1], points[-1], time)

    def draw_frame(self, quad_position: Sequence[float], quad_euler: Sequence[float],
                   load_position: Sequence[float], predicted_quad: np.ndarray | None = None,
                   predicted_load: np.ndarray | None = None,
                   time_in_recording: float | None = None, slack: bool = False) -> None:
        """Pose everything that moves for one instant (all in I, z down).

        Args:
            quad_position: quad CoG (3,) [m].
            quad_euler: (phi, theta, psi) (3,) [rad].
            load_position: load (3,) [m].
            predicted_quad, predicted_load: optional predicted paths (N + 1, 3) [m].
            time_in_recording: replay time [s] when Meshcat is recording (ignored otherwise).
            slack: the cable is slack: drawn as a thin amber line, not the black cylinder.
        """
        quad_position = checked_array("draw_frame", "quad_position", quad_position, (3,))
        load_position = checked_array("draw_frame", "load_position", load_position, (3,))
        quad_euler = checked_array("draw_frame", "quad_euler", quad_euler, (3,))
        mc, root = self.meshcat, self.root
        mc.SetTransform(f"{root}/quad", quad_pose(quad_position, quad_euler), time_in_recording)
        mc.SetTransform(f"{root}/load", RigidTransform(load_position), time_in_recording)
        cable, hidden = ("slack_cable", "cable") if slack else ("cable", "slack_cable")
        set_piece(self.meshcat, f"{root}/{cable}", quad_position, load_position, time_in_recording)
        mc.SetProperty(f"{root}/{cable}", "visible", True, time_in_recording)
        mc.SetProperty(f"{root}/{hidden}", "visible", False, time_in_recording)
        self._draw_prediction("quad", predicted_quad, PREDICTED_QUAD_RGBA, time_in_recording)
        self._draw_prediction("load", predicted_load, PREDICTED_LOAD_RGBA, time_in_recording)
