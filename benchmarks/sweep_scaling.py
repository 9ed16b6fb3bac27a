"""Sweep scaling: the same 16 flights on a LocalCluster of 1 and of 2 workers, in one run.

The flights: scenario 1 (``load_displacement``) with 8 load masses 0.5-2.25 kg, NMPC and LQR,
``--duration`` simulated seconds each (default 2 s), through :func:`run_sweep` (the code path
of ``slung-drake sweep``, results.csv written after every flight). Per worker count:

* ``cluster start`` — the LocalCluster's start-up (its worker threads; each worker's flight
  process starts with its first flight, inside the sweep), paid once per sweep, not per flight;
* ``sweep`` — wall time from the first submission to the last row written;
* ``compute`` — the sum over flights of the workers' compute time (Dask's task stream);
* ``overhead per flight`` — ``(workers * sweep - compute) / flights``: the time a worker slot
  was not flying (scheduling, transport, result handling, and the last flights' tail when a
  worker waits for the other to finish), as a share of the mean flight compute time.

The speed-up is ``sweep(1) / sweep(N)``, 1 being the first ``--workers`` count. On a shared
machine other jobs take cores from the workers and each flight computes longer with more
workers; the ``CPU-bound speed-up`` ``N * flight(1) / flight(N)`` is what those slower flights
allow with zero overhead, and the load average before and after is printed.

Usage: python benchmarks/sweep_scaling.py [--duration 2] [--workers 1 2] [--json FILE]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dask.distributed import Client, get_task_stream  # noqa: E402

from slung_drake.sweep.run import local_cluster, run_sweep  # noqa: E402
from slung_drake.sweep.spec import load_sweep  # noqa: E402

SWEEP = """
name = "sweep_scaling"
description = "16 flights: scenario 1, 8 load masses, NMPC and LQR"
scenario = "load_displacement"
controllers = ["nmpc", "lqr"]
[grid]
"load.mass" = [0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.25]
"""


def measure(sweep_file: Path, duration: float, workers: int, out: Path) -> dict[str, Any]:
    """One sweep of the 16 flights on a new LocalCluster of ``workers``; its timings [s]."""
    sweep = load_sweep(sweep_file, duration=duration)
    start = time.perf_counter()
    with local_cluster(workers) as cluster, Client(cluster) as client:
        started = time.perf_counter() - start
        with get_task_stream(client) as stream:
            begin = time.perf_counter()
            rows = run_sweep(sweep, out, scheduler=cluster.scheduler_address,
                             stream=io.StringIO())  # no progress line in the timing
            elapsed = time.perf_counter() - begin
    compute = sum(part["stop"] - part["start"] for task in stream.data
                  for part in task["startstops"] if part["action"] == "compute")
    flights = len(rows)
    return {"workers": workers, "flights": flights, "failed": sum(r["status"] != "ok"
                                                                  for r in rows),
            "cluster_start_s": started, "sweep_s": elapsed, "compute_s": compute,
            "flight_s": compute / flights,
            "overhead_per_flight_s": (workers * elapsed - compute) / flights}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0, help="simulated s per flight")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    args = parser.parse_args(argv)
    load_before = os.getloadavg()
    results = []
    with tempfile.TemporaryDirectory() as folder:
        sweep_file = Path(folder) / "sweep_scaling.toml"
        sweep_file.write_text(SWEEP)
        for workers in args.workers:
            results.append(measure(sweep_file, args.duration, workers,
                                   Path(folder) / f"workers{workers}"))
            print(f"{workers} worker(s) done", file=sys.stderr)
    load_after = os.getloadavg()
    print(f"16 flights of {args.duration:g} s simulated; load average before "
          f"{load_before[0]:.2f}, after {load_after[0]:.2f} ({os.cpu_count()} cores)")
    print("| workers | cluster start s | sweep s | flight compute s (mean) | "
          "overhead per flight s | overhead % of a flight | speed-up | CPU-bound speed-up | "
          "failed |")
    print("|---|---|---|---|---|---|---|---|---|")
    base = results[0]["sweep_s"]
    for r in results:
        r["speedup"] = base / r["sweep_s"]
        r["overhead_share"] = r["overhead_per_flight_s"] / r["flight_s"]
        r["cpu_bound_speedup"] = r["workers"] * results[0]["flight_s"] / r["flight_s"]
        print(f"| {r['workers']} | {r['cluster_start_s']:.1f} | {r['sweep_s']:.1f} | "
              f"{r['flight_s']:.2f} | {r['overhead_per_flight_s']:.3f} | "
              f"{100 * r['overhead_share']:.1f} | {r['speedup']:.2f} | "
              f"{r['cpu_bound_speedup']:.2f} | {r['failed']} |")
    if args.json is not None:
        args.json.write_text(json.dumps({"duration_s": args.duration, "load_before": load_before,
                                         "load_after": load_after, "results": results},
                                        indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
