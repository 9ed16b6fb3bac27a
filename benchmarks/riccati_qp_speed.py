"""Riccati interior point vs condensed dense interior point: time per QP solve.

For the team NMPC sizes (nx, nu, m) = (36, 9, 30), (60, 18, 60), (84, 27, 100) (3, 6, 9
vehicles) at K = 20, one random well-posed stage QP each (dense dynamics near identity,
convex cost with a cross term, input boxes, two state boxes per node, m general rows per
stage and at the terminal node), solved in the same process by

* ``riccati``: :func:`slung_drake.control.nmpc.riccati_qp.solve_stage_qp` (tol 1e-8);
* ``dense``: :func:`~slung_drake.control.nmpc.riccati_qp.condense_stage_qp` onto the inputs,
  then :func:`slung_drake.control.nmpc.dense_qp.solve_dense_qp` (tol 1e-8), timed separately
  as ``condense`` and ``dense solve``.

Each time is the median of ``--repeats`` solves (the first call, numba's compile or cache
load, not counted). A K sweep for the smallest size shows the growth in K.

Usage: OPENBLAS_NUM_THREADS=1 python benchmarks/riccati_qp_speed.py [--repeats 20] [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from slung_drake.control.nmpc.dense_qp import solve_dense_qp
from slung_drake.control.nmpc.riccati_qp import StageQp, condense_stage_qp, solve_stage_qp

SIZES = [(36, 9, 30), (60, 18, 60), (84, 27, 100)]


def team_like_qp(K: int, nx: int, nu: int, m: int, seed: int = 0) -> StageQp:
    """A random stage QP of the given sizes (module docstring)."""
    rng = np.random.default_rng(seed)
    A = np.eye(nx) + 0.1 * rng.standard_normal((K, nx, nx)) / np.sqrt(nx)
    B = rng.standard_normal((K, nx, nu)) / np.sqrt(nx)
    M = rng.standard_normal((K + 1, nx, nx))
    Q = M @ M.transpose(0, 2, 1) / nx
    R = np.tile(0.1 * np.eye(nu), (K, 1, 1))
    x_lb = np.full((K + 1, nx), -np.inf)
    x_lb[:, :2] = -0.5
    d = np.abs(rng.standard_normal((K + 1, m))) + 0.5
    return StageQp(Q=Q, R=R, q=rng.standard_normal((K + 1, nx)), r=np.zeros((K, nu)), A=A, B=B,
                   c=0.01 * rng.standard_normal((K, nx)), x0=0.05 * rng.standard_normal(nx),
                   S=0.01 * rng.standard_normal((K, nu, nx)),
                   u_lb=-np.ones((K, nu)), u_ub=np.ones((K, nu)), x_lb=x_lb, x_ub=-x_lb,
                   Cx=rng.standard_normal((K + 1, m, nx)), Cu=rng.standard_normal((K, m, nu)),
                   d=d)


def median_time(fn, repeats: int) -> tuple[float, object]:
    """Median wall time of ``fn()`` over ``repeats`` calls (s), and its last result."""
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times)), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--quick", action="store_true", help="smallest size only, 3 repeats")
    args = parser.parse_args()
    repeats = 3 if args.quick else args.repeats
    sizes = SIZES[:1] if args.quick else SIZES
    solve_stage_qp(team_like_qp(2, 4, 2, 3))  # compile / load the numba cache
    print(f"{'K':>3} {'nx':>3} {'nu':>3} {'m':>4} | {'riccati ms':>10} {'it':>3} | "
          f"{'condense ms':>11} {'dense solve ms':>14} {'it':>3} | {'ratio':>6} {'max|dU|':>8}")
    for K, (nx, nu, m) in [(20, s) for s in sizes]:
        qp = team_like_qp(K, nx, nu, m)
        t_r, res = median_time(lambda qp=qp: solve_stage_qp(qp), repeats)
        dense_repeats = max(1, repeats // (4 if nx > 36 else 1))
        t_c, cond = median_time(lambda qp=qp: condense_stage_qp(qp), dense_repeats)
        t_d, dense = median_time(lambda cond=cond: solve_dense_qp(*cond[:6], tol=1e-8),
                                 dense_repeats)
        diff = float(np.abs(res.U.reshape(-1) - dense.z).max())
        print(f"{K:3d} {nx:3d} {nu:3d} {m:4d} | {1e3 * t_r:10.2f} {res.iterations:3d} | "
              f"{1e3 * t_c:11.2f} {1e3 * t_d:14.2f} {dense.iterations:3d} | "
              f"{(t_c + t_d) / t_r:6.1f} {diff:8.1e}"
              + ("" if res.converged and dense.converged else "  (not converged!)"))
    nx, nu, m = SIZES[0]
    print(f"\nK sweep, (nx, nu, m) = ({nx}, {nu}, {m}): riccati ms, iterations, ms/iteration/K")
    for K in (5, 10, 20, 40, 80) if not args.quick else (5, 10):
        qp = team_like_qp(K, nx, nu, m)
        t_r, res = median_time(lambda qp=qp: solve_stage_qp(qp), repeats)
        print(f"{K:3d}  {1e3 * t_r:8.2f} ms  {res.iterations:3d} it  "
              f"{1e6 * t_r / res.iterations / K:6.1f} us/it/stage")


if __name__ == "__main__":
    main()
