"""Riccati interior point: time per QP solve on the team NMPC's QPs, and against a condensed
dense interior point on random problems.

Team QPs: :meth:`~slung_drake.control.nmpc.team_ocp.TeamOcp.linearise` at K = 20 for 3, 6, 9
vehicles on a rigid 1.4 kg payload (attachments evenly on a 0.4 m circle, 1 m cables, the
team defaults' weights and Table 1 bounds, tensions in [1, 25] N, the vehicles at least 0.8 of
their hover spacing apart; (nx, nu, m) = (36, 9, 9), (60, 18, 27), (84, 27, 54)), about a
perturbed hover guess on a reference moving at (0.5, 0.2, 0) m/s (states +- 0.02, inputs
+- 0.2 SI, seeds 0..2) and from the cold guess of a swinging start (payload 0.3 m off, 0.4 m/s),
solved at tol 1e-8. ``--baseline FILE`` also times another version of the solver module (e.g.
``git show REV:slung_drake/control/nmpc/riccati_qp.py > /tmp/old_riccati_qp.py``) on the same
QPs, interleaved in this process, and prints the time ratio (machine load cancels out).

Random problems: for (nx, nu, m) = (36, 9, 30), (60, 18, 60), (84, 27, 100) at K = 20, one
random well-posed stage QP each (dense dynamics near identity, convex cost with a cross term,
input boxes, two state boxes per node, m general rows per stage and at the terminal node),
solved in the same process by

* ``riccati``: :func:`slung_drake.control.nmpc.riccati_qp.solve_stage_qp` (tol 1e-8);
* ``dense``: :func:`~slung_drake.control.nmpc.riccati_qp.condense_stage_qp` onto the inputs,
  then :func:`slung_drake.control.nmpc.dense_qp.solve_dense_qp` (tol 1e-8), timed separately
  as ``condense`` and ``dense solve``.

Each time is the median of ``--repeats`` solves (the first call, numba's compile or cache
load, not counted). A K sweep for the smallest size shows the growth in K.

Usage: OPENBLAS_NUM_THREADS=1 python benchmarks/riccati_qp_speed.py [--repeats 20] [--quick]
       [--baseline FILE]
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from slung_drake.control.nmpc.dense_qp import solve_dense_qp
from slung_drake.control.nmpc.riccati_qp import StageQp, condense_stage_qp, solve_stage_qp
from slung_drake.control.nmpc.team_ocp import TeamOcp, TeamOcpBounds
from slung_drake.control.reference import team_flat_reference
from slung_drake.params import (
    ControlConstraints,
    EnvironmentParams,
    PayloadParams,
    TeamMember,
    VehicleParams,
)
from slung_drake.params.team import TEAM_NMPC_DEFAULTS, TeamWeights
from slung_drake.physics.team_kernels import TeamKernels
from slung_drake.physics.team_model import TeamPredictionModel

SIZES = [(36, 9, 30), (60, 18, 60), (84, 27, 100)]
TEAMS = (3, 6, 9)
SPREAD = math.radians(30.0)


def team_ocp(count: int, horizon: int = 20) -> TeamOcp:
    """The team OCP of the module docstring for ``count`` vehicles."""
    payload = PayloadParams(kind="rigid", mass=1.4, inertia=(0.03, 0.03, 0.06), shape="box",
                            size=(0.8, 0.8, 0.03))
    angles = 2.0 * math.pi * np.arange(count) / count
    members = [TeamMember(attachment=(0.4 * math.cos(a), 0.4 * math.sin(a), 0.0),
                          cable_length=1.0) for a in angles]
    model = TeamPredictionModel.from_params(VehicleParams(), payload, members,
                                            EnvironmentParams())
    spacing = 2.0 * (0.4 + math.sin(SPREAD)) * math.sin(math.pi / count)
    bounds = TeamOcpBounds(tension_min=1.0, tension_max=25.0,
                           min_distance=min(1.2, 0.8 * spacing),
                           payload_tilt_max=math.radians(30.0))
    constraints = ControlConstraints.for_vehicle(VehicleParams(), EnvironmentParams())
    step, substeps = float(TEAM_NMPC_DEFAULTS["step"]), 4
    return TeamOcp(model, TeamKernels(model), TeamWeights(), constraints, bounds, horizon,
                   step, substeps, SPREAD)


def team_qps(count: int) -> list[tuple[str, StageQp]]:
    """The team QPs of the module docstring: ``(name, qp)``."""
    ocp = team_ocp(count)
    flats = []
    for k in range(ocp.K + 1):
        flat = np.zeros((6, 3))
        flat[1] = (0.5, 0.2, 0.0)
        flat[0] = (0.0, 0.0, -2.0) + flat[1] * k * ocp.step
        flats.append(team_flat_reference(flat, (0.0, 0.0, 0.0)))
    Xref, Uref = ocp.reference(np.array(flats))
    out = []
    for seed in range(3):
        rng = np.random.default_rng(seed)
        Xbar = Xref + 0.02 * rng.standard_normal(Xref.shape)
        Ubar = Uref + 0.2 * rng.standard_normal(Uref.shape)
        out.append((f"perturbed {seed}", ocp.linearise(Xbar[0], Xbar, Ubar, Xref, Uref,
                                                        Uref[0])))
    x0 = Xref[0].copy()
    x0[ocp.model.layout.payload_position] += (0.3, -0.1, 0.0)
    x0[ocp.model.layout.payload_velocity] += (0.0, 0.4, 0.0)
    Xbar, Ubar = ocp.cold_guess(x0, Xref, Uref)
    out.append(("swinging start", ocp.linearise(x0, Xbar, Ubar, Xref, Uref, Uref[0])))
    return out


def load_baseline(path: str):
    """The ``solve_stage_qp`` of another version of the solver module (a file)."""
    spec = importlib.util.spec_from_file_location(Path(path).stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module.solve_stage_qp


def team_table(repeats: int, teams: tuple[int, ...], baseline) -> None:
    """Time per solve and iterations on the team QPs (and the baseline's, interleaved)."""
    head = f"{'N':>2} {'nx':>3} {'nu':>3} {'m':>3} {'QP':>15} | {'ms':>7} {'it':>3}"
    if baseline is not None:
        head += f" | {'base ms':>7} {'it':>3} {'ratio':>6} {'max|dU|':>8}"
    print(head)
    for count in teams:
        for name, qp in team_qps(count):
            K, nx, nu, m = qp.sizes
            solvers = [solve_stage_qp] + ([baseline] if baseline is not None else [])
            times = [[] for _ in solvers]
            results = [fn(qp) for fn in solvers]              # compile / warm up
            for _ in range(max(3, repeats // (count // 3))):
                for fn, t in zip(solvers, times):
                    start = time.perf_counter()
                    fn(qp)
                    t.append(time.perf_counter() - start)
            t_new, res = float(np.median(times[0])), results[0]
            row = f"{count:2d} {nx:3d} {nu:3d} {m:3d} {name:>15} | {1e3 * t_new:7.2f} " \
                  f"{res.iterations:3d}"
            if baseline is not None:
                t_old, old = float(np.median(times[1])), results[1]
                row += (f" | {1e3 * t_old:7.2f} {old.iterations:3d} {t_old / t_new:6.2f} "
                        f"{float(np.abs(res.U - old.U).max()):8.1e}")
            print(row + ("" if res.converged else "  (not converged!)"))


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
    parser.add_argument("--baseline", help="another riccati_qp.py to time on the team QPs")
    args = parser.parse_args()
    repeats = 3 if args.quick else args.repeats
    sizes = SIZES[:1] if args.quick else SIZES
    solve_stage_qp(team_like_qp(2, 4, 2, 3))  # compile / load the numba cache
    baseline = load_baseline(args.baseline) if args.baseline else None
    team_table(repeats, TEAMS[:1] if args.quick else TEAMS, baseline)
    print("\nRandom problems:")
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
