"""Team NMPC speed: our RTI step against a CasADi RTI peer of the identical team OCP, for
N = 2, 3, 4, 6, 9 vehicles, in one run.

The team OCP is :class:`~slung_drake.control.nmpc.team_ocp.TeamOcp` as the ``nmpc`` team
factory builds it (:func:`team_scenario`: ``scenarios/team_figure_eight.toml`` with N vehicles
on a rigid disc, the file's 30 deg spread and 1.2 m spacing; its ``[nmpc]`` defaults: K = 20
intervals of 0.1 s, one RK4 step each, control period 0.02 s). Modes:

* ``rti``: our :class:`~slung_drake.control.nmpc.team_sqp.TeamGaussNewton`, one Gauss-Newton
  step, the QP by the Riccati interior point (:mod:`slung_drake.control.nmpc.riccati_qp`);
* ``casadi-rti``: :class:`TeamCasadiPeer`, the same OCP written in CasADi from the same
  :class:`~slung_drake.physics.team_model.TeamPredictionModel` equations on SX, one full
  ``sqpmethod`` step with the Gauss-Newton Hessian and HPIPM with the stage structure (the
  single vehicle's casadi-rti, ``benchmarks/nmpc_speed.py``);
* ``rti-tight``: our RTI with the QP solved to :data:`TIGHT_QP_TOLERANCE` (what it costs
  to stop where HPIPM stops);
* ``sqp`` (opt-in): our converged SQP on the same QPs.

Closed loop on the model itself (the cheap plant, as nmpc_speed.py flies its prediction
plant): the team flies the figure-eight from ``T0`` s (full speed, 1 m/s peak) with every body
displaced by ``OFFSET``, the plant integrating the model (our compiled RK4, 0.02 s) under the
``rti`` command; at every control step every mode solves from the same measured state, the
same reference and the same warm start (the ``rti`` plan shifted as the block shifts it), each
timed by the wall clock around its ``solve`` (ms), the order of the modes alternating from step
to step, and the whole flight repeated in ``--rounds`` rounds with the modes' order rotated,
so load on the shared machine hits every mode alike. The casadi-rti plan is compared with
ours at every step (the largest first-input difference is reported), and before the timing
:func:`check_peer` checks one step from a cold guess (the whole plan, :data:`RTI_TOLERANCE`);
a failed check ends the run with exit code 1.

Usage: python benchmarks/team_nmpc_speed.py [--sizes 2 3 4 6 9] [--steps 100] [--rounds 3]
                                            [--quick] [--json FILE] [--modes ...] [--no-check]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from casadi_rti import rk4_function, rti_solver, setup_casadi  # noqa: E402
from nmpc_speed import summarise  # noqa: E402

from slung_drake import controllers as registry  # noqa: E402
from slung_drake.control.nmpc.result import STATUS_OK, STATUS_SOLVER_FAILURE, SolveResult  # noqa: E402
from slung_drake.control.nmpc.team_ocp import TeamOcp  # noqa: E402
from slung_drake.control.nmpc.team_sqp import TeamGaussNewton  # noqa: E402
from slung_drake.control.reference import TeamReferenceSource, YawSchedule  # noqa: E402
from slung_drake.params import NmpcSettings, TeamMember  # noqa: E402
from slung_drake.params.scenario import TeamScenario  # noqa: E402
from slung_drake.physics.team_kernels import TeamKernels  # noqa: E402
from slung_drake.scenario import load_scenario, resolve_scenario  # noqa: E402
from slung_drake.simulation.flight import build_reference  # noqa: E402

TEAM_SIZES = (2, 3, 4, 6, 9)
MODES = ("rti", "casadi-rti", "rti-tight", "sqp")
DEFAULT_MODES = ("rti", "casadi-rti", "rti-tight")
#: The QP tolerance of "rti-tight" and of the check's reference step: our Riccati interior
#: point run to the end (its default 1e-8 is relative to the QP data's magnitude, ~1e3 here,
#: and stops ~2 iterations before HPIPM's defaults do).
TIGHT_QP_TOLERANCE = 1e-12
#: The issue's targets for our RTI step's median [ms], and against the peer.
TARGETS_MS = {3: 5.0, 6: 20.0, 9: 33.0}
TARGET_RATIO = 0.5
#: The file the teams are built from, where on its figure-eight the flight starts [s] (the
#: ramp ends at 5 s) and how far every body starts from its reference there [m].
SCENARIO, T0, OFFSET = "team_figure_eight", 5.0, (0.3, -0.3, 0.15)
#: The geometry (module docstring of :func:`team_scenario`).
CABLE, SPREAD_DEG, RING_MIN, SPACING = 1.0, 30.0, 0.4, 1.25
PAYLOAD_MASS_PER_VEHICLE = 1.4 / 3.0
#: One casadi-rti step equals one of ours with the QP solved to the end
#: (:data:`TIGHT_QP_TOLERANCE`): the whole plan (states and inputs, SI) to this. At our
#: default QP tolerance the cold step's plans differ by up to ~1e-2 (reported, not checked).
RTI_TOLERANCE = 1e-5


def ring_radius(n: int) -> float:
    """The attachments' ring [m]: 0.4 m, or larger where the vehicles at the spread (1 m
    cables at 30 deg, radially outward: ``ring + 0.5`` m from the centre) would be closer
    than :data:`SPACING` (1.25 m, over the file's 1.2 m minimum): N = 6 needs 0.75 m,
    N = 9 1.33 m."""
    reach = CABLE * math.sin(math.radians(SPREAD_DEG))
    return max(RING_MIN, SPACING / (2.0 * math.sin(math.pi / n)) - reach) if n > 1 else RING_MIN


def team_scenario(n: int) -> TeamScenario:
    """``team_figure_eight`` with N vehicles: a rigid disc of ``1.4 N / 3`` kg (each cable's
    hover tension the file's three-vehicle one, 5.3 N) and radius ring + 0.05 m, its
    attachments evenly on :func:`ring_radius` (vehicle 1 on +x) 0.1 m above its centre of mass
    (a pair of cables on the plane of the centre of mass could not roll it: the team of two's
    Riccati terminal weight would not exist), 1 m cables, the file's 30 deg spread and
    1.2 m minimum spacing, bounds and weights."""
    base = load_scenario(resolve_scenario(SCENARIO))
    ring, mass = ring_radius(n), PAYLOAD_MASS_PER_VEHICLE * n
    radius = ring + 0.05
    payload = dataclasses.replace(
        base.payload, kind="rigid", mass=mass, shape="box", size=(2 * radius, 2 * radius, 0.03),
        inertia=(mass * radius ** 2 / 4, mass * radius ** 2 / 4, mass * radius ** 2 / 2))
    members = tuple(TeamMember(attachment=(ring * math.cos(2 * math.pi * i / n),
                                           ring * math.sin(2 * math.pi * i / n), -0.1),
                               cable_length=CABLE) for i in range(n))
    team = dataclasses.replace(base.team, cable_angle_deg=SPREAD_DEG)
    return dataclasses.replace(base, name=f"team_nmpc_speed_{n}", payload=payload,
                               members=members, team=team)


def build_controller(scenario: TeamScenario, horizon: int | None = None):
    """The ``nmpc`` team factory's block (:class:`~slung_drake.systems.team_nmpc.
    TeamNmpcController`) for ``scenario`` with our RTI, at ``horizon`` if given."""
    if horizon is not None:
        scenario = dataclasses.replace(scenario, nmpc=dataclasses.replace(scenario.nmpc,
                                                                          horizon=horizon))
    return registry.entry("nmpc").team(scenario, solver="rti")


class TeamCasadiPeer:
    """The :class:`TeamOcp` in CasADi, solved by one RTI step (one full ``sqpmethod`` step,
    Gauss-Newton Hessian, HPIPM with the stage structure); :class:`TeamGaussNewton`'s
    ``solve`` contract, so it can stand in for it.

    Variables stage by stage, ``(x_0, u_0, x_1, u_1, ..., x_K)``; rows stage by stage: stage k's
    dynamics ``x_{k+1} - F(x_k, u_k)`` (the model's RK4, ``ocp.substeps`` steps of
    ``ocp.step / substeps``), then its path rows: the N tensions
    (:meth:`TeamPredictionModel.tensions` on SX) in ``[tension_min, tension_max]`` for k < K,
    and the squared pair distances ``>= d_min^2`` for k >= 1 (node K's close the list). Cost:
    ``ocp.q``, ``ocp.r`` on nodes and inputs, ``ocp.P`` on node K, ``ocp.s`` on
    ``u_0 - u_prev`` (a parameter, switched off without ``u_prev``, as :meth:`TeamOcp.cost`),
    ``ocp.w_t`` on each node's tensions against ``ocp.hover_t`` (a least-squares residual with
    its Gauss-Newton Hessian, as our QP has it); bounds ``ocp.x_lb/x_ub`` on nodes 1..K,
    ``ocp.u_lb/u_ub``; node 0 fixed to the measured state. The reference states and inputs per
    node and ``u_prev`` are parameters.
    """

    def __init__(self, ocp: TeamOcp) -> None:
        ca = setup_casadi()
        self.ocp = ocp
        model, K, nx, nu, b = ocp.model, ocp.K, ocp.nx, ocp.nu, ocp.bounds
        xs, us = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
        xl, ul = [xs[i] for i in range(nx)], [us[i] for i in range(nu)]
        f = ca.Function("f", [xs, us], [ca.vertcat(*model.derivatives(xl, ul).tolist())])
        F = rk4_function(ca, f, xs, us, ocp.step / ocp.substeps, ocp.substeps)
        tension = ca.Function("t", [xs, us], [ca.vertcat(*model.tensions(xl, ul).tolist())])
        pos = ocp.position_columns
        gaps = [xs[pos[i]] - xs[pos[j]] for i, j in ocp.pairs]
        distance = ca.Function("d2", [xs], [ca.vertcat(*[ca.sumsqr(g) for g in gaps])
                                            if gaps else ca.SX(0, 1)])
        X = [ca.SX.sym(f"x{k}", nx) for k in range(K + 1)]
        U = [ca.SX.sym(f"u{k}", nu) for k in range(K)]
        Xref, Uref = ca.SX.sym("Xref", nx, K + 1), ca.SX.sym("Uref", nu, K)
        u_prev, change = ca.SX.sym("u_prev", nu), ca.SX.sym("change")
        cost = sum(ca.sum1(ocp.q * (X[k] - Xref[:, k]) ** 2)
                   + ca.sum1(ocp.r * (U[k] - Uref[:, k]) ** 2) for k in range(K))
        eK = X[K] - Xref[:, K]
        cost += ca.dot(eK, ca.mtimes(ca.DM(ocp.P), eK))
        cost += change * ca.sum1(ocp.s * (U[0] - u_prev) ** 2)
        # tension sharing, w_t |t(x_k, u_k) - t_h|^2: a least-squares residual (Gauss-Newton)
        sharing = ca.vertcat(*[np.sqrt(ocp.w_t) * (tension(X[k], U[k]) - ocp.hover_t)
                               for k in range(K)])
        cost += ca.sumsqr(sharing)
        npair = len(ocp.pairs)
        rows, lbg, ubg = [], [], []
        for k in range(K):
            rows += [X[k + 1] - F(X[k], U[k]), tension(X[k], U[k])]
            lbg += [np.zeros(nx), np.full(ocp.count, b.tension_min)]
            ubg += [np.zeros(nx), np.full(ocp.count, b.tension_max)]
            if k > 0 and npair:
                rows.append(distance(X[k]))
                lbg.append(np.full(npair, b.min_distance ** 2))
                ubg.append(np.full(npair, np.inf))
        if npair:
            rows.append(distance(X[K]))
            lbg.append(np.full(npair, b.min_distance ** 2))
            ubg.append(np.full(npair, np.inf))
        self._lbg, self._ubg = np.concatenate(lbg), np.concatenate(ubg)
        w = ca.vertcat(*[ca.vertcat(X[k], U[k]) for k in range(K)], X[K])
        p = ca.vertcat(ca.vec(Xref), ca.vec(Uref), u_prev, change)
        nlp = {"x": w, "f": cost, "g": ca.vertcat(*rows), "p": p}
        stages = {"N": K, "nx": [nx] * (K + 1), "nu": [nu] * K + [0],
                  "ng": [ocp.count] + [ocp.count + npair] * (K - 1) + [npair]}
        self.solver = rti_solver(ca, f"team_rti_{ocp.count}", nlp, stages, residual=sharing)
        self._z_lb = np.concatenate([np.tile(np.concatenate([ocp.x_lb, ocp.u_lb]), K), ocp.x_lb])
        self._z_ub = np.concatenate([np.tile(np.concatenate([ocp.x_ub, ocp.u_ub]), K), ocp.x_ub])

    def solve(self, x0, Xref, Uref, X_guess, U_guess, u_prev=None) -> SolveResult:
        """One RTI step (states (K+1, n), inputs (K, 3N), SI), :class:`TeamGaussNewton`'s
        contract."""
        ocp = self.ocp
        K, nx, nu = ocp.K, ocp.nx, ocp.nu
        z_lb, z_ub = self._z_lb.copy(), self._z_ub.copy()
        z_lb[:nx] = z_ub[:nx] = x0
        guess = np.concatenate([np.hstack([X_guess[:K], U_guess]).ravel(), X_guess[K]])
        change = 0.0 if u_prev is None else 1.0
        u_prev = np.zeros(nu) if u_prev is None else np.asarray(u_prev, float)
        # column-major vec of (nx, K+1) and (nu, K): node by node
        p = np.concatenate([np.asarray(Xref).ravel(), np.asarray(Uref).ravel(), u_prev,
                            [change]])
        sol = self.solver(x0=guess, p=p, lbx=z_lb, ubx=z_ub, lbg=self._lbg, ubg=self._ubg)
        z = np.concatenate([np.asarray(sol["x"]).ravel(), np.zeros(nu)]).reshape(K + 1, nx + nu)
        X, U = z[:, :nx], z[:K, nx:]
        stats = self.solver.stats()
        ok = int(stats["iter_count"]) == 1 and bool(np.all(np.isfinite(z)))
        return SolveResult(X, U, STATUS_OK if ok else STATUS_SOLVER_FAILURE,
                           int(stats["iter_count"]), str(stats["return_status"]))


class Team:
    """One team's OCP, its solvers by mode, its reference and its cheap plant."""

    def __init__(self, n: int, modes: tuple[str, ...], horizon: int | None = None) -> None:
        self.n = n
        self.scenario = team_scenario(n)
        self.controller = build_controller(self.scenario, horizon)
        self.ocp: TeamOcp = self.controller.ocp
        self.settings: NmpcSettings = self.controller.settings
        self.kernels = TeamKernels(self.ocp.model)
        self.source = TeamReferenceSource(build_reference(self.scenario),
                                          YawSchedule(self.scenario.yaw_schedule))
        start = time.perf_counter()
        self.solvers = {}
        for mode in modes:
            if mode == "rti":
                self.solvers[mode] = self.controller.solver
            elif mode == "rti-tight":
                self.solvers[mode] = TeamGaussNewton(self.ocp, self.settings,
                                                     qp_tolerance=TIGHT_QP_TOLERANCE,
                                                     qp_iterations=200)
            elif mode == "sqp":
                self.solvers[mode] = TeamGaussNewton(
                    self.ocp, dataclasses.replace(self.settings, solver="sqp"))
            else:
                self.solvers[mode] = TeamCasadiPeer(self.ocp)
        self.build_s = time.perf_counter() - start

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(Xref, Uref)`` over the horizon from ``t`` (the block's preview)."""
        times = self.controller.preview.times(t)
        return self.ocp.reference(np.array([self.source.flat_at(s) for s in times]))

    def initial_state(self) -> np.ndarray:
        """The reference state at :data:`T0` with every body displaced by :data:`OFFSET`."""
        x = self.reference(T0)[0][0].copy()
        layout = self.ocp.model.layout
        x[layout.payload_position] += OFFSET
        for i in range(self.n):
            x[layout.vehicle(i).start:layout.vehicle(i).start + 3] += OFFSET
        return x

    def minimum_spacing(self) -> float:
        """The least distance between two vehicles at the hover [m]."""
        d2 = self.ocp.distances_squared(self.ocp.hover_x[None])
        return float(np.sqrt(np.min(d2))) if d2.size else math.inf


def check_peer(n: int = 3, horizon: int | None = None) -> dict:
    """One casadi-rti step against one of our rti steps from the same cold guess (the
    reference from the displaced start, :meth:`TeamOcp.cold_guess`, ``u_prev`` = the hover):
    the whole plan's largest difference (SI) to ours with the QP solved to the end
    (``rti-tight``: checked against :data:`RTI_TOLERANCE`) and to ours at the default QP
    tolerance (``default_*``: reported), and the step's size."""
    team = Team(n, ("rti", "casadi-rti", "rti-tight"), horizon)
    x0 = team.initial_state()
    Xref, Uref = team.reference(T0)
    guess = team.ocp.cold_guess(x0, Xref, Uref)
    u_prev = team.ocp.hover_u
    default = team.solvers["rti"].solve(x0, Xref, Uref, *guess, u_prev)
    ours = team.solvers["rti-tight"].solve(x0, Xref, Uref, *guess, u_prev)
    peer = team.solvers["casadi-rti"].solve(x0, Xref, Uref, *guess, u_prev)
    row = {"n": n, "horizon": team.ocp.K, "status": int(peer.status),
           "ours_status": int(ours.status),
           "plan_difference": float(max(np.max(np.abs(peer.X - ours.X)),
                                        np.max(np.abs(peer.U - ours.U)))),
           "first_input_difference": float(np.max(np.abs(peer.U[0] - ours.U[0]))),
           "default_plan_difference": float(max(np.max(np.abs(peer.X - default.X)),
                                                np.max(np.abs(peer.U - default.U)))),
           "default_first_input_difference": float(np.max(np.abs(peer.U[0]
                                                                 - default.U[0]))),
           "step": float(max(np.max(np.abs(ours.X - guess[0])),
                             np.max(np.abs(ours.U - guess[1])))),
           "tolerance": RTI_TOLERANCE}
    row["ok"] = bool(row["plan_difference"] < RTI_TOLERANCE and peer.status == STATUS_OK
                     and ours.status == STATUS_OK and default.status == STATUS_OK)
    return row


def fly(team: Team, modes: list[str], steps: int) -> dict[str, dict[str, np.ndarray]]:
    """One closed-loop flight of ``steps`` control steps flown by ``rti``'s command (the
    block's clip; the block's backup law where it fails), every mode solving the same
    problem at every step (module docstring). Per mode: ``ms``, ``status``, ``iterations``;
    also the casadi-rti plans' first-input difference to ours."""
    ocp, kernels, settings = team.ocp, team.kernels, team.settings
    period, K = settings.control_period, ocp.K
    x, u = team.initial_state(), ocp.hover_u.copy()
    plan, plan_time = None, math.nan
    out = {mode: {"ms": np.zeros(steps), "status": np.zeros(steps, int),
                  "iterations": np.zeros(steps)} for mode in modes}
    difference = np.zeros(steps)
    for step in range(steps):
        t = T0 + step * period
        Xref, Uref = team.reference(t)
        shift = (int(math.floor((t - plan_time) / ocp.step + 1e-9)) if plan is not None else K)
        guess = (ocp.shift(*plan, shift) if shift < K else ocp.cold_guess(x, Xref, Uref))
        order = modes if step % 2 == 0 else modes[::-1]
        results = {}
        for mode in order:
            X0, U0 = guess[0].copy(), guess[1].copy()
            start = time.perf_counter()
            result = team.solvers[mode].solve(x, Xref, Uref, X0, U0, u)
            out[mode]["ms"][step] = 1e3 * (time.perf_counter() - start)
            out[mode]["status"][step] = result.status
            out[mode]["iterations"][step] = result.iterations
            results[mode] = result
        ours = results["rti"]
        if "casadi-rti" in results:
            difference[step] = np.max(np.abs(results["casadi-rti"].U[0] - ours.U[0]))
        if ours.status == STATUS_OK:
            u = np.clip(ours.U[0], ocp.u_lb, ocp.u_ub)
            plan, plan_time = (ours.X, ours.U), t
        else:
            u, plan = team.controller.backup_input(x, team.source.flat_at(t)), None
        x = kernels.integrate(x[None], u[None], period, 1)[0]
    if "casadi-rti" in out:
        out["casadi-rti"]["first_input_difference"] = difference
    return out


def growth_exponent(sizes: list[int], medians: list[float], lo: int = 3, hi: int = 9
                    ) -> float | None:
    """``log(m_hi / m_lo) / log(hi / lo)``: the power of N the median grows with."""
    if lo not in sizes or hi not in sizes:
        return None
    m = dict(zip(sizes, medians))
    return float(math.log(m[hi] / m[lo]) / math.log(hi / lo))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=None,
                        help=f"team sizes (default {' '.join(map(str, TEAM_SIZES))}; 2 3 "
                             "with --quick)")
    parser.add_argument("--steps", type=int, default=None,
                        help="control steps per flight (default 100, 5 with --quick)")
    parser.add_argument("--rounds", type=int, default=None,
                        help="flights per team, the modes' order rotated (default 3, 1 with "
                             "--quick)")
    parser.add_argument("--quick", action="store_true", help="smoke test: N = 2, 3, K = 8")
    parser.add_argument("--json", type=Path, help="write the numbers to this file")
    parser.add_argument("--modes", nargs="+", default=list(DEFAULT_MODES), choices=MODES)
    parser.add_argument("--no-check", action="store_true",
                        help="skip the same-step check of the CasADi peer")
    args = parser.parse_args(argv)
    sizes = args.sizes or ([2, 3] if args.quick else list(TEAM_SIZES))
    steps = args.steps or (5 if args.quick else 100)
    rounds = args.rounds or (1 if args.quick else 3)
    horizon = 8 if args.quick else None
    modes = list(dict.fromkeys(["rti", *args.modes]))
    check = None
    if "casadi-rti" in modes and not args.no_check:
        check = [check_peer(n, horizon) for n in sorted({min(sizes), 3} & set(sizes)
                                                         or {min(sizes)})]
        ok = all(row["ok"] for row in check)
        print(f"Same-step check of casadi-rti (one RTI step from the cold guess, whole plan "
              f"to {RTI_TOLERANCE:g} SI): " + ("passed" if ok else "FAILED"))
        for row in check:
            print("  " + ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                                   for k, v in row.items()))
        if not ok:
            return 1
    results: dict[int, dict] = {}
    for n in sizes:
        team = Team(n, tuple(modes), horizon)
        runs: dict[str, list] = {mode: [] for mode in modes}
        for r in range(rounds):
            order = modes[r % len(modes):] + modes[:r % len(modes)]
            flight = fly(team, order, steps)
            for mode in modes:
                runs[mode].append(flight[mode])
        row = {"states": team.ocp.nx, "inputs": team.ocp.nu, "horizon": team.ocp.K,
               "ring_m": ring_radius(n), "payload_kg": team.ocp.model.payload_mass,
               "min_spacing_m": team.minimum_spacing(), "build_s": team.build_s,
               "modes": {mode: summarise(r) for mode, r in runs.items()}}
        if "casadi-rti" in modes:
            row["casadi_first_input_difference"] = float(max(
                np.max(f["first_input_difference"]) for f in runs["casadi-rti"]))
            ours, peer = row["modes"]["rti"], row["modes"]["casadi-rti"]
            row["ratio_median"] = ours["median_ms"] / peer["median_ms"]
            row["ratio_p95"] = ours["p95_ms"] / peer["p95_ms"]
            # the ratio step by step (both modes timed on the same step, back to back)
            per_step = np.concatenate([a["ms"] / b["ms"] for a, b in
                                       zip(runs["rti"], runs["casadi-rti"])])
            row["median_step_ratio"] = float(np.median(per_step))
        results[n] = row
        print(f"N = {n}: n = {row['states']}, 3N = {row['inputs']}, spacing "
              f"{row['min_spacing_m']:.2f} m, built in {team.build_s:.1f} s; " + ", ".join(
                  f"{m} {s['median_ms']:.2f} / {s['p95_ms']:.2f} ms" for m, s in
                  row["modes"].items()), flush=True)
    K = next(iter(results.values()))["horizon"]
    print(f"\nTeam figure-eight from {T0:g} s, displaced {OFFSET} m, K = {K} x "
          f"{NmpcSettings().step if horizon is None else 0.1:g} s, {rounds} round(s) x {steps} "
          "control steps per team, every mode on the same states")
    header = f"{'N':>3}{'n':>5}{'rti med':>10}{'rti p95':>10}"
    if "casadi-rti" in modes:
        header += f"{'cas med':>10}{'cas p95':>10}{'ratio med':>10}{'ratio p95':>10}" \
                  f"{'step ratio':>11}{'du0 max':>10}"
    if "sqp" in modes:
        header += f"{'sqp med':>10}{'sqp p95':>10}{'sqp it':>7}"
    print(header + f"{'fails':>7}")
    for n, row in results.items():
        ours = row["modes"]["rti"]
        line = f"{n:>3}{row['states']:>5}{ours['median_ms']:>10.2f}{ours['p95_ms']:>10.2f}"
        if "casadi-rti" in modes:
            peer = row["modes"]["casadi-rti"]
            line += (f"{peer['median_ms']:>10.2f}{peer['p95_ms']:>10.2f}"
                     f"{row['ratio_median']:>10.2f}{row['ratio_p95']:>10.2f}"
                     f"{row['median_step_ratio']:>11.2f}"
                     f"{row['casadi_first_input_difference']:>10.1e}")
        if "sqp" in modes:
            sqp = row["modes"]["sqp"]
            line += f"{sqp['median_ms']:>10.2f}{sqp['p95_ms']:>10.2f}" \
                    f"{sqp['median_iterations']:>7.0f}"
        fails = sum(s["failures"] for s in row["modes"].values())
        print(line + f"{fails:>7d}")
    sizes_run = list(results)
    growth = {mode: growth_exponent(sizes_run, [results[n]["modes"][mode]["median_ms"]
                                                for n in sizes_run]) for mode in modes}
    if any(g is not None for g in growth.values()):
        print("growth N = 3 -> 9 (median ~ N^a): " + ", ".join(
            f"{mode} a = {g:.2f}" for mode, g in growth.items() if g is not None))
    targets = {n: {"target_ms": TARGETS_MS[n],
                   "met": results[n]["modes"]["rti"]["median_ms"] <= TARGETS_MS[n]}
               for n in TARGETS_MS if n in results}
    if targets:
        print("targets (rti median): " + ", ".join(
            f"N = {n} <= {v['target_ms']:g} ms {'met' if v['met'] else 'NOT met'}"
            for n, v in targets.items())
            + (f"; ratio to casadi-rti <= {TARGET_RATIO:g}: "
               + ", ".join(f"N = {n} {r['ratio_median']:.2f}" for n, r in results.items())
               if "casadi-rti" in modes else ""))
    if args.json:
        args.json.write_text(json.dumps({
            "scenario": SCENARIO, "t0": T0, "offset": OFFSET, "steps": steps, "rounds": rounds,
            "horizon": K, "modes": modes, "check": check, "growth_exponent_3_9": growth,
            "targets": targets, "teams": {str(n): row for n, row in results.items()}},
            indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
