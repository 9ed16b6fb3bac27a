"""The ``slung-drake`` command line.

    slung-drake list
    slung-drake controllers
    slung-drake run SCENARIO [--controller NAME ...] [--solver rti|sqp|ipopt|snopt]
                             [--duration S] [--mixer priority|airmode|clip] [--out DIR]
                             [--meshcat] [--no-plots] [--no-replay]
    slung-drake compare [--duration S] [--solver rti|sqp|ipopt|snopt] [--out DIR] [--teams]
                        [--publish]
    slung-drake plan SCENARIO [--out DIR]
    slung-drake lqr-demo [--r0 M] [--duration S] [--out DIR]
    slung-drake sweep SWEEP [--workers N] [--scheduler ADDRESS] [--out DIR] [--resume]
                            [--duration S]

``--controller`` takes registered names (``slung-drake controllers``; built-in or a plug-in's,
:mod:`slung_drake.controllers`), several at once or repeated; ``both`` (the default) is the
scenario's own list.

Every input problem — a scenario file that is missing, unreadable, not UTF-8 or malformed, a
numeric option out of range, an unknown controller or one that lacks an input the scenario
needs, a controller plug-in that cannot be registered, an output folder that cannot be
written — is ONE line on stderr,
``slung-drake: error: <file or option>: <problem>; allowed: ...``, with exit code 2, found before
anything is simulated or written. Numeric options obey the scenario files' rules in the same
words: ``--duration`` is the ``duration`` key's range, ``--r0`` the ``initial.load_offset`` rule
for the default cable.

Outputs go to ``--out`` (an existing folder is reused, its outputs overwritten — except by
``sweep``, which refuses a folder holding a sweep's ``results.csv`` or ``sweep.json`` unless
``--resume`` continues that very sweep) or to a new folder ``runs/<name>-<YYYYmmdd-HHMMSS>``,
created atomically (``-2``, ``-3``, ... appended when a
run started in the same second took the name). It stays under ``runs/``: the name is a
scenario's label or file stem (never a path; see :mod:`slung_drake.scenario`) or the command.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

from slung_drake.controllers import RegistryError
from slung_drake.params import (
    MIXER_MODES,
    SOLVERS,
    ControlConstraints,
    EstimatorParams,
    LoadParams,
    Range,
)
from slung_drake.params.estimation import FEEDBACKS
from slung_drake.scenario import DURATION, ScenarioError, load_offset_limit, number_problem

__all__ = ["main", "build_parser", "scenario_script_main", "OptionError", "number_argument",
           "integer_argument"]

#: Where default output folders are made.
RUNS = Path("runs")
#: lqr-demo's initial load offset r0 [m]: the ``initial.load_offset`` rule for the default
#: cable with s = 0, i.e. |r0| < swing_ratio_max * l.
_R0_LIMIT = load_offset_limit(LoadParams().cable_length, 0.0,
                              ControlConstraints().swing_ratio_max)
R0_RANGE = Range(-_R0_LIMIT, _R0_LIMIT, lo_open=True, hi_open=True)
_WRITABLE = "allowed: a folder you can write to, existing or new"


class OptionError(ValueError):
    """A command-line option cannot be used; one line: the option, the problem, what is allowed."""

    def __init__(self, option: str, problem: str) -> None:
        super().__init__(f"argument {option}: {problem}")


class _Parser(argparse.ArgumentParser):
    """argparse whose errors are one line (no usage block), exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"slung-drake: error: {message}\n")


def number_argument(allowed: Range) -> Callable[[str], float]:
    """An argparse type: a number in ``allowed``, refused in the scenario files' words."""

    def parse(text: str) -> float:
        try:
            value: Any = float(text)
        except ValueError:
            value = text
        problem = number_problem(value, allowed)
        if problem is not None:
            raise argparse.ArgumentTypeError(problem)
        return value

    return parse


def _out_folder_problem(path: Path) -> str | None:
    """Why ``path`` cannot be an output folder, or None; creates nothing to find out.

    It must be a folder, or not exist yet; the nearest folder that exists must be writable.
    """
    try:
        absolute = path.absolute()
        existing = next(p for p in (absolute, *absolute.parents) if p.exists())  # "/" exists
    except OSError as error:  # e.g. a parent folder that cannot be searched
        return f"{path} cannot be checked ({error.strerror}); {_WRITABLE}"
    if existing == absolute and not existing.is_dir():
        return f"{path} is not a folder; {_WRITABLE}"
    if not existing.is_dir():
        return f"{existing} is not a folder, so {path} cannot be made in it; {_WRITABLE}"
    if not os.access(existing, os.W_OK | os.X_OK):
        return f"{existing} is not writable; {_WRITABLE}"
    return None


def _out_folder(text: str) -> Path:
    """An argparse type: a usable output folder (checked here, created after all checks)."""
    problem = _out_folder_problem(Path(text)) if text else f"empty; {_WRITABLE}"
    if problem is not None:
        raise argparse.ArgumentTypeError(problem)
    return Path(text)


def _stamp() -> str:
    """The local time to the second, as in a default folder's name: ``YYYYmmdd-HHMMSS``."""
    return datetime.datetime.now().strftime("%Y%m%d-%H%M%S")


def _new_run_folder(label: str) -> Path:
    """A new folder ``runs/<label>-<time>`` (``-2``, ``-3``, ... if taken), made atomically."""
    problem = _out_folder_problem(RUNS)
    if problem is not None:
        raise OptionError("--out", f"not given, and the default folder {RUNS}/ fails: {problem}")
    stamp = _stamp()
    RUNS.mkdir(parents=True, exist_ok=True)
    count = 1
    while True:
        folder = RUNS / (f"{label}-{stamp}" if count == 1 else f"{label}-{stamp}-{count}")
        try:
            folder.mkdir()  # atomic: fails if another run made it first
            return folder
        except FileExistsError:
            count += 1


def _make_out_folder(out: Path | None, label: str) -> Path:
    """The output folder, made once every input is checked and before anything is simulated."""
    try:
        if out is None:
            return _new_run_folder(label)
        out.mkdir(parents=True, exist_ok=True)
        return out
    except OSError as error:
        raise OptionError("--out", f"{error.filename} cannot be made ({error.strerror}); "
                          f"{_WRITABLE}") from None


def _list(args: argparse.Namespace) -> int:
    from slung_drake.scenario import bundled_scenarios, load_scenario

    for name, path in bundled_scenarios().items():
        scenario = load_scenario(path)
        print(f"{name:<18} {scenario.duration:5.1f} s  {scenario.description}")
    return 0


def _controllers(args: argparse.Namespace) -> int:
    from slung_drake.controllers import registry

    for name, found in registry().items():
        print(f"{name:<12} {found.origin:<24} {found.description}")
    return 0


def _chosen_controllers(requested: list[str], scenario: Any) -> tuple[str, ...]:
    """The ``--controller`` names in order, ``both`` replaced by the scenario's own list,
    each checked against the registry and the scenario (one-line :class:`OptionError`)."""
    from slung_drake import controllers

    chosen: list[str] = []
    for name in requested:
        for one in scenario.controllers if name in controllers.ALIASES else (name,):
            if controllers.unknown_problem(one) is not None:
                raise OptionError("--controller", f"{one!r} is not a registered controller; "
                                  f"allowed: {', '.join(controllers.names())} (`slung-drake "
                                  "controllers`), or 'both' (the scenario's own list)")
            problem = controllers.unsupported_problem(one, scenario)
            if problem is not None:
                raise OptionError("--controller", problem)
            if one not in chosen:
                chosen.append(one)
    return tuple(chosen)


def _check_solver_taken(solver: str | None, chosen: tuple[str, ...]) -> None:
    """``--solver`` given for controllers none of which takes one: a one-line OptionError
    (it would be silently ignored)."""
    from slung_drake import controllers

    if solver is None or any("solver" in controllers.entry(c).options for c in chosen):
        return
    takers = [name for name, e in controllers.registry().items() if "solver" in e.options]
    raise OptionError("--solver", f"none of the controllers flown ({', '.join(chosen)}) takes "
                      f"a solver; allowed: with a controller that does ({', '.join(takers)})")


def _run(args: argparse.Namespace) -> int:
    from slung_drake.params.scenario import TeamScenario
    from slung_drake.report.outputs import run_scenario
    from slung_drake.scenario import load_scenario, resolve_scenario

    scenario = load_scenario(resolve_scenario(args.scenario))
    if args.mixer is not None:
        scenario = dataclasses.replace(
            scenario, low_level=dataclasses.replace(scenario.low_level, mixer=args.mixer))
    if args.feedback is not None:
        if isinstance(scenario, TeamScenario):
            raise OptionError("--feedback", f"{scenario.name} is a team, which flies on the "
                              "true state; allowed: --feedback with a single-vehicle scenario")
        estimator = scenario.estimator or EstimatorParams()
        scenario = dataclasses.replace(
            scenario, estimator=dataclasses.replace(estimator, feedback=args.feedback))
    controllers = _chosen_controllers(args.controller or ["both"], scenario)
    _check_solver_taken(args.solver, controllers)
    if scenario.plan is not None:  # planned now (cached for the flights): a course with no
        from slung_drake.simulation.flight import plan_scenario  # plan writes nothing

        plan_scenario(scenario)
    out = _make_out_folder(args.out, scenario.name)
    meshcat = None
    if args.meshcat:
        from slung_drake.view.scene import start_meshcat
        meshcat = start_meshcat()
        print(f"Meshcat: {meshcat.web_url()}")
    run_scenario(scenario, controllers, args.solver, args.duration, out, meshcat=meshcat,
                 plots=not args.no_plots, replay=not args.no_replay)
    if meshcat is not None and sys.stdin.isatty():
        input(f"Meshcat still serving {meshcat.web_url()}; press Enter to exit. ")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from slung_drake.report.compare import README_MARKERS, TEAM_MARKERS, compare, publish_tables

    markers = [TEAM_MARKERS] if args.teams else [README_MARKERS, TEAM_MARKERS]
    if args.publish:  # checked before flying: both files, their markers
        for path in _PUBLISHED:
            if not path.is_file():
                raise OptionError("--publish", f"{path} not found; allowed: run it from the "
                                  "repository's top folder")
            text = path.read_text(encoding="utf-8")
            for pair in markers:
                if not all(marker in text for marker in pair):
                    raise OptionError("--publish", f"{path} lacks the table markers; allowed: "
                                      f"a file holding {pair[0]!r} and {pair[1]!r}")
    out = _make_out_folder(args.out, "compare")
    tables = compare(out, duration=args.duration, solver=args.solver, paper=not args.teams)
    if args.publish:
        publish_tables(tables, *_PUBLISHED)
        print(f"{'team table' if args.teams else 'tables'} written to {_PUBLISHED[0]} and "
              f"{_PUBLISHED[1]}")
    return 0


#: Where ``compare --publish`` writes the table (relative to the repository's top folder).
_PUBLISHED = (Path("docs") / "compare.md", Path("README.md"))


def _lqr_demo(args: argparse.Namespace) -> int:
    from slung_drake.report.lqr_demo import run_lqr_demo

    run_lqr_demo(_make_out_folder(args.out, "lqr-demo"), r0=args.r0, duration=args.duration)
    return 0


#: ``sweep --workers``: LocalCluster workers (each flies in its own flight process).
WORKERS = Range(1, 1024)


def integer_argument(allowed: Range) -> Callable[[str], int]:
    """An argparse type: a whole number in ``allowed``."""

    def parse(text: str) -> int:
        if not text.isdigit() or not allowed.contains(int(text)):
            raise argparse.ArgumentTypeError(f"{text!r} is not allowed; allowed: an integer "
                                             f"in {allowed}")
        return int(text)
    return parse


def _sweep(args: argparse.Namespace) -> int:
    from slung_drake.sweep.report import write_report
    from slung_drake.sweep.run import (
        SchedulerUnreachable,
        check_out_folder,
        run_sweep,
        sweep_client,
    )
    from slung_drake.sweep.spec import load_sweep, resolve_sweep

    if args.resume and args.out is None:
        raise OptionError("--resume", "needs --out; allowed: --resume with --out DIR, the "
                          "folder of the sweep to resume")
    if args.workers is not None and args.scheduler is not None:
        raise OptionError("--workers", "not with --scheduler (an existing cluster has its own "
                          "workers); allowed: one of --workers, --scheduler")
    sweep = load_sweep(resolve_sweep(args.sweep), duration=args.duration)
    check_out_folder(sweep, args.out, args.resume)  # refusals before anything is created
    with contextlib.ExitStack() as stack:
        client = None
        if args.scheduler is not None:
            try:
                client = stack.enter_context(sweep_client(None, args.scheduler))
            except SchedulerUnreachable as error:
                raise OptionError("--scheduler", str(error)) from None
        out = _make_out_folder(args.out, sweep.name)
        rows = run_sweep(sweep, out, args.workers, args.scheduler, args.resume, client=client)
    table = write_report(sweep, rows, out)
    print(f"\n{sweep.name}: {sweep.description}\n{table}\noutputs written to {out}")
    return 0


def _plan(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from slung_drake.control.planning.planner import SAMPLE_STEP
    from slung_drake.report.plan_plot import plot_plan
    from slung_drake.scenario import load_scenario, resolve_scenario
    from slung_drake.simulation.flight import plan_scenario

    scenario = load_scenario(resolve_scenario(args.scenario))
    if scenario.plan is None:
        raise OptionError(args.scenario, "has no [plan]; allowed: a scenario with "
                          "[reference] kind = 'plan'")
    plan = plan_scenario(scenario)
    out = _make_out_folder(args.out, scenario.name)
    checks = plan.checks
    print(f"{scenario.name}: plan {plan.duration:.2f} s (from t = {plan.params.start_time:g} s),"
          f" planned in {plan.plan_s:.2f} s; lower bound {plan.minimum_time():.2f} s, "
          f"fastest keeping the load's bounds {plan.bounds_duration:.2f} s, GCS route "
          f"{plan.gcs_duration:.2f} s")
    print(f"regions: {len(plan.regions)} free boxes, {len(plan.corridor)} in the corridor, "
          f"{len(plan.piece_boxes)} pieces; re-solves {plan.resolves}")
    print(f"checked on samples every {SAMPLE_STEP:g} s: "
          + ", ".join(f"{k} {v:.3f}" for k, v in checks.items()))
    times = np.arange(0.0, plan.duration + SAMPLE_STEP, SAMPLE_STEP)
    record = {"duration": plan.duration, "plan_s": plan.plan_s, "start_time":
              plan.params.start_time, "gcs_duration": plan.gcs_duration,
              "bounds_duration": plan.bounds_duration, "minimum_time": plan.minimum_time(),
              "resolves": plan.resolves, "checks": checks,
              "pieces": [{"duration": float(h), "control_points": p.tolist(),
                          "box": [lo.tolist(), hi.tolist()]}
                         for h, p, (lo, hi) in zip(plan.trajectory.durations,
                                                   plan.trajectory.points, plan.piece_boxes)],
              "regions": [[lo.tolist(), hi.tolist()] for lo, hi in plan.regions],
              "path": {"t": times.tolist(),
                       "position": plan.trajectory.positions(times).tolist()}}
    (out / "plan.json").write_text(json.dumps(record, indent=1))
    plot_plan(plan, out / "plan.png")
    print(f"wrote {out / 'plan.json'} and {out / 'plan.png'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="slung-drake",
        description="Quadrotor with a slung load on Drake: the paper's scenarios, NMPC, LQR, "
                    "geometric control or your own controller.")
    commands = parser.add_subparsers(dest="command", required=True)

    commands.add_parser("list", help="the bundled scenarios").set_defaults(func=_list)
    commands.add_parser("controllers", help="the registered controllers: name, origin, "
                                            "description").set_defaults(func=_controllers)

    run = commands.add_parser("run", help="fly a scenario: table, metrics.json, CSV, plots, "
                                          "replay.html")
    run.add_argument("scenario", help="a bundled scenario name (see `list`) or a TOML file")
    run.add_argument("--controller", action="extend", nargs="+", default=None, metavar="NAME",
                     help="registered controllers to fly (`slung-drake controllers`), several "
                          "allowed; 'both' (default): the scenario's own list")
    run.add_argument("--solver", choices=SOLVERS, default=None,
                     help="NMPC solver (default: the scenario file's)")
    run.add_argument("--duration", type=number_argument(DURATION), default=None,
                     help=f"simulated time [s] in {DURATION} (default: the scenario file's)")
    run.add_argument("--mixer", choices=MIXER_MODES, default=None,
                     help="mixer desaturation (default: the scenario file's; 'clip' is the "
                          "paper's per-rotor clipping)")
    run.add_argument("--feedback", choices=FEEDBACKS, default=None,
                     help="what the controllers see: the true state or the estimator's "
                          "estimate from noisy sensors (default: the scenario file's)")
    run.add_argument("--out", type=_out_folder, default=None,
                     help="output folder (default: a new runs/<name>-<time>)")
    run.add_argument("--meshcat", action="store_true",
                     help="show each flight live in Meshcat (open the printed URL)")
    run.add_argument("--no-plots", action="store_true", help="write no PNG plots (batch use)")
    run.add_argument("--no-replay", action="store_true", help="write no replay.html")
    run.set_defaults(func=_run)

    plan = commands.add_parser("plan", help="plan a scenario's course (docs/planning.md): "
                                            "plan.json and plan.png, nothing flown")
    plan.add_argument("scenario", help="a bundled scenario name (see `list`) or a TOML file")
    plan.add_argument("--out", type=_out_folder, default=None,
                      help="output folder (default: a new runs/<name>-<time>)")
    plan.set_defaults(func=_plan)

    compare = commands.add_parser("compare", help="all four scenarios, their controllers, "
                                                  "next to the paper's figures; the team "
                                                  "table")
    compare.add_argument("--duration", type=number_argument(DURATION), default=None,
                         help=f"fly every scenario for this many seconds, in {DURATION}")
    compare.add_argument("--solver", choices=SOLVERS, default=None, help="NMPC solver")
    compare.add_argument("--out", type=_out_folder, default=None,
                         help="output folder (default: a new runs/compare-<time>)")
    compare.add_argument("--teams", action="store_true",
                         help="only the team table: every bundled team file, every team "
                              "controller")
    compare.add_argument("--publish", action="store_true",
                         help="also write the table(s) to docs/compare.md and the README "
                              "between their markers (run from the repository's top folder)")
    compare.set_defaults(func=_compare)

    demo = commands.add_parser("lqr-demo", help="LQR damping a displaced load on the "
                                                "prediction plant; table + PNG")
    demo.add_argument("--r0", type=number_argument(R0_RANGE), default=0.3,
                      help=f"initial load offset r [m] in {R0_RANGE} (inside the cable's reach)")
    demo.add_argument("--duration", type=number_argument(DURATION), default=10.0,
                      help=f"simulated time [s] in {DURATION}")
    demo.add_argument("--out", type=_out_folder, default=None,
                      help="output folder (default: a new runs/lqr-demo-<time>)")
    demo.set_defaults(func=_lqr_demo)

    sweep = commands.add_parser("sweep", help="a grid / Monte-Carlo sweep of flights on a Dask "
                                              "cluster: results.csv, figures, summary.md")
    sweep.add_argument("sweep", help="a bundled sweep name (sweeps/) or a sweep TOML file")
    sweep.add_argument("--workers", type=integer_argument(WORKERS), default=None,
                       help="local workers, each flying in its own process (default: one per core)")
    sweep.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="an existing Dask scheduler, e.g. tcp://host:8786 (default: a "
                            "LocalCluster)")
    sweep.add_argument("--out", type=_out_folder, default=None,
                       help="output folder (default: a new runs/<name>-<time>); one that "
                            "already holds a sweep's results is refused without --resume")
    sweep.add_argument("--resume", action="store_true",
                       help="continue the sweep in --out: fly only the flights not yet in its "
                            "results.csv, which must be this sweep's (its flights, identity "
                            "columns, sweep.json name and keys), else refused")
    sweep.add_argument("--duration", type=number_argument(DURATION), default=None,
                       help=f"fly every variant for this many seconds, in {DURATION}")
    sweep.set_defaults(func=_sweep)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from slung_drake.control.planning.planner import PlanningError

    try:
        return args.func(args)
    except (ScenarioError, OptionError, RegistryError, PlanningError) as error:
        print(f"slung-drake: error: {error}", file=sys.stderr)
        return 2


def scenario_script_main(scenario_file: Path, argv: list[str] | None = None) -> int:
    """Entry point of ``scenarios/<name>.py``: ``slung-drake run <that file> [options]``."""
    return main(["run", str(scenario_file), *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
