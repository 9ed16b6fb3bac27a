"""Team prediction kernels' speed: one team NMPC step's model work, against the plain-Python
model with AutoDiffXd, measured in the same process.

For N = 2, 3, 4, 6, 9 vehicles (rigid and point payload, the test's unequal team of
tests/test_team_kernels.py) and M = 20 intervals of 0.1 s (one RK4 step each) from
perturbed hover states:

* ``sens``: :meth:`TeamKernels.integrate_with_sensitivities` (end states, A, B),
* ``tens``: :meth:`TeamKernels.tensions_with_jacobians` at the 20 nodes,
* ``step``: the two together, against the targets (rigid: N = 3 <= 1 ms, 6 <= 4 ms,
  9 <= 10 ms),
* ``baseline``: the same end states and A, B by AutoDiffXd through
  ``TeamPredictionModel.derivatives`` in a plain-Python RK4 (fewer repetitions), and the
  ratio ``baseline / sens``.

Times are the best over ``--rounds`` of the mean of ``--repeats`` calls [ms per batch], on one
thread (``OPENBLAS_NUM_THREADS=1``; the kernels themselves are single-threaded).

Usage: python benchmarks/team_kernels_speed.py [--rounds 5] [--repeats 50]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.autodiffutils import InitializeAutoDiff

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from slung_drake.physics.team_kernels import TeamKernels  # noqa: E402
from slung_drake.physics.team_model import TeamPredictionModel  # noqa: E402

TEAM_SIZES = (2, 3, 4, 6, 9)
INTERVALS, STEP = 20, 0.1
#: The brief's budgets for one batch of the rigid payload [ms].
TARGETS_MS = {3: 1.0, 6: 4.0, 9: 10.0}


def team(n: int, rigid: bool) -> TeamPredictionModel:
    """n vehicles of 3.5, 3.9, ... kg on cables of 1.0, 1.15, ... m; a rigid 3 kg payload's
    attachments on a ring of 0.3 m, 0.1 m above its centre of mass."""
    ring = tuple((0.3 * math.cos(2 * math.pi * i / n), 0.3 * math.sin(2 * math.pi * i / n), -0.1)
                 for i in range(n))
    return TeamPredictionModel(tuple(3.5 + 0.4 * i for i in range(n)), 3.0, (0.08, 0.1, 0.15),
                               ring if rigid else ((0.0, 0.0, 0.0),) * n,
                               tuple(1.0 + 0.15 * i for i in range(n)), 9.81, rigid)


def batch(model: TeamPredictionModel) -> tuple[np.ndarray, np.ndarray]:
    """20 states and inputs around the 30 deg hover (as an NMPC's plan would be)."""
    x, u, _ = model.hover((0.0, 0.0, -3.0), math.radians(30.0))
    rng = np.random.default_rng(0)
    return (x + 0.05 * rng.normal(size=(INTERVALS, x.size)),
            u + 0.3 * rng.normal(size=(INTERVALS, u.size)))


def best_ms(call: Callable[[], object], rounds: int, repeats: int) -> float:
    """Best over ``rounds`` of the mean wall time of ``repeats`` calls [ms]."""
    best = math.inf
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(repeats):
            call()
        best = min(best, (time.perf_counter() - start) / repeats)
    return 1e3 * best


def autodiff_batch(model: TeamPredictionModel, X: np.ndarray, U: np.ndarray) -> None:
    """End states and A, B of every interval by AutoDiffXd through the plain-Python model."""
    for x, u in zip(X, U):
        z = InitializeAutoDiff(np.concatenate([x, u]))[:, 0]
        y, v = z[:x.size], z[x.size:]
        k1 = model.derivatives(y, v)
        k2 = model.derivatives(y + 0.5 * STEP * k1, v)
        k3 = model.derivatives(y + 0.5 * STEP * k2, v)
        k4 = model.derivatives(y + STEP * k3, v)
        end = y + (STEP / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        np.vstack([e.derivatives() for e in end])


def measure(n: int, rigid: bool, rounds: int, repeats: int) -> str:
    """One table row: the kernels' and the baseline's times [ms] for one team."""
    model = team(n, rigid)
    kernels = TeamKernels(model)
    X, U = batch(model)
    sens = best_ms(lambda: kernels.integrate_with_sensitivities(X, U, STEP, 1), rounds, repeats)
    tens = best_ms(lambda: kernels.tensions_with_jacobians(X, U), rounds, repeats)
    baseline = best_ms(lambda: autodiff_batch(model, X, U), 1, 1)
    target = TARGETS_MS.get(n) if rigid else None
    verdict = "" if target is None else f"{target:4.1f} {'ok' if sens + tens <= target else 'MISS'}"
    return (f"{n:>3} {'rigid' if rigid else 'point':>7} {model.layout.size:>4} {sens:8.3f} "
            f"{tens:8.3f} {sens + tens:8.3f} {verdict:>9} {baseline:10.1f} "
            f"{baseline / sens:8.0f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args()
    print(f"M = {INTERVALS} intervals of {STEP} s, one RK4 step each; ms per batch")
    print(f"{'N':>3} {'payload':>7} {'n':>4} {'sens':>8} {'tens':>8} {'step':>8} "
          f"{'target':>9} {'baseline':>10} {'ratio':>8}")
    for n in TEAM_SIZES:
        for rigid in (True, False):
            print(measure(n, rigid, args.rounds, args.repeats), flush=True)


if __name__ == "__main__":
    main()
