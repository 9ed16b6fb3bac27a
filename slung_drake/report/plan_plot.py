"""The plan's drawing (``slung-drake plan``): the obstacles, the corridor's boxes and the load's
path from above (x, y) and from the side (x, altitude -z) [m]."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

from slung_drake.control.planning.planner import SAMPLE_STEP, Plan
from slung_drake.control.planning.regions import obstacle_box

__all__ = ["plot_plan"]


def plot_plan(plan: Plan, path: Path) -> Figure:
    """Draw ``plan`` to ``path`` (PNG): obstacles grey, inflated obstacles dashed, the
    corridor's boxes blue, the path red. From above, an obstacle wholly over the vehicle
    (a roof) is outlined only, so that it does not hide what is under it."""
    figure = Figure(figsize=(12, 5))
    top, side = figure.subplots(1, 2)
    points = plan.trajectory.positions(np.arange(0.0, plan.duration + SAMPLE_STEP, SAMPLE_STEP))
    overhead = points[:, 2].min() - plan.footprint.cable_height  # the quad's highest z [m]
    for axes, (i, j), sign in ((top, (0, 1), 1.0), (side, (0, 2), -1.0)):
        for lo, hi in plan.corridor:
            a, b = sorted((lo[j] * sign, hi[j] * sign))
            axes.add_patch(Rectangle((lo[i], a), hi[i] - lo[i], b - a, fill=False,
                                     edgecolor="tab:blue", alpha=0.3))
        for lo, hi in plan.inflated:
            a, b = sorted((lo[j] * sign, hi[j] * sign))
            axes.add_patch(Rectangle((lo[i], a), hi[i] - lo[i], b - a, fill=False,
                                     linestyle="--", edgecolor="grey"))
        for obstacle in plan.obstacles:
            lo, hi = obstacle_box(obstacle)
            if obstacle.kind == "cylinder" and j == 1:
                axes.add_patch(Circle(tuple(obstacle.center[:2]), obstacle.radius,
                                      color="grey", alpha=0.7))
                continue
            a, b = sorted((lo[j] * sign, hi[j] * sign))
            if j == 1 and hi[2] < overhead:  # over the vehicle throughout: outline it
                axes.add_patch(Rectangle((lo[i], a), hi[i] - lo[i], b - a, fill=False,
                                         edgecolor="grey", hatch="//", alpha=0.4))
                continue
            axes.add_patch(Rectangle((lo[i], a), hi[i] - lo[i], b - a, color="grey",
                                     alpha=0.7))
        axes.plot(points[:, i], sign * points[:, j], color="tab:red", label="load")
        axes.set_xlabel("x [m]")
        axes.set_ylabel("y [m]" if j == 1 else "altitude -z [m]")
        axes.set_aspect("equal")
        axes.autoscale_view()
    top.set_title(f"plan {plan.duration:.2f} s, planned in {plan.plan_s:.2f} s")
    side.axhline(0.0, color="black", linewidth=0.8)
    figure.savefig(path, dpi=100)
    return figure
