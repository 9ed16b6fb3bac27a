"""Team flights' cost against one vehicle's, measured in the same process.

Three flights of the same length with the geometric controllers, each flown ``--rounds``
times, interleaved (single, 3, 6, single, 3, 6, ...), best of the rounds:

* ``single``: one vehicle with its point load hovering (``scenarios/load_displacement.toml``
  with the load at rest below it, the file's cable and load), flown by ``geometric``;
* ``team3``: three vehicles at a 30 deg spread under a 1.5 kg point payload on 1 m cables,
  hovering, flown by ``geometric``'s team law;
* ``team6``: the same with six vehicles (3 kg, so that each carries about as much).

The issue's targets are ratios: ``team3 / single <= 3.5`` and ``team6 / team3 <= 2.2`` of the
wall time of :func:`slung_drake.simulation.flight.fly` /
:func:`slung_drake.simulation.team_flight.fly_team` (diagram build, simulation, metrics and
record). A hover keeps the comparison about the cost of the blocks, not of a manoeuvre.

Usage: python benchmarks/team_speed.py [--duration 6] [--rounds 3] [--json FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

from slung_drake.params import InitialCondition, TeamMember
from slung_drake.params.scenario import HoverSpec
from slung_drake.scenario import load_scenario, resolve_scenario
from slung_drake.simulation.flight import fly
from slung_drake.simulation.team_flight import fly_team

_HOVER = (0.0, 0.0, -2.0)


def single_vehicle():
    scenario = load_scenario(resolve_scenario("load_displacement"))
    return dataclasses.replace(scenario, initial=InitialCondition(position=_HOVER),
                               reference=HoverSpec(position=_HOVER))


def team(count: int, mass: float):
    scenario = load_scenario(resolve_scenario("team_lift"))
    members = tuple(TeamMember(cable_length=1.0) for _ in range(count))
    payload = dataclasses.replace(scenario.payload, mass=mass)
    return dataclasses.replace(scenario, members=members, payload=payload,
                               reference=HoverSpec(position=_HOVER))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--duration", type=float, default=6.0)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    flights = {"single": lambda: fly(single_vehicle(), "geometric", duration=args.duration,
                                     progress=False),
               "team3": lambda: fly_team(team(3, 1.5), "geometric", duration=args.duration,
                                         progress=False),
               "team6": lambda: fly_team(team(6, 3.0), "geometric", duration=args.duration,
                                         progress=False)}
    for run in flights.values():  # compile every kernel and warm every cache first
        run()
    walls: dict[str, list[float]] = {name: [] for name in flights}
    for _ in range(args.rounds):
        for name, run in flights.items():
            start = time.perf_counter()
            result = run()
            walls[name].append(time.perf_counter() - start)
            if result.stopped is not None:
                raise SystemExit(f"{name} stopped early: {result.stopped}")
    best = {name: min(values) for name, values in walls.items()}
    ratios = {"team3/single": best["team3"] / best["single"],
              "team6/team3": best["team6"] / best["team3"]}
    print(f"{args.duration:g} s flights, best of {args.rounds} interleaved rounds:")
    for name, value in best.items():
        print(f"  {name:<8} {value:7.3f} s wall  ({args.duration / value:5.1f}x real time)")
    for name, value in ratios.items():
        print(f"  {name:<14} {value:5.2f}")
    if args.json is not None:
        args.json.write_text(json.dumps({"duration_s": args.duration, "best_wall_s": best,
                                         "ratios": ratios, "walls_s": walls}, indent=2) + "\n")


if __name__ == "__main__":
    main()
