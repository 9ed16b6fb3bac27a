"""Planning time and plan quality on random courses: 5, 10, 20 and 30 obstacles (vertical
cylinders and axis-aligned boxes) scattered over a 14 m stretch, one vehicle (the paper's X-4
with its 1.5 kg load on 1.5 m) and a team of three (team_plate's), planned cold by
:func:`slung_drake.simulation.flight.plan_scenario` exactly as ``slung-drake run`` plans.

    OPENBLAS_NUM_THREADS=1 python benchmarks/planning_speed.py [--seeds 5] [--json out.json]

For each obstacle count and seed it prints the planning wall time, the plan's duration, the
fastest duration the load's own bounds allow over the same regions (``bounds_duration``: the
time-optimal scaling before the Table 1 checks slow it) and the analytic lower bound, or the
one-line reason a course has no plan (a start or goal walled in by the inflated obstacles).
Times are this machine's wall clock, the median and the worst over the seeds per count.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from slung_drake.control.planning.planner import PlanningError  # noqa: E402
from slung_drake.scenario import bundled_scenarios, read_toml, scenario_from_data  # noqa: E402
from slung_drake.simulation import flight  # noqa: E402

COUNTS = (5, 10, 20, 30)
SINGLE = """
name = "random_course"
duration = 120.0
controllers = ["nmpc"]
[initial]
position = [0.0, 0.0, -3.5]
[plan]
goal = [14.0, 0.0, -2.0]
[reference]
kind = "plan"
"""


def random_obstacles(count: int, rng: np.random.Generator) -> list[dict]:
    """``count`` obstacles in x in [2, 12] m, |y| <= 6 m: cylinders 0.1-0.3 m thick or boxes
    0.3-1.5 m wide, 3-6 m tall, standing on the ground; none within 1.5 m of the start's or
    the goal's line ends."""
    out = []
    while len(out) < count:
        x, y = rng.uniform(2.0, 12.0), rng.uniform(-6.0, 6.0)
        height = rng.uniform(3.0, 6.0)
        if rng.random() < 0.5:
            out.append({"kind": "cylinder", "center": [x, y, -height / 2],
                        "radius": float(rng.uniform(0.1, 0.3)), "height": height})
        else:
            size = [float(rng.uniform(0.3, 1.5)), float(rng.uniform(0.3, 1.5)), height]
            out.append({"kind": "box", "center": [x, y, -height / 2], "size": size})
    return out


def course(base: dict, obstacles: list[dict], name: str):
    data = {**base, "obstacles": obstacles}
    return scenario_from_data(data, Path(f"{name}.toml"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    import tomllib

    single = tomllib.loads(SINGLE)
    team = read_toml(bundled_scenarios()["team_plate"])
    team.pop("yaw_schedule", None)
    team["reference"] = {"kind": "plan"}
    team["plan"] = {"goal": [14.0, 0.0, -2.0]}
    team["duration"] = 120.0
    rows = []
    for who, base in (("one vehicle", single), ("team of 3", team)):
        for count in COUNTS:
            for seed in range(args.seeds):
                rng = np.random.default_rng(1000 * count + seed)
                scenario = course(base, random_obstacles(count, rng), f"{who}-{count}-{seed}")
                try:
                    plan = flight.plan_scenario(scenario)
                except PlanningError as error:
                    rows.append({"who": who, "count": count, "seed": seed, "error": str(error)})
                    print(f"{who:11s} {count:2d} obstacles seed {seed}: no plan ({error})")
                    continue
                row = {"who": who, "count": count, "seed": seed, "plan_s": plan.plan_s,
                       "duration_s": plan.duration, "bounds_duration_s": plan.bounds_duration,
                       "lower_bound_s": plan.minimum_time()}
                rows.append(row)
                print(f"{who:11s} {count:2d} obstacles seed {seed}: planned in "
                      f"{plan.plan_s:5.2f} s, plan {plan.duration:5.2f} s (bounds alone "
                      f"{plan.bounds_duration:5.2f} s, ratio "
                      f"{plan.duration / plan.bounds_duration:4.2f})")
    print("\n| who | obstacles | planned | plan_s median / max | duration / bounds-only (median) |")
    print("|---|---|---|---|---|")
    for who in ("one vehicle", "team of 3"):
        for count in COUNTS:
            ok = [r for r in rows if r["who"] == who and r["count"] == count and "error" not in r]
            tried = sum(1 for r in rows if r["who"] == who and r["count"] == count)
            if not ok:
                print(f"| {who} | {count} | 0 / {tried} | - | - |")
                continue
            times = [r["plan_s"] for r in ok]
            ratio = float(np.median([r["duration_s"] / r["bounds_duration_s"] for r in ok]))
            print(f"| {who} | {count} | {len(ok)} / {tried} | {np.median(times):.2f} / "
                  f"{max(times):.2f} s | {ratio:.2f} |")
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0 if all(math.isfinite(r.get("plan_s", 0.0)) for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
