"""Identifying the load across its class: EKF against MHE, adaptation off and on (issue 31).

Draws ``--draws`` wrong-model hovers from the class the issue names -- a true load of
0.5-2.0 kg on 0.75-2.0 m, believed with each parameter -40 % to +40 % off (a belief the
vehicle cannot hover redrawn: ``(M + m) g`` above 90 % of the motors' collective limit
``4 b w_max^2``), released with the load 0.3-0.6 m out in a random direction, the load's
lowest point 1.5 m above the ground -- and flies each for 10 s on estimated feedback (the
scenario ``model_mismatch``'s sensors and estimator otherwise) with both controllers, the EKF
alone and the MHE, adaptation off and on; and once with ``[model]`` equal to the truth and no
identification (the RMSD reference).

Reports per method, controller and adaptation: the worst and median final errors of mass [%]
and cable [cm], the final sigmas, the share of samples after 3 s with the truth inside 1 and
3 sigma (the worst flight's), the adaptive flights' quad RMSD over t >= 3 s and over the whole
flight against the truth-model flight's, and the MHE flights' wall time against the EKF's
(the same draw and controller, the median ratio). ``--json`` writes every flight's numbers.

    python benchmarks/identification_class.py --draws 12 --jobs 2 [--seed 31] [--json F]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from slung_drake.params import EnvironmentParams, VehicleParams  # noqa: E402
from slung_drake.scenario import load_scenario, resolve_scenario  # noqa: E402

#: the class (issue 31)
MASS, LENGTH, BELIEF, SWING = (0.5, 2.0), (0.75, 2.0), (0.6, 1.4), (0.3, 0.6)
CLEARANCE = 1.5  # m, the load's lowest point above the ground
DURATION, AFTER = 10.0, 3.0  # s


def draw(rng: np.random.Generator) -> dict:
    """One member of the class, its belief hoverable by the vehicle."""
    vehicle, env = VehicleParams(), EnvironmentParams()
    lift = 4.0 * vehicle.thrust_constant(env) * vehicle.max_rotor_speed ** 2
    while True:
        m, l = rng.uniform(*MASS), rng.uniform(*LENGTH)
        bm, bl = m * rng.uniform(*BELIEF), l * rng.uniform(*BELIEF)
        if (vehicle.mass + bm) * env.gravity <= 0.9 * lift:
            break
    swing, heading = rng.uniform(*SWING), rng.uniform(0.0, 2.0 * np.pi)
    return dict(mass=m, length=l, belief_mass=bm, belief_length=bl,
                offset=(swing * np.cos(heading), swing * np.sin(heading)),
                altitude=-(l + CLEARANCE))


def scenario_of(member: dict, method: str | None, adaptive: bool):
    """``model_mismatch`` made the member's flight; ``method`` None: the truth-model one."""
    base = load_scenario(resolve_scenario("model_mismatch"))
    truth = method is None
    load = dataclasses.replace(base.load, mass=member["mass"], cable_length=member["length"])
    model = dataclasses.replace(
        base.model, load_mass=member["mass"] if truth else member["belief_mass"],
        cable_length=member["length"] if truth else member["belief_length"])
    position = (0.0, 0.0, member["altitude"])
    initial = dataclasses.replace(base.initial, position=position,
                                  load_offset=tuple(member["offset"]))
    reference = dataclasses.replace(base.reference, position=position)
    estimator = (dataclasses.replace(base.estimator, identify=(), adaptive=False,
                                     identification_method="ekf") if truth else
                 dataclasses.replace(base.estimator, identification_method=method,
                                     adaptive=adaptive))
    return dataclasses.replace(base, load=load, model=model, initial=initial,
                               reference=reference, estimator=estimator, duration=DURATION)


def fly_one(task: tuple) -> dict:
    """One flight's numbers."""
    from slung_drake.simulation.flight import fly

    index, member, method, controller, adaptive = task
    started = time.perf_counter()
    run = fly(scenario_of(member, method, adaptive), controller, progress=False)
    wall = time.perf_counter() - started
    t = run.result.time
    x, reference = run.result["state"], run.result["reference"]
    error = np.linalg.norm(x[:, :3] - reference[:, :3], axis=1)
    late = t >= AFTER
    out = dict(draw=index, method=method or "truth", controller=controller, adaptive=adaptive,
               wall_s=wall, stopped=run.stopped is not None,
               rmsd_late_m=float(np.sqrt(np.mean(error[late] ** 2))),
               rmsd_m=float(np.sqrt(np.mean(error ** 2))))
    if method is not None:
        truth = np.array([member["mass"], member["length"]])
        value, sigma = run.result["load_parameters"], run.result["load_parameter_sigma"]
        inside = np.abs(value[late] - truth)
        out.update(mass_error_pct=float(100 * (value[-1, 0] - truth[0]) / truth[0]),
                   cable_error_cm=float(100 * (value[-1, 1] - truth[1])),
                   mass_sigma_pct=float(100 * sigma[-1, 0] / truth[0]),
                   cable_sigma_cm=float(100 * sigma[-1, 1]),
                   in1=np.mean(inside <= sigma[late], axis=0).tolist(),
                   in3=np.mean(inside <= 3 * sigma[late], axis=0).tolist())
    return out


def table(rows: list[dict]) -> str:
    """The markdown table of the module docstring."""
    truth = {(r["draw"], r["controller"]): r for r in rows if r["method"] == "truth"}
    ekf = {(r["draw"], r["controller"], r["adaptive"]): r for r in rows if r["method"] == "ekf"}
    lines = ["| method | controller | adaptive | mass err % (worst, median) | cable err cm "
             "(worst, median) | final sigma % / cm (worst) | in 1 sigma (worst m, l) | "
             "in 3 sigma (worst m, l) | RMSD t>=3 / truth (worst) | RMSD / truth (worst) | "
             "wall / EKF (median) |", "|" + "---|" * 11]
    for method in ("ekf", "mhe"):
        for controller in ("nmpc", "lqr"):
            for adaptive in (False, True):
                group = [r for r in rows if (r["method"], r["controller"], r["adaptive"])
                         == (method, controller, adaptive)]
                if not group:
                    continue
                mass = np.abs([r["mass_error_pct"] for r in group])
                cable = np.abs([r["cable_error_cm"] for r in group])
                in1 = np.min([r["in1"] for r in group], axis=0)
                in3 = np.min([r["in3"] for r in group], axis=0)
                late = max(r["rmsd_late_m"] / truth[r["draw"], controller]["rmsd_late_m"]
                           for r in group)
                whole = max(r["rmsd_m"] / truth[r["draw"], controller]["rmsd_m"] for r in group)
                wall = np.median([r["wall_s"] / ekf[r["draw"], controller, adaptive]["wall_s"]
                                  for r in group])
                lines.append(
                    f"| {method} | {controller} | {'on' if adaptive else 'off'} | "
                    f"{mass.max():.1f}, {np.median(mass):.1f} | {cable.max():.1f}, "
                    f"{np.median(cable):.1f} | {max(r['mass_sigma_pct'] for r in group):.1f} "
                    f"/ {max(r['cable_sigma_cm'] for r in group):.1f} | {in1[0]:.2f}, "
                    f"{in1[1]:.2f} | {in3[0]:.2f}, {in3[1]:.2f} | {late:.2f} | {whole:.2f} | "
                    f"{wall:.2f} |")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=12)
    parser.add_argument("--seed", type=int, default=31)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    members = [draw(rng) for _ in range(args.draws)]
    tasks = [(i, member, method, controller, adaptive)
             for i, member in enumerate(members) for controller in ("nmpc", "lqr")
             for method, adaptive in ((None, False), ("ekf", False), ("ekf", True),
                                      ("mhe", False), ("mhe", True))]
    rows = []
    started = time.perf_counter()
    with ProcessPoolExecutor(args.jobs) as pool:
        futures = [pool.submit(fly_one, task) for task in tasks]
        for done, future in enumerate(as_completed(futures), 1):
            rows.append(future.result())
            elapsed = time.perf_counter() - started
            print(f"\r{done}/{len(tasks)} flights, {elapsed:.0f} s, ETA "
                  f"{elapsed / done * (len(tasks) - done):.0f} s", end="", file=sys.stderr,
                  flush=True)
    print(file=sys.stderr)
    for i, member in enumerate(members):
        print(f"draw {i}: {member['mass']:.2f} kg on {member['length']:.2f} m, believed "
              f"{member['belief_mass']:.2f} kg on {member['belief_length']:.2f} m, released "
              f"{np.hypot(*member['offset']):.2f} m out")
    print(table(rows))
    stopped = [r for r in rows if r["stopped"]]
    print(f"{len(stopped)} of {len(rows)} flights stopped early")
    if args.json:
        args.json.write_text(json.dumps(dict(members=members, flights=rows), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
