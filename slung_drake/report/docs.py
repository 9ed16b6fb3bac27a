"""Regenerate the repository's generated documents: ``make docs`` runs this module.

``python -m slung_drake.report.docs notebooks [NOTEBOOK ...]``
    Executes each notebook top to bottom in a fresh IPython kernel and saves it in place, with
    its outputs (tables, figures), so that someone browsing the repository sees them. Default:
    every ``notebooks/*.ipynb``, full durations (``SLUNG_DRAKE_NOTEBOOK_DURATION`` unset, the
    variable the test suite sets to run them quickly). Needs the ``docs`` extra
    (``pip install -e ".[docs]"``: nbclient, nbformat, ipykernel).
``python -m slung_drake.report.docs pictures``
    Flies scenarios 1 and 3 with their files' controllers, as ``slung-drake run`` does, and
    copies the runner's figures to the README's pictures: :data:`README_PICTURES`; plans the
    bundled courses, as ``slung-drake plan`` does, and draws their ``plan.png`` to
    :data:`PLAN_PICTURES` (nothing flown: a few seconds).

The other generated files have their own entry points, which ``make docs`` also runs:
``python -m slung_drake.report.loop_analysis docs/attitude_loop.md`` and
``python -m slung_drake.report.diagram_figure`` (``docs/diagram.svg``, needs Graphviz ``dot``).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = ROOT / "notebooks"
#: README picture -> (bundled scenario, the runner's figure of it).
README_PICTURES: dict[str, tuple[str, str]] = {
    "docs/scenario1_load_displacement.png": ("load_displacement", "time_histories.png"),
    "docs/scenario3_waypoint_circuit.png": ("waypoint_square", "waypoint_circuit.png"),
}
#: README picture -> the bundled course whose plan (``slung-drake plan``'s plan.png) it is.
PLAN_PICTURES: dict[str, str] = {
    "docs/plan_forest.png": "forest",
    "docs/plan_window.png": "window",
    "docs/plan_warehouse.png": "warehouse",
}
#: Longest a notebook cell may run [s] (scenario 4 at full length takes about two minutes).
CELL_TIMEOUT = 1800

__all__ = ["PLAN_PICTURES", "README_PICTURES", "execute_notebook", "draw_plan_pictures",
           "draw_readme_pictures", "main"]


def execute_notebook(path: Path) -> None:
    """Run ``path`` in a fresh kernel and save it in place with its outputs.

    The kernel works in a temporary folder, so files a notebook writes (its plots) do not
    land in the repository. A cell that raises stops the run with
    ``nbclient.exceptions.CellExecutionError`` and the file is left as it was. Runs at full
    length: the short test duration is removed from the kernel's environment.
    """
    import nbformat
    from nbclient import NotebookClient

    with warnings.catch_warnings():  # a cell without an id: normalize() below gives it one
        warnings.simplefilter("ignore", nbformat.validator.MissingIDFieldWarning)
        notebook = nbformat.read(path, as_version=4)
    notebook = nbformat.from_dict(nbformat.validator.normalize(notebook)[1])
    environment = {k: v for k, v in os.environ.items() if k != "SLUNG_DRAKE_NOTEBOOK_DURATION"}
    with tempfile.TemporaryDirectory() as scratch:
        client = NotebookClient(notebook, timeout=CELL_TIMEOUT, kernel_name="python3",
                                record_timing=False,  # no timestamps: reruns change outputs only
                                resources={"metadata": {"path": scratch}})
        client.execute(env=environment)  # passed on to the kernel's process
    nbformat.write(notebook, path)


def draw_readme_pictures(root: Path = ROOT) -> list[Path]:
    """Fly each scenario of :data:`README_PICTURES` and copy its figure into ``root``."""
    from slung_drake.report.outputs import write_plots
    from slung_drake.scenario import load_scenario, resolve_scenario
    from slung_drake.simulation.flight import fly

    written = []
    with tempfile.TemporaryDirectory() as scratch:
        for target, (name, figure) in README_PICTURES.items():
            scenario = load_scenario(resolve_scenario(name))
            runs = {controller: fly(scenario, controller) for controller in scenario.controllers}
            out = Path(scratch) / name
            out.mkdir()
            write_plots(scenario, runs, out)
            written.append(Path(shutil.copyfile(out / figure, root / target)))
    return written


def draw_plan_pictures(root: Path = ROOT) -> list[Path]:
    """Plan each course of :data:`PLAN_PICTURES` and draw its plan into ``root``."""
    from slung_drake.report.plan_plot import plot_plan
    from slung_drake.scenario import load_scenario, resolve_scenario
    from slung_drake.simulation.flight import plan_scenario

    written = []
    for target, name in PLAN_PICTURES.items():
        plot_plan(plan_scenario(load_scenario(resolve_scenario(name))), root / target)
        written.append(root / target)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m slung_drake.report.docs",
                                     description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    notebooks = commands.add_parser("notebooks", help="execute the notebooks in place")
    notebooks.add_argument("paths", nargs="*", type=Path,
                           help="notebooks to execute (default: notebooks/*.ipynb)")
    commands.add_parser("pictures", help="redraw the README's scenario and plan pictures")
    args = parser.parse_args(argv)
    if args.command == "notebooks":
        for path in args.paths or sorted(NOTEBOOKS.glob("*.ipynb")):
            print(f"executing {path}", file=sys.stderr, flush=True)
            execute_notebook(path)
    else:
        for path in [*draw_readme_pictures(), *draw_plan_pictures()]:
            print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
