"""Meshcat 3-D scene of a team: N quadrotors, their N cables and the one payload they carry.

The scene is drawn the way :mod:`slung_drake.view.scene` draws one vehicle (its frames, its
quad, its cable pieces, its colours), for N vehicles and a payload with a shape and an
attitude; :class:`TeamMeshcatPublisher` draws it live while a team's diagram simulates.

Frames, units and signs
-----------------------
* The data are in the paper's inertial frame I (x forward, y right, **z down**) [m]; the whole
  scene hangs under ``/<prefix>``, posed by :data:`~slung_drake.view.scene.X_WI` in Meshcat's
  z-up world W, so altitude points up on screen.
* Each vehicle's body frame: :func:`~slung_drake.view.scene.quad_pose` from its CoG and
  (phi, theta, psi) [rad]. The payload's body frame P (origin at its centre of mass, z down,
  level at zero attitude) is posed the same way from its centre and its ZYX roll, pitch, yaw:
  ``X_IP = quad_pose(position, rpy)``, ``R = Rz(yaw) Ry(pitch) Rx(roll)``.
* The payload's shape (:class:`~slung_drake.params.PayloadParams`, ``size`` along P's axes
  [m]): ``"point"`` a sphere of diameter ``size[0]``; ``"bar"`` and ``"box"`` a box of
  ``size`` centred on the origin; ``"triangle"`` an equilateral plate inscribed in ``size``
  (one corner along +x) with its centroid, the plate's centre of mass, at the origin: corners
  :func:`triangle_corners`, thickness ``size[2]``, a triangle-mesh prism.

What is drawn (paths relative to ``/<prefix>``)
-----------------------------------------------
``ground`` (the plane z = 0, translucent), ``reference`` (static line strip),
``vehicle{i}`` (body, two arms, four rotor discs, rotor 1 red; i = 1..N), ``cable{i}`` (a black
cylinder from vehicle i's CoG to attachment i while taut; hidden while slack, when
``slack_cable{i}``, an amber line, is shown) and ``payload``. Moving straight pieces are unit
pieces along local +z, posed by :func:`~slung_drake.view.scene.segment_pose` and stretched by
the ``scale`` property, so that a Meshcat recording can animate them.

Ports of :class:`TeamMeshcatPublisher`: ``payload_state`` (12: position [m], rpy [rad],
velocity [m/s], body rates [rad/s]), ``vehicle{i}_plant_state`` (12 each,
:class:`~slung_drake.layouts.PlantState`), ``slack`` (N, optional: 1 while cable i is slack).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.geometry import Box, Cylinder, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, DiagramBuilder, EventStatus, LeafSystem, System

from slung_drake.layouts import PlantState
from slung_drake.params import (
    ParameterError,
    PayloadParams,
    SceneStyle,
    VehicleParams,
    checked_array,
)
from slung_drake.physics.rotor import rotor_positions
from slung_drake.view.scene import (
    BODY_RGBA,
    CABLE_RGBA,
    FRONT_ROTOR_RGBA,
    GROUND_RGBA,
    LOAD_RGBA,
    REFERENCE_RGBA,
    ROTOR_RGBA,
    SLACK_CABLE_RGBA,
    X_WI,
    quad_pose,
    segment_pose,
)

__all__ = ["TeamVisualizer", "TeamMeshcatPublisher", "add_team_live_view", "triangle_corners",
           "attachment_points"]

#: The payload state's position and roll-pitch-yaw (its first six entries, the logged
#: columns x, y, z, roll, pitch, yaw).
_PAYLOAD_POSITION = slice(0, 3)
_PAYLOAD_RPY = slice(3, 6)
_PAYLOAD_STATE_SIZE = 12
#: The least extent [m] the camera frames, so that a team hovering at one point is in view.
_MIN_CAMERA_EXTENT = 2.0
# Thickness of the ground slab below the plane z = 0 [m] (as the single vehicle's scene).
_GROUND_SLAB = 0.01


def triangle_corners(size: Sequence[float]) -> np.ndarray:
    """The corners (3, 3) in the payload frame P of the ``"triangle"`` plate of ``size`` [m].

    The triangle inscribed in the ``size[0]`` by ``size[1]`` box, one corner along +x and the
    opposite side parallel to y, with its centroid at the origin: ``(2 a / 3, 0, 0)`` and
    ``(-a / 3, +-b / 2, 0)`` for ``(a, b) = size[:2]`` (equilateral when ``a = b sqrt(3) / 2``).
    """
    a, b = float(size[0]), float(size[1])
    return np.array([[2.0 * a / 3.0, 0.0, 0.0], [-a / 3.0, b / 2.0, 0.0],
                     [-a / 3.0, -b / 2.0, 0.0]])


def attachment_points(payload_position: Sequence[float], payload_rpy: Sequence[float],
                      attachments: np.ndarray) -> np.ndarray:
    """The attachments (N, 3) given in P, in I [m]: ``p + R(rpy) a_i`` for each row ``a_i``."""
    return quad_pose(payload_position, payload_rpy).multiply(
        np.asarray(attachments, dtype=float).T).T


def _add_quad(meshcat: Meshcat, path: str, vehicle: VehicleParams, style: SceneStyle,
              rgba: Rgba) -> None:
    """A quad at ``path``, drawn as :class:`~slung_drake.view.scene.SlungLoadVisualizer` draws
    its own: a cubic body at the CoG, two arms in the rotor plane, four rotor discs."""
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


def _add_unit_piece(meshcat: Meshcat, path: str, geometry: Cylinder | None, rgba: Rgba,
                    line_width: float) -> None:
    """A unit piece along local +z in [0, 1] at ``path``: ``geometry`` or, None, a line."""
    if geometry is None:
        unit = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 1.0]])  # columns (0,0,0), (0,0,1)
        meshcat.SetLine(f"{path}/geometry", unit, line_width, rgba)
    else:
        meshcat.SetObject(f"{path}/geometry", geometry, rgba)
        meshcat.SetTransform(f"{path}/geometry", RigidTransform([0.0, 0.0, 0.5]))


def _set_payload_shape(meshcat: Meshcat, path: str, payload: PayloadParams, rgba: Rgba) -> None:
    """The payload's shape at ``path`` in its frame P (module docstring)."""
    if payload.shape == "point":
        meshcat.SetObject(path, Sphere(payload.size[0] / 2.0), rgba)
    elif payload.shape == "triangle":
        half = payload.size[2] / 2.0
        corners = triangle_corners(payload.size)
        vertices = np.vstack([corners - [0.0, 0.0, half], corners + [0.0, 0.0, half]])
        caps = [(0, 1, 2), (3, 5, 4)]
        sides = [face for a, b in ((0, 1), (1, 2), (2, 0))
                 for face in ((a, b, b + 3), (a, b + 3, a + 3))]
        faces = np.asfortranarray(np.array(caps + sides, dtype=np.int32).T)
        meshcat.SetTriangleMesh(path, np.asfortranarray(vertices.T), faces, rgba)
    else:  # "bar", "box"
        meshcat.SetObject(path, Box(*payload.size), rgba)


class TeamVisualizer:
    """Draws N quads, their cables, the payload, the ground and the reference in a Meshcat.

    The static scene is set up on construction; :meth:`draw_frame` then poses the moving parts
    for one instant. Several visualizers can share one Meshcat under different ``prefix`` es
    (``body_rgba`` and ``payload_rgba`` then tell them apart).
    """

    def __init__(self, meshcat: Meshcat, vehicle: VehicleParams, payload: PayloadParams,
                 num_vehicles: int, style: SceneStyle = SceneStyle(), prefix: str = "team",
                 body_rgba: Rgba = BODY_RGBA, payload_rgba: Rgba = LOAD_RGBA) -> None:
        if not prefix or "/" in prefix:
            raise ParameterError(
                f"TeamVisualizer.prefix = {prefix!r} is invalid; allowed: a non-empty name "
                "without '/'")
        if isinstance(num_vehicles, bool) or not isinstance(num_vehicles, int | np.integer) \
                or num_vehicles < 1:
            raise ParameterError(
                f"TeamVisualizer.num_vehicles = {num_vehicles!r} is invalid; allowed: an "
                "integer >= 1")
        self.meshcat = meshcat
        self.vehicle = vehicle
        self.payload = payload
        self.num_vehicles = int(num_vehicles)
        self.style = style
        self.root = f"/{prefix}"
        self._build(body_rgba, payload_rgba)

    def _build(self, body_rgba: Rgba, payload_rgba: Rgba) -> None:
        mc, st, root = self.meshcat, self.style, self.root
        mc.Delete(root)
        mc.SetTransform(root, X_WI)
        # The ground slab's top face is the plane z = 0 (z down: the slab is at z > 0).
        mc.SetObject(f"{root}/ground", Box(st.ground_size, st.ground_size, _GROUND_SLAB),
                     GROUND_RGBA)
        mc.SetTransform(f"{root}/ground", RigidTransform([0.0, 0.0, _GROUND_SLAB / 2.0]))
        for i in range(1, self.num_vehicles + 1):
            _add_quad(mc, f"{root}/vehicle{i}", self.vehicle, st, body_rgba)
            _add_unit_piece(mc, f"{root}/cable{i}", Cylinder(st.cable_radius, 1.0), CABLE_RGBA,
                            st.line_width)
            _add_unit_piece(mc, f"{root}/slack_cable{i}", None, SLACK_CABLE_RGBA, st.line_width)
            mc.SetProperty(f"{root}/slack_cable{i}", "visible", False)
        _set_payload_shape(mc, f"{root}/payload", self.payload, payload_rgba)

    def set_reference_path(self, points: np.ndarray) -> None:
        """Draw the payload's reference path, (P, 3) points in I [m], as a static line strip."""
        points = checked_array("TeamVisualizer.set_reference_path", "points", points, (None, 3))
        self.meshcat.SetLine(f"{self.root}/reference", points.T.copy(), self.style.line_width,
                             REFERENCE_RGBA)

    def set_camera(self, points: np.ndarray) -> None:
        """Aim the camera at the centre of ``points`` (M, 3) in I [m], from behind, right, above.

        As the single vehicle's camera: from -x, +y in I and above, ``style.camera_distance``
        times the points' extent (at least 2 m) away, in Drake's world frame (z up).
        """
        points = checked_array("TeamVisualizer.set_camera", "points", points, (None, 3))
        points_w = X_WI.multiply(points.T).T
        centre = 0.5 * (points_w.min(axis=0) + points_w.max(axis=0))
        extent = max(float(np.ptp(points_w, axis=0).max()), _MIN_CAMERA_EXTENT)
        direction = np.array([-1.0, -1.3, 0.8]) / np.linalg.norm([-1.0, -1.3, 0.8])
        self.meshcat.SetCameraPose(centre + self.style.camera_distance * extent * direction,
                                   centre)

    def _set_piece(self, path: str, start: np.ndarray, end: np.ndarray,
                   time: float | None) -> None:
        pose, length = segment_pose(start, end)
        self.meshcat.SetTransform(path, pose, time)
        self.meshcat.SetProperty(path, "scale", [1.0, 1.0, length], time)

    def draw_frame(self, payload_position: Sequence[float], payload_rpy: Sequence[float],
                   vehicle_positions: np.ndarray, vehicle_eulers: np.ndarray,
                   attachment_positions: np.ndarray, slack: Sequence[float],
                   time_in_recording: float | None = None) -> None:
        """Pose everything that moves for one instant (all in I, z down).

        Args:
            payload_position: the payload's centre (3,) [m].
            payload_rpy: its roll, pitch, yaw (3,) [rad].
            vehicle_positions: each vehicle's CoG (N, 3) [m].
            vehicle_eulers: each vehicle's (phi, theta, psi) (N, 3) [rad].
            attachment_positions: each cable's end on the payload (N, 3) [m] in I.
            slack: (N,) above 0.5 where a cable is slack (drawn as an amber line).
            time_in_recording: replay time [s] when Meshcat is recording (ignored otherwise).
        """
        owner, n = "TeamVisualizer.draw_frame", self.num_vehicles
        position = checked_array(owner, "payload_position", payload_position, (3,))
        rpy = checked_array(owner, "payload_rpy", payload_rpy, (3,))
        vehicles = checked_array(owner, "vehicle_positions", vehicle_positions, (n, 3))
        eulers = checked_array(owner, "vehicle_eulers", vehicle_eulers, (n, 3))
        ends = checked_array(owner, "attachment_positions", attachment_positions, (n, 3))
        slack = checked_array(owner, "slack", slack, (n,))
        mc, root, time = self.meshcat, self.root, time_in_recording
        mc.SetTransform(f"{root}/payload", quad_pose(position, rpy), time)
        for i in range(n):
            mc.SetTransform(f"{root}/vehicle{i + 1}", quad_pose(vehicles[i], eulers[i]), time)
            shown, hidden = ((f"slack_cable{i + 1}", f"cable{i + 1}") if slack[i] > 0.5
                             else (f"cable{i + 1}", f"slack_cable{i + 1}"))
            self._set_piece(f"{root}/{shown}", vehicles[i], ends[i], time)
            mc.SetProperty(f"{root}/{shown}", "visible", True, time)
            mc.SetProperty(f"{root}/{hidden}", "visible", False, time)


class TeamMeshcatPublisher(LeafSystem):
    """Live view of a team: draws one frame of a :class:`TeamVisualizer` on each publish.

    .. pydrake_system::

        name: TeamMeshcatPublisher
        input_ports:
        - payload_state
        - vehicle1_plant_state
        - vehicle2_plant_state
        - slack

    (Shown for a team of two: one ``vehicle{i}_plant_state`` per vehicle, i = 1..N.)

    Input ports (all in I, z down): ``payload_state`` (12: position [m], rpy [rad], velocity,
    body rates), ``vehicle{i}_plant_state`` (12, :class:`~slung_drake.layouts.PlantState`),
    ``slack`` (N, optional: 1 while cable i is slack; unconnected, every cable is drawn taut).
    No outputs, no state. ``attachments`` (N, 3) [m] are the cables' ends in the payload frame;
    each frame draws them at ``p + R(rpy) a_i``. Each publish reports the simulation time to
    Meshcat and passes it as ``time_in_recording`` (ignored unless Meshcat is recording).
    """

    def __init__(self, visualizer: TeamVisualizer, attachments: np.ndarray,
                 publish_period: float = 1.0 / 30.0) -> None:
        super().__init__()
        if not (np.isfinite(publish_period) and publish_period > 0.0):
            raise ParameterError(
                f"TeamMeshcatPublisher.publish_period = {publish_period!r} is invalid; "
                "allowed: a finite number in (0, inf) [s]")
        count = visualizer.num_vehicles
        self._visualizer = visualizer
        self._attachments = checked_array("TeamMeshcatPublisher", "attachments", attachments,
                                          (count, 3))
        self._payload = self.DeclareVectorInputPort("payload_state", _PAYLOAD_STATE_SIZE)
        self._vehicles = [self.DeclareVectorInputPort(f"vehicle{i}_{PlantState.PORT}",
                                                      PlantState.SIZE)
                          for i in range(1, count + 1)]
        self._slack = self.DeclareVectorInputPort("slack", count)
        self.DeclarePeriodicPublishEvent(publish_period, 0.0, self._publish)
        self.DeclareForcedPublishEvent(self._publish)

    def _publish(self, context: Context) -> EventStatus:
        time = context.get_time()
        payload = self._payload.Eval(context)
        position, rpy = payload[_PAYLOAD_POSITION], payload[_PAYLOAD_RPY]
        states = np.array([port.Eval(context) for port in self._vehicles])
        slack = (self._slack.Eval(context) if self._slack.HasValue(context)
                 else np.zeros(len(self._vehicles)))
        self._visualizer.meshcat.SetSimulationTime(time)
        self._visualizer.draw_frame(
            position, rpy, states[:, PlantState.POSITION], states[:, PlantState.EULER],
            attachment_points(position, rpy, self._attachments), slack, time_in_recording=time)
        return EventStatus.Succeeded()


def add_team_live_view(builder: DiagramBuilder, meshcat: Meshcat, vehicle: VehicleParams,
                       payload: PayloadParams, attachments: np.ndarray,
                       reference_path: np.ndarray, payload_block: System,
                       plants: Sequence[System]) -> TeamMeshcatPublisher:
    """Wire a live Meshcat view of a team into ``builder``; returns the publisher.

    Adds a :class:`TeamMeshcatPublisher` (subsystem ``"meshcat"``, 30 Hz) fed by
    ``payload_block``'s ``"payload_state"`` and ``"slack"`` and each of ``plants``' (the N
    ``QuadrotorPlant`` s, vehicle 1 first) ``"plant_state"``. ``attachments`` (N, 3) [m] in
    the payload frame; ``reference_path`` (P, 3) [m] in I, the payload's reference sampled
    by the caller, is drawn when it moves, and the camera is aimed at it.
    """
    visualizer = TeamVisualizer(meshcat, vehicle, payload, len(plants))
    path = checked_array("add_team_live_view", "reference_path", reference_path, (None, 3))
    if path.shape[0] > 1 and np.ptp(path, axis=0).max() > 1e-9:
        visualizer.set_reference_path(path)
    visualizer.set_camera(path)
    publisher = builder.AddSystem(TeamMeshcatPublisher(visualizer, attachments))
    publisher.set_name("meshcat")
    builder.Connect(payload_block.GetOutputPort("payload_state"),
                    publisher.GetInputPort("payload_state"))
    builder.Connect(payload_block.GetOutputPort("slack"), publisher.GetInputPort("slack"))
    for i, plant in enumerate(plants, start=1):
        builder.Connect(plant.GetOutputPort(PlantState.PORT),
                        publisher.GetInputPort(f"vehicle{i}_{PlantState.PORT}"))
    return publisher
