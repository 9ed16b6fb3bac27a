"""Each flight in a child process of its worker, killed when it outlives its wall-clock limit.

A sweep's ``flight_timeout`` is checked by the flight itself after each hundredth of the
flight, which cannot stop a flight stuck inside one call (a solver that never returns). So a
worker does not fly: it hands the flight to a *flight process* — a child Python interpreter
started with :mod:`subprocess` (a Dask worker is a daemonic process, which ``multiprocessing``
forbids to have children) — and waits at most the limit plus :data:`HANG_GRACE`. A flight
process that has not answered by then is killed and a new one is started for the next flight.

A flight process is started once per worker thread (an import of Drake and the package, a few
seconds) and then reused: a flight costs only the pickling of its task and outcome. It exits
when its worker closes its pipe or dies (it watches its parent), so a killed worker leaves no
flight running. Pickled functions are found in the child through the parent's ``sys.path``.

Protocol: the parent writes pickled ``(function, argument)`` pairs on the child's stdin; the
child writes one byte when it is ready, then one pickled ``("returned", value)`` or
``("raised", "<type>: <message>")`` per pair on its stdout (its own prints go to stderr).
"""

from __future__ import annotations

import atexit
import importlib
import os
import pickle
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

__all__ = ["HANG_GRACE", "SINGLE_THREADED_BLAS", "FlightProcess", "Hung", "Died", "call_isolated",
           "shutdown"]

#: Wall-clock time [s] a flight process gets beyond the flight's own limit before it is killed:
#: room for the flight's cooperative check (after each hundredth) to report first.
HANG_GRACE = 1.0
#: Set in every flight process: one BLAS thread (one flight per core, and the NMPC's many small
#: products are slower threaded; see the Makefile), whatever the worker's environment says.
SINGLE_THREADED_BLAS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
                        "MKL_NUM_THREADS": "1"}
#: How often a flight process checks that its parent lives [s].
_PARENT_POLL = 0.5
#: What a flight process imports before it says it is ready (so that a flight's clock does
#: not run while Drake loads).
_PRELOAD = "slung_drake.sweep.run"


class Hung(Exception):
    """The call did not return within its limit; its flight process was killed."""


class Died(Exception):
    """The flight process ended without answering (e.g. a crash in compiled code)."""


class FlightProcess:
    """One child interpreter that runs pickled calls one at a time (module docstring)."""

    def __init__(self) -> None:
        env = {**os.environ, **SINGLE_THREADED_BLAS,
               "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
        self.process = subprocess.Popen([sys.executable, "-m", __name__, _PRELOAD],
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
        if self.process.stdout.read(1) != b"R":  # type: ignore[union-attr]
            self.kill()
            raise Died(f"the flight process did not start (exit code {self.process.returncode})")

    def call(self, function: Callable[[Any], Any], argument: Any, timeout: float) -> Any:
        """``function(argument)`` in the child, within ``timeout`` [s] of wall-clock time.

        Raises :class:`Hung` (the child is then killed), :class:`Died`, or RuntimeError with
        the child's one-line exception.
        """
        answers: queue.Queue[tuple[str, Any]] = queue.Queue()

        def read() -> None:
            try:
                answers.put(pickle.load(self.process.stdout))  # type: ignore[arg-type]
            except (EOFError, OSError, ValueError, pickle.UnpicklingError):  # ValueError: the
                answers.put(("died", None))  # pipe closed under the read by kill()

        pickle.dump((function, argument), self.process.stdin)  # type: ignore[arg-type]
        self.process.stdin.flush()  # type: ignore[union-attr]
        threading.Thread(target=read, daemon=True).start()
        try:
            kind, value = answers.get(timeout=timeout)
        except queue.Empty:
            self.kill()
            raise Hung(f"no answer within {timeout:g} s; the flight process was killed"
                       ) from None
        if kind == "died":
            self.kill()
            raise Died(f"the flight process died (exit code {self.process.returncode})")
        if kind == "raised":
            raise RuntimeError(value)
        return value

    def alive(self) -> bool:
        return self.process.poll() is None

    def kill(self) -> None:
        """End the child now and reap it."""
        if self.alive():
            self.process.kill()
        self.process.wait()
        for pipe in (self.process.stdin, self.process.stdout):
            if pipe is not None:
                pipe.close()


_IDLE: list[FlightProcess] = []
_LOCK = threading.Lock()


def call_isolated(function: Callable[[Any], Any], argument: Any, timeout: float) -> Any:
    """``function(argument)`` in an idle flight process (a new one if none), as
    :meth:`FlightProcess.call`; the process is reused unless it hung or died."""
    with _LOCK:
        process = _IDLE.pop() if _IDLE else None
    if process is None or not process.alive():
        process = FlightProcess()
    try:
        value = process.call(function, argument, timeout)
    except RuntimeError:  # the call raised in the child, which is sound: reused
        _release(process)
        raise
    _release(process)  # a hung or dead one is not (killed by call)
    return value


def _release(process: FlightProcess) -> None:
    with _LOCK:
        _IDLE.append(process)


@atexit.register
def shutdown() -> None:
    """End every idle flight process of this process (at exit, and in tests)."""
    with _LOCK:
        idle = list(_IDLE)
        _IDLE.clear()
    for process in idle:
        process.kill()


def _watch_parent(parent: int) -> None:
    """Exit as soon as the parent is gone (re-parented), whatever the flight is doing."""
    while os.getppid() == parent:
        time.sleep(_PARENT_POLL)
    os._exit(1)


def _serve() -> None:
    """The child's loop (module docstring)."""
    answers = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # prints of the flights go to stderr, never into the answers
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()
    for name in sys.argv[1:]:
        importlib.import_module(name)
    answers.write(b"R")
    answers.flush()
    calls = sys.stdin.buffer
    while True:
        try:
            function, argument = pickle.load(calls)
        except EOFError:
            return
        try:
            answer: tuple[str, Any] = ("returned", function(argument))
        except Exception as error:
            answer = ("raised", " ".join(f"{type(error).__name__}: {error}".split()))
        pickle.dump(answer, answers)
        answers.flush()


if __name__ == "__main__":
    _serve()
