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
``slack_cable{i}``, an amber line, is shown), ``payload``, and, when asked, ``obstacles`` and
``plan`` (as :mod:`slung_drake.view.scene`'s). Moving straight pieces are unit
pieces along local +z, posed by :func:`~slung_drake.view.scene.segment_pose` and stretched by
the ``scale`` property, so that a Meshcat recording can animate them.

Ports of :class:`TeamMeshcatPublisher`: ``payload_state`` (12,
:class:`~slung_drake.layouts.PayloadState`: position [m], rpy [rad], velocity [m/s], angular
velocity in P [rad/s]), ``vehicle{i}_plant_state`` (12 each,
:class:`~slung_drake.layouts.PlantState`), ``slack`` (N, optional: 1 while cable i is slack).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.geometry import Box, Cylinder, Meshcat, Rgba, Sphere
from pydrake.systems.framework import Context, DiagramBuilder, EventStatus, LeafSystem, System

from slung_drake.layouts import PayloadState, PlantState
from slung_drake.params import (
    ParameterError,
    PayloadParams,
    SceneStyle,
    VehicleParams,
    checked_array,
)
from slung_drake.params.course import ObstacleParams
from slung_drake.physics.team import attachment_kinematics
from slung_drake.view.scene import (
    BODY_RGBA,
    CABLE_RGBA,
    LOAD_RGBA,
    REFERENCE_RGBA,
    SLACK_CABLE_RGBA,
    add_obstacles,
    add_planned_path,
    add_quad,
    add_scene_root,
    add_unit_piece,
    aim_camera,
    quad_pose,
    set_piece,
)

__all__ = ["TeamVisualizer", "TeamMeshcatPublisher", "add_team_live_view", "triangle_corners"]

#: The least extent [m] the camera frames, so that a team hovering at one point is in view.
_MIN_CAMERA_EXTENT = 2.0


def triangle_corners(size: Sequence[float]) -> np.ndarray:
    """The corners (3, 3) in the payload frame P of the ``"triangle"`` plate of ``size`` [m].

    The triangle inscribed in the ``size[0]`` by ``size[1]`` box, one corner along +x and the
    opposite side parallel to y, with its centroid at the origin: ``(2 a / 3, 0, 0)`` and
    ``(-a / 3, +-b / 2, 0)`` for ``(a, b) = size[:2]`` (equilateral when ``a = b sqrt(3) / 2``).
    """
    a, b = float(size[0]), float(size[1])
    return np.array([[2.0 * a / 3.0, 0.0, 0.0], [-a / 3.0, b / 2.0, 0.0],
                     [-a / 3.0, -b / 2.0, 0.0]])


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
        counted = isinstance(num_vehicles, int | np.integer) and not isinstance(num_vehicles, bool)
        if not counted or num_vehicles < 1:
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
        add_scene_root(mc, root, st)
        for i in range(1, self.num_vehicles + 1):
            add_quad(mc, f"{root}/vehicle{i}", self.vehicle, st, body_rgba)
            add_unit_piece(mc, f"{root}/cable{i}", Cylinder(st.cable_radius, 1.0), CABLE_RGBA,
                           st.line_width)
            add_unit_piece(mc, f"{root}/slack_cable{i}", None, SLACK_CABLE_RGBA, st.line_width)
            mc.SetProperty(f"{root}/slack_cable{i}", "visible", False)
        _set_payload_shape(mc, f"{root}/payload", self.payload, payload_rgba)

    def set_reference_path(self, points: np.ndarray) -> None:
        """Draw the payload's reference path, (P, 3) points in I [m], as a static line strip."""
        points = checked_array("TeamVisualizer.set_reference_path", "points", points, (None, 3))
        self.meshcat.SetLine(f"{self.root}/reference", points.T.copy(), self.style.line_width,
                             REFERENCE_RGBA)

    def set_obstacles(self, obstacles: Sequence[ObstacleParams]) -> None:
        """Draw ``obstacles`` (translucent boxes and cylinders,
        :func:`~slung_drake.view.scene.add_obstacles`)."""
        add_obstacles(self.meshcat, self.root, obstacles)

    def set_planned_path(self, points: np.ndarray) -> None:
        """Draw the payload's planned path, (P, 3) points in I [m], as a static line strip."""
        add_planned_path(self.meshcat, self.root, points, self.style.line_width,
                         "TeamVisualizer.set_planned_path")

    def set_camera(self, points: np.ndarray) -> None:
        """Aim the camera at the centre of ``points`` (M, 3) in I [m], from behind, right, above.

        As the single vehicle's camera: from -x, +y in I and above, ``style.camera_distance``
        times the points' extent (at least 2 m) away, in Drake's world frame (z up).
        """
        points = checked_array("TeamVisualizer.set_camera", "points", points, (None, 3))
        aim_camera(self.meshcat, points, self.style.camera_distance, _MIN_CAMERA_EXTENT)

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
            set_piece(mc, f"{root}/{shown}", vehicles[i], ends[i], time)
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

    Input ports (all in I, z down): ``payload_state`` (12,
    :class:`~slung_drake.layouts.PayloadState`), ``vehicle{i}_plant_state`` (12,
    :class:`~slung_drake.layouts.PlantState`), ``slack`` (N, optional: 1 while cable i is
    slack; unconnected, every cable is drawn taut). No outputs, no state. ``attachments``
    (N, 3) [m] are the cables' ends in the payload frame; each frame draws them where the
    physics has them (:func:`~slung_drake.physics.team.attachment_kinematics`:
    ``p + R(rpy) a_i``, a point payload's all at its centre). Each publish reports the
    simulation time to Meshcat and passes it as ``time_in_recording`` (ignored unless Meshcat
    is recording).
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
        self._payload = self.DeclareVectorInputPort(PayloadState.PORT, PayloadState.SIZE)
        self._vehicles = [self.DeclareVectorInputPort(f"vehicle{i}_{PlantState.PORT}",
                                                      PlantState.SIZE)
                          for i in range(1, count + 1)]
        self._slack = self.DeclareVectorInputPort("slack", count)
        self.DeclarePeriodicPublishEvent(publish_period, 0.0, self._publish)
        self.DeclareForcedPublishEvent(self._publish)

    def _publish(self, context: Context) -> EventStatus:
        time = context.get_time()
        payload = np.array(self._payload.Eval(context))
        ends = attachment_kinematics(payload, self._visualizer.payload.rigid, self._attachments)[0]
        states = np.array([port.Eval(context) for port in self._vehicles])
        slack = (self._slack.Eval(context) if self._slack.HasValue(context)
                 else np.zeros(len(self._vehicles)))
        self._visualizer.meshcat.SetSimulationTime(time)
        self._visualizer.draw_frame(
            payload[PayloadState.POSITION], payload[PayloadState.EULER],
            states[:, PlantState.POSITION], states[:, PlantState.EULER], ends, slack,
            time_in_recording=time)
        return EventStatus.Succeeded()


def add_team_live_view(builder: DiagramBuilder, meshcat: Meshcat, vehicle: VehicleParams,
                       payload: PayloadParams, attachments: np.ndarray,
                       reference_path: np.ndarray, payload_block: System,
                       plants: Sequence[System],
                       obstacles: Sequence[ObstacleParams] = ()) -> TeamMeshcatPublisher:
    """Wire a live Meshcat view of a team into ``builder``; returns the publisher.

    Adds a :class:`TeamMeshcatPublisher` (subsystem ``"meshcat"``, 30 Hz) fed by
    ``payload_block``'s ``"payload_state"`` and ``"slack"`` and each of ``plants``' (the N
    ``QuadrotorPlant`` s, vehicle 1 first) ``"plant_state"``. ``attachments`` (N, 3) [m] in
    the payload frame; ``reference_path`` (P, 3) [m] in I, the payload's reference sampled
    by the caller, is drawn when it moves, and the camera is aimed at it; ``obstacles``
    are drawn too.
    """
    visualizer = TeamVisualizer(meshcat, vehicle, payload, len(plants))
    path = checked_array("add_team_live_view", "reference_path", reference_path, (None, 3))
    if path.shape[0] > 1 and np.ptp(path, axis=0).max() > 1e-9:
        visualizer.set_reference_path(path)
    visualizer.set_obstacles(obstacles)
    visualizer.set_camera(path)
    publisher = builder.AddSystem(TeamMeshcatPublisher(visualizer, attachments))
    publisher.set_name("meshcat")
    builder.Connect(payload_block.GetOutputPort(PayloadState.PORT),
                    publisher.GetInputPort(PayloadState.PORT))
    builder.Connect(payload_block.GetOutputPort("slack"), publisher.GetInputPort("slack"))
    for i, plant in enumerate(plants, start=1):
        builder.Connect(plant.GetOutputPort(PlantState.PORT),
                        publisher.GetInputPort(f"vehicle{i}_{PlantState.PORT}"))
    return publisher
