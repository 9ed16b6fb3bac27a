"""What a person looks at after a sweep: per-parameter figures and a summary table.

A flight is a **success** when it flew its whole duration (status ``ok``) and no body touched
the ground (``ground_contact_s`` empty). For each varied key, ``sweep_<key>.png`` shows, per
controller, against the key's values: the success rate, and the distributions of the sweep's
:class:`Layout` metrics — for one vehicle (:data:`SINGLE`) the quad and load RMSD [m], the
load settling time [s] (flights whose swing settled) and the motor clipping time [s]; for a
team (:data:`TEAM`) the payload's RMSD [m] (the headline), its attitude RMSD [rad] (null for a
point payload), the least distance between two vehicles [m] and the longest motor clipping of
any vehicle [s] — every flight a dot, the median of each group a line.
A group is one value of the key when it takes at most :data:`MAX_GROUPS` values (a grid), else
one of :data:`MAX_GROUPS` equal bins of its range (random draws). Values that are not numbers
(e.g. a whole vector) are categories, in order of first appearance.

``summary.md`` holds the summary table (also printed; the same metrics, median [10th, 90th
percentile]), the definition above and every flight that did not fly to the end, with its
reason. The table counts the flights whose cable (any of a team's) went slack and gives their
slack times (``slack_events``, ``slack_time_s``; every flight's own are in ``results.csv``).
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from slung_drake.report.plots import controller_colours
from slung_drake.sweep.run import STATUSES
from slung_drake.sweep.spec import Sweep

__all__ = ["MAX_GROUPS", "Layout", "SINGLE", "TEAM", "layout", "is_success", "summary_table",
           "plot_parameter", "write_report"]

MAX_GROUPS = 12
_MARKERS = ("o", "s", "^")


@dataclass(frozen=True)
class Layout:
    """The metrics a sweep's report shows, the headline first.

    ``metrics`` are (``results.csv`` column, figure panel label, table header); ``counted``
    holds the columns whose table entry also counts the flights that have the metric (under
    the header ``counted[column]``), e.g. the settled flights.
    """

    metrics: tuple[tuple[str, str, str], ...]
    counted: Mapping[str, str]


#: One vehicle's sweep.
SINGLE = Layout(
    metrics=(("rmsd_quad_m", "RMSD quad [m]", "RMSD quad m"),
             ("rmsd_load_m", "RMSD load [m]", "RMSD load m"),
             ("load_settling_s", "load settling [s]\n(settled flights)", "settling s"),
             ("motor_clipping_s", "motor clipping [s]", "clipping s")),
    counted={"load_settling_s": "settled"})
#: A team's sweep: the payload's RMSD the headline.
TEAM = Layout(
    metrics=(("rmsd_payload_m", "RMSD payload [m]", "RMSD payload m"),
             ("rmsd_payload_attitude_rad", "RMSD payload\nattitude [rad]", "RMSD attitude rad"),
             ("min_vehicle_distance_m", "least vehicle\ndistance [m]", "min distance m"),
             ("motor_clipping_s", "motor clipping [s]\n(any vehicle)", "clipping s")),
    counted={})


def layout(sweep: Sweep) -> Layout:
    """The sweep's report metrics: :data:`TEAM` for a team sweep, else :data:`SINGLE`."""
    return TEAM if sweep.team else SINGLE


def is_success(row: dict[str, str]) -> bool:
    """Flew to the end without ground contact (module docstring)."""
    return row["status"] == "ok" and row["ground_contact_s"] == ""


def _number(text: str) -> float | None:
    return float(text) if text else None


def _quantiles(values: Sequence[float]) -> str:
    """``median [p10, p90]`` of ``values``, or ``-`` when there are none."""
    if not values:
        return "-"
    p10, p50, p90 = np.percentile(values, [10, 50, 90])
    return f"{p50:.3g} [{p10:.3g}, {p90:.3g}]"


def summary_table(sweep: Sweep, rows: Sequence[dict[str, str]]) -> str:
    """The per-controller summary as a Markdown table (readable on a terminal too)."""
    shown = layout(sweep)
    headers = ["controller", "flights", "success", "ok / envelope / timeout / error"]
    for column, _, header in shown.metrics:
        headers += [shown.counted[column], header] if column in shown.counted else [header]
    headers += ["slack", "slack s"]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for controller in sweep.controllers:
        mine = [r for r in rows if r["controller"] == controller]
        if not mine:
            continue
        counts = " / ".join(str(sum(r["status"] == s for r in mine)) for s in STATUSES)
        success = sum(map(is_success, mine))

        def values(key: str, group: list[dict[str, str]] = mine) -> list[float]:
            return [v for v in (_number(r[key]) for r in group) if v is not None]

        cells = [controller, str(len(mine)), f"{success / len(mine):.0%}", counts]
        for column, _, _ in shown.metrics:
            found = values(column)
            cells += ([f"{len(found)}/{len(mine)}"] if column in shown.counted else []) + [
                _quantiles(found)]
        slacked = [r for r in mine if (_number(r.get("slack_events", "")) or 0.0) > 0.0]
        cells += [f"{len(slacked)}/{len(mine)}", _quantiles(values("slack_time_s", slacked))]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


@dataclass(frozen=True)
class _Axis:
    """Where each row sits on a parameter's axis, and its group."""

    x: np.ndarray              #: position of each row
    group: np.ndarray          #: group number of each row
    centres: np.ndarray        #: position of each group
    labels: list[str] | None   #: tick labels of categories, None for a numeric axis


def _parse_cell(cell: str) -> object:
    """A varied value back from its cell: a number or list (JSON), else the text itself."""
    try:
        return json.loads(cell)
    except ValueError:
        return cell


def _axis(cells: Sequence[str]) -> _Axis:
    """The axis of one varied key from its ``results.csv`` cells (module docstring)."""
    parsed = [_parse_cell(c) for c in cells]
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in parsed):
        x = np.array(parsed, dtype=float)
        distinct = np.unique(x)
        if distinct.size <= MAX_GROUPS:
            return _Axis(x, np.searchsorted(distinct, x), distinct, None)
        edges = np.linspace(x.min(), x.max(), MAX_GROUPS + 1)
        group = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, MAX_GROUPS - 1)
        return _Axis(x, group, 0.5 * (edges[:-1] + edges[1:]), None)
    labels = list(dict.fromkeys(cells))
    group = np.array([labels.index(c) for c in cells])
    return _Axis(group.astype(float), group, np.arange(len(labels), dtype=float), labels)


def plot_parameter(sweep: Sweep, rows: Sequence[dict[str, str]], key: str, path: Path) -> Path:
    """``path`` (PNG): success rate and metric distributions against ``key``, per controller."""
    axis = _axis([r[key] for r in rows])
    metrics = [(column, label) for column, label, _ in layout(sweep).metrics]
    figure = Figure(figsize=(7.0, 11.0), layout="constrained")
    panels = figure.subplots(1 + len(metrics), 1, sharex=True)
    step = np.min(np.diff(axis.centres)) if axis.centres.size > 1 else 1.0
    colours = controller_colours(sweep.controllers)
    for k, controller in enumerate(sweep.controllers):
        mine = np.array([r["controller"] == controller for r in rows])
        if not mine.any():
            continue
        colour = colours[controller]
        offset = (k - 0.5 * (len(sweep.controllers) - 1)) * 0.08 * step  # dots side by side
        success = np.array([is_success(r) for r in rows])
        groups = [g for g in range(axis.centres.size) if (mine & (axis.group == g)).any()]
        rate = [success[mine & (axis.group == g)].mean() * 100.0 for g in groups]
        panels[0].plot(axis.centres[groups] + offset, rate, _MARKERS[k % len(_MARKERS)] + "-",
                       color=colour, label=controller)  # offset: equal rates stay visible
        for panel, (metric, _) in zip(panels[1:], metrics):
            value = np.array([_number(r[metric]) if r[metric] else np.nan for r in rows])
            have = mine & ~np.isnan(value)
            panel.plot(axis.x[have] + offset, value[have], ".", color=colour, alpha=0.5)
            medians = [(axis.centres[g], np.median(value[have & (axis.group == g)]))
                       for g in groups if (have & (axis.group == g)).any()]
            if medians:
                panel.plot(*zip(*medians), "-", color=colour, label=f"{controller} median")
    panels[0].set_ylabel("success [%]")
    panels[0].set_ylim(-5.0, 105.0)
    panels[0].legend(loc="best", fontsize="small")
    for panel, (_, label) in zip(panels[1:], metrics):
        panel.set_ylabel(label)
    for panel in panels:
        panel.grid(True, alpha=0.3)
    if axis.labels is not None:
        panels[-1].set_xticks(axis.centres, axis.labels, rotation=30, ha="right")
    panels[-1].set_xlabel(key)
    figure.suptitle(f"{sweep.name}: {len(rows)} flights against {key}")
    figure.savefig(path, dpi=110)
    return path


def _file_label(key: str) -> str:
    """A file-name-safe form of a key path: ``gust.amplitude[1]`` -> ``gust.amplitude_1``."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", key).strip("_")


def write_report(sweep: Sweep, rows: Sequence[dict[str, str]], out_dir: Path) -> str:
    """Write ``sweep_<key>.png`` per varied key and ``summary.md``; the summary table."""
    table = summary_table(sweep, rows)
    figures = [plot_parameter(sweep, rows, key, out_dir / f"sweep_{_file_label(key)}.png")
               for key in sweep.keys] if rows else []
    failed = [r for r in rows if r["status"] != "ok"]
    lines = [f"# Sweep {sweep.name}", "", *([sweep.description, ""] if sweep.description else []),
             f"Sweep file `{sweep.path}`, base scenario `{sweep.base}`, {len(sweep.variants)} "
             f"variants x {len(sweep.controllers)} controllers, {len(rows)} flights in "
             "`results.csv`.", "", table, "",
             "Success: flew the whole duration (status `ok`) with no ground contact. Metric "
             "columns: median [10th, 90th percentile] over the flights that have the metric.",
             "", *[f"![{p.stem}]({p.name})" for p in figures], ""]
    if failed:
        lines += ["## Flights that did not fly to the end", "",
                  "| index | controller | values | status | reason |", "|---|---|---|---|---|"]
        lines += [f"| {r['index']} | {r['controller']} | "
                  + ", ".join(f"{k} = {r[k]}" for k in sweep.keys)
                  + f" | {r['status']} | {r['reason'].replace('|', '/')} |" for r in failed]
    (out_dir / "summary.md").write_text("\n".join(lines).rstrip() + "\n")
    return table
