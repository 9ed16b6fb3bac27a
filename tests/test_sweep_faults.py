"""Faults a sweep survives: a worker killed mid-sweep, a flight that hangs, a flight process
that dies. Every process a test starts is ended by the test (checked with psutil).

The cluster of the first test is real: a ``dask scheduler`` and two ``dask worker`` processes
on 127.0.0.1 (the scheduler on a free port, found through its scheduler file), each in its own
process group so that one worker is killed with everything it started.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import psutil
import pytest
import sweep_faults
from dask.distributed import Client

from slung_drake.sweep import flight_process
from slung_drake.sweep import run as sweep_run
from slung_drake.sweep.flight_process import SINGLE_THREADED_BLAS
from slung_drake.sweep.run import FlightTask, read_results, run_sweep
from slung_drake.sweep.spec import load_sweep

#: Measured, not flown: the only columns that may differ between two runs of one flight.
TIMING_KEYS = {"solve_ms_median", "solve_ms_p95", "solve_ms_max", "wall_s", "realtime_factor"}
SIX_FLIGHTS = """
name = "six"
scenario = "load_displacement"
controllers = ["lqr"]
duration = 1.0
[grid]
"load.mass" = [1.0, 1.25, 1.5, 1.75, 2.0, 2.25]
"""
#: Bound on every wait for a process [s]: generous for 2 loaded cores, never reached.
WAIT = 120.0


def _flown(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in row.items() if k not in TIMING_KEYS} for row in rows]


def _wait_for(condition, what: str) -> None:
    deadline = time.monotonic() + WAIT
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def _my_flight_processes() -> list[psutil.Process]:
    return [p for p in psutil.Process().children(recursive=True)
            if flight_process.__name__ in " ".join(p.cmdline())]


@contextlib.contextmanager
def _dask_cluster(folder: Path, workers: int) -> Iterator[tuple[Client, list[subprocess.Popen]]]:
    """``dask scheduler`` and ``workers`` x ``dask worker`` on 127.0.0.1; all killed on exit."""
    scheduler_file = folder / "scheduler.json"
    env = {**os.environ, **SINGLE_THREADED_BLAS,
           "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    common = {"start_new_session": True, "stdout": subprocess.DEVNULL,
              "stderr": subprocess.DEVNULL, "env": env}
    processes = [subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
         "--port", "0", "--no-dashboard", "--scheduler-file", str(scheduler_file)], **common)]
    try:
        _wait_for(scheduler_file.exists, "the scheduler file")
        processes += [subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
             str(scheduler_file), "--host", "127.0.0.1", "--nworkers", "1", "--nthreads", "1",
             "--no-dashboard"], **common) for _ in range(workers)]
        with Client(scheduler_file=str(scheduler_file), timeout=WAIT) as client:
            client.wait_for_workers(workers, timeout=WAIT)
            yield client, processes[1:]
    finally:
        for process in processes:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(process.pid, signal.SIGKILL)
            process.wait()


def test_a_worker_killed_mid_sweep_loses_no_flight(tmp_path: Path) -> None:
    sweep_file = tmp_path / "six.toml"
    sweep_file.write_text(SIX_FLIGHTS)
    out = tmp_path / "out"
    with _dask_cluster(tmp_path, workers=2) as (client, workers):
        nannies = client.run(os.getppid)  # worker address -> its nanny: the `dask worker`
        sweep = subprocess.Popen(
            [sys.executable, "-m", "slung_drake.cli", "sweep", str(sweep_file),
             "--scheduler", client.scheduler.address, "--out", str(out)],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            busy: list[str] = []
            _wait_for(lambda: busy.extend(w for w, tasks in client.processing().items()
                                          if tasks) or busy, "a flight in progress")
            victim = next(p for p in workers if p.pid == nannies[busy[0]])
            os.killpg(victim.pid, signal.SIGKILL)  # the worker and its flight process
            victim.wait()
            _, err = sweep.communicate(timeout=WAIT)
        finally:
            if sweep.poll() is None:
                sweep.kill()
                sweep.wait()
        assert sweep.returncode == 0, err
        assert len(client.nthreads()) == 1  # the killed worker is gone, the sweep went on
    rows = list(read_results(out / "results.csv").values())
    local = run_sweep(load_sweep(sweep_file), tmp_path / "local", workers=1)
    assert len(rows) == 6 and {r["status"] for r in rows} == {"ok"}
    assert _flown(rows) == _flown(local)


def test_a_flight_that_hangs_is_a_timeout_row_and_the_worker_flies_on(
        tmp_path: Path, monkeypatch) -> None:
    # One worker thread: the flight after the hung one is flown by the same worker. The hang
    # is one call that never returns (tests/sweep_faults.py), which no cooperative check sees.
    monkeypatch.setattr(sweep_run, "fly_task", sweep_faults.hang_the_1kg_flight)
    sweep_file = tmp_path / "hang.toml"
    sweep_file.write_text(SIX_FLIGHTS.replace("[1.0, 1.25, 1.5, 1.75, 2.0, 2.25]", "[1.0, 1.5]")
                          .replace("duration = 1.0", "duration = 0.3\nflight_timeout = 5.0"))
    out = tmp_path / "out"
    assert sweep_faults.sweep_on_threads(sweep_file, out, workers=1) == 0
    hung, flown = read_results(out / "results.csv").values()
    assert (hung["load.mass"], hung["status"]) == ("1.0", "timeout")
    assert "wall-clock limit 5 s exceeded" in hung["reason"] and "stuck" in hung["reason"]
    assert (flown["load.mass"], flown["status"]) == ("1.5", "ok"), flown["reason"]
    assert _my_flight_processes() == []  # the hung one killed, the idle one ended


def test_a_flight_process_that_dies_is_an_error_row(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(sweep_run, "fly_task", sweep_faults.die_in_the_1kg_flight)
    (tmp_path / "six.toml").write_text(SIX_FLIGHTS)
    sweep = load_sweep(tmp_path / "six.toml")
    try:
        outcome = sweep_run.run_flight(FlightTask.of(sweep.flights()[0], sweep, tmp_path))
    finally:
        flight_process.shutdown()
    assert outcome["status"] == "error"
    assert outcome["reason"] == "Died: the flight process died (exit code 3)"
    assert _my_flight_processes() == []


def test_a_call_that_does_not_return_is_killed_at_its_limit() -> None:
    # The flight process's own contract, without a flight: Hung after the limit, the child
    # killed and reaped, and the next call gets a new, working process.
    process = flight_process.FlightProcess()
    try:
        with pytest.raises(flight_process.Hung, match="no answer within 0.2 s"):
            process.call(sweep_faults.block_forever, None, 0.2)
        assert not process.alive()
        assert flight_process.call_isolated(abs, -2.5, 30.0) == 2.5
        with pytest.raises(RuntimeError, match="ValueError: math domain error"):
            flight_process.call_isolated(sweep_faults.square_root, -1.0, 30.0)
        assert flight_process.call_isolated(sweep_faults.square_root, 9.0, 30.0) == 3.0
    finally:
        process.kill()
        flight_process.shutdown()
    assert _my_flight_processes() == []
