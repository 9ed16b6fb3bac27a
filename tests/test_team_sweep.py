"""Sweeps of team scenarios: vehicle paths, scale factors, the team size, flights and resume.

The spec tests only expand and validate (no flight); the flights are 0.3 s long, so that each
sweep takes seconds: what is checked is the sweep machinery on teams, not the controllers.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from slung_drake.controllers import team_names
from slung_drake.params.team import TeamMember, even_team
from slung_drake.scenario import ScenarioError, load_scenario, team_start
from slung_drake.simulation.team_metrics import TEAM_METRIC_KEYS, VEHICLE_METRIC_KEYS
from slung_drake.sweep.report import write_report
from slung_drake.sweep.run import read_results, result_fields, run_sweep
from slung_drake.sweep.spec import load_sweep

ROOT = Path(__file__).resolve().parent.parent
PLATE = ROOT / "scenarios" / "team_plate.toml"


def sweep_file(tmp_path: Path, body: str, base: str = "team_plate",
               head: str = "") -> Path:
    """A sweep of the base scenario ``base`` (a bundled name or a file) with ``body``."""
    path = tmp_path / "sweep.toml"
    path.write_text(f'scenario = "{base}"\n{head}\n{body}')
    return path


def plate_with_cables(tmp_path: Path, lengths: tuple[float, ...]) -> Path:
    """team_plate with its cables' lengths ``lengths`` [m] (as a file next to the sweep)."""
    text = PLATE.read_text()
    for length in lengths:
        text = text.replace("cable_length = 1.0\n", f"cable_length = {length!r}#\n", 1)
    path = tmp_path / "plate.toml"
    path.write_text(text.replace("#\n", "\n"))
    return path


# --- Paths and their errors ----------------------------------------------------------------------
REFUSED = {
    "unknown payload key": ('"payload.masss" = [1.0]', "variant 0", "payload.masss"),
    "vehicle index beyond the team": ('"vehicles[3].cable_length" = [1.0]',
                                      "grid.vehicles[3].cable_length",
                                      "vehicles[0] to vehicles[2]"),
    "[*] on a section that is not a list": ('"payload[*].mass" = [1.0]', "grid.payload[*].mass",
                                            "after vehicles only"),
    "[i] on a section that is not a list": ('"team[0].min_tension" = [1.0]',
                                            "grid.team[0].min_tension", "after vehicles only"),
    "vehicles without an index": ('"vehicles.cable_length" = [1.0]', "grid.vehicles.cable_length",
                                  "vehicles[*].key"),
    "the vehicles as a whole": ('"vehicles" = [[]]', "grid.vehicles", "vehicles.count"),
    "list element beyond the list": ('"vehicles[0].attachment[3]" = [1.0]',
                                     "grid.vehicles[0].attachment[3]", "a list of 3"),
    "element of a number": ('"vehicles[*].cable_length[0]" = [1.0]',
                            "grid.vehicles[*].cable_length[0]", "not a list"),
    "scale on a string": ('"payload.shape" = {scale = [2.0]}', "grid.payload.shape:scale",
                          "not a number or a list of numbers"),
    "scale on a list of lists": ('"reference.yaw_schedule" = {scale = [2.0]}',
                                 "grid.reference.yaw_schedule:scale", "not a number"),
    "scale on a key the base lacks": ('"gust.amplitude" = {scale = [2.0]}',
                                      "grid.gust.amplitude:scale", "no value in the base"),
    "a factor that is not a number": ('"payload.mass" = {scale = ["x"]}',
                                      "grid.payload.mass:scale", "a finite number"),
    "factors not a list": ('"payload.mass" = {scale = 2.0}', "grid.payload.mass.scale",
                           "non-empty list"),
    "a scaled team size": ('"vehicles.count" = {scale = [2.0]}', "grid.vehicles.count",
                           "cannot be scaled"),
    "a team size beyond the reader's": ('"vehicles.count" = [7]', "grid.vehicles.count",
                                        "an integer in [1, 6]"),
    "a team size that is not an integer": ('"vehicles.count" = [3.5]', "grid.vehicles.count",
                                           "an integer in [1, 6]"),
    "a team too crowded to start": ('"vehicles.count" = [6]', 'variant 0 {"vehicles.count": 6}',
                                    "min_vehicle_distance"),
    "one vehicle and every vehicle": ('"vehicles[*].cable_length" = [1.0]\n'
                                      '"vehicles[1].cable_length" = [1.1]',
                                      "vehicles[1].cable_length: overlaps", "once"),
}


@pytest.mark.parametrize("case", REFUSED)
def test_a_wrong_team_path_is_one_line_naming_the_key(case: str, tmp_path: Path) -> None:
    body, key, allowed = REFUSED[case]
    path = sweep_file(tmp_path, f"[grid]\n{body}\n")
    with pytest.raises(ScenarioError) as caught:
        load_sweep(path)
    line = str(caught.value)
    assert "\n" not in line and line.startswith(f"{path}: ") and key in line, line
    assert "allowed" in line and allowed in line, line


@pytest.mark.parametrize("body", ['"vehicles[0].cable_length" = [1.0]',
                                  '"vehicles.count" = [2]', '"payload.mass" = [1.0]',
                                  '"team.min_tension" = [2.0]'])
def test_a_team_key_on_a_single_vehicle_sweep_is_refused(body: str, tmp_path: Path) -> None:
    path = sweep_file(tmp_path, f"[grid]\n{body}\n", base="load_displacement")
    with pytest.raises(ScenarioError, match="is a team key but the base scenario has one "
                                            "vehicle; allowed"):
        load_sweep(path)


def test_vehicle_paths_write_one_vehicle_every_vehicle_and_list_elements(tmp_path: Path) -> None:
    sweep = load_sweep(sweep_file(tmp_path, """
[set]
"vehicles[2].restitution" = 0.5
[grid]
"vehicles[0].attachment[1]" = [0.05]
"vehicles[*].attachment[2]" = [-0.01]
"vehicles[1].cable_length" = [1.1, 1.2]
"payload.inertia[2]" = [0.07]
""", head="duration = 0.5"))
    assert [v.values["vehicles[1].cable_length"] for v in sweep.variants] == [1.1, 1.2]
    scenario = sweep.variants[1].scenario
    assert scenario.duration == 0.5 and sweep.team and sweep.controllers == team_names()
    np.testing.assert_array_equal(scenario.cable_lengths, [1.0, 1.2, 1.0])
    assert [m.restitution for m in scenario.members] == [0.0, 0.0, 0.5]
    np.testing.assert_array_equal(scenario.attachments, [[0.4, 0.05, -0.01],
                                                         [-0.2, 0.34641, -0.01],
                                                         [-0.2, -0.34641, -0.01]])
    assert scenario.payload.inertia == (0.03, 0.03, 0.07)


# --- Scaling --------------------------------------------------------------------------------------
def test_a_scale_multiplies_every_element_and_each_vehicle_its_own(tmp_path: Path) -> None:
    plate = plate_with_cables(tmp_path, (1.0, 1.1, 1.2))
    sweep = load_sweep(sweep_file(tmp_path, """
[set]
"payload.size" = {scale = 2.0}
[grid]
"payload.inertia" = {scale = [0.5, 1.5]}
"vehicles[*].cable_length" = {scale = [0.8]}
"payload.mass" = {scale = [1.5]}
""", base=plate.name))
    assert sweep.keys == ("payload.inertia:scale", "vehicles[*].cable_length:scale",
                          "payload.mass:scale")
    low, high = (v.scenario for v in sweep.variants)
    assert high.payload.inertia == pytest.approx((0.045, 0.045, 0.09), rel=1e-15)
    assert low.payload.inertia == pytest.approx((0.015, 0.015, 0.03), rel=1e-15)
    np.testing.assert_allclose(high.cable_lengths, [0.8, 0.88, 0.96], rtol=1e-15)
    assert high.payload.mass == pytest.approx(2.25) and high.payload.size == (1.2, 1.4, 0.06)
    assert sweep.variants[1].values == {"payload.inertia:scale": 1.5,
                                        "vehicles[*].cable_length:scale": 0.8,
                                        "payload.mass:scale": 1.5}


def test_a_scale_works_on_one_vehicle_and_on_defaults_the_file_leaves_out(tmp_path: Path) -> None:
    sweep = load_sweep(sweep_file(tmp_path, """
[grid]
"load.mass" = {scale = [0.5, 2.0]}
"vehicle.mass" = {scale = [1.1]}
[random]
count = 2
"initial.load_offset[0]" = {scale = {uniform = [0.5, 1.0]}}
""", base="load_displacement", head='controllers = ["lqr"]'))
    base = load_scenario(ROOT / "scenarios" / "load_displacement.toml")
    assert not sweep.team and len(sweep.variants) == 4
    for variant in sweep.variants:
        factor = variant.values["initial.load_offset[0]:scale"]
        assert 0.5 <= factor < 1.0
        assert variant.scenario.initial.load_offset[0] == base.initial.load_offset[0] * factor
        assert variant.scenario.vehicle.mass == pytest.approx(base.vehicle.mass * 1.1)
    assert [v.scenario.load.mass for v in sweep.variants[::2]] == [
        base.load.mass * 0.5, base.load.mass * 2.0]


# --- The team size --------------------------------------------------------------------------------
def test_a_team_of_k_is_even_on_the_mean_radius_with_the_mean_cable() -> None:
    members = (TeamMember(attachment=(0.0, 0.5, -0.1), cable_length=1.0, restitution=0.2),
               TeamMember(attachment=(-0.3, 0.0, -0.1), cable_length=1.4, restitution=0.0))
    assert even_team(members, 2) == members
    team = even_team(members, 5)
    attachments = np.array([m.attachment for m in team])
    np.testing.assert_allclose(np.hypot(attachments[:, 0], attachments[:, 1]), 0.4)
    np.testing.assert_allclose(attachments[:, 2], -0.1)
    azimuths = np.degrees(np.arctan2(attachments[:, 1], attachments[:, 0]))
    np.testing.assert_allclose(azimuths % 360.0, [(90.0 + 72.0 * k) % 360.0 for k in range(5)])
    assert {m.cable_length for m in team} == {1.2} and {m.restitution for m in team} == {0.1}
    centre = even_team((TeamMember(cable_length=1.2),) * 2, 3)  # a point payload's
    assert [m.attachment for m in centre] == [(0.0, 0.0, 0.0)] * 3


@pytest.mark.parametrize(("base", "count"), [("team_plate", 4), ("team_plate", 5),
                                             ("team_lift", 3), ("team_box_gust", 3)])
def test_a_sweeps_team_size_starts_every_vehicle_evenly_spaced(base: str, count: int,
                                                               tmp_path: Path) -> None:
    sweep = load_sweep(sweep_file(tmp_path, f'[set]\n"team.min_vehicle_distance" = 1.0\n'
                                  f'[grid]\n"vehicles.count" = [{count}]\n', base=base))
    scenario = sweep.variants[0].scenario
    assert scenario.num_vehicles == count
    payload, vehicles = team_start(scenario)
    offsets = vehicles[:, :2] - payload[:2]
    radius = np.hypot(offsets[:, 0], offsets[:, 1])
    np.testing.assert_allclose(radius, radius[0], atol=1e-12)
    gaps = np.linalg.norm(vehicles - np.roll(vehicles, -1, axis=0), axis=1)
    np.testing.assert_allclose(gaps, 2.0 * radius[0] * math.sin(math.pi / count), atol=1e-12)
    assert gaps.min() >= scenario.team.min_vehicle_distance


def test_the_team_size_is_made_first_so_every_vehicle_key_applies_to_the_new_team(
        tmp_path: Path) -> None:
    sweep = load_sweep(sweep_file(tmp_path, """
[set]
"team.min_vehicle_distance" = 1.0
"vehicles[3].restitution" = 0.3
[grid]
"vehicles.count" = [4]
"vehicles[*].cable_length" = {scale = [1.2]}
"""))
    scenario = sweep.variants[0].scenario
    np.testing.assert_allclose(scenario.cable_lengths, [1.2] * 4)
    assert [m.restitution for m in scenario.members] == [0.0, 0.0, 0.0, 0.3]


# --- The bundled team sweep -----------------------------------------------------------------------
def test_the_bundled_team_robustness_sweep_is_the_full_factorial_relative_to_its_base() -> None:
    sweep = load_sweep(ROOT / "sweeps" / "team_robustness.toml")
    base = load_scenario(sweep.base)
    assert sweep.team and sweep.controllers == team_names()  # every team controller
    assert len(sweep.variants) == 3 * 3 * 3 * 2
    assert sweep.keys == ("payload.mass:scale", "payload.inertia:scale",
                          "vehicles[*].cable_length:scale", "vehicles.count")
    found = {(v.scenario.payload.mass / base.payload.mass,
              v.scenario.payload.inertia[2] / base.payload.inertia[2],
              float(np.mean(v.scenario.cable_lengths) / np.mean(base.cable_lengths)),
              v.scenario.num_vehicles) for v in sweep.variants}
    assert {tuple(round(x, 12) for x in f) for f in found} == {
        (m, i, c, n) for m in (0.5, 1.0, 1.5) for i in (0.5, 1.0, 1.5)
        for c in (0.8, 1.0, 1.2) for n in (3, 4)}


# --- Flights on a real LocalCluster ---------------------------------------------------------------
TINY = """
[grid]
"payload.mass" = {scale = [0.8, 1.2]}
"""


def test_a_team_sweep_flies_on_dask_with_the_team_columns_and_report(tmp_path: Path) -> None:
    sweep = load_sweep(sweep_file(tmp_path, TINY, head="duration = 0.3"))
    out = tmp_path / "out"
    rows = run_sweep(sweep, out, workers=2, stream=io.StringIO())
    assert [(r["index"], r["controller"]) for r in rows] == [
        (str(i), c) for i in range(2) for c in team_names()]
    assert {r["status"] for r in rows} == {"ok"}
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert header == result_fields(sweep) and header[-len(TEAM_METRIC_KEYS):] == list(
        TEAM_METRIC_KEYS)
    assert "rmsd_quad_m" not in header and "vehicles" not in header
    assert all(float(r["rmsd_payload_m"]) > 0.0 and r["min_vehicle_distance_m"] for r in rows)
    for row in rows:  # each flight's per-vehicle metrics beside the rows
        vehicles = json.loads((out / "vehicles" / f"{row['flight']}.json").read_text())
        assert len(vehicles) == 3 and set(vehicles[0]) == set(VEHICLE_METRIC_KEYS)
    table = write_report(sweep, rows, out)
    assert table.splitlines()[0].startswith(
        "| controller | flights | success | ok / envelope / timeout / error | RMSD payload m |")
    assert all(f"| {c} | 2 | 100% | 2 / 0 / 0 / 0 |" in table for c in team_names())
    assert (out / "sweep_payload.mass_scale.png").stat().st_size > 10_000


def test_resume_of_a_team_sweep_flies_only_the_missing_flights(tmp_path: Path) -> None:
    sweep = load_sweep(sweep_file(tmp_path, TINY, head='duration = 0.3\ncontrollers = '
                                  '["geometric"]'))
    out = tmp_path / "out"
    first = run_sweep(sweep, out, workers=1, stream=io.StringIO())
    results = out / "results.csv"
    lines = results.read_text().splitlines(keepends=True)
    results.write_text("".join(lines[:2]))  # as if killed after the first flight
    stream = io.StringIO()
    again = run_sweep(sweep, out, workers=1, resume=True, stream=stream)
    assert "resuming, 1 of 2 flights already in" in stream.getvalue()
    assert "sweep: 1/1 done" in stream.getvalue()
    assert again[0] == first[0]  # kept, its timings included
    assert [r["flight"] for r in again] == [r["flight"] for r in first]
    assert read_results(results) == {r["flight"]: r for r in again}
