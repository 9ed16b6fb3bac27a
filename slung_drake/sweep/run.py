"""Running a sweep: one Dask task per flight, each result written to disk as it arrives.

:func:`run_sweep` submits every flight of a :class:`~slung_drake.sweep.spec.Sweep` to a Dask
cluster — a ``dask.distributed.LocalCluster`` of single-threaded worker processes by default,
or an existing cluster's scheduler — and collects the results with ``as_completed``. Dask does
the scheduling, the transport and the retries (a task whose worker died is rerun elsewhere,
``distributed.scheduler.allowed-failures`` times); nothing here re-implements them.

A flight (:func:`run_flight`, on a worker) never stops the sweep. Its row's ``status`` is

* ``ok`` — flew the whole duration;
* ``envelope`` — left the models' envelope (:class:`~slung_drake.envelope.StopReason` in
  ``reason``); its metrics are those of the flight up to that instant;
* ``timeout`` — exceeded the sweep's ``flight_timeout`` of wall-clock time (checked after each
  hundredth of the flight; the NMPC's own ``time_budget`` bounds one control step);
* ``error`` — raised (the exception in ``reason``), or its worker died more often than Dask
  retries.

A flight writes its metrics only (and its signals CSV when the sweep asks): no plots, no replay
page, no Meshcat server. Outputs in the sweep's folder:

* ``results.csv`` — one row per flight (:func:`result_fields`), rewritten atomically and sorted
  (variant index, then the sweep's controller order) after each arrival, so the same sweep gives
  the same rows whatever the number of workers or the order they finish in (only the measured
  timing columns ``solve_ms_*``, ``wall_s``, ``realtime_factor`` differ between runs), and a
  killed sweep loses only the flights in progress;
* ``sweep.json`` — the resolved sweep, every variant's values, the software versions;
* ``signals/<flight>.csv`` — when the sweep's ``signals = true`` (the workers write it, so an
  external cluster needs the folder on a file system they share).

``resume=True`` keeps the rows of ``results.csv`` whose flight key (a hash of the variant's
scenario table and controller, :func:`~slung_drake.sweep.spec.flight_key`) is in the sweep and
flies only the others.
"""

from __future__ import annotations

import contextlib
import csv
import datetime
import gc
import importlib.metadata
import math
import os
import platform
import sys
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from dask.distributed import Client, LocalCluster, as_completed

from slung_drake.feasibility import feasibility_warnings
from slung_drake.metrics import METRIC_KEYS
from slung_drake.runner import fly, write_json, write_signals_csv
from slung_drake.scenario import scenario_from_data
from slung_drake.sweep.spec import Flight, Sweep

__all__ = ["FlightTask", "FlightTimeout", "SchedulerUnreachable", "CONNECT_TIMEOUT", "STATUSES",
           "SINGLE_THREADED_BLAS", "local_cluster", "run_flight", "run_sweep", "result_fields",
           "read_results", "Progress"]

#: A flight's outcome (module docstring).
STATUSES = ("ok", "envelope", "timeout", "error")
#: Set in every LocalCluster worker process: one BLAS thread per worker (one worker per core,
#: and the NMPC's many small products are slower threaded; see the Makefile).
SINGLE_THREADED_BLAS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
                        "MKL_NUM_THREADS": "1"}
#: How long to wait for an existing scheduler to answer [s].
CONNECT_TIMEOUT = 10.0
_OUTCOME_FIELDS = ("status", "reason", "warnings")
_SOFTWARE = ("slung_drake", "drake", "numpy", "matplotlib", "dask", "distributed")


@dataclass(frozen=True)
class FlightTask:
    """What a worker needs to fly one flight: plain data, so any cluster can carry it."""

    data: dict[str, Any]      #: the variant's scenario table
    label: str                #: the base scenario's file, naming it in messages
    controller: str
    timeout: float            #: wall-clock limit [s]
    signals: str | None       #: where to write the signals CSV, or None

    @classmethod
    def of(cls, flight: Flight, sweep: Sweep, out_dir: Path) -> FlightTask:
        signals = (str((out_dir / "signals" / f"{flight.key}.csv").absolute())
                   if sweep.signals else None)
        return cls(flight.variant.data, str(sweep.base), flight.controller,
                   sweep.flight_timeout, signals)


class SchedulerUnreachable(ConnectionError):
    """``--scheduler`` names no Dask scheduler that answers; the message is one line."""


class FlightTimeout(Exception):
    """A flight ran longer than its wall-clock limit."""


def _one_line(text: str) -> str:
    return " ".join(text.split())


def run_flight(task: FlightTask) -> dict[str, Any]:
    """Fly one flight (on a worker); its outcome fields and metrics, whatever happens.

    Every exception a flight raises becomes an ``error`` outcome: a sweep is where flights
    that break are looked for, and one must not stop the others.
    """
    start = time.perf_counter()

    def check_wall_clock(simulated: float) -> None:
        elapsed = time.perf_counter() - start
        if elapsed > task.timeout:
            raise FlightTimeout(f"wall-clock limit {task.timeout:g} s exceeded after "
                                f"{elapsed:.1f} s, at t = {simulated:.3f} s simulated")

    warnings = ""
    try:
        scenario = scenario_from_data(task.data, task.label)
        warnings = " | ".join(feasibility_warnings(scenario))
        run = fly(scenario, task.controller, progress=False, on_progress=check_wall_clock)
    except FlightTimeout as error:
        return {"status": "timeout", "reason": str(error), "warnings": warnings}
    except Exception as error:  # a flight's failure is a row (docstring)
        return {"status": "error", "reason": _one_line(f"{type(error).__name__}: {error}"),
                "warnings": warnings}
    if task.signals is not None:
        Path(task.signals).parent.mkdir(parents=True, exist_ok=True)
        write_signals_csv(run.result, Path(task.signals))
    return {"status": "envelope" if run.stopped else "ok",
            "reason": _one_line(str(run.stopped)) if run.stopped else "",
            "warnings": warnings, **run.metrics}


def result_fields(sweep: Sweep) -> list[str]:
    """The columns of ``results.csv``: identity, varied values, outcome, every metric."""
    return ["index", "flight", "controller", *sweep.keys, *_OUTCOME_FIELDS, *METRIC_KEYS]


def _cell(value: Any) -> str:
    """One CSV cell: exact numbers (``repr``), lists as JSON, None and non-finite as empty."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_cell(v) for v in value) + "]"
    return repr(value) if isinstance(value, float) else str(value)


def _row(flight: Flight, outcome: Mapping[str, Any]) -> dict[str, str]:
    identity = {"index": flight.variant.index, "flight": flight.key,
                "controller": flight.controller, **flight.variant.values}
    fields = {**identity, **{k: outcome.get(k) for k in (*_OUTCOME_FIELDS, *METRIC_KEYS)}}
    return {k: _cell(v) for k, v in fields.items()}


def read_results(path: Path) -> dict[str, dict[str, str]]:
    """The rows of a ``results.csv`` by flight key (empty if there is no file)."""
    if not path.is_file():
        return {}
    with path.open(newline="") as stream:
        return {row["flight"]: row for row in csv.DictReader(stream) if row.get("flight")}


def _write_results(path: Path, fields: list[str], rows: list[dict[str, str]]) -> None:
    """All rows, atomically (a temporary file renamed over the old one)."""
    partial = path.with_suffix(".csv.partial")
    with partial.open("w", newline="") as stream:
        writer = csv.DictWriter(stream, fields, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    os.replace(partial, path)


def _versions() -> dict[str, str]:
    found = {"python": platform.python_version()}
    for name in _SOFTWARE:
        try:
            found[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            found[name] = "not installed"
    return found


class Progress:
    """The live line: done / failed / running, flights per minute, ETA (stderr by default).

    Redrawn in place on a terminal; in a log, one line per finished flight. ``running`` is
    the flights left, at most the cluster's worker threads at that moment (``slots``).
    """

    def __init__(self, total: int, stream: TextIO | None = None) -> None:
        self.total = total
        self.stream = sys.stderr if stream is None else stream
        self.interactive = self.stream.isatty()
        self.start = time.perf_counter()
        self.done = self.failed = 0

    def line(self, slots: int) -> str:
        minutes = (time.perf_counter() - self.start) / 60.0
        rate = self.done / minutes if minutes > 0 else 0.0
        left = self.total - self.done
        eta = f"{left / rate:.1f} min" if rate > 0 else "-"
        return (f"sweep: {self.done}/{self.total} done, {self.failed} failed, "
                f"{min(left, slots)} running, {rate:.1f} flights/min, ETA {eta}")

    def finished(self, failed: bool, slots: int) -> None:
        self.done += 1
        self.failed += failed
        text = self.line(slots)
        self.stream.write(("\r" + text) if self.interactive else (text + "\n"))
        self.stream.flush()

    def close(self) -> None:
        if self.interactive:
            self.stream.write("\n")
            self.stream.flush()


@contextlib.contextmanager
def _client(workers: int | None, scheduler: str | None) -> Iterator[Any]:
    """A Dask client: on the scheduler at ``scheduler``, else on a new LocalCluster of
    ``workers`` (default: one per core) single-threaded worker processes, closed on exit."""
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT)
        except (OSError, ValueError) as error:  # refused, timed out, not an address
            raise SchedulerUnreachable(
                f"cannot connect to {scheduler!r} ({_one_line(str(error))}); allowed: the "
                "address of a running Dask scheduler, e.g. tcp://host:8786") from None
        with client:
            yield client
        return
    with local_cluster(workers) as cluster, Client(cluster) as client:
        yield client


def local_cluster(workers: int | None = None) -> LocalCluster:
    """A new LocalCluster of ``workers`` (default: one per core) worker processes, one thread
    and single-threaded BLAS each; its scheduler's HTTP server (always started; the dashboard
    with bokeh) on a free port, so that many clusters can run on one machine."""
    # Collect this process's garbage here, on the calling thread: Dask's event-loop thread
    # would otherwise meet it, and a Drake object that must die on the thread that made it
    # (a Meshcat server left in collectable garbage, e.g. an exception's frames) aborts the
    # interpreter there (seen in the suite). A replay's own Meshcat is freed as soon as the
    # page is written (checked with a weak reference).
    gc.collect()
    return LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                        processes=True, dashboard_address=":0", env=SINGLE_THREADED_BLAS)


def run_sweep(sweep: Sweep, out_dir: Path, workers: int | None = None,
              scheduler: str | None = None, resume: bool = False,
              stream: TextIO | None = None) -> list[dict[str, str]]:
    """Fly every flight of ``sweep`` not already done; the sorted rows of ``results.csv``.

    Args:
        sweep: the validated sweep.
        out_dir: the sweep's folder (created if needed).
        workers: LocalCluster worker processes (default: one per core); ignored with
            ``scheduler``.
        scheduler: address of an existing Dask scheduler, e.g. ``tcp://host:8786``.
        resume: keep the rows of ``out_dir/results.csv`` that belong to this sweep.
        stream: where the progress line goes (default stderr).
    """
    stream = sys.stderr if stream is None else stream
    out_dir.mkdir(parents=True, exist_ok=True)
    results = out_dir / "results.csv"
    flights = sweep.flights()
    order = {flight.key: position for position, flight in enumerate(flights)}
    fields = result_fields(sweep)
    rows: dict[str, dict[str, str]] = {}
    if resume:
        earlier = read_results(results)
        rows = {flight.key: _row(flight, earlier[flight.key]) for flight in flights
                if flight.key in earlier}
        dropped = len(set(earlier) - set(order))
        stream.write(f"sweep: resuming, {len(rows)} of {len(flights)} flights already in "
                     f"{results}" + (f" ({dropped} rows of other flights dropped)\n"
                                     if dropped else "\n"))

    def save() -> list[dict[str, str]]:
        ordered = [rows[key] for key in sorted(rows, key=order.__getitem__)]
        _write_results(results, fields, ordered)
        return ordered

    todo = [flight for flight in flights if flight.key not in rows]
    with _client(workers, scheduler) if todo else contextlib.nullcontext() as client:
        threads = client.nthreads() if client is not None else {}
        started = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
        write_json({**sweep.resolved(), "software": _versions(),
                    "run": {"started": started, "scheduler": scheduler or "LocalCluster",
                            "workers": len(threads) if client else None,  # None: no flight
                            "threads": sum(threads.values()) if client else None,
                            "flights": len(flights), "already_done": len(rows)}},
                   out_dir / "sweep.json")
        ordered = save()
        if client is None:
            return ordered
        progress = Progress(len(todo), stream)
        futures = {client.submit(run_flight, FlightTask.of(flight, sweep, out_dir),
                                 pure=False): flight for flight in todo}
        for future in as_completed(futures):
            flight = futures.pop(future)
            try:
                outcome = future.result()
            except Exception as error:  # e.g. KilledWorker: a row, not a stop
                outcome = {"status": "error",
                           "reason": _one_line(f"{type(error).__name__}: {error}")}
            rows[flight.key] = _row(flight, outcome)
            ordered = save()
            progress.finished(outcome["status"] != "ok", sum(client.nthreads().values()))
        progress.close()
    return ordered
