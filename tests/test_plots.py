"""Result figures: what each draws (the records' arrays, labels and units, reference and
Table 1 lines, one line per controller and quantity) and the PNG of the documented size.

Synthetic data stand in for simulations (a decaying load swing at hover, a 1-cos gust, an
inclined square circuit, a load circle); the figures' readability was checked by eye.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from matplotlib import image
from matplotlib.colors import to_hex

from slung_drake.control.reference import ConstantReference
from slung_drake.params import (
    STATE_NAMES,
    ControlConstraints,
    EnvironmentParams,
    LoadParams,
    ParameterError,
    VehicleParams,
)
from slung_drake.report.plots import (
    DPI,
    controller_colours,
    load_circle_figure,
    plot_load_circle,
    plot_time_histories,
    plot_waypoint_circuit,
    plot_wind_and_drag,
    time_histories_figure,
    waypoint_circuit_figure,
    wind_and_drag_figure,
)
from slung_drake.simulation.record import FlightRecord, reference_record

L = LoadParams().cable_length
WEIGHT = (VehicleParams().mass + LoadParams().mass) * EnvironmentParams().gravity


def _png_size(path: Path) -> tuple[int, int]:
    """(width, height) from the PNG header (IHDR chunk)."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def _assert_drawn_png(path: Path, width_in: float, height_in: float) -> None:
    assert _png_size(path) == (round(width_in * DPI), round(height_in * DPI))
    pixels = image.imread(path)[:, :, :3]
    # A figure with axes, lines and text is far from uniform; an empty canvas has std 0.
    assert pixels.std() > 0.05


def _run(t: np.ndarray, quad: np.ndarray, offset_rs: np.ndarray, **extra) -> FlightRecord:
    """A run whose load hangs on the cable at horizontal offset (r, s) from the quad."""
    zeta = np.sqrt(L**2 - (offset_rs**2).sum(axis=1))
    return FlightRecord(t, quad, quad + np.column_stack([offset_rs, zeta]), **extra)


def _hover_runs() -> dict[str, FlightRecord]:
    t = np.linspace(0.0, 6.0, 301)
    runs = {}
    for name, rate, dip in (("NMPC", 1.2, 0.1), ("LQR", 0.8, 0.6)):
        swing = np.exp(-rate * t) * np.cos(2.8 * t)
        quad = np.column_stack([-0.2 * swing, 0 * t, -2.0 + dip * np.sin(np.pi * t / 6)])
        inputs = np.column_stack([0.1 * np.sin(3 * t), -2.0 * swing, -WEIGHT * (1 + 0.3 * swing)])
        runs[name] = _run(t, quad, np.column_stack([swing, 0 * t]), inputs=inputs)
    return runs


def _lines(ax) -> dict[str, list]:
    """The axes' lines grouped by legend label (unlabelled ones, e.g. a second bound, as "")."""
    grouped: dict[str, list] = {}
    for line in ax.get_lines():
        label = line.get_label()
        grouped.setdefault("" if label.startswith("_") else label, []).append(line)
    return grouped


def _assert_line(line, x: np.ndarray, y: np.ndarray, colour: str | None = None,
                 linestyle: str | None = None) -> None:
    np.testing.assert_array_equal(line.get_xdata(), x)
    np.testing.assert_array_equal(line.get_ydata(), y)
    if colour is not None:
        assert to_hex(line.get_color()) == colour
    if linestyle is not None:
        assert line.get_linestyle() == linestyle


def _horizontal_levels(lines: list) -> list[float]:
    """The y values of axhline-style lines (constant y)."""
    levels = []
    for line in lines:
        y = np.asarray(line.get_ydata(), dtype=float)
        assert np.all(y == y[0])
        levels.append(float(y[0]))
    return sorted(levels)


def test_time_histories_draw_each_record_with_reference_and_table_1_bounds(tmp_path):
    runs = _hover_runs()
    t_ref = np.linspace(0, 6, 7)
    reference = reference_record(ConstantReference([0, 0, -2] + [0] * 9), t_ref)
    limits = ControlConstraints()
    fig = time_histories_figure(runs, reference, limits, title="Scenario 1: load displacement")
    axes = np.array(fig.axes).reshape(4, 2)
    colours = controller_colours(list(runs))
    assert fig.get_suptitle() == "Scenario 1: load displacement"
    # Position panels: one line per controller (its colour, its record's arrays) + reference.
    positions = {(0, 0): ("x [m]", lambda r: r.quad_position[:, 0]),
                 (1, 0): ("y [m]", lambda r: r.quad_position[:, 1]),
                 (0, 1): ("r [m]", lambda r: r.load_offset[:, 0]),
                 (1, 1): ("s [m]", lambda r: r.load_offset[:, 1])}
    for (i, j), (ylabel, value) in positions.items():
        ax = axes[i, j]
        assert ax.get_ylabel() == ylabel
        lines = _lines(ax)
        assert {k: len(v) for k, v in lines.items()} == {"NMPC": 1, "LQR": 1, "reference": 1}
        for name, run in runs.items():
            _assert_line(lines[name][0], run.t, value(run), colours[name], "-")
        _assert_line(lines["reference"][0], t_ref, value(reference), "#000000", "--")
    # Altitude: quad solid and load dash-dot per controller, up = -z, ground shaded below 0.
    altitude = axes[2, 0]
    lines = _lines(altitude)
    assert altitude.get_ylabel() == "altitude -z [m]"
    for name, run in runs.items():
        quad, load = lines[name]
        _assert_line(quad, run.t, -run.quad_position[:, 2], colours[name], "-")
        _assert_line(load, run.t, -run.load_position[:, 2], colours[name], "-.")
    _assert_line(lines["reference"][0], t_ref, np.full(7, 2.0))
    ground = [p for p in altitude.patches if p.get_label() == "ground (z = 0)"]
    assert len(ground) == 1 and ground[0].get_extents().height > 0
    assert max(ground[0].get_path().transformed(ground[0].get_patch_transform())
               .vertices[:, 1]) == 0.0
    # Commands with Table 1's bounds: roll and pitch rate +-pi rad/s, thrust -62.8 .. -15.7 N.
    commands = {(2, 1): (0, "roll rate [rad/s]", limits.roll_rate_max),
                (3, 1): (1, "pitch rate [rad/s]", limits.pitch_rate_max),
                (3, 0): (2, "T [N] (negative = up)", None)}
    for (i, j), (column, ylabel, bound) in commands.items():
        ax = axes[i, j]
        lines = _lines(ax)
        assert ax.get_ylabel() == ylabel and set(lines) == {"NMPC", "LQR", "Table 1 bound", ""}
        for name, run in runs.items():
            _assert_line(lines[name][0], run.t, run.inputs[:, column], colours[name])
        levels = _horizontal_levels(lines["Table 1 bound"] + lines[""])
        expected = [-bound, bound] if bound else [limits.thrust_min, limits.thrust_max]
        assert levels == pytest.approx(expected)
    # Each controller: one line in each of the 8 panels, two (quad and load) in the altitude one.
    for name in runs:
        assert sum(len(_lines(ax).get(name, [])) for ax in axes.flat) == 9
    # Time is labelled once, on the bottom row.
    assert [ax.get_xlabel() for ax in axes.flat] == [""] * 6 + ["time [s]"] * 2
    out = plot_time_histories(runs, tmp_path / "hover.png", reference, limits)
    _assert_drawn_png(out, 11.0, 11.0)


def test_wind_and_drag_draw_speed_and_force_magnitudes(tmp_path):
    t = np.linspace(0.0, 10.0, 201)
    gust = np.where(t < 5.0, 0.0, 3.5 * 0.5 * (1 - np.cos(np.pi * np.clip(t - 5.0, 0, 2) / 2)))
    wind = np.column_stack([gust, 0 * t, 0 * t])
    drag = 0.5 * 1.184 * 0.1 * wind * np.abs(wind)
    runs = {}
    for name, gain in (("NMPC", 0.05), ("LQR", 0.07)):
        quad = np.column_stack([gain * gust, 0 * t, -2.0 + 0 * t])
        runs[name] = _run(t, quad, np.column_stack([0.02 * gust, 0 * t]),
                          wind_velocity=wind, quad_drag=(1 + gain) * drag, load_drag=0.5 * drag)
    fig = wind_and_drag_figure(runs)
    top, bottom = fig.axes[:2]
    assert top.get_ylabel() == "wind speed [m/s]" and bottom.get_ylabel() == "drag force [N]"
    assert bottom.get_xlabel() == "time [s]"
    colours = controller_colours(list(runs))
    for name, run in runs.items():
        _assert_line(_lines(top)[name][0], t, np.abs(gust), colours[name])
        vehicle, load = _lines(bottom)[name]
        _assert_line(vehicle, t, np.linalg.norm(run.quad_drag, axis=1), colours[name], "-")
        _assert_line(load, t, np.linalg.norm(run.load_drag, axis=1), colours[name], "-.")
    assert np.max(_lines(top)["NMPC"][0].get_ydata()) == pytest.approx(3.5)
    _assert_drawn_png(plot_wind_and_drag(runs, tmp_path / "gust.png"), 10.0, 7.0)


def _square_circuit() -> np.ndarray:
    """Inclined square: sides 5 m, corners at altitudes 2, 3, 4, 3 m, back to the start."""
    return np.array([[0, 0, -2], [5, 0, -3], [5, 5, -4], [0, 5, -3], [0, 0, -2]], dtype=float)


def test_waypoint_circuit_draws_paths_east_north_up_and_numbers_each_corner_once(tmp_path):
    corners = _square_circuit()
    t = np.linspace(0.0, 20.0, 401)
    exact = np.column_stack([np.interp(t, np.linspace(0, 20, 5), corners[:, i])
                             for i in range(3)])
    runs = {"NMPC": _run(t, exact + 0.05 * np.sin(t)[:, None], np.zeros((t.size, 2))),
            "LQR": _run(t, exact + 0.4 * np.sin(0.5 * t)[:, None],
                        0.1 * np.column_stack([np.sin(t), np.cos(t)]))}
    reference = FlightRecord(t, exact, exact + np.array([0, 0, L]))
    fig = waypoint_circuit_figure(runs, corners, reference)
    space, plan = fig.axes
    colours = controller_colours(list(runs))
    # Plan view from above: east (y) across, north (x) up.
    assert (plan.get_xlabel(), plan.get_ylabel()) == ("y (east) [m]", "x (north) [m]")
    lines = _lines(plan)
    for name, run in runs.items():
        _assert_line(lines[f"{name} quad"][0], run.quad_position[:, 1], run.quad_position[:, 0],
                     colours[name], "-")
        _assert_line(lines[f"{name} load"][0], run.load_position[:, 1], run.load_position[:, 0],
                     colours[name], "-.")
        # 3-D view: (east, north, altitude = -z).
        quad_3d = _lines(space)[f"{name} quad"][0].get_data_3d()
        np.testing.assert_array_equal(np.column_stack(quad_3d),
                                      run.quad_position[:, [1, 0, 2]] * [1, 1, -1])
    _assert_line(lines["reference"][0], exact[:, 1], exact[:, 0], "#000000", "--")
    _assert_line(lines["waypoints"][0], corners[:, 1], corners[:, 0])
    assert lines["waypoints"][0].get_marker() == "o"
    # Five corners, the last the first again: numbered 1 to 4 once each, at their points.
    labels = [(text.get_text().strip(), text.xy) for text in plan.texts]
    assert labels == [(str(k + 1), (corners[k, 1], corners[k, 0])) for k in range(4)]
    assert space.get_zlabel() == "altitude -z [m]"
    out = plot_waypoint_circuit(runs, tmp_path / "circuit.png", corners, reference)
    _assert_drawn_png(out, 14.0, 6.5)


def test_load_circle_draws_the_offset_seen_from_above(tmp_path):
    t = np.linspace(0.0, 6.0, 301)
    circle = np.column_stack([np.cos(2 * np.pi * t / 3), np.sin(2 * np.pi * t / 3)])
    hover = np.tile([0.0, 0.0, -2.0], (t.size, 1))
    runs = {"NMPC": _run(t, hover + 0.3 * np.column_stack([circle, 0 * t]), 0.8 * circle),
            "LQR": _run(t, hover + 0.35 * np.column_stack([circle, 0 * t]), 0.75 * circle)}
    reference = _run(t, hover, circle)
    fig = load_circle_figure(runs, reference)
    plane, space = fig.axes
    assert (plane.get_xlabel(), plane.get_ylabel()) == ("s (east) [m]", "r (north) [m]")
    lines = _lines(plane)
    colours = controller_colours(list(runs))
    for name, scale in (("NMPC", 0.8), ("LQR", 0.75)):
        # The offset (r, s) is the load relative to the quad, not the load's position.
        run = runs[name]
        _assert_line(lines[name][0], run.load_offset[:, 1], run.load_offset[:, 0], colours[name])
        np.testing.assert_allclose(run.load_offset[:, :2], scale * circle, atol=1e-12)
    _assert_line(lines["reference"][0], reference.load_offset[:, 1],
                 reference.load_offset[:, 0], "#000000", "--")
    _assert_line(lines["quad CoG"][0], [0.0], [0.0])
    reference_3d = np.column_stack(_lines(space)["load reference"][0].get_data_3d())
    np.testing.assert_allclose(reference_3d[:, 2], -reference.load_position[:, 2])
    out = plot_load_circle(runs, tmp_path / "circle.png", reference)
    _assert_drawn_png(out, 13.0, 6.5)


def test_plain_mappings_are_accepted(tmp_path):
    run = _hover_runs()["NMPC"]
    arrays = {"t": run.t, "quad_position": run.quad_position, "load_position": run.load_position}
    axes = np.array(time_histories_figure({"NMPC": arrays}).axes).reshape(4, 2)
    _assert_line(_lines(axes[0, 0])["NMPC"][0], run.t, run.quad_position[:, 0])
    # Without inputs the command panels say so instead of drawing a line.
    assert "NMPC" not in _lines(axes[3, 0])
    assert [text.get_text() for text in axes[3, 0].texts] == ["not recorded"]
    _assert_drawn_png(plot_time_histories({"NMPC": arrays}, tmp_path / "m.png"), 11.0, 11.0)


def test_colours_are_fixed_per_controller():
    a = controller_colours(["NMPC", "LQR", "PID"])
    b = controller_colours(["lqr", "nmpc"])
    assert a["NMPC"] == b["nmpc"] and a["LQR"] == b["lqr"]
    assert len(set(a.values())) == 3


def test_reference_record_hangs_the_load_on_the_cable():
    state = np.zeros(len(STATE_NAMES))
    state[[STATE_NAMES.index(name) for name in ("x", "y", "z", "r", "s")]] = (
        1.0, 2.0, -2.0, 0.3, -0.4)
    ref = reference_record(ConstantReference(state), np.linspace(0.0, 1.0, 5))
    # |rho| = l and (r, s) as given, to rounding (one sqrt of an O(1) number: ~1e-16).
    np.testing.assert_allclose(np.linalg.norm(ref.load_offset, axis=1), L, atol=1e-12)
    np.testing.assert_allclose(ref.load_offset[:, :2], [[0.3, -0.4]] * 5, atol=1e-12)
    assert np.all(ref.load_offset[:, 2] > 0.0)  # below the quad (z down)


def test_bad_input_is_rejected_with_field_and_range(tmp_path):
    t = np.linspace(0.0, 1.0, 4)
    with pytest.raises(ParameterError, match=r"FlightRecord\.load_position has shape \(4, 2\)"):
        FlightRecord(t, np.zeros((4, 3)), np.zeros((4, 2)))
    with pytest.raises(ParameterError, match=r"FlightRecord\.t .*strictly increasing"):
        FlightRecord(t[::-1], np.zeros((4, 3)), np.zeros((4, 3)))
    with pytest.raises(ParameterError, match=r"runs is invalid; allowed: a non-empty mapping"):
        plot_time_histories({}, tmp_path / "x.png")
    with pytest.raises(ParameterError, match=r"runs\['LQR'\] = \['speed'\] .*keys among"):
        plot_time_histories({"LQR": {"speed": t}}, tmp_path / "x.png")
    with pytest.raises(ParameterError, match=r"runs \['NMPC', 'LQR'\] have no wind_velocity"):
        plot_wind_and_drag(_hover_runs(), tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()
