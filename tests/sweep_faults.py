"""Faults injected into sweep flights by replacing ``slung_drake.sweep.run.fly_task``.

Valid input no longer fails or hangs at run time, so the tests make a flight do so. These run
in flight processes (:mod:`slung_drake.sweep.flight_process`), which import them by name: this
folder is on the test process's ``sys.path``, which flight processes inherit.
"""

from __future__ import annotations

import math
import os
import threading
from pathlib import Path
from typing import Any

from slung_drake.sweep.run import FlightTask, fly_task


def _one_kilogram(task: FlightTask) -> bool:
    return task.data.get("load", {}).get("mass") == 1.0


def fail_the_1kg_flight(task: FlightTask) -> dict[str, Any]:
    """Raise in the flight process for the 1 kg variant; fly the others."""
    if _one_kilogram(task):
        raise RuntimeError("injected failure in the 1 kg flight")
    return fly_task(task)


def hang_the_1kg_flight(task: FlightTask) -> dict[str, Any]:
    """Never return for the 1 kg variant (one call that blocks: no cooperative check runs)."""
    if _one_kilogram(task):
        threading.Event().wait()
    return fly_task(task)


def die_in_the_1kg_flight(task: FlightTask) -> dict[str, Any]:
    """End the flight process at once (exit code 3) for the 1 kg variant, as a crash would."""
    if _one_kilogram(task):
        os._exit(3)
    return fly_task(task)


def block_forever(_: object) -> None:
    """A call that never returns."""
    threading.Event().wait()


def blas_environment(_: object) -> dict[str, str | None]:
    """The BLAS thread variables of the flight process's environment."""
    from slung_drake.sweep.flight_process import SINGLE_THREADED_BLAS

    return {name: os.environ.get(name) for name in SINGLE_THREADED_BLAS}


def square_root(x: float) -> float:
    """math.sqrt: raises ValueError for x < 0 (a call that raises in the flight process)."""
    return math.sqrt(x)


def sweep_on_threads(sweep_file: Path, out: Path, workers: int) -> int:
    """``slung-drake sweep sweep_file --out out`` on an in-process Dask ``LocalCluster`` of
    ``workers`` single-threaded workers (where a replaced ``fly_task`` reaches the flights);
    returns the exit code and ends the flight processes.

    No garbage collection on Dask's threads: a Drake Meshcat left in a reference cycle by an
    earlier test in this process must die on the thread that made it (slung_drake.sweep.run
    local_cluster's note); collected here, and the collector paused while threads fly.
    """
    import gc

    from dask.distributed import LocalCluster

    from slung_drake.cli import main
    from slung_drake.sweep import flight_process

    gc.collect()
    gc.disable()
    try:
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=False,
                          dashboard_address=":0") as cluster:
            return main(["sweep", str(sweep_file), "--scheduler", cluster.scheduler_address,
                         "--out", str(out)])
    finally:
        gc.enable()
        flight_process.shutdown()
