"""Which integrator flies the detailed closed loop: accuracy against a tight reference, and cost.

Every bundled scenario is flown with each controller under several Drake integrators
(``SimulatorConfig``: scheme, step, accuracy, error control) and compared, on the common
log grid (``log_period``), with a reference flight (Runge-Kutta 5, error-controlled,
``accuracy = 1e-9``, the closed loop's own step cap). Reported per flight and integrator: the
largest distance over the whole flight of the quad and of the load from the reference
[mm], QuadrotorPlant derivative evaluations per simulated second and the wall time.

Usage: python benchmarks/integrator_study.py [--scenarios ...] [--controllers ...]
                                             [--duration S] [--short] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pydrake.systems.analysis import SimulatorConfig  # noqa: E402

from slung_drake.layouts import PlantState  # noqa: E402
from slung_drake.params.scenario import TeamScenario  # noqa: E402
from slung_drake.scenario import bundled_scenarios, load_scenario  # noqa: E402
from slung_drake.simulation.flight import build_controller, build_reference
from slung_drake.simulation.wiring import build_closed_loop
from slung_drake.systems.quadrotor import QuadrotorPlant

REFERENCE = ("rk5, accuracy 1e-9", "runge_kutta5", 1e-9, True, None)
#: (label, Drake scheme, accuracy, error control, fixed step as a multiple of the step cap).
#: "before": what ``ClosedLoop.simulate`` ran until the study (the Simulator's default RK3
#: accuracy, 1e-4); "rk3, accuracy 1e-3" is its default now.
CANDIDATES = (
    ("before: rk3, accuracy 1e-4", "runge_kutta3", 1e-4, True, None),
    ("rk3, accuracy 1e-2", "runge_kutta3", 1e-2, True, None),
    ("rk3, accuracy 1e-3", "runge_kutta3", 1e-3, True, None),
    ("bs3, accuracy 1e-3", "bogacki_shampine3", 1e-3, True, None),
    ("rk5, accuracy 1e-7", "runge_kutta5", 1e-7, True, None),
    ("rk3, fixed step = cap", "runge_kutta3", None, False, 1.0),
    ("rk3, fixed step = cap / 2", "runge_kutta3", None, False, 0.5),
    ("rk2, fixed step = cap / 2", "runge_kutta2", None, False, 0.5),
    ("rk5, fixed step = cap", "runge_kutta5", None, False, 1.0),
)
#: The candidates that decide the choice (``--short``): the code before, the chosen accuracy
#: and its neighbours, and the cheapest fixed step.
SHORT = tuple(CANDIDATES[i] for i in (0, 1, 2, 3, 5))


def flight(scenario, controller: str, duration: float | None, spec) -> dict:
    """One flight under the integrator ``spec``: logged positions, cost."""
    _, scheme, accuracy, error_control, fraction = spec
    closed = build_closed_loop(
        scenario.vehicle, scenario.load, scenario.environment,
        build_controller(controller, scenario), build_reference(scenario),
        gust=scenario.gust, initial_state=scenario.initial_state(),
        constraints=scenario.constraints, low_level=scenario.low_level)
    step = closed.max_step * (fraction or 1.0)
    config = SimulatorConfig(integration_scheme=scheme, max_step_size=step,
                             accuracy=accuracy or 1e-3, use_error_control=error_control)
    calls = [0]
    original = QuadrotorPlant.DoCalcTimeDerivatives

    def counted(self, context, derivatives):
        calls[0] += 1
        original(self, context, derivatives)

    QuadrotorPlant.DoCalcTimeDerivatives = counted
    try:
        start = time.perf_counter()
        result = closed.simulate(duration or scenario.duration, config=config,
                                 stop_on_model_error=True)
        wall = time.perf_counter() - start
    finally:
        QuadrotorPlant.DoCalcTimeDerivatives = original
    simulated = result.time[-1]
    return {"time": result.time, "quad": result["quad_state"][:, PlantState.POSITION],
            "load": result["load_position"], "derivatives_per_s": calls[0] / simulated,
            "wall_s": wall, "step_s": step, "stopped": result.stopped is not None}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    singles = [name for name, path in bundled_scenarios().items()
               if not isinstance(load_scenario(path), TeamScenario)]  # teams: team_speed.py
    parser.add_argument("--scenarios", nargs="+", default=singles)
    parser.add_argument("--controllers", nargs="+", default=["lqr", "nmpc"],
                        choices=["lqr", "nmpc"])
    parser.add_argument("--duration", type=float, default=None)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--short", action="store_true",
                        help="only the candidates that decide the choice (SHORT)")
    args = parser.parse_args(argv)
    candidates = SHORT if args.short else CANDIDATES
    rows = []
    for name in args.scenarios:
        scenario = load_scenario(bundled_scenarios()[name])
        for controller in args.controllers:
            ref = flight(scenario, controller, args.duration, REFERENCE)
            for spec in candidates:
                got = flight(scenario, controller, args.duration, spec)
                k = min(len(got["time"]), len(ref["time"]))
                quad_mm = 1e3 * np.max(np.linalg.norm(got["quad"][:k] - ref["quad"][:k], axis=1))
                load_mm = 1e3 * np.max(np.linalg.norm(got["load"][:k] - ref["load"][:k], axis=1))
                row = {"flight": f"{name}/{controller}", "integrator": spec[0],
                       "quad_mm": quad_mm, "load_mm": load_mm,
                       "derivatives_per_s": got["derivatives_per_s"],
                       "wall_ratio_to_reference": got["wall_s"] / ref["wall_s"],
                       "reference_derivatives_per_s": ref["derivatives_per_s"],
                       "step_s": got["step_s"], "same_length": len(got["time"]) == len(ref["time"])}
                rows.append(row)
                print(f"{row['flight']:<26} {spec[0]:<28} quad {quad_mm:8.3f} mm  load "
                      f"{load_mm:8.3f} mm  {row['derivatives_per_s']:6.0f} derivs/s  "
                      f"(reference {ref['derivatives_per_s']:.0f})", flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
