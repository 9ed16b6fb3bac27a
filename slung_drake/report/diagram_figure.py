"""The closed-loop diagram as a figure: Graphviz ``dot`` renders Drake's graph to SVG.

``python -m slung_drake.report.diagram_figure`` redraws ``docs/diagram.svg``
(:func:`regenerate_docs_svg`).
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

from slung_drake.control.reference import ConstantReference
from slung_drake.params import CostWeights, EnvironmentParams, LoadParams, VehicleParams
from slung_drake.physics.dynamics import PredictionModel
from slung_drake.simulation.closed_loop import ClosedLoop
from slung_drake.simulation.wiring import LOG_PREFIX, build_closed_loop
from slung_drake.systems.lqr import LqrController, design_lqr
from slung_drake.systems.wind_gust import GustParams

__all__ = ["write_diagram_svg", "regenerate_docs_svg"]


def write_diagram_svg(closed_loop: ClosedLoop, path: str | Path, max_depth: int = 1,
                      show_loggers: bool = False) -> Path:
    """Render the diagram with Graphviz ``dot`` to an SVG file; returns the path.

    Loggers are hidden by default (``show_loggers``) so the figure shows the block layout.
    Raises ``RuntimeError`` if ``dot`` is not installed (``apt-get install graphviz``).
    """
    dot = shutil.which("dot")
    if dot is None:
        raise RuntimeError("Graphviz 'dot' not found on PATH; install graphviz to render")
    graph = closed_loop.diagram.GetGraphvizString(max_depth=max_depth)
    if not show_loggers:
        graph = _without_loggers(graph)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    subprocess.run([dot, "-Tsvg", "-o", str(path)], input=graph.encode(), check=True)
    return path


def _without_loggers(graph: str) -> str:
    """Drop the logger nodes (``sID [...>];`` blocks named ``log_*``) and their edges."""
    node = re.compile(r"^s(\d+) \[.*?^>\];\n", flags=re.DOTALL | re.MULTILINE)
    ids = [m.group(1) for m in node.finditer(graph) if f"name={LOG_PREFIX}" in m.group(0)]
    if not ids:
        return graph
    graph = node.sub(lambda m: "" if m.group(1) in ids else m.group(0), graph)
    return re.sub(rf"^.*\bs(?:{'|'.join(ids)}):.*\n", "", graph, flags=re.MULTILINE)


def regenerate_docs_svg() -> Path:
    """Build the paper's LQR closed loop and render ``docs/diagram.svg``."""
    vehicle, load, env = VehicleParams(), LoadParams(), EnvironmentParams()
    hover = PredictionModel.from_params(vehicle, load, env).hover_state((0.0, 0.0, -2.0))
    closed_loop = build_closed_loop(
        vehicle, load, env, LqrController(design_lqr(vehicle, load, env, CostWeights())),
        ConstantReference(hover), gust=GustParams())
    return write_diagram_svg(closed_loop, Path(__file__).resolve().parents[2] / "docs"
                             / "diagram.svg")


if __name__ == "__main__":
    print(regenerate_docs_svg())
