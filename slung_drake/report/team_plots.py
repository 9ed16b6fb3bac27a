"""Figures of team flights (N vehicles, one payload) as PNG files, controllers overlaid.

Every figure takes ``records``, a mapping ``controller name ->``
:class:`~slung_drake.simulation.team_record.TeamRecord`. Each ``team_*_figure`` function
returns the :class:`matplotlib.figure.Figure` (Agg canvas: no pyplot state or GUI backend is
touched); its ``plot_team_*`` counterpart writes it as a PNG of a fixed pixel size, as
:mod:`slung_drake.report.plots` does for one vehicle.

Frames, units and signs
-----------------------
* Inputs are in the paper's inertial frame I: x north/forward, y east/right, **z down** [m].
  Plots show **altitude = -z** (up is up); the payload's attitude in degrees (its yaw
  unwrapped); thrust commands T [N] are negative upward.
* The top view is seen from above with north up and east to the right (horizontal axis y,
  vertical axis x); the side view has x (north) across and altitude up.

Colours and line styles
-----------------------
A controller has one colour (:func:`~slung_drake.report.plots.controller_colours`) and one
line style (:data:`CONTROLLER_LINESTYLES`, by its order in ``records``) in every panel. Where
a panel has one line per cable or vehicle (tensions, thrust commands), the colour is that of
cable / vehicle i (:data:`VEHICLE_COLOURS`) and the line style tells the controllers apart.
The reference is black and dashed.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from slung_drake.params import ParameterError
from slung_drake.report.plots import (
    _REFERENCE_STYLE,
    _decorate,
    _line_width,
    _save,
    controller_colours,
)
from slung_drake.simulation.team_record import TeamRecord

__all__ = ["CONTROLLER_LINESTYLES", "VEHICLE_COLOURS", "least_vehicle_distance",
           "plot_team_time_histories", "team_time_histories_figure", "plot_team_paths",
           "team_paths_figure"]

#: Line style of the k-th controller (cycled); the reference's dashes are not among them.
CONTROLLER_LINESTYLES: tuple[str | tuple, ...] = ("-", "-.", ":", (0, (5, 1, 1, 1, 1, 1)))
#: Colour of cable and vehicle i (1-based: entry i - 1, cycled); matplotlib's "Dark2".
VEHICLE_COLOURS: tuple[str, ...] = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e",
                                    "#e6ab02", "#a6761d", "#666666")
_TIME_WIDTH = 12.0  # [in]
_ROW_HEIGHT = 2.6  # [in]

#: A panel draws on its axes from the records, their colours and styles.
_Panel = Callable[[Axes, dict[str, TeamRecord], dict[str, str], dict[str, object]], None]


def least_vehicle_distance(vehicle_position: np.ndarray) -> np.ndarray:
    """The least distance between the centres of any two vehicles (K,) [m] at each sample of
    ``vehicle_position`` (K, N, 3), N >= 2."""
    positions = np.asarray(vehicle_position, dtype=float)
    count = positions.shape[1]
    if count < 2:
        raise ParameterError(f"least_vehicle_distance: {count} vehicle(s); allowed: at least 2")
    pairs = [np.linalg.norm(positions[:, i] - positions[:, j], axis=1)
             for i in range(count) for j in range(i + 1, count)]
    return np.min(pairs, axis=0)


def _records(records: Mapping[str, TeamRecord]) -> dict[str, TeamRecord]:
    if not isinstance(records, Mapping) or not records or not all(
            isinstance(record, TeamRecord) for record in records.values()):
        raise ParameterError("records is invalid; allowed: a non-empty mapping name -> "
                             "TeamRecord")
    return dict(records)


def _styles(records: dict[str, TeamRecord]) -> dict[str, object]:
    return {name: CONTROLLER_LINESTYLES[k % len(CONTROLLER_LINESTYLES)]
            for k, name in enumerate(records)}


def _vehicle_colour(i: int) -> str:
    """Colour of vehicle / cable ``i`` (0-based)."""
    return VEHICLE_COLOURS[i % len(VEHICLE_COLOURS)]


def _controller_panel(value: Callable[[TeamRecord], np.ndarray], ylabel: str, title: str,
                      reference: Callable[[TeamRecord], np.ndarray] | None = None,
                      only: Callable[[TeamRecord], bool] = lambda record: True) -> _Panel:
    """A panel of one quantity per controller (its colour and style), and the first record's
    reference when given; records failing ``only`` are left out."""
    def draw(ax: Axes, records: dict[str, TeamRecord], colours: dict[str, str],
             styles: dict[str, object]) -> None:
        for index, (name, record) in enumerate(records.items()):
            if only(record):
                ax.plot(record.t, value(record), color=colours[name], linestyle=styles[name],
                        linewidth=_line_width(index), label=name)
        if reference is not None:
            first = next(iter(records.values()))
            ax.plot(first.t, reference(first), label="reference", **_REFERENCE_STYLE)
        _decorate(ax, "time [s]", ylabel, title)
    return draw


def _per_vehicle_panel(value: Callable[[TeamRecord], np.ndarray], ylabel: str,
                       title: str) -> _Panel:
    """A panel of one (K, N) quantity: vehicle i's colour, the controller's line style."""
    def draw(ax: Axes, records: dict[str, TeamRecord], colours: dict[str, str],
             styles: dict[str, object]) -> None:
        for index, (name, record) in enumerate(records.items()):
            data = value(record)
            for i in range(data.shape[1]):
                ax.plot(record.t, data[:, i], color=_vehicle_colour(i), linestyle=styles[name],
                        linewidth=0.8 * _line_width(index))
        _decorate(ax, "time [s]", ylabel, title)
    return draw


def _distance_panel(min_vehicle_distance: float | None) -> _Panel:
    """Least distance between vehicles per controller (teams of two or more), and the band
    below the least allowed shaded when given."""
    distances = _controller_panel(lambda r: least_vehicle_distance(r.vehicle_position),
                                  "distance [m]", "Least distance between two vehicles' centres",
                                  only=lambda r: r.num_vehicles > 1)

    def draw(ax: Axes, records: dict[str, TeamRecord], colours: dict[str, str],
             styles: dict[str, object]) -> None:
        distances(ax, records, colours, styles)
        if min_vehicle_distance is not None:
            ax.axhspan(0.0, min_vehicle_distance, color="0.88", zorder=0,
                       label="closer than allowed")
        if all(record.num_vehicles < 2 for record in records.values()):
            ax.text(0.5, 0.5, "one vehicle: no distance", transform=ax.transAxes,
                    ha="center", va="center", color="0.4")
    return draw


def _attitude(i: int) -> Callable[[TeamRecord], np.ndarray]:
    """The payload's roll (i = 0), pitch (1) or unwrapped yaw (2) [deg]."""
    if i == 2:
        return lambda record: np.degrees(np.unwrap(record.payload_rpy[:, 2]))
    return lambda record: np.degrees(record.payload_rpy[:, i])


def _time_panels(min_vehicle_distance: float | None) -> dict[str, _Panel]:
    rigid = {"only": lambda record: record.payload.rigid}
    return {
        "x": _controller_panel(lambda r: r.payload_position[:, 0], "x [m]", "Payload x (north)",
                               lambda r: r.reference[:, 0]),
        "y": _controller_panel(lambda r: r.payload_position[:, 1], "y [m]", "Payload y (east)",
                               lambda r: r.reference[:, 1]),
        "altitude": _controller_panel(lambda r: -r.payload_position[:, 2], "altitude -z [m]",
                                      "Payload altitude", lambda r: -r.reference[:, 2]),
        "roll": _controller_panel(_attitude(0), "roll [deg]", "Payload roll", **rigid),
        "pitch": _controller_panel(_attitude(1), "pitch [deg]", "Payload pitch", **rigid),
        "yaw": _controller_panel(_attitude(2), "yaw [deg]", "Payload yaw",
                                 lambda r: np.degrees(np.unwrap(r.reference[:, 3])), **rigid),
        "tension": _per_vehicle_panel(lambda r: r.tension, "tension [N]", "Cable tensions"),
        "thrust": _per_vehicle_panel(lambda r: r.inputs[:, :, 2], "T [N] (negative = up)",
                                     "Thrust commands"),
        "distance": _distance_panel(min_vehicle_distance),
    }


def _legend(fig: Figure, axes: list[Axes], records: dict[str, TeamRecord],
            colours: dict[str, str], styles: dict[str, object]) -> None:
    """One legend below the panels: each controller (colour and style), the reference and
    bounds, and each vehicle's colour (its cable's too)."""
    entries: dict[str, object] = {
        name: Line2D([], [], color=colours[name], linestyle=styles[name], linewidth=2.0)
        for name in records}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(label, handle)
    count = max(record.num_vehicles for record in records.values())
    for i in range(count):
        entries[f"vehicle / cable {i + 1}"] = Line2D([], [], color=_vehicle_colour(i),
                                                     linewidth=2.0)
    fig.legend(list(entries.values()), list(entries), loc="lower center",
               ncols=min(len(entries), 6), fontsize="small")


def plot_team_time_histories(records: Mapping[str, TeamRecord], path: str | Path,
                             title: str | None = None,
                             min_vehicle_distance: float | None = None) -> Path:
    """:func:`team_time_histories_figure` as a PNG at ``path`` (1200 pixels wide, 1500 high
    with a rigid payload, 980 for point payloads only); returns the path."""
    return _save(team_time_histories_figure(records, title, min_vehicle_distance), path)


def team_time_histories_figure(records: Mapping[str, TeamRecord], title: str | None = None,
                               min_vehicle_distance: float | None = None) -> Figure:
    """The payload against its reference, the cables and the vehicles against time.

    Panels: the payload's x, y and altitude against the (first record's) reference; with any
    rigid payload, its roll, pitch and yaw [deg] (yaw against the reference yaw; point
    payloads are left out of these); every cable's tension and every vehicle's thrust
    command; the least distance between any two vehicles' centres, with the distances below
    ``min_vehicle_distance`` [m] shaded when given (``TeamParams.min_vehicle_distance``).
    """
    records = _records(records)
    colours, styles = controller_colours(list(records)), _styles(records)
    if any(record.payload.rigid for record in records.values()):
        layout = [("x", "roll"), ("y", "pitch"), ("altitude", "yaw"), ("tension", "thrust"),
                  ("distance",)]
    else:
        layout = [("x", "y"), ("altitude", "distance"), ("tension", "thrust")]
    height = _ROW_HEIGHT * len(layout) + 2.0
    fig = Figure(figsize=(_TIME_WIDTH, height))
    # Fixed margins in inches (the title, the legend below), as plots.py's time figures.
    fig.subplots_adjust(left=0.7 / _TIME_WIDTH, right=1.0 - 0.25 / _TIME_WIDTH,
                        top=1.0 - 0.9 / height, bottom=1.2 / height, wspace=0.2, hspace=0.4)
    names = ", ".join(records)
    fig.suptitle(title or f"Team of {max(r.num_vehicles for r in records.values())} carrying "
                 f"a {next(iter(records.values())).payload.shape} payload ({names})")
    grid = fig.add_gridspec(len(layout), 2)
    panels = _time_panels(min_vehicle_distance)
    axes: list[Axes] = []
    for row, names_in_row in enumerate(layout):
        for col, key in enumerate(names_in_row):
            cell = grid[row, :] if len(names_in_row) == 1 else grid[row, col]
            ax = fig.add_subplot(cell, sharex=axes[0] if axes else None)
            panels[key](ax, records, colours, styles)
            if row < len(layout) - 1:
                ax.set_xlabel("")  # the time axis is shared: labelled on the bottom row
            axes.append(ax)
    _legend(fig, axes, records, colours, styles)
    return fig


def _view(ax: Axes, records: dict[str, TeamRecord], colours: dict[str, str],
          styles: dict[str, object], columns: tuple[Callable[[np.ndarray], np.ndarray], ...]
          ) -> None:
    """Payload (thick) and vehicle (thin) paths of every record, the first record's reference
    and its vehicles' starts (a dot and the number), in the view whose (across, up) are ``columns``
    of (..., 3) points in I."""
    across, up = columns
    for index, (name, record) in enumerate(records.items()):
        for i in range(record.num_vehicles):
            points = record.vehicle_position[:, i]
            ax.plot(across(points), up(points), color=colours[name], linestyle=styles[name],
                    linewidth=0.8, alpha=0.7, label=f"{name} vehicles" if i == 0 else None)
        ax.plot(across(record.payload_position), up(record.payload_position),
                color=colours[name], linestyle=styles[name], linewidth=_line_width(index) + 0.4,
                label=f"{name} payload")
    first = next(iter(records.values()))
    ax.plot(across(first.reference[:, :3]), up(first.reference[:, :3]), label="payload reference",
            **_REFERENCE_STYLE)
    for i, start in enumerate(first.vehicle_position[0]):
        ax.plot(across(start), up(start), marker="o", markersize=4, color=_vehicle_colour(i))
        ax.annotate(f" {i + 1}", (across(start), up(start)), fontsize="small",
                    color=_vehicle_colour(i), fontweight="bold")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize="small")


def plot_team_paths(records: Mapping[str, TeamRecord], path: str | Path,
                    title: str | None = None) -> Path:
    """:func:`team_paths_figure` as a 1400 x 650 pixel PNG at ``path``; returns the path."""
    return _save(team_paths_figure(records, title), path)


def team_paths_figure(records: Mapping[str, TeamRecord], title: str | None = None) -> Figure:
    """The payload's path (thick) and each vehicle's (thin) with the payload's reference
    (dashed): seen from above (y east across, x north up) and from the side (x north across,
    altitude up); each vehicle's start is a dot with its number (the first record's)."""
    records = _records(records)
    colours, styles = controller_colours(list(records)), _styles(records)
    fig = Figure(figsize=(14.0, 6.5), layout="constrained")
    top, side = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    _view(top, records, colours, styles, (lambda p: p[..., 1], lambda p: p[..., 0]))
    _decorate(top, "y (east) [m]", "x (north) [m]", "Top view (from above)")
    _view(side, records, colours, styles, (lambda p: p[..., 0], lambda p: -p[..., 2]))
    _decorate(side, "x (north) [m]", "altitude -z [m]", "Side view")
    fig.suptitle(title or f"Team paths ({', '.join(records)})")
    return fig
