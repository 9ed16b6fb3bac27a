"""Replays of recorded team flights: Meshcat animations of N vehicles and their payload.

:func:`record_team_replay` animates one :class:`~slung_drake.simulation.team_record.TeamRecord`
or several overlaid (one per controller, each in its plot colour) at the same replay times,
as :func:`slung_drake.report.replay.record_replay` does for one vehicle; the page is written
by :func:`slung_drake.report.replay.save_replay_html`. The scene, its frames (the paper's z-down
frame I placed in Meshcat's z-up world) and colours are
:mod:`slung_drake.view.team_scene`'s.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from pydrake.geometry import Meshcat

from slung_drake.params import SceneStyle, VehicleParams
from slung_drake.params.course import ObstacleParams
from slung_drake.report.replay import (
    checked_reference_path,
    coloured,
    draw_course,
    frame_sample_indices,
    record_frames,
)
from slung_drake.simulation.team_record import TeamRecord
from slung_drake.view.team_scene import TeamVisualizer

__all__ = ["record_team_replay"]


def record_team_replay(meshcat: Meshcat, flights: TeamRecord | Mapping[str, TeamRecord],
                       vehicle: VehicleParams = VehicleParams(), fps: float = 30.0,
                       prefix: str = "team", reference_path: np.ndarray | None = None,
                       style: SceneStyle = SceneStyle(),
                       obstacles: Sequence[ObstacleParams] = (),
                       planned_path: np.ndarray | None = None) -> int:
    """Record one team flight, or several overlaid, as a Meshcat animation; returns the
    frame count (the longest flight's).

    ``flights`` is one record (drawn under ``/<prefix>`` in the scene's colours) or a mapping
    ``name -> TeamRecord`` (each under ``/<name>``, vehicles and payload in that controller's
    plot colour, :func:`~slung_drake.report.plots.controller_colours`; a flight that ends first
    holds its last frame). The reference path drawn with each flight is ``reference_path``
    (P, 3) [m] in I, P >= 2, or, None, that flight's own payload reference ``(x, y, z)`` when
    it moves. ``obstacles`` and the payload's ``planned_path`` (P, 3) [m] in I are drawn once,
    with the first flight (:func:`~slung_drake.report.replay.draw_course`). Frame k shows
    each flight's latest sample at or before ``t[0] + k / fps``
    (:func:`~slung_drake.report.replay.frame_sample_indices`); replay time starts at 0. Any
    previous recording in ``meshcat`` is deleted; the camera is aimed at everything drawn and
    the recording is published, ready for ``save_replay_html``.
    """
    reference_path = checked_reference_path("record_team_replay", reference_path)
    drawn = []
    scene_points = []
    for name, (flight, body_rgba, payload_rgba) in coloured(
            flights, TeamRecord, prefix, "record_team_replay.flights").items():
        indices = frame_sample_indices(flight.t, fps)  # validates fps before drawing anything
        visualizer = TeamVisualizer(meshcat, vehicle, flight.payload, flight.num_vehicles, style,
                                    name, body_rgba, payload_rgba)
        path = flight.reference[:, :3] if reference_path is None else reference_path
        if np.ptp(path, axis=0).max() > 1e-9:
            visualizer.set_reference_path(path)
        scene_points += [path, flight.payload_position, flight.vehicle_position.reshape(-1, 3)]
        drawn.append((visualizer, flight, indices))
    draw_course(drawn[0][0], obstacles, planned_path, scene_points)
    drawn[0][0].set_camera(np.vstack(scene_points))

    def draw(visualizer: TeamVisualizer, flight: TeamRecord, k: int, at: float) -> None:
        visualizer.draw_frame(
            flight.payload_position[k], flight.payload_rpy[k], flight.vehicle_position[k],
            flight.vehicle_euler[k], flight.attachment_position[k], flight.slack[k],
            time_in_recording=at)

    return record_frames(meshcat, fps, drawn, draw)
