"""Self-contained replays of recorded flights: Meshcat animations saved as one HTML page.

:func:`record_replay` animates recorded flights
(:class:`~slung_drake.simulation.record.FlightRecord`,
the record of each flight) with ``StartRecording`` / ``SetTransform`` / ``SetProperty`` per
frame / ``StopRecording`` / ``PublishRecording`` (one flight, or several overlaid at the same
replay times, e.g. NMPC and LQR, each in its controller's plot colour), and
:func:`save_replay_html` writes ``Meshcat.StaticHtml()``, a page that needs no server. The scene
and its frames and colours are :mod:`slung_drake.view.scene`'s.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.colors import to_rgba
from pydrake.geometry import Meshcat, Rgba

from slung_drake.params import LoadParams, ParameterError, SceneStyle, VehicleParams, checked_array
from slung_drake.params.course import ObstacleParams
from slung_drake.report.plots import controller_colours
from slung_drake.simulation.record import FlightRecord
from slung_drake.view.scene import BODY_RGBA, LOAD_RGBA, SlungLoadVisualizer

__all__ = ["frame_sample_indices", "record_replay", "save_replay_html", "coloured",
           "checked_reference_path", "draw_course", "record_frames"]


def frame_sample_indices(t: np.ndarray, fps: float) -> np.ndarray:
    """Sample shown in each replay frame: the latest sample at or before ``t[0] + k / fps``.

    Frames k = 0 .. floor((t[-1] - t[0]) fps) (zero-order hold: no interpolation, so predicted
    trajectories stay those the controller really computed). Returns (F,) integer indices.
    """
    if not (np.isfinite(fps) and 0.0 < fps <= 1000.0):
        raise ParameterError(f"fps = {fps!r} is invalid; allowed: a finite number in (0, 1000]")
    t = np.asarray(t, dtype=float)
    count = int(np.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    frame_times = t[0] + np.arange(count) / fps
    return np.searchsorted(t, frame_times + 1e-12, side="right") - 1


def checked_reference_path(caller: str, path: np.ndarray | None) -> np.ndarray | None:
    """``path`` (P, 3) [m], P >= 2, checked (a :class:`ParameterError` naming ``caller``)."""
    if path is None:
        return None
    path = checked_array(caller, "reference_path", path, (None, 3))
    if path.shape[0] < 2:
        raise ParameterError(f"{caller}.reference_path has {path.shape[0]} point(s); "
                             "allowed: at least 2")
    return path


def draw_course(visualizer: Any, obstacles: Sequence[ObstacleParams],
                planned_path: np.ndarray | None, scene_points: list[np.ndarray]) -> None:
    """Draw ``obstacles`` and ``planned_path`` (P, 3) [m] with ``visualizer`` (a
    ``SlungLoadVisualizer`` or a ``TeamVisualizer``) and add the path to ``scene_points`` (the
    camera frames it; obstacles may stand far away and are not framed)."""
    visualizer.set_obstacles(obstacles)
    if planned_path is not None:
        visualizer.set_planned_path(planned_path)
        scene_points.append(np.asarray(planned_path, dtype=float))


def coloured(flights: Any | Mapping[str, Any], single: type, prefix: str, argument: str
             ) -> dict[str, tuple[Any, Rgba, Rgba]]:
    """``name -> (record, body colour, load colour)``: one ``single`` record under
    ``prefix`` in the scene's colours, or each of a mapping in its controller's plot colour
    (:func:`~slung_drake.report.plots.controller_colours`); ``argument`` names the flights in
    the error for an empty mapping."""
    if isinstance(flights, single):
        return {prefix: (flights, BODY_RGBA, LOAD_RGBA)}
    if not flights:
        raise ParameterError(f"{argument} is an empty mapping; allowed: one "
                             f"{single.__name__} or a non-empty mapping name -> "
                             f"{single.__name__}")
    accents = {name: Rgba(*to_rgba(hex_colour))
               for name, hex_colour in controller_colours(list(flights)).items()}
    return {name: (flight, accents[name], accents[name]) for name, flight in flights.items()}


def record_frames(meshcat: Meshcat, fps: float,
                  drawn: Sequence[tuple[Any, Any, np.ndarray]],
                  draw: Callable[[Any, Any, int, float], None]) -> int:
    """One Meshcat recording of every ``(visualizer, flight, sample indices)`` in ``drawn``:
    frame j of a flight is ``draw(visualizer, flight, indices[j], j / fps)``. Any previous
    recording is deleted; the new one is published. Returns the most frames of a flight."""
    meshcat.DeleteRecording()
    meshcat.StartRecording(fps, True)
    for visualizer, flight, indices in drawn:
        for frame, k in enumerate(indices):
            draw(visualizer, flight, int(k), frame / fps)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    return max(int(indices.size) for _, _, indices in drawn)


def record_replay(meshcat: Meshcat,
                  trajectory: FlightRecord | Mapping[str, FlightRecord],
                  vehicle: VehicleParams = VehicleParams(), load: LoadParams = LoadParams(),
                  fps: float = 30.0, style: SceneStyle = SceneStyle(),
                  prefix: str = "slung_load", reference_path: np.ndarray | None = None,
                  obstacles: Sequence[ObstacleParams] = (),
                  planned_path: np.ndarray | None = None) -> int:
    """Record one flight, or several overlaid, as a Meshcat animation; returns the frame count.

    ``trajectory`` is one :class:`~slung_drake.simulation.record.FlightRecord` (drawn under
    ``/<prefix>``)
    or a mapping ``name -> FlightRecord`` (each drawn under ``/<name>``, at the same replay
    times, with body and load in that controller's plot colour,
    :func:`slung_drake.report.plots.controller_colours`; a flight that ends first holds its last
    frame). Every record needs ``quad_euler``; its ``predicted_quad`` / ``predicted_load``, when
    present, are drawn too. ``reference_path`` (P, 3) [m] in I, P >= 2, is drawn as a static
    line with each flight. ``obstacles`` (translucent) and ``planned_path`` (P, 3) [m] in I
    (a static line) are drawn once, with the first flight (under its path; they stay when
    another flight is hidden in Meshcat's controls, not when the first is). Any previous
    recording in ``meshcat`` is deleted. Frame k shows each
    flight's latest sample at or before ``t[0] + k / fps`` (:func:`frame_sample_indices`);
    replay time starts at 0. The camera is aimed at everything drawn, and the recording is
    published so that :func:`save_replay_html` (or a connected browser) can play it.
    """
    reference_path = checked_reference_path("record_replay", reference_path)
    flights = coloured(trajectory, FlightRecord, prefix, "record_replay.trajectory")
    missing = [name for name, (flight, _, _) in flights.items() if flight.quad_euler is None]
    if missing:
        raise ParameterError(f"record_replay: flights {missing} have no quad_euler; allowed: "
                             "records with (K, 3) Euler angles")
    drawn = []
    scene_points = []
    for name, (flight, body_rgba, load_rgba) in flights.items():
        indices = frame_sample_indices(flight.t, fps)  # validates fps before drawing anything
        visualizer = SlungLoadVisualizer(meshcat, vehicle, load, style, name, body_rgba,
                                         load_rgba)
        if reference_path is not None:
            visualizer.set_reference_path(reference_path)
            scene_points.append(reference_path)
        scene_points += [flight.quad_position, flight.load_position]
        drawn.append((visualizer, flight, indices))
    draw_course(drawn[0][0], obstacles, planned_path, scene_points)
    drawn[0][0].set_camera(np.vstack(scene_points))

    def draw(visualizer: SlungLoadVisualizer, flight: FlightRecord, k: int, at: float) -> None:
        visualizer.draw_frame(
            flight.quad_position[k], flight.quad_euler[k], flight.load_position[k],
            None if flight.predicted_quad is None else flight.predicted_quad[k],
            None if flight.predicted_load is None else flight.predicted_load[k],
            time_in_recording=at, slack=flight.slack is not None and bool(flight.slack[k]))

    return record_frames(meshcat, fps, drawn, draw)


def save_replay_html(meshcat: Meshcat, path: str | Path) -> Path:
    """Write ``meshcat.StaticHtml()`` (a self-contained page, about 2 MB) to ``path``."""
    path = Path(path)
    path.write_text(meshcat.StaticHtml(), encoding="utf-8")
    return path
