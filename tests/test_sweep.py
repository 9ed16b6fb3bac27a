"""Sweeps: the file's rules, deterministic rows on a real LocalCluster, failures, resume.

The flights are short (0.5-1 s simulated) so that each sweep takes seconds; what is checked is
the sweep machinery, not the controllers (their flights are tested elsewhere).
"""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import sweep_faults
from dask.distributed import Client

from slung_drake.cli import main
from slung_drake.params import CostWeights
from slung_drake.scenario import ScenarioError
from slung_drake.simulation.metrics import METRIC_KEYS
from slung_drake.sweep import run as sweep_run
from slung_drake.sweep.flight_process import SINGLE_THREADED_BLAS
from slung_drake.sweep.report import write_report
from slung_drake.sweep.run import (
    FlightTask,
    fly_task,
    local_cluster,
    read_results,
    run_sweep,
)
from slung_drake.sweep.spec import load_sweep

ROOT = Path(__file__).resolve().parent.parent
#: Measured, not flown: the only columns that may differ between two runs of one flight.
TIMING_KEYS = {"solve_ms_median", "solve_ms_p95", "solve_ms_max", "wall_s", "realtime_factor"}
FOUR_FLIGHTS = """
name = "four"
scenario = "load_displacement"
controllers = ["nmpc", "lqr"]
duration = 0.5
[grid]
"load.mass" = [1.0, 2.0]
"""


def write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def flown(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    """The rows without the measured timing columns."""
    return [{k: v for k, v in row.items() if k not in TIMING_KEYS} for row in rows]


# --- The file: variants, draws, keys ------------------------------------------------------------
def test_the_bundled_sweeps_load_with_the_variants_the_issue_asks_for() -> None:
    # This source tree's sweeps (an editable install elsewhere maps bundled names to its own
    # tree; tests/test_packaging.py checks that the names map here). team_robustness:
    # tests/test_team_sweep.py.
    sweeps = {path.stem: load_sweep(path) for path in sorted((ROOT / "sweeps").glob("*.toml"))}
    assert set(sweeps) == {"load_robustness", "gust_robustness", "model_robustness",
                           "team_robustness", "identification_class"}
    load = sweeps["load_robustness"]
    masses = {v.scenario.load.mass for v in load.variants}
    cables = {v.scenario.load.cable_length for v in load.variants}
    assert len(load.variants) >= 40 and load.controllers == ("nmpc", "lqr")
    assert (min(masses), max(masses), min(cables), max(cables)) == (0.5, 2.5, 0.75, 2.5)
    assert {v.scenario.initial.load_offset for v in load.variants} == {(0.6, 0.0)}  # [set]
    # hanging still, the longest cable's load is 1 m above the ground (z down, ground z = 0)
    assert {v.scenario.reference.position[2] + v.scenario.load.cable_length
            for v in load.variants if v.scenario.load.cable_length == 2.5} == {-1.0}
    gust = sweeps["gust_robustness"]
    amplitudes = {v.scenario.gust.amplitude for v in gust.variants}
    assert len(amplitudes) == len(gust.variants) == 25
    assert all(a[2] == 0.0 for a in amplitudes)  # the base gust's vertical component is kept
    assert {v.scenario.name for v in gust.variants} == {"wind_gust"}
    # issue 20: beliefs -40 % .. +40 % of the 1.5 kg, 1.5 m truth, adaptation off and on,
    # identification on for all, every start held by the true cable
    model = sweeps["model_robustness"]
    beliefs = {(v.scenario.believed_load.mass, v.scenario.believed_load.cable_length,
                v.scenario.adaptive) for v in model.variants}
    assert beliefs == {(m, l, a) for m in (0.9, 1.5, 2.1) for l in (0.9, 1.5, 2.1)
                       for a in (False, True)}
    assert {(v.scenario.load.mass, v.scenario.load.cable_length) for v in model.variants} == {
        (1.5, 1.5)}
    assert {v.scenario.identify for v in model.variants} == {("load_mass", "cable_length")}
    # issue 31: its sibling across the class, each draw flown by the EKF and the MHE,
    # adaptation off and on; beliefs relative to each draw's truth; the load's lowest point
    # at least 1 m above the ground
    cls = sweeps["identification_class"]
    assert len(cls.variants) == 48 and cls.controllers == ("nmpc", "lqr")
    settings = {(v.scenario.estimator.identification_method, v.scenario.adaptive)
                for v in cls.variants}
    assert settings == {(m, a) for m in ("ekf", "mhe") for a in (False, True)}
    for v in cls.variants:
        truth, belief, start = v.scenario.load, v.scenario.believed_load, v.scenario.initial
        assert 0.5 <= truth.mass <= 2.0 and 0.75 <= truth.cable_length <= 2.0
        assert 0.6 <= belief.mass / truth.mass <= 1.1
        assert 0.6 <= belief.cable_length / truth.cable_length <= 1.4
        assert 0.3 <= start.load_offset[0] <= 0.6
        assert start.position[2] + truth.cable_length <= -1.0
        assert v.scenario.reference.position == start.position
    # the same draws under every setting
    assert len({(v.scenario.load.mass, v.scenario.load.cable_length)
                for v in cls.variants}) == 12


def test_a_factor_of_another_path_multiplies_that_path_s_variant_value(tmp_path: Path) -> None:
    """``{scale = ..., of = "path"}``: the value is the factor times the variant's own value
    at the other path (written after it, whichever table sets either), its column
    ``path/other``; the other path itself, a non-string and vehicles.count are refused in one
    line naming the key."""
    sweep = load_sweep(write(tmp_path, FOUR_FLIGHTS.replace(
        '"load.mass" = [1.0, 2.0]',
        '"load.mass" = [1.0, 2.0]\n"model.load_mass" = {scale = [0.5, 1.5], of = "load.mass"}')))
    got = [(v.scenario.load.mass, v.scenario.believed_load.mass) for v in sweep.variants]
    assert got == [(1.0, 0.5), (1.0, 1.5), (2.0, 1.0), (2.0, 3.0)]
    assert "model.load_mass/load.mass" in sweep.keys
    assert [v.values["model.load_mass/load.mass"] for v in sweep.variants] == [0.5, 1.5] * 2
    for entry, key in (('{scale = [0.5], of = "model.load_mass"}', "of"),
                       ('{scale = [0.5], of = 3}', "of"),
                       ('{scale = [0.5], of = "vehicles.count"}', "of")):
        text = FOUR_FLIGHTS.replace('"load.mass" = [1.0, 2.0]',
                                    f'"load.mass" = [1.0, 2.0]\n"model.load_mass" = {entry}')
        with pytest.raises(ScenarioError) as error:
            load_sweep(write(tmp_path, text))
        assert f"model.load_mass.{key}" in str(error.value) and "\n" not in str(error.value)


def test_a_grid_is_the_cartesian_product_first_key_slowest(tmp_path: Path) -> None:
    sweep = load_sweep(write(tmp_path, FOUR_FLIGHTS.replace(
        '"load.mass" = [1.0, 2.0]',
        '"load.mass" = [1.0, 2.0]\n"initial.load_offset[1]" = [0.0, 0.1, 0.2]')))
    values = [tuple(v.values.values()) for v in sweep.variants]
    assert values == [(m, s) for m in (1.0, 2.0) for s in (0.0, 0.1, 0.2)]
    assert [v.scenario.initial.load_offset for v in sweep.variants[:3]] == [
        (1.0, 0.0), (1.0, 0.1), (1.0, 0.2)]  # element 0 is the base scenario's
    keys = [f.key for f in sweep.flights()]
    assert len(set(keys)) == len(keys) == 12
    assert keys == [f.key for f in load_sweep(sweep.path).flights()]  # stable


def test_random_draws_are_seeded_per_draw_and_independent_of_the_count(tmp_path: Path) -> None:
    text = """
scenario = "wind_gust"
controllers = ["lqr"]
[random]
count = {count}
seed = 11
"load.mass" = {{uniform = [0.5, 2.0]}}
"gust.amplitude[1]" = {{normal = [0.0, 1.0]}}
"nmpc.horizon" = {{choice = [20, 30]}}
"""
    few = load_sweep(write(tmp_path, text.format(count=3), "few.toml"))
    many = load_sweep(write(tmp_path, text.format(count=40), "many.toml"))
    assert [v.values for v in many.variants[:3]] == [v.values for v in few.variants]
    masses = [v.values["load.mass"] for v in many.variants]
    assert all(0.5 <= m < 2.0 for m in masses) and len(set(masses)) == 40
    assert {v.values["nmpc.horizon"] for v in many.variants} == {20, 30}
    assert [v.scenario.gust.amplitude[1] for v in many.variants] == [
        v.values["gust.amplitude[1]"] for v in many.variants]
    reseeded = load_sweep(write(tmp_path, text.format(count=3).replace("11", "12"), "b.toml"))
    assert [v.values for v in reseeded.variants] != [v.values for v in few.variants]


# --- Flights on a real LocalCluster ---------------------------------------------------------------
def test_two_workers_give_the_rows_of_one_worker(tmp_path: Path) -> None:
    sweep = load_sweep(write(tmp_path, FOUR_FLIGHTS))
    runs = {n: run_sweep(sweep, tmp_path / f"w{n}", workers=n) for n in (1, 2)}
    assert flown(runs[1]) == flown(runs[2])
    assert [(r["index"], r["controller"]) for r in runs[2]] == [
        ("0", "nmpc"), ("0", "lqr"), ("1", "nmpc"), ("1", "lqr")]
    assert {r["status"] for r in runs[2]} == {"ok"}
    assert all(r[k] != "" for r in runs[2] for k in ("rmsd_quad_m", "max_swing_m", "wall_s"))
    on_disk = read_results(tmp_path / "w2" / "results.csv")
    assert list(on_disk.values()) == runs[2]  # what was returned is what was written
    assert list(runs[2][0])[-len(METRIC_KEYS):] == list(METRIC_KEYS)  # every metrics.json key


def test_weights_no_controller_can_be_designed_with_are_refused_before_any_flight(
        tmp_path: Path, capsys) -> None:
    # A zero state weight is a number in range (weights are >= 0), but no LQR exists for it:
    # the variant is refused when the sweep is read, in one line, and nothing is flown.
    zero = [0.0] * len(CostWeights().state_diag)
    sweep_file = write(tmp_path, f"""
scenario = "load_displacement"
controllers = ["lqr"]
duration = 0.5
[grid]
"weights.state_diag" = [{list(CostWeights().state_diag)}, {zero}]
""")
    out = tmp_path / "out"
    assert main(["sweep", str(sweep_file), "--out", str(out)]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and "weights.state_diag" in lines[0] and "allowed" in lines[0]
    assert not out.exists()


def test_a_flight_that_fails_at_run_time_is_a_row_with_its_reason(tmp_path: Path,
                                                                   monkeypatch, capsys) -> None:
    # The failure is injected (tests/sweep_faults.py): the workers are threads of this process
    # (an in-process cluster, reached with --scheduler), whose flight processes are handed the
    # replaced fly_task, which raises for the 1 kg variant.
    monkeypatch.setattr(sweep_run, "fly_task", sweep_faults.fail_the_1kg_flight)
    sweep_file = write(tmp_path, """
scenario = "load_displacement"
controllers = ["lqr"]
duration = 0.5
signals = true
[grid]
"load.mass" = [1.5, 1.0]
""")
    out = tmp_path / "out"
    assert sweep_faults.sweep_on_threads(sweep_file, out, workers=2) == 0
    good, bad = read_results(out / "results.csv").values()
    assert (good["status"], good["reason"]) == ("ok", "")
    assert bad["status"] == "error" and "injected failure" in bad["reason"]
    assert bad["reason"].startswith("RuntimeError")
    assert all(bad[k] == "" for k in METRIC_KEYS)
    assert sorted(p.name for p in (out / "signals").iterdir()) == [f"{good['flight']}.csv"]
    header = (out / "signals" / f"{good['flight']}.csv").read_text().splitlines()[0]
    assert header.startswith("time,state.x")
    assert "1 failed" in capsys.readouterr().err
    summary = (out / "summary.md").read_text()
    assert "| lqr | 2 | 50% | 1 / 0 / 0 / 1 |" in summary and "RuntimeError" in summary
    assert (out / "sweep_load.mass.png").stat().st_size > 10_000


def test_a_flight_past_its_wall_clock_limit_is_a_timeout_row(tmp_path: Path) -> None:
    # The limit is checked after each hundredth of the flight: 1 ns has passed by the first.
    sweep = load_sweep(write(tmp_path, FOUR_FLIGHTS))
    task = FlightTask(sweep.variants[0].data, str(sweep.base), "lqr", 1e-9, None)
    outcome = fly_task(task)
    assert outcome["status"] == "timeout" and "wall-clock limit 1e-09 s" in outcome["reason"]


def test_resume_after_a_killed_sweep_flies_only_the_missing_flights(tmp_path: Path) -> None:
    sweep_file = write(tmp_path, FOUR_FLIGHTS.replace('["nmpc", "lqr"]', '["lqr"]').replace(
        "[1.0, 2.0]", "[1.0, 1.25, 1.5, 1.75]").replace("0.5", "1.0"))
    out = tmp_path / "out"
    results = out / "results.csv"
    command = [sys.executable, "-m", "slung_drake.cli", "sweep", str(sweep_file),
               "--workers", "1", "--out", str(out)]
    # Its own process group, so that the kill takes the LocalCluster's workers with it.
    proc = subprocess.Popen(command, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        while proc.poll() is None and len(read_results(results)) < 1:
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    before = read_results(results)
    assert 1 <= len(before) < 4, "the sweep finished before it could be killed"

    proc = subprocess.run([*command, "--resume"], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert f"resuming, {len(before)} of 4 flights already in" in proc.stderr
    assert f"sweep: {4 - len(before)}/{4 - len(before)} done" in proc.stderr
    after = read_results(results)
    assert len(after) == 4 and {r["status"] for r in after.values()} == {"ok"}
    assert all(after[key] == row for key, row in before.items())  # kept, timings included
    with results.open(newline="") as stream:
        assert [row["index"] for row in csv.DictReader(stream)] == ["0", "1", "2", "3"]


def test_the_report_summarises_every_controller(tmp_path: Path) -> None:
    sweep = load_sweep(write(tmp_path, FOUR_FLIGHTS))
    rows = [{"index": "0", "controller": c, "load.mass": "1.0", "status": s, "reason": "",
             "ground_contact_s": g, "rmsd_quad_m": "0.1", "rmsd_load_m": "0.2",
             "load_settling_s": "", "motor_clipping_s": "0.0"}
            for c, s, g in (("nmpc", "ok", ""), ("lqr", "ok", "1.5"))]
    table = write_report(sweep, rows, tmp_path)
    assert "| nmpc | 1 | 100% | 1 / 0 / 0 / 0 |" in table  # flew to the end, no contact
    assert "| lqr | 1 | 0% | 1 / 0 / 0 / 0 |" in table     # touched the ground at 1.5 s
    assert table in (tmp_path / "summary.md").read_text()


# --- Malformed sweep files: one line, exit code 2, nothing flown or written -----------------------
HEAD = 'scenario = "load_displacement"\ncontrollers = ["lqr"]\nduration = 0.5\n'
MALFORMED = {
    "not TOML": ("[grid\n", "syntax"),
    "unknown top-level key": (HEAD + "workers = 3\n[grid]\n\"load.mass\" = [1.0]\n", "workers"),
    "unknown base scenario": ('scenario = "nope"\n[grid]\n"load.mass" = [1.0]\n', "scenario"),
    "unknown controller": (HEAD.replace('"lqr"', '"pid"') + '[grid]\n"load.mass" = [1.0]\n',
                           "controllers"),
    "nothing varied": (HEAD, "grid"),
    "grid value not a list": (HEAD + '[grid]\n"load.mass" = 1.0\n', "grid.load.mass"),
    "grid value empty": (HEAD + '[grid]\n"load.mass" = []\n', "grid.load.mass"),
    "grid value repeated": (HEAD + '[grid]\n"load.mass" = [1.0, 1.0]\n', "grid.load.mass"),
    "not a key path": (HEAD + '[grid]\n"load..mass" = [1.0]\n', "grid.load..mass"),
    "a key that cannot vary": (HEAD + '[grid]\n"controllers" = [["lqr"]]\n', "grid.controllers"),
    "an unknown scenario key": (HEAD + '[grid]\n"load.masss" = [1.0]\n', "variant 0"),
    "a value the scenario refuses": (HEAD + '[grid]\n"load.mass" = [1.0, -1.0]\n',
                                     "variant 1 {\"load.mass\": -1.0}: load.mass"),
    "a combination the scenario refuses": (
        HEAD + '[grid]\n"load.cable_length" = [1.5, 0.75]\n', "variant 1"),
    "an index beyond the list": (HEAD + '[grid]\n"initial.load_offset[2]" = [0.1]\n',
                                 "grid.initial.load_offset[2]"),
    "an index into a number": (HEAD + '[grid]\n"load.mass[0]" = [0.1]\n', "grid.load.mass[0]"),
    "a key set twice": (HEAD + '[set]\n"load.mass" = 1.0\n[grid]\n"load.mass" = [1.0]\n',
                        "load.mass: overlaps"),
    "random without count": (HEAD + '[random]\n"load.mass" = {uniform = [1.0, 2.0]}\n',
                             "random.count"),
    "random draws nothing": (HEAD + "[random]\ncount = 3\n", "random"),
    "uniform low >= high": (HEAD + '[random]\ncount = 3\n"load.mass" = {uniform = [2.0, 1.0]}\n',
                            "random.load.mass.uniform"),
    "normal std 0": (HEAD + '[random]\ncount = 3\n"load.mass" = {normal = [1.0, 0.0]}\n',
                     "random.load.mass.normal"),
    "unknown distribution": (HEAD + '[random]\ncount = 3\n"load.mass" = {beta = [1.0, 2.0]}\n',
                             "random.load.mass"),
    "normal draw the scenario refuses": (
        HEAD + '[random]\ncount = 50\nseed = 1\n"load.mass" = {normal = [0.0, 1.0]}\n',
        ": load.mass: LoadParams.mass"),
    "flight_timeout not positive": (HEAD + 'flight_timeout = 0\n[grid]\n"load.mass" = [1.0]\n',
                                    "flight_timeout"),
    "signals not a flag": (HEAD + 'signals = "yes"\n[grid]\n"load.mass" = [1.0]\n', "signals"),
}


def _refused(argv: list[str], capsys) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("slung-drake: error: "), err
    return lines[0]


@pytest.mark.parametrize("case", MALFORMED)
def test_a_malformed_sweep_file_is_one_line_exit_code_2_and_nothing_is_run(
        case: str, tmp_path: Path, capsys) -> None:
    text, key = MALFORMED[case]
    path = write(tmp_path, text, "bad.toml")
    line = _refused(["sweep", str(path), "--out", str(tmp_path / "out")], capsys)
    assert line.startswith(f"slung-drake: error: {path}: ") and key in line, line
    assert "allowed" in line or "required" in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("argv", "option"), [
    (["--resume"], "--resume"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "--workers"),
    (["--scheduler", "tcp://127.0.0.1:1", "--out", "{tmp}/out"], "--scheduler"),
])
def test_sweep_options_that_cannot_work_are_one_line_and_exit_code_2(
        argv: list[str], option: str, tmp_path: Path, capsys, monkeypatch) -> None:
    # Nothing listens on port 1: the refusal is the connection's timeout, shortened here.
    monkeypatch.setattr(sweep_run, "CONNECT_TIMEOUT", 1.0)
    path = write(tmp_path, FOUR_FLIGHTS)
    line = _refused(["sweep", str(path), *(a.format(tmp=tmp_path) for a in argv)], capsys)
    assert f"argument {option}: " in line and "allowed" in line
    assert not (tmp_path / "out" / "results.csv").exists()


def test_flight_processes_run_single_threaded_blas(monkeypatch) -> None:
    # With 4 threads asked for in the worker's environment (a Dask worker started without the
    # nanny's pre-spawn-environ, or a local sweep's own process), a flight still gets one BLAS
    # thread: its flight process sets it.
    from slung_drake.sweep import flight_process

    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "4")
    flight_process.shutdown()  # no idle flight process started with another environment
    try:
        seen = flight_process.call_isolated(sweep_faults.blas_environment, None, 60.0)
    finally:
        flight_process.shutdown()
    assert seen == SINGLE_THREADED_BLAS


def test_a_local_cluster_is_one_worker_thread_per_worker_asked() -> None:
    # Threads: each only hands flights to its flight process (slung_drake.sweep.run
    # local_cluster), so no second import of Drake in a worker process.
    with local_cluster(2) as cluster, Client(cluster) as client:
        workers = client.scheduler_info()["workers"].values()
        assert len(workers) == 2 and all(w["nthreads"] == 1 for w in workers)
        assert set(client.run(os.getpid).values()) == {os.getpid()}
