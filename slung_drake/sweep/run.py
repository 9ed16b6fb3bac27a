"""Running a sweep: one Dask task per flight, each result written to disk as it arrives.

:func:`run_sweep` submits every flight of a :class:`~slung_drake.sweep.spec.Sweep` to a Dask
cluster — a ``dask.distributed.LocalCluster`` of one worker thread per core by default (each
flies in its own flight process), or an existing cluster's scheduler — and collects the results
with ``as_completed``. Dask does the scheduling, the transport and the retries (a task whose
worker died is rerun elsewhere, ``distributed.scheduler.allowed-failures`` times); nothing here
re-implements them.

A flight (:func:`run_flight`, on a worker) never stops the sweep. Its row's ``status`` is

* ``ok`` — flew the whole duration;
* ``envelope`` — left the models' envelope (:class:`~slung_drake.physics.envelope.StopReason` in
  ``reason``); its metrics are those of the flight up to that instant;
* ``timeout`` — exceeded the sweep's ``flight_timeout`` of wall-clock time: checked after each
  hundredth of the flight, and pre-emptively, since each flight runs in a child process of its
  worker (:mod:`~slung_drake.sweep.flight_process`) that is killed when it has not returned
  one second past the limit (a flight stuck inside one call);
* ``error`` — raised (the exception in ``reason``), its flight process died, or its worker
  died more often than Dask retries.

A flight writes its metrics only (and its signals CSV when the sweep asks): no plots, no replay
page, no Meshcat server. Outputs in the sweep's folder:

* ``results.csv`` — one row per flight (:func:`result_fields`), rewritten atomically and sorted
  (variant index, then the sweep's controller order) after each arrival, so the same sweep gives
  the same rows whatever the number of workers or the order they finish in (only the measured
  timing columns ``solve_ms_*``, ``wall_s``, ``realtime_factor`` differ between runs), and a
  killed sweep loses only the flights in progress;
* ``sweep.json`` — the resolved sweep, every variant's values, the software versions;
* ``signals/<flight>.csv`` — when the sweep's ``signals = true`` (the workers write it, so an
  external cluster needs the folder on a file system they share);
* ``vehicles/<flight>.json`` — a team flight's per-vehicle metrics (``metrics.json``'s
  ``vehicles`` list: :data:`~slung_drake.simulation.team_metrics.VEHICLE_METRIC_KEYS` of each
  vehicle, in order), which do not fit a row; the row's team metrics
  (:data:`~slung_drake.simulation.team_metrics.TEAM_METRIC_KEYS`) are each the worst vehicle
  or cable. Written by this process, as the rows, for every flight that returned metrics.

A team sweep (its base scenario a team) flies each flight with
:func:`~slung_drake.simulation.team_flight.fly_team` and its metric columns are the team's
(:func:`metric_keys`); everything else (statuses, timeouts, resume) is the same.

``resume=True`` keeps the rows of ``results.csv`` and flies only the other flights, once
:func:`check_out_folder` has found the folder to be this sweep's: every row's flight key (a hash
of the variant's scenario table and controller, :func:`~slung_drake.sweep.spec.flight_key`)
one of the sweep's, its identity cells (index, controller, varied values) the sweep's, and
``sweep.json``'s ``name`` and ``keys`` equal; anything else (a folder with neither file
included) is refused before anything is changed. Without it, a folder that already holds
``results.csv`` or ``sweep.json`` is refused.
"""

from __future__ import annotations

import contextlib
import csv
import datetime
import gc
import importlib.metadata
import json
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

from slung_drake.params.scenario import TeamScenario
from slung_drake.report.outputs import write_json, write_signals_csv
from slung_drake.scenario import ScenarioError, scenario_from_data
from slung_drake.simulation.feasibility import feasibility_warnings
from slung_drake.simulation.flight import fly
from slung_drake.simulation.metrics import METRIC_KEYS
from slung_drake.simulation.team_flight import fly_team
from slung_drake.simulation.team_metrics import TEAM_METRIC_KEYS
from slung_drake.sweep.flight_process import HANG_GRACE, Died, Hung, call_isolated
from slung_drake.sweep.spec import Flight, Sweep

__all__ = ["FlightTask", "FlightTimeout", "SchedulerUnreachable", "CONNECT_TIMEOUT", "STATUSES",
           "IDENTITY_FIELDS", "SWEEP_JSON_MATCH", "local_cluster",
           "sweep_client", "run_flight", "fly_task", "run_sweep", "result_fields", "metric_keys",
           "read_results",
           "check_out_folder", "Progress"]

#: A flight's outcome (module docstring).
STATUSES = ("ok", "envelope", "timeout", "error")
#: How long to wait for an existing scheduler to answer [s].
CONNECT_TIMEOUT = 10.0
_OUTCOME_FIELDS = ("status", "reason", "warnings")
#: The columns that name a flight in ``results.csv``, before the varied keys' columns.
IDENTITY_FIELDS = ("index", "flight", "controller")
#: The ``sweep.json`` fields ``--resume`` requires equal to the sweep's (the rest describe a
#: run and are rewritten: the file's path, description, flight_timeout_s, signals, variants).
SWEEP_JSON_MATCH = ("name", "keys")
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
    """Fly one flight (on a worker) in a flight process; its outcome, whatever happens.

    :func:`fly_task` runs in a child process of the worker
    (:mod:`slung_drake.sweep.flight_process`), killed when it has not returned
    :data:`~slung_drake.sweep.flight_process.HANG_GRACE` seconds after ``task.timeout``: a
    flight stuck inside one call is a ``timeout`` row too, and the worker flies on.
    """
    limit = task.timeout + HANG_GRACE
    try:
        return call_isolated(fly_task, task, limit)
    except Hung:
        return {"status": "timeout", "reason": f"wall-clock limit {task.timeout:g} s exceeded: "
                f"no return within {limit:g} s (stuck in one call), its process killed"}
    except (Died, RuntimeError) as error:
        return {"status": "error", "reason": _one_line(f"{type(error).__name__}: {error}")}


def fly_task(task: FlightTask) -> dict[str, Any]:
    """Fly one flight here; its outcome fields and metrics, whatever happens.

    Every exception a flight raises becomes an ``error`` outcome: a sweep is where flights
    that break are looked for, and one must not stop the others. The wall-clock limit is
    checked after each hundredth of the flight (:func:`run_flight` also bounds one call).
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
        flies = fly_team if isinstance(scenario, TeamScenario) else fly
        run = flies(scenario, task.controller, progress=False, on_progress=check_wall_clock)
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


def metric_keys(sweep: Sweep) -> tuple[str, ...]:
    """The metric columns of ``results.csv``: a team's scalar metrics for a team sweep (its
    per-vehicle list goes to ``vehicles/<flight>.json``), else one vehicle's."""
    return TEAM_METRIC_KEYS if sweep.team else METRIC_KEYS


def result_fields(sweep: Sweep) -> list[str]:
    """The columns of ``results.csv``: identity, varied values, outcome, every metric."""
    return ["index", "flight", "controller", *sweep.keys, *_OUTCOME_FIELDS, *metric_keys(sweep)]


def _cell(value: Any) -> str:
    """One CSV cell: exact numbers (``repr``), lists as JSON, None and non-finite as empty."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_cell(v) for v in value) + "]"
    return repr(value) if isinstance(value, float) else str(value)


def _row(flight: Flight, outcome: Mapping[str, Any], metrics: tuple[str, ...]
         ) -> dict[str, str]:
    identity = {"index": flight.variant.index, "flight": flight.key,
                "controller": flight.controller, **flight.variant.values}
    fields = {**identity, **{k: outcome.get(k) for k in (*_OUTCOME_FIELDS, *metrics)}}
    return {k: _cell(v) for k, v in fields.items()}


def read_results(path: Path) -> dict[str, dict[str, str]]:
    """The rows of a ``results.csv`` (UTF-8) by flight key (empty if there is no file)."""
    if not path.is_file():
        return {}
    with path.open(newline="", encoding="utf-8") as stream:
        return {row["flight"]: row for row in csv.DictReader(stream) if row.get("flight")}


class ResultsRefused(ScenarioError):
    """``--out`` holds results this sweep must not touch; one line: the file, what differs."""


def _read_table(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    """The header and rows of a CSV file; ResultsRefused when it is not a readable CSV."""
    try:
        with path.open(newline="", encoding="utf-8") as stream:
            reader = csv.reader(stream, strict=True)
            header = next(reader, None)
            table = list(reader)
    except UnicodeDecodeError as error:
        raise ResultsRefused(path, "encoding", f"byte {error.start} is not UTF-8; allowed: "
                             "the UTF-8 results.csv this sweep wrote") from None
    except csv.Error as error:
        raise ResultsRefused(path, "format", f"not CSV ({_one_line(str(error))}); allowed: "
                             "the results.csv this sweep wrote") from None
    except OSError as error:
        raise ResultsRefused(path, "file", f"cannot be read ({error.strerror}); allowed: a "
                             "readable results.csv") from None
    if not header or len(set(header)) != len(header):
        problem = "no header" if not header else "a column named twice in the header"
        raise ResultsRefused(path, "header", f"{problem}; allowed: the header this sweep "
                             "writes (index, flight, controller, ...)")
    rows = []
    for number, cells in enumerate(table, start=2):  # line 1 is the header
        if len(cells) != len(header):
            raise ResultsRefused(path, f"line {number}", f"{len(cells)} cells under a header "
                                 f"of {len(header)}; allowed: one cell per column")
        rows.append(dict(zip(header, cells)))
    return header, rows


def _check_header(sweep: Sweep, path: Path, header: list[str]) -> None:
    """Identity columns, then the varied keys, then the outcome: as this sweep writes them;
    metric columns after those may differ (a newer or older version's metrics)."""
    mine = [*IDENTITY_FIELDS, *sweep.keys, *_OUTCOME_FIELDS]
    if header[:len(mine)] != mine:
        found = ", ".join(header[:len(mine)])
        raise ResultsRefused(path, "header", f"columns {found} are another sweep's; allowed: "
                             f"this sweep's {', '.join(mine)}, then metric columns")


def _check_rows(sweep: Sweep, path: Path, rows: list[dict[str, str]]
                ) -> dict[str, dict[str, str]]:
    """Every row one of this sweep's flights, once, with its identity cells; by flight key."""
    flights = {flight.key: flight for flight in sweep.flights()}
    kept: dict[str, dict[str, str]] = {}
    for number, row in enumerate(rows, start=2):
        key = row["flight"]
        flight = flights.get(key)
        if flight is None:
            raise ResultsRefused(path, f"line {number}: flight", f"{key!r} is not one of this "
                                 "sweep's flights (another sweep's results?); allowed: the "
                                 "flight keys of this sweep's variants and controllers")
        if key in kept:
            raise ResultsRefused(path, f"line {number}: flight", f"{key!r} is a second row of "
                                 "one flight; allowed: one row per flight")
        expected = {k: v for k, v in _row(flight, {}, ()).items()
                    if k in (*IDENTITY_FIELDS, *sweep.keys)}
        for column, value in expected.items():
            if row[column] != value:
                raise ResultsRefused(path, f"line {number}: {column}", f"{row[column]!r} "
                                     f"differs from this sweep's {value!r} for flight {key}; "
                                     "allowed: the rows this sweep wrote")
        if row["status"] not in STATUSES:
            raise ResultsRefused(path, f"line {number}: status", f"{row['status']!r} is not "
                                 f"allowed; allowed: one of {', '.join(STATUSES)}")
        kept[key] = row
    return kept


def _check_sweep_json(sweep: Sweep, path: Path) -> None:
    """The fields :data:`SWEEP_JSON_MATCH` of an earlier run's ``sweep.json`` equal ours."""
    try:
        earlier = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise ResultsRefused(path, "file", f"unreadable ({_one_line(str(error))}); allowed: "
                             "the sweep.json this sweep wrote") from None
    ours = sweep.resolved()
    for field in SWEEP_JSON_MATCH:
        theirs = earlier.get(field) if isinstance(earlier, dict) else None
        if theirs != ours[field]:
            raise ResultsRefused(path, field, f"{theirs!r} differs from this sweep's "
                                 f"{ours[field]!r}; allowed: the folder of this sweep")


def check_out_folder(sweep: Sweep, out_dir: Path | None, resume: bool
                     ) -> dict[str, dict[str, str]]:
    """The rows ``--resume`` keeps, by flight key; ResultsRefused before anything is changed.

    Without ``resume`` a folder that holds a sweep's results (``results.csv`` or
    ``sweep.json``) is refused, never overwritten. With it, ``results.csv`` must be this
    sweep's: a UTF-8 CSV whose header starts with the identity, varied-key and outcome columns
    this sweep writes (metric columns after them may differ), every row one of this sweep's
    flights, once, with the same identity cells, a known status; and ``sweep.json``'s fields
    :data:`SWEEP_JSON_MATCH` equal to this sweep's. A sweep writes both files before its first
    flight, so a folder with neither holds nothing to resume (a mistyped path, most likely):
    refused too.
    """
    if out_dir is None:
        return {}
    results, described = out_dir / "results.csv", out_dir / "sweep.json"
    partial = results.with_suffix(".csv.partial")
    if partial.exists() and not partial.is_file():  # a file of ours is removed; not this
        raise ResultsRefused(partial, "--out", "is not a file; allowed: no results.csv.partial "
                             "or the file an interrupted sweep left (it is removed)")
    if not resume:
        for path in (results, described):
            if path.exists():
                raise ResultsRefused(path, "--out", "already holds a sweep's results; "
                                     "allowed: --resume to continue that sweep, or a new or "
                                     "empty folder")
        return {}
    if not (described.exists() or results.exists()):
        raise ResultsRefused(out_dir, "--resume", "holds no sweep to resume (no sweep.json or "
                             "results.csv); allowed: the --out folder of an interrupted run of "
                             "this sweep, or no --resume to start it there")
    if described.exists():
        _check_sweep_json(sweep, described)
    if not results.exists():
        return {}
    header, rows = _read_table(results)
    _check_header(sweep, results, header)
    return _check_rows(sweep, results, rows)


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
def sweep_client(workers: int | None, scheduler: str | None) -> Iterator[Any]:
    """A Dask client: on the scheduler at ``scheduler``, else on a new LocalCluster of
    ``workers`` (default: one per core) worker threads (:func:`local_cluster`), closed on exit.
    Raises :class:`SchedulerUnreachable` at once when ``scheduler`` does not answer."""
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT)
        except (OSError, ValueError, TypeError) as error:  # refused, timed out, not an address
            raise SchedulerUnreachable(
                f"cannot connect to {scheduler!r} ({_one_line(str(error))}); allowed: the "
                "address of a running Dask scheduler, e.g. tcp://host:8786") from None
        with client:
            yield client
        return
    with local_cluster(workers) as cluster, Client(cluster) as client:
        yield client


def local_cluster(workers: int | None = None) -> LocalCluster:
    """A new in-process LocalCluster of ``workers`` (default: one per core) worker threads;
    its scheduler's HTTP server (always started; the dashboard with bokeh) on a free port, so
    that many clusters can run on one machine.

    Threads, not worker processes: a worker only hands each flight to its flight process
    (:mod:`~slung_drake.sweep.flight_process`, single-threaded BLAS) and waits, so the flights
    still run in parallel, one process per core, and a worker process would only add a second
    import of Drake and the package (about 5 s) and a nanny before the first flight."""
    # Collect this process's garbage here, on the calling thread: Dask's event-loop thread
    # would otherwise meet it, and a Drake object that must die on the thread that made it
    # (a Meshcat server left in collectable garbage, e.g. an exception's frames) aborts the
    # interpreter there (seen in the suite). A replay's own Meshcat is freed as soon as the
    # page is written (checked with a weak reference).
    gc.collect()
    return LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                        processes=False, dashboard_address=":0")


def run_sweep(sweep: Sweep, out_dir: Path, workers: int | None = None,
              scheduler: str | None = None, resume: bool = False,
              stream: TextIO | None = None, client: Client | None = None
              ) -> list[dict[str, str]]:
    """Fly every flight of ``sweep`` not already done; the sorted rows of ``results.csv``.

    Every refusal comes before anything is created or changed: ``out_dir`` checked
    (:func:`check_out_folder`), then the cluster reached, then ``out_dir`` made.

    Args:
        sweep: the validated sweep.
        out_dir: the sweep's folder (created if needed).
        workers: LocalCluster workers, each flying in its own flight process (default: one
            per core); ignored with
            ``scheduler`` or ``client``.
        scheduler: address of an existing Dask scheduler, e.g. ``tcp://host:8786`` (with
            ``client``, the address it is connected to, for ``sweep.json``).
        resume: keep the rows of ``out_dir/results.csv``, which must be this sweep's.
        stream: where the progress line goes (default stderr).
        client: a Dask client already connected (then ``workers`` and ``scheduler`` unused).
    """
    stream = sys.stderr if stream is None else stream
    rows = check_out_folder(sweep, out_dir, resume)
    results = out_dir / "results.csv"
    flights = sweep.flights()
    order = {flight.key: position for position, flight in enumerate(flights)}
    fields = result_fields(sweep)
    fields += list(dict.fromkeys(k for row in rows.values() for k in row if k not in fields))
    todo = [flight for flight in flights if flight.key not in rows]
    if client is not None or not todo:
        connection: contextlib.AbstractContextManager[Any] = contextlib.nullcontext(client)
    else:
        connection = sweep_client(workers, scheduler)
    with connection as client:
        out_dir.mkdir(parents=True, exist_ok=True)
        partial = results.with_suffix(".csv.partial")
        if partial.exists():
            partial.unlink()
            stream.write(f"sweep: removed {partial}, left by an interrupted write "
                         f"({results.name} holds every finished flight)\n")
        if resume:
            stream.write(f"sweep: resuming, {len(rows)} of {len(flights)} flights already in "
                         f"{results}\n")

        def save() -> list[dict[str, str]]:
            ordered = [rows[key] for key in sorted(rows, key=order.__getitem__)]
            _write_results(results, fields, ordered)
            return ordered

        threads = client.nthreads() if todo else {}
        started = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
        write_json({**sweep.resolved(), "software": _versions(),
                    "run": {"started": started, "scheduler": scheduler or "LocalCluster",
                            "workers": len(threads) if todo else None,  # None: no flight
                            "threads": sum(threads.values()) if todo else None,
                            "flights": len(flights), "already_done": len(rows)}},
                   out_dir / "sweep.json")
        ordered = save()
        if not todo:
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
            rows[flight.key] = _row(flight, outcome, metric_keys(sweep))
            if "vehicles" in outcome:  # a team flight's per-vehicle metrics
                (out_dir / "vehicles").mkdir(exist_ok=True)
                write_json(outcome["vehicles"], out_dir / "vehicles" / f"{flight.key}.json")
            ordered = save()
            progress.finished(outcome["status"] != "ok", sum(client.nthreads().values()))
        progress.close()
    return ordered
