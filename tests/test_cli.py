"""The ``slung-drake`` command line: list, run (every bundled scenario), errors, determinism."""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from slung_drake import cli
from slung_drake.cli import main
from slung_drake.controllers import team_names
from slung_drake.params.scenario import TeamScenario
from slung_drake.report import compare
from slung_drake.report import outputs as runner
from slung_drake.report.compare import PAPER_ERA_ROWS, paper_scenarios
from slung_drake.scenario import bundled_scenarios, load_scenario, resolve_scenario
from slung_drake.simulation import flight
from slung_drake.simulation.metrics import METRIC_KEYS
from slung_drake.simulation.team_metrics import TEAM_METRIC_KEYS

ROOT = Path(__file__).resolve().parent.parent
TIMING_KEYS = {"solve_ms_median", "solve_ms_p95", "solve_ms_max", "wall_s", "realtime_factor"}


def test_list_names_every_bundled_scenario(capsys) -> None:
    assert main(["list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert sorted(line.split()[0] for line in out) == sorted(bundled_scenarios())


#: The bundled single-vehicle scenarios (a team's run: tests/test_team_flights.py).
SINGLE = sorted(name for name, path in bundled_scenarios().items()
                if not isinstance(load_scenario(path), TeamScenario))


@pytest.mark.parametrize("name", SINGLE)
def test_every_scenario_runs_end_to_end_with_its_controllers(name: str, tmp_path: Path,
                                                            capsys) -> None:
    assert main(["run", name, "--controller", "both", "--duration", "0.6",
                 "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "rmsd_quad_m" in out and "nmpc" in out and "lqr" in out
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    listed = load_scenario(resolve_scenario(name)).controllers
    assert set(metrics) == set(listed) >= {"nmpc", "lqr"}  # the file's list (some add geometric)
    for controller in listed:
        assert tuple(metrics[controller]) == METRIC_KEYS
        header = (tmp_path / f"signals_{controller}.csv").read_text().splitlines()[0]
        assert header.startswith("time,state.x") and "rotor_speeds.w1" in header
    assert metrics["nmpc"]["solve_ms_median"] is not None
    assert metrics["lqr"]["solve_ms_median"] is None
    assert (tmp_path / "time_histories.png").stat().st_size > 10_000
    assert (tmp_path / "replay.html").stat().st_size > 100_000
    info = json.loads((tmp_path / "run_info.json").read_text())
    assert info["scenario"] == name and info["duration_s"] == 0.6


def test_scenario_specific_plots(tmp_path: Path) -> None:
    for name, plot in (("wind_gust", "wind_and_drag.png"),
                       ("waypoint_square", "waypoint_circuit.png"),
                       ("load_circle", "load_circle.png")):
        assert main(["run", name, "--controller", "lqr", "--duration", "0.3",
                     "--out", str(tmp_path / name)]) == 0
        assert (tmp_path / name / plot).stat().st_size > 10_000


@pytest.mark.parametrize("flags, png, html", [(["--no-plots"], False, True),
                                              (["--no-replay"], True, False),
                                              (["--no-plots", "--no-replay"], False, False)])
def test_no_plots_and_no_replay_skip_only_those_outputs(flags: list[str], png: bool,
                                                         html: bool, tmp_path: Path,
                                                         caplog) -> None:
    # Drake's C++ log reaches Python's "drake" logger: listened to at INFO, the level of its
    # "Meshcat listening for connections" line, which a batch run's replay must not print.
    with caplog.at_level(logging.INFO, logger="drake"):
        assert main(["run", "load_displacement", "--controller", "lqr", "--duration", "0.2",
                     "--out", str(tmp_path), *flags]) == 0
    assert not [r for r in caplog.records if "listening" in r.getMessage()]
    assert (tmp_path / "metrics.json").is_file() and (tmp_path / "signals_lqr.csv").is_file()
    assert bool(list(tmp_path.glob("*.png"))) == png
    assert (tmp_path / "replay.html").is_file() == html


def test_same_scenario_twice_gives_identical_metrics(tmp_path: Path) -> None:
    runs = []
    for k in range(2):
        assert main(["run", "load_displacement", "--duration", "0.5",
                     "--out", str(tmp_path / str(k))]) == 0
        runs.append(json.loads((tmp_path / str(k) / "metrics.json").read_text()))
    for controller in ("nmpc", "lqr"):
        a, b = ({k: v for k, v in r[controller].items() if k not in TIMING_KEYS} for r in runs)
        assert a == b


def test_a_malformed_file_is_one_line_and_exit_code_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('duration = 5.0\n[load]\nmass = -2.0\n[reference]\nkind = "hover"\n')
    proc = subprocess.run([sys.executable, "-m", "slung_drake.cli", "run", str(bad)],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert f"{bad}: load.mass" in lines[0] and "(0, inf)" in lines[0]


def test_an_unknown_scenario_name_is_one_line_and_exit_code_2(capsys) -> None:
    assert main(["run", "no_such_scenario"]) == 2
    err = capsys.readouterr().err
    assert "bundled" in err and len(err.strip().splitlines()) == 1


def test_scenario_script_uses_the_same_runner(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "scenarios/load_displacement.py", "--controller",
                           "lqr", "--duration", "0.3", "--out", str(tmp_path)],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert tuple(json.loads((tmp_path / "metrics.json").read_text())["lqr"]) == METRIC_KEYS


@pytest.mark.parametrize("feedback", ["perfect", "estimated"])
def test_feedback_option_chooses_what_the_controller_sees(tmp_path: Path, feedback: str,
                                                          capsys) -> None:
    # load_displacement has no [estimator]: --feedback estimated adds the default filter.
    assert main(["run", "load_displacement", "--controller", "lqr", "--duration", "0.3",
                 "--feedback", feedback, "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())["lqr"]
    assert (metrics["estimation_rmse_position_m"] is not None) == (feedback == "estimated")
    header = (tmp_path / "signals_lqr.csv").read_text().splitlines()[0]
    assert ("estimate.x" in header) == (feedback == "estimated")


def test_lqr_demo_prints_a_table_and_writes_a_plot(tmp_path: Path, capsys) -> None:
    assert main(["lqr-demo", "--duration", "3", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "final load swing" in out and "min cable tension" in out
    png = tmp_path / "lqr_demo.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_compare_runs_every_scenario_and_writes_the_table(tmp_path: Path, capsys,
                                                          monkeypatch) -> None:
    # The table is what is checked: each scenario's figures and replay page (what `run` writes,
    # checked by the tests of `run`) are not drawn here.
    monkeypatch.setattr(runner, "write_plots", lambda *args: [])
    monkeypatch.setattr(runner, "write_replay", lambda *args: None)
    assert main(["compare", "--duration", "0.3", "--out", str(tmp_path)]) == 0
    written = (tmp_path / "compare.md").read_text()
    table = written[:written.index(compare.README_MARKERS[1])]
    rows = [line for line in table.splitlines() if line.startswith("| ") and "scenario" not in line]
    flown = sum(len(load_scenario(path).controllers) for path in paper_scenarios().values())
    assert flown == 3 * len(paper_scenarios())  # nmpc, lqr and geometric each
    assert len(rows) == flown + len(PAPER_ERA_ROWS)
    assert "| geometric |" in table
    assert "lqr, paper-era loop" in table
    assert "(0.064)" in table and "Ours (paper)" in capsys.readouterr().out
    data = json.loads((tmp_path / "compare.json").read_text())
    assert set(data["metrics"]) == set(paper_scenarios())
    assert "wind_gust_estimated" not in paper_scenarios()  # beyond the paper
    teams = written[written.index(compare.TEAM_MARKERS[0]):]  # every team file x controller
    team_rows = [line for line in teams.splitlines() if line.startswith("| team_")]
    assert len(team_rows) == len(team_names()) * len(compare.team_scenarios())
    assert set(data["teams"]["metrics"]) == set(compare.team_scenarios())


def test_compare_teams_flies_only_the_team_table_and_publishes_it_alone(
        tmp_path: Path, monkeypatch, capsys) -> None:
    """``compare --teams``: the paper's scenarios are not flown; ``--publish`` writes the
    team table between its markers only, and refuses files without them before flying."""
    flown: list[str] = []
    metrics = dict.fromkeys(TEAM_METRIC_KEYS, 0.0)

    def fake_run(scenario, controllers, *args, **kwargs) -> dict[str, SimpleNamespace]:
        flown.append(scenario.name)
        return {c: SimpleNamespace(metrics=metrics, stopped=None) for c in controllers}
    monkeypatch.setattr(compare, "run_scenario", fake_run)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "docs").mkdir()
    for path in (tmp_path / "README.md", tmp_path / "docs" / "compare.md"):
        path.write_text(f"{compare.README_MARKERS[0]}\npaper\n{compare.README_MARKERS[1]}\n")
    assert main(["compare", "--teams", "--publish", "--out", "out"]) == 2
    assert "lacks the table markers" in capsys.readouterr().err and not flown
    begin, end = compare.TEAM_MARKERS
    for path in (tmp_path / "README.md", tmp_path / "docs" / "compare.md"):
        path.write_text(path.read_text() + f"{begin}\n{end}\n")
    assert main(["compare", "--teams", "--publish", "--out", "out"]) == 0
    assert set(flown) == set(compare.team_scenarios())
    readme = (tmp_path / "README.md").read_text()
    assert "\npaper\n" in readme and "| team_figure_eight | geometric |" in readme
    assert json.loads((tmp_path / "out" / "compare.json").read_text()).keys() == {"teams"}
    assert cli.build_parser().parse_args(["compare"]).teams is False


def test_a_flight_that_leaves_the_model_envelope_is_stopped_and_reported(tmp_path: Path,
                                                                         capsys) -> None:
    # Pitched 89.98 degrees at the start: the ZYX Euler kinematics are singular there
    # (|cos theta| < 1e-3), so the run must end with its logs, metrics and a reason, not with
    # a traceback.
    scenario = tmp_path / "pitched.toml"
    scenario.write_text('duration = 1.0\n[reference]\nkind = "hover"\n'
                        '[initial]\nattitude = [0.0, 1.5705]\n')
    assert main(["run", str(scenario), "--controller", "lqr", "--no-replay",
                 "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "lqr: stopped at t = " in out and "gimbal_lock" in out
    stopped = json.loads((tmp_path / "out" / "run_info.json").read_text())["stopped"]["lqr"]
    assert (stopped["kind"], stopped["block"]) == ("gimbal_lock", "plant")
    assert stopped["time_s"] == 0.0 and "singularity" in stopped["message"]
    assert "lqr" in json.loads((tmp_path / "out" / "metrics.json").read_text())


def test_a_load_flung_over_the_quads_plane_flies_on(tmp_path: Path) -> None:
    # Scenario 1's LQR through the paper-era per-rotor clipping mixer flips the quad and flings
    # the load over its horizontal plane at 1.97 s (where the (r, s) chart ends and runs used
    # to stop): the cable holds it there, and the flight goes on to its end. 2.3 s: the
    # tumbling, falling quad after that takes integrator steps of ~7e-5 s (measured), 20 s of
    # CPU for the next 0.4 s of flight.
    assert main(["run", "load_displacement", "--controller", "lqr", "--duration", "2.3",
                 "--mixer", "clip", "--no-plots", "--no-replay", "--out", str(tmp_path)]) == 0
    assert json.loads((tmp_path / "run_info.json").read_text())["stopped"]["lqr"] is None
    with (tmp_path / "signals_lqr.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert float(rows[-1]["time"]) == pytest.approx(2.3, abs=0.011)
    above = [float(r["load_position.z"]) < float(r["quad_state.z"]) for r in rows]
    assert any(above)  # z down: the load above the quad


# --- Input problems: one line on stderr, exit code 2, nothing written --------------------------

SCENARIO = b'duration = 1.0\n[reference]\nkind = "hover"\n'  # a valid minimal scenario


def _write(name: str, content: bytes) -> Callable[[Path], Any]:
    return lambda tmp: (tmp / name).write_bytes(content)


def _make_folder(name: str) -> Callable[[Path], Any]:
    return lambda tmp: (tmp / name).mkdir()


def _nothing(tmp: Path) -> None:
    return None


# Bad scenario files, flown without --out (a default runs/ folder would appear in the working
# folder): (setup, the file). The line must name the file.
BAD_FILES = {
    "not UTF-8 (Latin-1 e-acute)": (_write("latin1.toml", b'description = "caf\xe9"\n' + SCENARIO),
                                    "latin1.toml"),
    "binary garbage": (_write("garbage.toml", bytes(range(256))), "garbage.toml"),
    "binary garbage that is valid UTF-8": (_write("nul.toml", b"\x00\x01\x02" * 40), "nul.toml"),
    "a folder": (_make_folder("folder.toml"), "folder.toml"),
    "a folder without .toml": (_make_folder("scenes"), "scenes"),
    "a missing file": (_nothing, "missing.toml"),
    "name is a path": (_write("up.toml", b'name = "../../x"\n' + SCENARIO), "up.toml"),
    "name is absolute": (_write("abs.toml", b'name = "/tmp/x"\n' + SCENARIO), "abs.toml"),
    "name is hidden": (_write("dot.toml", b'name = ".x"\n' + SCENARIO), "dot.toml"),
}

# Every numeric option of every subcommand, with values it must refuse.
DURATIONS = ("-1", "0", "nan", "inf", "-inf", "abc", "", "3600.5")
NUMERIC_OPTIONS = {
    ("run", "--duration"): (["run", "load_displacement"], DURATIONS),
    ("compare", "--duration"): (["compare"], DURATIONS),
    ("lqr-demo", "--duration"): (["lqr-demo"], DURATIONS),
    ("lqr-demo", "--r0"): (["lqr-demo"], ("2.0", "-2.0", "1.5", "nan", "inf", "-inf", "abc", "")),
    ("sweep", "--duration"): (["sweep", "load_robustness"], DURATIONS),
    ("sweep", "--workers"): (["sweep", "load_robustness"], ("0", "-1", "1.5", "abc", "", "1025")),
}

# Every case: (setup, argv with {tmp} for the test's folder, what the line must name).
MALFORMED: dict[str, tuple[Callable[[Path], Any], list[str], str]] = {
    **{f"scenario file: {kind}": (setup, ["run", f"{{tmp}}/{name}"], f"{{tmp}}/{name}")
       for kind, (setup, name) in BAD_FILES.items()},
    **{f"{command} {option}={value}": (_nothing, [*head, f"{option}={value}"], option)
       for (command, option), (head, values) in NUMERIC_OPTIONS.items() for value in values},
    "a malformed file is found before --out is made": (
        _write("bad.toml", b"duration = -1.0\n"), ["run", "{tmp}/bad.toml", "--out", "{tmp}/new"],
        "{tmp}/bad.toml"),
    "--out is a file": (_write("taken", b""), ["run", "load_displacement", "--out", "{tmp}/taken"],
                        "--out"),
    "--out under a file": (_write("taken", b""), ["lqr-demo", "--out", "{tmp}/taken/sub"], "--out"),
    "--out empty": (_nothing, ["compare", "--out="], "--out"),
    "default runs/ is a file": (_write("runs", b""), ["lqr-demo"], "--out"),
    "unknown controller": (_nothing, ["run", "load_displacement", "--controller", "pid"],
                           "--controller"),
    "--solver for controllers that take none": (
        _nothing, ["run", "load_displacement", "--controller", "lqr", "geometric", "--solver",
                   "rti"], "--solver"),
    # Weights no Riccati equation can be solved with (nothing weighted): refused when the file
    # is read, whichever controller the file lists (--controller may choose the other).
    **{f"weights without a Riccati solution ({controller})": (
        _write(f"zero_q_{controller}.toml",
               f'controllers = ["{controller}"]\n'.encode() + SCENARIO
               + b"[weights]\nstate_diag = [" + b", ".join([b"0.0"] * 12) + b"]\n"),
        ["run", f"{{tmp}}/zero_q_{controller}.toml"], "weights.state_diag")
       for controller in ("lqr", "nmpc")},
}


def _tree(root: Path) -> list[Path]:
    """Everything under ``root``: what a refused command must leave unchanged."""
    return sorted(root.rglob("*"))


def _refused(argv: list[str], capsys) -> str:
    """Run the CLI on bad input; assert exit code 2 and one stderr line, and return that line."""
    try:
        code = main(argv)
    except SystemExit as exit_:  # argparse's refusals
        code = exit_.code
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("slung-drake: error: "), err
    return lines[0]


def test_the_malformed_cases_cover_every_numeric_option() -> None:
    commands = next(a for a in cli.build_parser()._actions
                    if isinstance(a, argparse._SubParsersAction)).choices
    typed = {(name, action.option_strings[0]) for name, parser in commands.items()
             for action in parser._actions if action.type not in (None, cli._out_folder)}
    assert typed == set(NUMERIC_OPTIONS)


@pytest.mark.parametrize("case", MALFORMED)
def test_a_malformed_input_is_one_line_exit_code_2_and_writes_nothing(
        case: str, tmp_path: Path, monkeypatch, capsys) -> None:
    setup, argv, names = MALFORMED[case]
    setup(tmp_path)
    monkeypatch.chdir(tmp_path)
    before = _tree(tmp_path)
    line = _refused([arg.format(tmp=tmp_path) for arg in argv], capsys)
    assert names.format(tmp=tmp_path) in line
    assert any(word in line for word in ("allowed", "expected a number in", "choose from"))
    assert _tree(tmp_path) == before


def test_lqr_demo_refuses_a_load_beyond_the_cable_in_the_scenario_files_words(capsys) -> None:
    line = _refused(["lqr-demo", "--r0", "2.0"], capsys)
    assert line == "slung-drake: error: argument --r0: 2.0 is outside the allowed range (-1.5, 1.5)"
    line = _refused(["lqr-demo", "--duration", "nan"], capsys)
    assert line.endswith("--duration: nan is outside the allowed range (0, 3600]")


def test_an_unreadable_scenario_file(tmp_path: Path, monkeypatch, capsys) -> None:
    secret = tmp_path / "secret.toml"
    secret.write_bytes(SCENARIO)
    secret.chmod(0)
    if os.access(secret, os.R_OK):
        # Root reads it regardless of its mode: the file loads. The refusal a user would get
        # is then checked with the answer the OS gives them.
        assert load_scenario(secret).name == "secret"

        def denied(self: Path, *args: Any, **kwargs: Any) -> str:
            raise PermissionError(13, "Permission denied", str(self))
        monkeypatch.setattr(Path, "read_text", denied)
    monkeypatch.chdir(tmp_path)
    before = _tree(tmp_path)
    line = _refused(["run", str(secret)], capsys)
    assert f"{secret}: file: cannot be read (Permission denied)" in line
    assert _tree(tmp_path) == before


def test_out_in_a_folder_that_is_not_writable(tmp_path: Path, monkeypatch, capsys) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    if os.access(locked, os.W_OK):
        # Root writes anywhere: the folder is accepted. The refusal a user would get is then
        # checked with the answer the OS gives them.
        assert cli._out_folder_problem(locked / "sub") is None
        real_access = os.access
        monkeypatch.setattr(os, "access", lambda path, mode: (
            Path(path) != locked and real_access(path, mode)))
    monkeypatch.chdir(tmp_path)
    before = _tree(tmp_path)
    for argv in (["run", "load_displacement", "--out", str(locked / "sub")],
                 ["lqr-demo", "--out", str(locked)]):
        line = _refused(argv, capsys)
        assert f"--out: {locked} is not writable" in line
    assert _tree(tmp_path) == before


def test_an_existing_folder_is_a_valid_out_empty_or_not(tmp_path: Path) -> None:
    (tmp_path / "old_metrics.json").write_text("{}")
    for folder in (tmp_path, tmp_path / "new" / "deeper"):
        args = cli.build_parser().parse_args(["lqr-demo", "--out", str(folder)])
        assert args.out == folder


def test_default_output_folders_never_collide(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    quick = [cli._make_out_folder(None, "x") for _ in range(2)]  # most likely the same second
    assert quick[0] != quick[1] and all(f.is_dir() and f.parent == cli.RUNS for f in quick)
    monkeypatch.setattr(cli, "_stamp", lambda: "20250101-120000")
    same_second = [cli._make_out_folder(None, "y").name for _ in range(3)]
    assert same_second == ["y-20250101-120000", "y-20250101-120000-2", "y-20250101-120000-3"]


# --- Strict JSON --------------------------------------------------------------------------------

def _strict_json(path: Path) -> Any:
    """The file's data, failing on any NaN or Infinity token."""
    def refuse(token: str) -> None:
        raise AssertionError(f"{path.name} contains {token}")
    return json.loads(path.read_text(), parse_constant=refuse)


def test_write_json_turns_non_finite_numbers_into_null(tmp_path: Path) -> None:
    data = {"a": math.inf, "b": [math.nan, 1.5, (-math.inf,)], "c": {"d": None, "e": 2}}
    assert _strict_json(runner.write_json(data, tmp_path / "x.json")) == {
        "a": None, "b": [None, 1.5, [None]], "c": {"d": None, "e": 2}}


def test_metrics_json_is_strict_when_a_metric_is_infinite(tmp_path: Path, monkeypatch,
                                                          capsys) -> None:
    # A run whose wall time reads 0 has realtime_factor = inf (metrics.compute_metrics).
    real = flight.compute_metrics
    monkeypatch.setattr(flight, "compute_metrics",
                        lambda log, limits, length, wall_s: real(log, limits, length, 0.0))
    assert main(["run", "load_displacement", "--controller", "lqr", "--duration", "0.2",
                 "--out", str(tmp_path)]) == 0
    table = capsys.readouterr().out
    assert next(line for line in table.splitlines() if "realtime_factor" in line).endswith("inf")
    assert _strict_json(tmp_path / "metrics.json")["lqr"]["realtime_factor"] is None
    assert _strict_json(tmp_path / "run_info.json")["duration_s"] == 0.2


def test_compare_json_is_strict_when_a_metric_is_not_finite(tmp_path: Path, monkeypatch) -> None:
    metrics = {**dict.fromkeys(METRIC_KEYS + TEAM_METRIC_KEYS, 0.0), "ground_contact_s": None,
               "load_settling_s": None, "rmsd_quad_m": math.nan, "realtime_factor": math.inf}

    def fake_run(scenario, controllers, *args, **kwargs) -> dict[str, SimpleNamespace]:
        return {c: SimpleNamespace(metrics=metrics, stopped=None) for c in controllers}
    monkeypatch.setattr(compare, "run_scenario", fake_run)
    # Only the paper-era row is flown (by compare itself): briefly.
    assert main(["compare", "--duration", "0.3", "--out", str(tmp_path)]) == 0
    data = _strict_json(tmp_path / "compare.json")
    assert data["metrics"]["load_circle"]["nmpc"]["realtime_factor"] is None
    assert data["metrics"]["load_circle"]["nmpc"]["rmsd_quad_m"] is None


@pytest.mark.parametrize(("edit", "key"), [
    (("duration = 40.0", "duration = 5.0"), "duration"),
    (("goal = [10.0, 0.0, -3.0]", "goal = [10.0, 0.0, 3.0]"), "plan.goal"),
    (('kind = "plan"', 'kind = "plan"\nstart_time = 2.0'), "reference.start_time"),
])
def test_a_course_without_a_plan_is_one_line_exit_2_and_writes_nothing(
        tmp_path, capsys, edit, key) -> None:
    """`run` on a course whose plan ends after the flight, whose goal is in the ground, or
    whose plan reference carries a key of its own: one line on stderr naming the key, exit
    2, no output folder (the plan is made before the folder)."""
    text = resolve_scenario("window").read_text().replace(*edit)
    path = tmp_path / "course.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-replay"]) == 2
    lines = [line for line in capsys.readouterr().err.strip().splitlines()
             if "INFO" not in line]  # Drake's own log lines from a GCS solve
    assert len(lines) == 1 and lines[0].startswith("slung-drake: error: ") and key in lines[0]
    assert not out.exists()
