"""What the sensors and the EKF add to a flight's wall time (issue 12: < 20 %).

Flies one bundled scenario with one controller twice on the detailed closed loop, with
perfect feedback (the paper's y = x) and with estimated feedback (``Sensors`` +
``SlungLoadEstimator`` at 200 Hz; offset-free control off in both, so the controller does the
same work), alternating ``--rounds`` times, and reports the median wall time of each flight's
simulation and the overhead, and the same for the process's CPU time over the whole ``fly``,
which other jobs on a shared machine disturb less than the wall clock (the issue's target is
on wall time; on an idle machine the two agree).

Usage: python benchmarks/estimator_overhead.py [--scenario load_displacement]
           [--controller nmpc|lqr] [--duration 4] [--rounds 3] [--json FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from slung_drake.params import EstimatorParams  # noqa: E402
from slung_drake.runner import fly  # noqa: E402
from slung_drake.scenario import load_scenario, resolve_scenario  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="load_displacement")
    parser.add_argument("--controller", choices=("nmpc", "lqr"), default="nmpc")
    parser.add_argument("--duration", type=float, default=4.0, help="simulated seconds")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    args = parser.parse_args(argv)
    base = load_scenario(resolve_scenario(args.scenario))
    scenarios = {
        "perfect": dataclasses.replace(base, estimator=None),
        "estimated": dataclasses.replace(
            base, estimator=EstimatorParams(feedback="estimated", offset_free=False)),
    }
    walls: dict[str, list[float]] = {name: [] for name in scenarios}
    cpus: dict[str, list[float]] = {name: [] for name in scenarios}
    for _ in range(args.rounds):
        for name, scenario in scenarios.items():
            start = time.process_time()
            run = fly(scenario, args.controller, duration=args.duration, progress=False)
            cpus[name].append(time.process_time() - start)
            walls[name].append(run.result.wall_time)
    median = {name: float(np.median(times)) for name, times in walls.items()}
    median_cpu = {name: float(np.median(times)) for name, times in cpus.items()}
    overhead = median["estimated"] / median["perfect"] - 1.0
    overhead_cpu = median_cpu["estimated"] / median_cpu["perfect"] - 1.0
    result = {"scenario": base.name, "controller": args.controller,
              "duration_s": args.duration, "rounds": args.rounds, "wall_s": walls,
              "cpu_s": cpus, "median_wall_s": median, "median_cpu_s": median_cpu,
              "overhead": overhead, "overhead_cpu": overhead_cpu}
    print(f"{base.name}/{args.controller}, {args.duration:g} s simulated, median of "
          f"{args.rounds}: perfect {median['perfect']:.2f} s, estimated "
          f"{median['estimated']:.2f} s wall: estimator overhead {overhead * 100:+.1f} %; "
          f"CPU of the whole fly {median_cpu['perfect']:.2f} / {median_cpu['estimated']:.2f} s:"
          f" {overhead_cpu * 100:+.1f} %")
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
