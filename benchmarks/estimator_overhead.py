"""What the sensors and the EKF add to a flight's wall time (issue 12: < 20 %).

Simulates one bundled scenario with one controller on the detailed closed loop twice, with
perfect feedback (the paper's y = x) and with estimated feedback (``Sensors`` +
``SlungLoadEstimator`` with their defaults; offset-free control off in both, so the controller
does the same work), in lockstep: the two simulators advance in turns by ``--chunk`` seconds
of simulated time (the order swapped every turn) and each turn is timed. Shared machines
drift (measured here: the same 4 s flight in 0.6 s one minute and 1.2 s the next); turns of
a few tens of milliseconds see the same machine, which whole flights run one after the other
do not. Reports per round the two simulations' wall and thread CPU times and their ratio,
and the overhead: the median over ``--rounds`` rounds of that ratio, minus one (after an
untimed short round that takes the process's one-time costs).

``--pairing identification`` (issue 20: < 25 %) pairs instead the scenario's estimated-feedback
flight without identification against the same flight with ``identify = ["load_mass",
"cable_length"]`` and ``adaptive = true`` (the scenario's own ``[estimator]`` otherwise, or the
defaults; the belief ``[model]`` the same in both). ``--pairing mhe`` (issue 31: at most
1.5x, i.e. +50 %) pairs that identifying, adaptive flight with the EKF alone
(``identification_method = "ekf"``) against the same with the moving-horizon estimator.

Usage: python benchmarks/estimator_overhead.py [--scenario load_displacement]
           [--controller nmpc|lqr] [--duration 4] [--chunk 0.1] [--rounds 5] [--json FILE]
           [--pairing estimator|identification|mhe]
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

from slung_drake.cli import integer_argument, number_argument  # noqa: E402
from slung_drake.params import EstimatorParams, Range  # noqa: E402
from slung_drake.scenario import (  # noqa: E402
    DURATION,
    ScenarioError,
    load_scenario,
    resolve_scenario,
)
from slung_drake.simulation.flight import scenario_closed_loop

#: --chunk: the simulated seconds of one turn [s]
CHUNK = Range(0.0, 10.0, lo_open=True)
#: --rounds
ROUNDS = Range(1, 1000)


def lockstep_round(scenarios: dict, controller: str, duration: float, chunk: float
                   ) -> tuple[dict[str, float], dict[str, float]]:
    """Simulate every scenario of ``scenarios`` for ``duration`` [s] in turns of ``chunk``
    [s]: per scenario the summed wall and thread CPU times [s] of its turns."""
    simulators = {}
    for name, scenario in scenarios.items():
        closed = scenario_closed_loop(scenario, controller)
        simulators[name] = closed.create_simulator()
    wall = dict.fromkeys(scenarios, 0.0)
    cpu = dict.fromkeys(scenarios, 0.0)
    turns = max(1, round(duration / chunk))
    for turn in range(turns + 1):
        for name in sorted(simulators, reverse=bool(turn % 2)):
            start_wall, start_cpu = time.perf_counter(), time.thread_time()
            if turn == 0:
                simulators[name].Initialize()
            else:
                simulators[name].AdvanceTo(duration * turn / turns)
            wall[name] += time.perf_counter() - start_wall
            cpu[name] += time.thread_time() - start_cpu
    return wall, cpu


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="load_displacement")
    parser.add_argument("--controller", choices=("nmpc", "lqr"), default="nmpc")
    parser.add_argument("--duration", type=number_argument(DURATION), default=4.0,
                        help="simulated seconds")
    parser.add_argument("--chunk", type=number_argument(CHUNK), default=0.1,
                        help="simulated seconds per turn")
    parser.add_argument("--rounds", type=integer_argument(ROUNDS), default=5)
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    parser.add_argument("--pairing", choices=("estimator", "identification", "mhe"),
                        default="estimator")
    args = parser.parse_args(argv)
    try:
        base = load_scenario(resolve_scenario(args.scenario))
    except ScenarioError as error:
        parser.error(f"argument --scenario: {error}")
    if args.pairing == "estimator":
        scenarios = {
            "perfect": dataclasses.replace(base, estimator=None),
            "estimated": dataclasses.replace(
                base, estimator=EstimatorParams(feedback="estimated", offset_free=False)),
        }
    elif args.pairing == "mhe":  # the baseline identifies with the EKF, the other adds the MHE
        own = dataclasses.replace(base.estimator or EstimatorParams(), feedback="estimated",
                                  identify=("load_mass", "cable_length"), adaptive=True)
        scenarios = {
            "perfect": dataclasses.replace(
                base, estimator=dataclasses.replace(own, identification_method="ekf")),
            "estimated": dataclasses.replace(
                base, estimator=dataclasses.replace(own, identification_method="mhe")),
        }
    else:  # the baseline is the estimated flight; "estimated" the one that identifies
        own = dataclasses.replace(base.estimator or EstimatorParams(), feedback="estimated")
        scenarios = {
            "perfect": dataclasses.replace(
                base, estimator=dataclasses.replace(own, identify=(), adaptive=False)),
            "estimated": dataclasses.replace(
                base, estimator=dataclasses.replace(
                    own, identify=("load_mass", "cable_length"), adaptive=True)),
        }
    walls: dict[str, list[float]] = {name: [] for name in scenarios}
    cpus: dict[str, list[float]] = {name: [] for name in scenarios}
    # An untimed short round first: the first flight in a process pays one-time costs
    # (numba's dispatch, first allocations) that are not the estimator's.
    lockstep_round(scenarios, args.controller, min(args.duration, 0.5), args.chunk)
    for _ in range(args.rounds):
        wall, cpu = lockstep_round(scenarios, args.controller, args.duration, args.chunk)
        for name in scenarios:
            walls[name].append(wall[name])
            cpus[name].append(cpu[name])
        print(f"  round: perfect {wall['perfect']:.3f} s, estimated {wall['estimated']:.3f} s "
              f"wall ({wall['estimated'] / wall['perfect'] - 1:+.1%}); CPU "
              f"{cpu['estimated'] / cpu['perfect'] - 1:+.1%}", flush=True)
    ratios = np.divide(walls["estimated"], walls["perfect"])
    ratios_cpu = np.divide(cpus["estimated"], cpus["perfect"])
    overhead = float(np.median(ratios)) - 1.0
    overhead_cpu = float(np.median(ratios_cpu)) - 1.0
    result = {"scenario": base.name, "controller": args.controller, "pairing": args.pairing,
              "duration_s": args.duration, "chunk_s": args.chunk, "rounds": args.rounds,
              "wall_s": walls, "cpu_s": cpus, "overhead": overhead,
              "overhead_cpu": overhead_cpu,
              "overhead_range": [float(ratios.min()) - 1.0, float(ratios.max()) - 1.0]}
    print(f"{base.name}/{args.controller}, {args.duration:g} s simulated in turns of "
          f"{args.chunk:g} s, {args.rounds} rounds: {args.pairing} overhead {overhead:+.1%} wall "
          f"(median; rounds {ratios.min() - 1:+.1%} to {ratios.max() - 1:+.1%}), "
          f"{overhead_cpu:+.1%} CPU")
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
