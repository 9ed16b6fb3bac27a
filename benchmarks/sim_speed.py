"""Simulation speed: each bundled scenario's whole flight, per controller, as real-time factors.

For every (scenario, controller) one *flight* is measured in a fresh Python process:

* ``fly``: simulated seconds per wall second of :func:`slung_drake.simulation.flight.fly` (diagram
build,
  simulation, metrics and the flight record; what ``slung-drake run`` does before writing);
* ``nmpc``: simulated seconds per wall second spent inside the NMPC's periodic update (the
  Drake discrete-update callback, solver included; NMPC flights only);
* ``outputs``: simulated seconds per wall second of writing that flight's outputs
  (``metrics.json``, ``signals_<controller>.csv``, the plots and ``replay.html``);
* ``derivatives_per_s``: ``QuadrotorPlant`` derivative evaluations per simulated second.

``fly`` is also reported per CPU second of the worker process (``realtime_cpu``), which other
jobs on a shared machine disturb less than the wall clock.

``--compare REV`` checks REV out into a temporary ``git worktree`` and flies the same flights
there too, alternating (this tree, REV, this tree, REV, ...), each in its own subprocess with
``PYTHONPATH`` at the tree it measures, and prints the speed-up ratio (this tree's real-time
factor over REV's). On a shared, noisy machine the ratios are what counts, not the absolute
figures.

Usage::

    python benchmarks/sim_speed.py                       # every scenario, NMPC and LQR
    python benchmarks/sim_speed.py --scenarios load_displacement --controllers lqr --duration 2
    python benchmarks/sim_speed.py --compare 4476be9 --json speed.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
CONTROLLERS = ("nmpc", "lqr")
#: The real-time factors a flight reports (simulated seconds per wall second).
FACTORS = ("fly", "nmpc", "outputs")


def _count_calls(cls: type, name: str, counter: dict[str, float], key: str,
                 timed: bool = False) -> None:
    """Wrap ``cls.name`` so that ``counter[key]`` counts its calls (or sums their wall time)."""
    original = getattr(cls, name)

    def wrapped(self: Any, *args: Any) -> Any:
        if not timed:
            counter[key] += 1
            return original(self, *args)
        start = time.perf_counter()
        try:
            return original(self, *args)
        finally:
            counter[key] += time.perf_counter() - start

    setattr(cls, name, wrapped)


def measure_flight(scenario_name: str, controller: str, duration: float | None) -> dict[str, Any]:
    """Fly one flight in this process (the package found on ``sys.path``) and time it.

    Uses only the API every revision since the runner existed has: ``runner.fly``,
    ``write_signals_csv``, ``write_plots``, ``write_replay``, the plant's
    ``DoCalcTimeDerivatives`` and the NMPC's ``_update`` callback.
    """
    import slung_drake
    from slung_drake.report import outputs as runner
    from slung_drake.scenario import bundled_scenarios, load_scenario
    from slung_drake.systems.nmpc import NmpcController
    from slung_drake.systems.quadrotor import QuadrotorPlant

    counter = {"derivatives": 0.0, "nmpc_s": 0.0}
    _count_calls(QuadrotorPlant, "DoCalcTimeDerivatives", counter, "derivatives")
    _count_calls(NmpcController, "_update", counter, "nmpc_s", timed=True)
    scenario = load_scenario(bundled_scenarios()[scenario_name])
    start, start_cpu = time.perf_counter(), time.process_time()
    run = runner.fly(scenario, controller, duration=duration, progress=False)
    fly_wall, fly_cpu = time.perf_counter() - start, time.process_time() - start_cpu
    simulated = float(run.result.time[-1] - run.result.time[0])
    with tempfile.TemporaryDirectory() as out:
        out_dir = Path(out)
        start = time.perf_counter()
        (out_dir / "metrics.json").write_text(json.dumps({controller: run.metrics}, default=str))
        runner.write_signals_csv(run.result, out_dir / f"signals_{controller}.csv")
        runner.write_plots(scenario, {controller: run}, out_dir)
        runner.write_replay(scenario, {controller: run}, out_dir)
        outputs_wall = time.perf_counter() - start
    nmpc_wall = counter["nmpc_s"]
    return {
        "scenario": scenario_name, "controller": controller, "simulated_s": simulated,
        "package": str(Path(slung_drake.__file__).parent),
        "wall_s": {"fly": fly_wall, "nmpc": nmpc_wall if controller == "nmpc" else None,
                   "outputs": outputs_wall},
        "realtime": {"fly": simulated / fly_wall,
                     "nmpc": simulated / nmpc_wall if controller == "nmpc" and nmpc_wall > 0
                     else None,
                     "outputs": simulated / outputs_wall},
        # CPU time of the process: less sensitive than wall time to other jobs on the machine
        "realtime_cpu": {"fly": simulated / fly_cpu},
        "derivatives_per_s": counter["derivatives"] / simulated,
        "integrator_steps": run.result.num_steps,
    }


def _run_worker(tree: Path, scenario: str, controller: str,
                duration: float | None) -> dict[str, Any]:
    """:func:`measure_flight` in a subprocess that imports the package from ``tree``."""
    env = dict(os.environ, PYTHONPATH=str(tree), OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
    command = [sys.executable, str(Path(__file__).resolve()), "--worker", scenario, controller]
    if duration is not None:
        command += ["--duration", repr(duration)]
    done = subprocess.run(command, env=env, cwd=tree, capture_output=True, text=True,
                          check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{scenario}/{controller} in {tree} failed:\n{done.stderr[-2000:]}")
    measured = json.loads(done.stdout.strip().splitlines()[-1])
    if Path(measured["package"]).resolve() != (tree / "slung_drake").resolve():
        raise RuntimeError(f"the worker for {tree} imported {measured['package']}")
    return measured


class _Worktree:
    """A temporary ``git worktree`` of ``rev`` (detached), removed on exit."""

    def __init__(self, rev: str) -> None:
        self.rev = rev
        self.path = Path(tempfile.mkdtemp(prefix="sim_speed_")) / "tree"

    def __enter__(self) -> Path:
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(self.path),
                        self.rev], check=True, capture_output=True, text=True)
        return self.path

    def __exit__(self, *exc: object) -> None:
        subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force",
                        str(self.path)], check=False, capture_output=True)


def _median(rows: list[dict[str, Any]], get: Callable[[dict[str, Any]], float | None]
            ) -> float | None:
    values = [v for v in map(get, rows) if v is not None]
    return statistics.median(values) if values else None


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Median real-time factors and derivative rate over repeated flights of one kind."""
    return {"realtime": {k: _median(rows, lambda r, k=k: r["realtime"][k]) for k in FACTORS},
            "realtime_cpu": {"fly": _median(rows, lambda r: r["realtime_cpu"]["fly"])},
            "derivatives_per_s": _median(rows, lambda r: r["derivatives_per_s"]),
            "repeats": len(rows)}


def _fmt(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def table(results: dict[str, dict[str, Any]], compare: str | None) -> str:
    """Markdown: real-time factors per flight (and the ratios to ``compare``)."""
    head = ["flight", "fly x real time", "fly x (CPU)", "NMPC updates x", "outputs x",
            "derivatives / sim s"]
    if compare:
        head += [f"fly speed-up vs {compare}", "fly speed-up (CPU)", "outputs speed-up",
                 f"{compare} fly x"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for flight, entry in results.items():
        ours = entry["current"]
        cells = [flight, _fmt(ours["realtime"]["fly"]), _fmt(ours["realtime_cpu"]["fly"]),
                 _fmt(ours["realtime"]["nmpc"]), _fmt(ours["realtime"]["outputs"]),
                 _fmt(ours["derivatives_per_s"], 0)]
        if compare:
            cells += [_fmt(entry["ratio"]["fly"], 1), _fmt(entry["ratio_cpu"], 1),
                      _fmt(entry["ratio"]["outputs"], 1), _fmt(entry["other"]["realtime"]["fly"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenarios", nargs="+", default=None,
                        help="bundled scenario names (default: all)")
    parser.add_argument("--controllers", nargs="+", choices=CONTROLLERS, default=CONTROLLERS)
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated seconds per flight (default: the scenario's)")
    parser.add_argument("--repeats", type=int, default=1, help="flights per kind and tree")
    parser.add_argument("--compare", metavar="REV", default=None,
                        help="also fly on git revision REV, interleaved, and print ratios")
    parser.add_argument("--json", metavar="FILE", type=Path, default=None)
    parser.add_argument("--worker", nargs=2, metavar=("SCENARIO", "CONTROLLER"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.duration is not None and not 0.0 < args.duration <= 3600.0:
        parser.error(f"argument --duration: {args.duration!r} is outside the allowed range "
                     "(0, 3600]")
    if args.repeats < 1:
        parser.error(f"argument --repeats: {args.repeats} is invalid; allowed: an integer >= 1")
    if args.worker:
        print(json.dumps(measure_flight(*args.worker, args.duration)))
        return 0

    sys.path.insert(0, str(REPO))
    from slung_drake.params.scenario import TeamScenario
    from slung_drake.scenario import bundled_scenarios, load_scenario
    names = args.scenarios or [name for name, path in bundled_scenarios().items()
                               if not isinstance(load_scenario(path), TeamScenario)]
    unknown = sorted(set(names) - set(bundled_scenarios()))
    if unknown:
        parser.error(f"argument --scenarios: {', '.join(unknown)} unknown; allowed: "
                     + ", ".join(bundled_scenarios()))
    flights = [(s, c) for s in names for c in args.controllers]
    trees: dict[str, Path] = {"current": REPO}
    raw: dict[str, dict[str, list[dict[str, Any]]]] = {
        f"{s}/{c}": {"current": [], "other": []} for s, c in flights}
    with (_Worktree(args.compare) if args.compare else _NullTree()) as other:
        if other is not None:
            trees["other"] = other
        for _ in range(args.repeats):
            for scenario, controller in flights:
                for label, tree in trees.items():  # interleaved: same machine load for both
                    measured = _run_worker(tree, scenario, controller, args.duration)
                    raw[f"{scenario}/{controller}"][label].append(measured)
                    print(f"{scenario}/{controller} [{label}]: fly "
                          f"{measured['realtime']['fly']:.2f}x real time", file=sys.stderr)
    results: dict[str, dict[str, Any]] = {}
    for flight, per_tree in raw.items():
        entry: dict[str, Any] = {"current": summarise(per_tree["current"])}
        if args.compare:
            entry["other"] = summarise(per_tree["other"])
            entry["ratio"] = {k: (None if entry["current"]["realtime"][k] is None
                                  or entry["other"]["realtime"][k] is None
                                  else entry["current"]["realtime"][k]
                                  / entry["other"]["realtime"][k]) for k in FACTORS}
            entry["ratio_cpu"] = (entry["current"]["realtime_cpu"]["fly"]
                                  / entry["other"]["realtime_cpu"]["fly"])
        results[flight] = entry
    print(table(results, args.compare))
    if args.json is not None:
        args.json.write_text(json.dumps({"compare": args.compare, "duration": args.duration,
                                         "results": results, "flights": raw}, indent=1))
    return 0


class _NullTree:
    """Stand-in for :class:`_Worktree` when there is nothing to compare with."""

    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> None:
        return None


if __name__ == "__main__":
    sys.exit(main())
