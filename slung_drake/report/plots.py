"""Paper-style result figures (figures 6-10) as PNG files, controllers overlaid.

Every figure takes ``runs``, a mapping ``controller name ->``
:class:`~slung_drake.simulation.record.FlightRecord` (or a mapping of its field names to arrays),
and draws all controllers on the same axes with one fixed colour per controller (its registry
colour, :mod:`slung_drake.controllers`; see :func:`controller_colours`). Each ``*_figure`` function
returns the :class:`matplotlib.figure.Figure` (Agg canvas: no pyplot state or GUI backend is
touched); its ``plot_*`` counterpart writes it as a PNG of a fixed pixel size.

Frames, units and signs
-----------------------
* Inputs are in the paper's inertial frame I: x north/forward, y east/right, **z down** [m].
  Plots show **altitude = -z** (up is up) and the load offset ``(r, s) = (x_load - x_quad,
  y_load - y_quad)`` [m].
* Plan views are seen from above with north up and east to the right: the horizontal axis is
  y (east), the vertical axis x (north). 3-D views use the right-handed axes
  (east y, north x, altitude -z), so they are not mirror images either.
* Commands: roll and pitch rates [rad/s], collective thrust T [N] (negative = upward). When
  :class:`~slung_drake.params.ControlConstraints` are given, their bounds are drawn dashed.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from slung_drake import controllers as registry
from slung_drake.params import ControlConstraints, ParameterError, checked_array
from slung_drake.simulation.record import FlightRecord

__all__ = [
    "DPI",
    "controller_colours",
    "plot_time_histories",
    "plot_wind_and_drag",
    "plot_waypoint_circuit",
    "plot_load_circle",
    "plot_identification",
    "plot_clearance",
    "clearance_figure",
    "identification_figure",
    "time_histories_figure",
    "wind_and_drag_figure",
    "waypoint_circuit_figure",
    "load_circle_figure",
]

#: Resolution of every PNG [dots per inch]; a figure of (w, h) inches is (100 w, 100 h) pixels.
DPI = 100
_REFERENCE_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.2}
_LIMIT_STYLE = {"color": "0.35", "linestyle": ":", "linewidth": 1.2}
_LOAD_LINESTYLE = "-."


def controller_colours(names: list[str] | tuple[str, ...]) -> dict[str, str]:
    """One colour per controller: its registry colour (any case; a palette colour picked by
    its name if unregistered), or, where two would share one, the first palette colour not
    yet taken. The same names in the same order always get the same colours, in every figure.
    """
    colours: dict[str, str] = {}
    for name in names:
        wanted = registry.colour(name)
        if wanted in colours.values():
            wanted = next((c for c in registry.PALETTE if c not in colours.values()), "#7f7f7f")
        colours[name] = wanted
    return colours


def _runs(runs: Mapping[str, FlightRecord | Mapping[str, Any]]) -> dict[str, FlightRecord]:
    """Validate ``runs`` and convert plain mappings to :class:`FlightRecord`."""
    if not isinstance(runs, Mapping) or len(runs) == 0:
        raise ParameterError("runs is invalid; allowed: a non-empty mapping name -> FlightRecord")
    allowed = [f.name for f in fields(FlightRecord)]
    out: dict[str, FlightRecord] = {}
    for name, run in runs.items():
        if isinstance(run, FlightRecord):
            out[name] = run
            continue
        if not isinstance(run, Mapping) or not set(run) <= set(allowed):
            given = sorted(run) if isinstance(run, Mapping) else type(run).__name__
            raise ParameterError(f"runs[{name!r}] = {given} is invalid; allowed: a FlightRecord "
                                 f"or a mapping with keys among {allowed}")
        out[name] = FlightRecord(**run)
    return out


def _require(runs: dict[str, FlightRecord], field: str, what: str) -> None:
    missing = [name for name, run in runs.items() if getattr(run, field) is None]
    if missing:
        raise ParameterError(f"{what}: runs {missing} have no {field}; allowed: (K, 3) arrays")


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    fig.savefig(path, format="png", dpi=DPI)
    return path


def _decorate(ax: Axes, xlabel: str, ylabel: str, title: str) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.4)


def _time_panel(ax: Axes, runs: dict[str, FlightRecord], colours: dict[str, str],
                value: Callable[[FlightRecord], np.ndarray | None], ylabel: str, title: str,
                reference: FlightRecord | None = None, linestyle: str = "-") -> None:
    """One quantity vs time for every run that has it (and the reference), labelled by name."""
    drawn = False
    for index, (name, run) in enumerate(runs.items()):
        data = value(run)
        if data is not None:
            ax.plot(run.t, data, color=colours[name], linestyle=linestyle, label=name,
                    linewidth=_line_width(index))
            drawn = True
    if reference is not None:
        ax.plot(reference.t, value(reference), label="reference", **_REFERENCE_STYLE)
    _decorate(ax, "time [s]", ylabel, title)
    if not drawn:
        ax.text(0.5, 0.5, "not recorded", transform=ax.transAxes, ha="center", va="center",
                color="0.4")


def _line_width(index: int) -> float:
    """Earlier controllers are drawn wider, so identical curves (a shared wind) stay visible."""
    return max(2.6 - 0.8 * index, 1.0)


def _limits(ax: Axes, low: float, high: float) -> None:
    """Dotted horizontal constraint bounds (Table 1)."""
    ax.axhline(low, label="Table 1 bound", **_LIMIT_STYLE)
    ax.axhline(high, **_LIMIT_STYLE)


def _figure_legend(fig: Figure, axes: np.ndarray, load_style: bool) -> None:
    """One legend above all panels: each label once, plus the load's line style if drawn."""
    entries: dict[str, Any] = {}
    for ax in np.ravel(axes):
        for handle, label in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(label, handle)
    if load_style:
        entries["load (dash-dot)"] = Line2D([], [], color="black", linestyle=_LOAD_LINESTYLE)
    fig.legend(list(entries.values()), list(entries), loc="lower center",
               ncols=min(len(entries), 6))


def _time_figure(size: tuple[float, float], rows: int, cols: int, title: str
                 ) -> tuple[Figure, np.ndarray]:
    """A figure of time panels sharing the time axis (labelled on the bottom row only).

    Fixed margins in inches (room for the title, the tick and axis labels and the legend
    below), not matplotlib's constrained layout: these panels all look alike, and the
    layout engine's text measuring doubled the time to write the figure.
    """
    width, height = size
    fig = Figure(figsize=size)
    fig.subplots_adjust(left=0.85 / width, right=1.0 - 0.25 / width, top=1.0 - 0.7 / height,
                        bottom=1.0 / height, wspace=1.0 * cols / width,
                        hspace=0.6 * rows / height)
    fig.suptitle(title)
    axes = np.atleast_2d(fig.subplots(rows, cols, sharex=True, squeeze=False))
    return fig, axes


def _only_bottom_time_labels(axes: np.ndarray) -> None:
    for ax in axes[:-1].flat:
        ax.set_xlabel("")


def plot_time_histories(runs: Mapping[str, FlightRecord | Mapping[str, Any]], path: str | Path,
                        reference: FlightRecord | None = None,
                        constraints: ControlConstraints | None = None,
                        title: str = "Quadrotor and slung-load response") -> Path:
    """:func:`time_histories_figure` as a 1100 x 1100 pixel PNG at ``path``; returns the path."""
    return _save(time_histories_figure(runs, reference, constraints, title), path)


def time_histories_figure(runs: Mapping[str, FlightRecord | Mapping[str, Any]],
                          reference: FlightRecord | None = None,
                          constraints: ControlConstraints | None = None,
                          title: str = "Quadrotor and slung-load response") -> Figure:
    """Quad x, y, altitude, load r, s and the commands vs time (paper figures 6, 8, 10).

    Left column: x, y [m], altitude of quad (solid) and load (dash-dot) [m] with the ground
    shaded, thrust T [N]. Right column: r, s [m], roll and pitch rate commands [rad/s]. Command
    panels skip runs without ``inputs`` and show the ``constraints`` bounds when given. A
    run's slack-cable intervals are shaded in its colour on every panel.
    """
    runs = _runs(runs)
    colours = controller_colours(list(runs))
    fig, axes = _time_figure((11.0, 11.0), 4, 2, title)

    def quad(i: int) -> Callable[[FlightRecord], np.ndarray]:
        return lambda run: run.quad_position[:, i]

    def offset(i: int) -> Callable[[FlightRecord], np.ndarray]:
        return lambda run: run.load_offset[:, i]

    def command(i: int) -> Callable[[FlightRecord], np.ndarray | None]:
        return lambda run: None if run.inputs is None else run.inputs[:, i]

    _time_panel(axes[0, 0], runs, colours, quad(0), "x [m]", "Quad x (north)", reference)
    _time_panel(axes[1, 0], runs, colours, quad(1), "y [m]", "Quad y (east)", reference)
    _time_panel(axes[0, 1], runs, colours, offset(0), "r [m]", "Load offset r (x)", reference)
    _time_panel(axes[1, 1], runs, colours, offset(1), "s [m]", "Load offset s (y)", reference)
    ax = axes[2, 0]
    _time_panel(ax, runs, colours, lambda run: run.altitude, "altitude -z [m]",
                "Altitude: quad (solid), load (dash-dot)", reference)
    _time_panel(ax, runs, colours, lambda run: run.load_altitude, "altitude -z [m]",
                "Altitude: quad (solid), load (dash-dot)", linestyle=_LOAD_LINESTYLE)
    low = min(0.0, *(run.load_altitude.min() for run in runs.values()))
    ax.axhspan(low - 0.2, 0.0, color="0.85", zorder=0, label="ground (z = 0)")
    panels = ((axes[2, 1], 0, "roll rate [rad/s]", "Roll rate command"),
              (axes[3, 1], 1, "pitch rate [rad/s]", "Pitch rate command"),
              (axes[3, 0], 2, "T [N] (negative = up)", "Collective thrust command"))
    for ax, i, label, name in panels:
        _time_panel(ax, runs, colours, command(i), label, name)
    if constraints is not None:
        _limits(axes[2, 1], -constraints.roll_rate_max, constraints.roll_rate_max)
        _limits(axes[3, 1], -constraints.pitch_rate_max, constraints.pitch_rate_max)
        _limits(axes[3, 0], constraints.thrust_min, constraints.thrust_max)
    _shade_slack(axes, runs, colours)
    _only_bottom_time_labels(axes)
    _figure_legend(fig, axes, load_style=True)
    return fig


def _shade_slack(axes: np.ndarray, runs: dict[str, FlightRecord], colours: dict[str, str]
                 ) -> None:
    """Each run's slack-cable intervals shaded in its colour on every panel."""
    for name, run in runs.items():
        for k, (start, end) in enumerate(run.slack_intervals()):
            for ax in np.ravel(axes):
                ax.axvspan(start, end, color=colours[name], alpha=0.15, zorder=0,
                           label=f"{name}: cable slack" if k == 0 else None)


def plot_wind_and_drag(runs: Mapping[str, FlightRecord | Mapping[str, Any]], path: str | Path,
                       title: str = "Wind gust and drag") -> Path:
    """:func:`wind_and_drag_figure` as a 1000 x 700 pixel PNG at ``path``; returns the path."""
    return _save(wind_and_drag_figure(runs, title), path)


def wind_and_drag_figure(runs: Mapping[str, FlightRecord | Mapping[str, Any]],
                         title: str = "Wind gust and drag") -> Figure:
    """Wind speed and drag force magnitudes vs time (paper figure 7).

    Top: ``|wind|`` [m/s]. Bottom: ``|F_d|`` on the vehicle (solid) and, where given, on the
    load (dash-dot) [N]. Every run needs ``wind_velocity`` and ``quad_drag``.
    """
    runs = _runs(runs)
    _require(runs, "wind_velocity", "plot_wind_and_drag")
    _require(runs, "quad_drag", "plot_wind_and_drag")
    colours = controller_colours(list(runs))
    fig, axes = _time_figure((10.0, 7.0), 2, 1, title)
    top, bottom = axes[0, 0], axes[1, 0]
    _time_panel(top, runs, colours, lambda run: np.linalg.norm(run.wind_velocity, axis=1),
                "wind speed [m/s]", "Wind speed |v_w|")
    drag_title = "Drag force |F_d|: vehicle (solid), load (dash-dot)"
    _time_panel(bottom, runs, colours, lambda run: np.linalg.norm(run.quad_drag, axis=1),
                "drag force [N]", drag_title)
    has_load = any(run.load_drag is not None for run in runs.values())
    if has_load:
        _time_panel(bottom, runs, colours,
                    lambda run: None if run.load_drag is None else np.linalg.norm(
                        run.load_drag, axis=1), "drag force [N]", drag_title,
                    linestyle=_LOAD_LINESTYLE)
    _only_bottom_time_labels(axes)
    _figure_legend(fig, axes, load_style=has_load)
    return fig


def _enu(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(east, north, up) = (y, x, -z) columns of (K, 3) points in I."""
    return points[:, 1], points[:, 0], -points[:, 2]


def _plan_axes(ax: Axes, title: str, east: str = "y (east) [m]",
               north: str = "x (north) [m]") -> None:
    _decorate(ax, east, north, title)
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize="small")


def _space_axes(ax: Any, title: str, points: list[np.ndarray]) -> None:
    """Label a 3-D axes (east, north, altitude) and give it equal scales on all three axes."""
    ax.set_xlabel("y (east) [m]")
    ax.set_ylabel("x (north) [m]")
    ax.set_zlabel("altitude -z [m]")
    ax.set_title(title)
    stacked = np.vstack(points)
    enu = np.stack(_enu(stacked), axis=1)
    centre = 0.5 * (enu.min(axis=0) + enu.max(axis=0))
    half = 0.5 * max(float(np.ptp(enu, axis=0).max()), 1.0)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.legend(loc="upper left", fontsize="small")


def _paths(ax: Any, runs: dict[str, FlightRecord], colours: dict[str, str], three_d: bool,
           quad: bool = True, load: bool = True) -> None:
    """Quad (solid) and load (dash-dot) paths of every run in plan or 3-D view."""
    for index, (name, run) in enumerate(runs.items()):
        for show, points, style, suffix in ((quad, run.quad_position, "-", "quad"),
                                            (load, run.load_position, _LOAD_LINESTYLE, "load")):
            if not show:
                continue
            east, north, up = _enu(points)
            coords = (east, north, up) if three_d else (east, north)
            ax.plot(*coords, color=colours[name], linestyle=style, label=f"{name} {suffix}",
                    linewidth=_line_width(index))


def _first_visits(points: np.ndarray, tolerance: float = 1e-6) -> list[int]:
    """Indices of points not within ``tolerance`` [m] of an earlier one (a closed circuit's
    last corner repeats its first and is numbered once)."""
    return [k for k in range(len(points))
            if not np.any(np.linalg.norm(points[:k] - points[k], axis=1) < tolerance)]


def plot_waypoint_circuit(runs: Mapping[str, FlightRecord | Mapping[str, Any]], path: str | Path,
                          waypoints: np.ndarray | None = None,
                          reference: FlightRecord | None = None,
                          title: str = "Waypoint circuit") -> Path:
    """:func:`waypoint_circuit_figure` as a 1400 x 650 pixel PNG at ``path``; returns the path."""
    return _save(waypoint_circuit_figure(runs, waypoints, reference, title), path)


def waypoint_circuit_figure(runs: Mapping[str, FlightRecord | Mapping[str, Any]],
                            waypoints: np.ndarray | None = None,
                            reference: FlightRecord | None = None,
                            title: str = "Waypoint circuit") -> Figure:
    """3-D and plan views of the quad and load paths around the waypoints (paper figure 9).

    ``waypoints`` (P, 3) in I [m] are drawn as numbered markers (a closed circuit's repeated
    last corner is numbered once); ``reference`` adds the reference quad path.
    """
    runs = _runs(runs)
    colours = controller_colours(list(runs))
    fig = Figure(figsize=(14.0, 6.5), layout="constrained")
    space = fig.add_subplot(1, 2, 1, projection="3d")
    plan = fig.add_subplot(1, 2, 2)
    points = [run.quad_position for run in runs.values()] + [
        run.load_position for run in runs.values()]
    if waypoints is not None:
        waypoints = checked_array("plot_waypoint_circuit", "waypoints", waypoints, (None, 3))
        points.append(waypoints)
    for ax, three_d in ((space, True), (plan, False)):
        _paths(ax, runs, colours, three_d)
        if reference is not None:
            east, north, up = _enu(reference.quad_position)
            ax.plot(*((east, north, up) if three_d else (east, north)),
                    label="reference", **_REFERENCE_STYLE)
        if waypoints is not None:
            east, north, up = _enu(waypoints)
            ax.plot(*((east, north, up) if three_d else (east, north)), color="black",
                    linestyle="none", marker="o", markersize=6, label="waypoints")
            for k in _first_visits(waypoints):
                label = f" {k + 1}"
                if three_d:
                    ax.text(east[k], north[k], up[k], label, fontsize="small")
                else:
                    ax.annotate(label, (east[k], north[k]), fontsize="small")
    _space_axes(space, "3-D view", points)
    _plan_axes(plan, "Plan view from above")
    fig.suptitle(title)
    return fig


def plot_load_circle(runs: Mapping[str, FlightRecord | Mapping[str, Any]], path: str | Path,
                     reference: FlightRecord | None = None,
                     title: str = "Load position tracking") -> Path:
    """:func:`load_circle_figure` as a 1300 x 650 pixel PNG at ``path``; returns the path."""
    return _save(load_circle_figure(runs, reference, title), path)


def load_circle_figure(runs: Mapping[str, FlightRecord | Mapping[str, Any]],
                       reference: FlightRecord | None = None,
                       title: str = "Load position tracking") -> Figure:
    """The load's offset in the r-s plane and its 3-D path, with the reference (figure 10 style).

    Left: load offset (s east, r north) seen from above, per controller, reference dashed.
    Right: quad (solid) and load (dash-dot) paths in 3-D.
    """
    runs = _runs(runs)
    colours = controller_colours(list(runs))
    fig = Figure(figsize=(13.0, 6.5), layout="constrained")
    plane = fig.add_subplot(1, 2, 1)
    space = fig.add_subplot(1, 2, 2, projection="3d")
    for index, (name, run) in enumerate(runs.items()):
        plane.plot(run.load_offset[:, 1], run.load_offset[:, 0], color=colours[name],
                   label=name, linewidth=_line_width(index))
    if reference is not None:
        plane.plot(reference.load_offset[:, 1], reference.load_offset[:, 0], label="reference",
                   **_REFERENCE_STYLE)
    plane.plot([0.0], [0.0], marker="+", color="black", markersize=10, linestyle="none",
               label="quad CoG")
    _plan_axes(plane, "Load offset seen from above", "s (east) [m]", "r (north) [m]")
    _paths(space, runs, colours, True)
    points = [run.quad_position for run in runs.values()] + [
        run.load_position for run in runs.values()]
    if reference is not None:
        east, north, up = _enu(reference.load_position)
        space.plot(east, north, up, label="load reference", **_REFERENCE_STYLE)
        points.append(reference.load_position)
    _space_axes(space, "3-D view", points)
    fig.suptitle(title)
    return fig


def plot_clearance(runs: Mapping[str, tuple[np.ndarray, np.ndarray]], path: str | Path,
                   kept: float | None = None,
                   title: str = "Clearance to the obstacles and the ground") -> Path:
    """:func:`clearance_figure` as a PNG at ``path``; returns the path."""
    return _save(clearance_figure(runs, kept, title), path)


def clearance_figure(runs: Mapping[str, tuple[np.ndarray, np.ndarray]],
                     kept: float | None = None,
                     title: str = "Clearance to the obstacles and the ground") -> Figure:
    """The clearance against time of every run (its controller's colour), its least value
    marked, with contact (0, red) and the plan's ``kept`` clearance [m] (dashed) when given.

    ``runs``: name -> ``(t (K,) [s], clearance (K,) [m])``, the signed least distance of any
    body or cable to any obstacle or the ground
    (:func:`slung_drake.simulation.metrics.vehicle_clearance_history`, a team's
    :func:`slung_drake.simulation.team_metrics.team_clearance_history`; negative:
    overlapping). One figure serves a vehicle and a team.
    """
    if not runs:
        raise ParameterError("clearance_figure: runs is empty; allowed: at least one run")
    colours = controller_colours(list(runs))
    fig, axes = _time_figure((10.0, 4.2), 1, 1, title)
    ax = axes[0, 0]
    for index, (name, (t, clearance)) in enumerate(runs.items()):
        least = int(np.argmin(clearance))
        ax.plot(t, clearance, color=colours[name], linewidth=_line_width(index),
                label=f"{name} (least {clearance[least]:.3f} m)")
        ax.plot(t[least], clearance[least], "o", color=colours[name])
    ax.axhline(0.0, color="tab:red", linewidth=1.2, label="contact")
    if kept is not None:
        ax.axhline(kept, label="plan's clearance", **_LIMIT_STYLE)
    _decorate(ax, "time [s]", "clearance [m]",
              "Least distance of the quad, the load and the cable to any obstacle")
    ax.legend(loc="upper right", fontsize="small")
    return fig


def plot_identification(runs: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
                        path: str | Path, truth: tuple[float, float],
                        identified: tuple[str, ...],
                        title: str = "Load identified in flight") -> Path:
    """:func:`identification_figure` as a PNG at ``path``; returns the path."""
    return _save(identification_figure(runs, truth, identified, title), path)


def identification_figure(runs: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
                          truth: tuple[float, float], identified: tuple[str, ...],
                          title: str = "Load identified in flight") -> Figure:
    """Each identified load parameter against time: the estimate of every run (its
    controller's colour) inside its 3-sigma band, and the truth (dashed black).

    ``runs``: name -> ``(t (K,) [s], estimates (K, 2), sigmas (K, 2))`` with columns load
    mass [kg], cable length [m] (the estimator's ``load_parameters`` and
    ``load_parameter_sigma``); ``truth``: the plant's (m, l); ``identified``: which of
    ``"load_mass"``, ``"cable_length"`` to draw (one panel each).
    """
    panels = [(0, "load_mass", "load mass [kg]", "Load mass m"),
              (1, "cable_length", "cable length [m]", "Cable length l")]
    panels = [p for p in panels if p[1] in identified]
    if not runs or not panels:
        raise ParameterError("identification_figure: allowed: at least one run and one "
                             "identified parameter")
    colours = controller_colours(list(runs))
    fig, axes = _time_figure((10.0, 3.2 * len(panels) + 0.8), len(panels), 1, title)
    for ax, (column, _, ylabel, name) in zip(axes[:, 0], panels):
        for run, (t, values, sigma) in runs.items():
            ax.fill_between(t, values[:, column] - 3.0 * sigma[:, column],
                            values[:, column] + 3.0 * sigma[:, column],
                            color=colours[run], alpha=0.15, linewidth=0)
            ax.plot(t, values[:, column], color=colours[run], label=f"{run} (3-sigma band)")
        ax.axhline(truth[column], label="truth", **_REFERENCE_STYLE)
        _decorate(ax, "t [s]", ylabel, f"{name}: estimate and 3-sigma band against the truth")
        ax.legend(loc="upper right", fontsize="small")
    _only_bottom_time_labels(axes)
    return fig
