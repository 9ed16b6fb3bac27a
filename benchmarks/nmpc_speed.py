"""NMPC speed: our modes and Drake's NLP solvers against CasADi peers on the identical OCP,
in closed loop.

Scenario 1 of the paper (``scenarios/load_displacement.toml``: hover at altitude 2 m, load
displaced r = 1 m, reference = hover with the load at rest), N = 30, on the
SlungLoadPredictionPlant (``slung_drake.simulation.prediction_loop.build_prediction_loop``). Every
mode runs the same NmpcController (same OCP, discretisation, constraints, tolerances, warm start =
the previous plan shifted by one interval, primal values only); for the CasADi modes the
controller's solver object is replaced by :class:`CasadiPeer`, which builds the same NLP from the
same ``PredictionModel`` equations in CasADi: "casadi-ipopt" (exact Hessian, MUMPS: the baseline of
the ratios), "casadi-rti" (one Gauss-Newton SQP step, HPIPM: the peer of our "rti"), "casadi-fatrop"
(converged: the peer of our "sqp"). Timing is the controller's ``solve_time`` output (wall clock
around the solve, per control step). Before timing, the peers are checked to solve the same problem
(:func:`check_peers`); a failed check ends the run with exit code 1.

Usage: python benchmarks/nmpc_speed.py [--steps 100] [--rounds 3] [--quick] [--json FILE]
                                       [--modes ...] [--no-check]
casadi is optional (the ``bench`` extra); without it the Drake modes still run.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from casadi_rti import rk4_function, rti_options, setup_casadi  # noqa: E402

from slung_drake.control.nmpc import make_solver
from slung_drake.control.nmpc.ocp import SlungLoadOcp
from slung_drake.control.nmpc.result import (
    STATUS_ITERATION_LIMIT,
    STATUS_OK,
    STATUS_SOLVER_FAILURE,
    STATUS_TIME_LIMIT,
    SolveResult,
)
from slung_drake.layouts import NUM_INPUTS, NUM_PREDICTION_STATES, PredictionState  # noqa: E402
from slung_drake.params import NmpcSettings  # noqa: E402
from slung_drake.physics.dynamics import PredictionModel
from slung_drake.scenario import load_scenario, resolve_scenario  # noqa: E402
from slung_drake.simulation.flight import build_reference
from slung_drake.simulation.prediction_loop import build_prediction_loop
from slung_drake.systems.nmpc import NmpcController  # noqa: E402

DRAKE_MODES = ("rti", "sqp", "ipopt", "snopt")
BASELINE = "casadi-ipopt"
#: The CasADi modes and the :class:`CasadiPeer` method each runs. "casadi-ipopt-lbfgs" is a
#: diagnostic: CasADi's Ipopt with the limited-memory Hessian Drake's Ipopt has to use, which
#: separates the cost of the missing Hessian from the cost of Drake's interface.
CASADI_MODES = {"casadi-rti": "rti", BASELINE: "ipopt", "casadi-ipopt-lbfgs": "ipopt-lbfgs",
                "casadi-fatrop": "fatrop"}
#: Our mode -> the CasADi peer solving the same problem the same way (one Gauss-Newton step;
#: converged), for the printed "ratio to peer".
PEERS = {"rti": "casadi-rti", "sqp": "casadi-fatrop"}


class CasadiPeer:
    """The OCP of :class:`SlungLoadOcp` in CasADi, solved by one of CasADi's solvers; the
    same ``solve`` contract as the project's solvers, so it can replace a controller's solver.

    The NLP is written stage by stage, as the structure-exploiting solvers need it: variables
    ``(x_0, v_0, u_0, x_1, v_1, u_1, ..., x_N, v_N)``, where ``v_k`` (the rates, the inputs with
    a non-zero change weight) is the previous input lifted into the state (``v_{k+1} = u_k``,
    ``v_0 = u_prev`` fixed), so the input-change penalty ``(u_k - v_k)' S (u_k - v_k)`` is a
    stage cost and the Hessian is block diagonal by stage; the rows are stage by stage too:
    stage k's dynamics ``x_{k+1} - F(x_k, u_k)``, then its path rows (the sphere surface at
    node k, k >= 1), the last node's sphere rows at the end. It is the identical OCP: same
    ``PredictionModel`` equations, same RK4 discretisation (only rk4 is mirrored), bounds, cost
    (times ``nlp_cost_scale``), tolerances and primal warm start. ``method``:

    * ``"ipopt"``: Ipopt, exact Hessian, MUMPS (the baseline); ``"ipopt-lbfgs"``: Ipopt with
      the limited-memory Hessian Drake's Ipopt has to use.
    * ``"rti"``: ``sqpmethod`` limited to one full step (``max_iter=1``, no line search) with
      the Gauss-Newton Hessian (the cost's own, plus the project's Levenberg-Marquardt term
      ``mu R`` on the inputs, so that the QP is the one our RTI solves) and HPIPM with the
      stage structure: the acados recipe. HPIPM needs ``inf=1e4`` (with its default 1e8 every
      QP ran into its iteration limit here).
    * ``"fatrop"``: Fatrop (structure-exploiting interior point), converged.
    """

    METHODS = ("ipopt", "ipopt-lbfgs", "rti", "fatrop")

    def __init__(self, ocp: SlungLoadOcp, settings: NmpcSettings, method: str) -> None:
        ca = setup_casadi()  # numpy ufuncs on SX: legacy, silent
        if settings.integrator != "rk4":
            raise ValueError("CasadiPeer mirrors the rk4 integrator only")
        if method not in self.METHODS:
            raise ValueError(f"method must be one of {self.METHODS}; got {method!r}")
        self.ocp, self.settings, self.method, N = ocp, settings, method, ocp.N
        nx, nu = NUM_PREDICTION_STATES, NUM_INPUTS
        self._lift = lift = np.flatnonzero(ocp.s)
        nxl = nx + lift.size
        self._nxl, self._nz = nxl, nxl + nu
        xs, us = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
        rhs, _ = ocp.model.rhs_components([xs[i] for i in range(nx)], [us[i] for i in range(nu)])
        f = ca.Function("f", [xs, us], [ca.vertcat(*rhs)])
        step = rk4_function(ca, f, xs, us, ocp.integrator.h, ocp.integrator.substeps)
        X = [ca.SX.sym(f"x{k}", nxl) for k in range(N + 1)]
        U = [ca.SX.sym(f"u{k}", nu) for k in range(N)]
        Xref = ca.SX.sym("Xref", nx, N + 1)
        W = ocp.stage_weights()
        cost = sum(ca.sum1(W[k] * (X[k][:nx] - Xref[:, k]) ** 2) for k in range(N))
        eN = X[N][:nx] - Xref[:, N]
        cost += ca.dot(eN, ca.mtimes(ca.DM(ocp.P), eN))
        cost += sum(ca.sum1(ocp.r * (U[k] - ocp.u_ref) ** 2)
                    + ca.sum1(ocp.s[lift] * (U[k][lift] - X[k][nx:]) ** 2) for k in range(N))
        cost = settings.nlp_cost_scale * cost
        c2 = ocp.swing_c2

        def swing(x):
            r, s = x[PredictionState.R], x[PredictionState.S]
            return ca.vertcat(r**2 + c2 * s**2, s**2 + c2 * r**2)

        rows, equality = [], []
        for k in range(N):
            rows.append(X[k + 1] - ca.vertcat(step(X[k][:nx], U[k]), U[k][lift]))
            equality += [True] * nxl
            if k > 0:  # node 0 is fixed: no path rows; node N's close the list, below
                rows.append(swing(X[k]))
                equality += [False] * 2
        rows.append(swing(X[N]))
        equality += [False] * 2
        self._equality = np.array(equality)
        w = ca.vertcat(*[ca.vertcat(X[k], U[k]) for k in range(N)], X[N])
        g = ca.vertcat(*rows)
        nlp = {"x": w, "f": cost, "g": g, "p": ca.vec(Xref)}
        self.solver = ca.nlpsol(f"nmpc_{method.replace('-', '_')}", *self._solver_options(
            ca, nlp, N, nxl, nu))
        free = np.full(lift.size, np.inf)  # the lifted inputs: bounded through u only
        # Node-major bounds; node 0's states are set per solve, node N has no input.
        self._z_lb = np.tile(np.concatenate([ocp.x_lb, -free, ocp.u_lb]), N + 1)[:-nu]
        self._z_ub = np.tile(np.concatenate([ocp.x_ub, free, ocp.u_ub]), N + 1)[:-nu]
        self._lbg = np.where(self._equality, 0.0, -np.inf)
        self._ubg = np.where(self._equality, 0.0, ocp.swing_limit)

    def _solver_options(self, ca, nlp: dict, N: int, nxl: int, nu: int) -> tuple:
        """``(plugin, nlp, options)`` for ``ca.nlpsol`` by ``self.method``."""
        settings = self.settings
        if self.method in ("ipopt", "ipopt-lbfgs"):
            opts = {"ipopt.tol": settings.tolerance,
                    "ipopt.constr_viol_tol": settings.constraint_tolerance,
                    "ipopt.max_iter": settings.max_iterations,
                    "ipopt.max_wall_time": settings.time_budget,
                    "ipopt.mu_strategy": "adaptive", "ipopt.print_level": 0,
                    "print_time": False}
            if self.method == "ipopt-lbfgs":
                opts["ipopt.hessian_approximation"] = "limited-memory"
            return "ipopt", nlp, opts
        if self.method == "fatrop":
            return "fatrop", nlp, {
                "structure_detection": "auto", "equality": self._equality.tolist(),
                "print_time": False,
                "fatrop": {"tol": settings.tolerance,
                           "constr_viol_tol": settings.constraint_tolerance,
                           "max_iter": settings.max_iterations, "print_level": 0}}
        # rti: the Gauss-Newton Hessian (the cost is quadratic: its Hessian is constant) with
        # the Levenberg-Marquardt term on the inputs, mu R scaled as the cost.
        lm = np.zeros(nlp["x"].shape[0])
        for k in range(N):
            lm[k * (nxl + nu) + nxl:(k + 1) * (nxl + nu)] = (
                2.0 * settings.levenberg_marquardt * settings.nlp_cost_scale * self.ocp.r)
        stages = {"N": N, "nx": [nxl] * (N + 1), "nu": [nu] * N + [0], "ng": [0] + [2] * N}
        return rti_options(ca, nlp, stages, lm)

    def solve(self, x0, Xref, X_guess, U_guess, u_prev=None) -> SolveResult:
        """Same contract as the project's solvers (states (N+1, 12), inputs (N, 3), SI)."""
        N, nx, nu, nz, lift = self.ocp.N, NUM_PREDICTION_STATES, NUM_INPUTS, self._nz, self._lift
        z_lb, z_ub = self._z_lb.copy(), self._z_ub.copy()
        z_lb[:nx] = z_ub[:nx] = x0
        v0 = (np.full(lift.size, np.nan) if u_prev is None else np.asarray(u_prev)[lift])
        # No u_prev: v_0 free, so the first change costs nothing (as in the project's OCP).
        z_lb[nx:self._nxl] = np.where(np.isnan(v0), -np.inf, v0)
        z_ub[nx:self._nxl] = np.where(np.isnan(v0), np.inf, v0)
        V = np.vstack([np.where(np.isnan(v0), U_guess[0, lift], v0), U_guess[:, lift]])
        guess = np.concatenate([np.hstack([X_guess[:N], V[:N], U_guess]).ravel(),
                                X_guess[N], V[N]])
        sol = self.solver(x0=guess, p=np.asarray(Xref).ravel(), lbx=z_lb, ubx=z_ub,
                          lbg=self._lbg, ubg=self._ubg)
        z = np.concatenate([np.asarray(sol["x"]).ravel(), np.zeros(nu)]).reshape(N + 1, nz)
        X, U = z[:, :nx], z[:N, self._nxl:]
        stats = self.solver.stats()
        text = str(stats["return_status"])
        iterations = int(stats["iter_count"])
        if self.method == "rti":  # one step is all it was asked for
            ok = iterations == 1 and bool(np.all(np.isfinite(z)))
            status = STATUS_OK if ok else STATUS_SOLVER_FAILURE
        elif stats["success"]:
            status = STATUS_OK
        elif "Iteration" in text:
            status = STATUS_ITERATION_LIMIT
        elif "Time" in text:
            status = STATUS_TIME_LIMIT
        else:
            status = STATUS_SOLVER_FAILURE
        return SolveResult(X, U, status, iterations, text)


#: The benchmark's scenario; its vehicle, load, environment, initial state and reference are
#: used (the NMPC settings are the benchmark's own, see :func:`run_mode`).
SCENARIO = "load_displacement"


def run_mode(mode: str, steps: int, horizon: int) -> dict[str, np.ndarray]:
    """Closed loop for ``steps`` control steps: per-step solve time [ms], status, iterations."""
    scenario = load_scenario(resolve_scenario(SCENARIO))
    vehicle, load, env = scenario.vehicle, scenario.load, scenario.environment
    # A CasADi mode runs in a controller built for our solver of the same kind (cheap to
    # build), whose solver object is then replaced.
    ours = mode if mode not in CASADI_MODES else "rti" if mode == "casadi-rti" else "sqp"
    settings = NmpcSettings(solver=ours, horizon=horizon,
                            control_period=NmpcSettings().step, time_budget=10.0)
    reference = build_reference(scenario)
    controller = NmpcController(vehicle, load, env, settings)
    if mode in CASADI_MODES:  # same OCP, other solver
        controller.solver = CasadiPeer(controller.ocp, settings, CASADI_MODES[mode])
    loop = build_prediction_loop(vehicle, load, env, controller, reference,
                                 scenario.initial_state(), log_period=settings.control_period,
                                 controller_logs=("solve_time", "status", "iterations"))
    # Samples at k T (k >= 1) show the update at (k - 1) T: steps updates need steps + 1 samples.
    result = loop.simulate(steps * settings.control_period + 0.5 * settings.control_period)
    data = {name: result[name][1:steps + 1, 0] for name in ("solve_time", "status", "iterations")}
    data["ms"] = 1e3 * data.pop("solve_time")
    return data


#: Tolerances of :func:`check_peers`. Converged solves at ``CHECK_SETTINGS`` (step / KKT
#: tolerance 1e-8, constraints 1e-9): costs to 1e-6 relative (each solver's suboptimality is
#: far below that), first inputs to 1e-4 (rad/s, N). One RTI step: the same QP solved by two
#: methods, HPIPM's interior point stopping at its own tolerance, so the plans to 1e-6 SI.
CHECK_SETTINGS = {"time_budget": 60.0, "max_iterations": 1000, "tolerance": 1e-8,
                  "constraint_tolerance": 1e-9}
COST_TOLERANCE, INPUT_TOLERANCE, RTI_TOLERANCE = 1e-6, 1e-4, 1e-6


def check_peers(horizon: int = 30) -> dict:
    """Whether every CasADi peer solves the benchmark's problem: on scenario 1's initial state
    (hover, load displaced 1 m; reference hover; ``u_prev`` = hover), our converged ``sqp``
    against casadi-ipopt and casadi-fatrop (cost and first input of the optimum), and one
    ``rti`` step against one casadi-rti step from the same cold guess (the whole plan).

    Returns ``{"ok": bool, "peers": {mode: {...differences..., "ok": bool}}}``.
    """
    scenario = load_scenario(resolve_scenario(SCENARIO))
    model = PredictionModel.from_params(scenario.vehicle, scenario.load, scenario.environment)
    controller = NmpcController(scenario.vehicle, scenario.load, scenario.environment,
                                NmpcSettings(horizon=horizon))
    x0 = scenario.initial_state()
    Xref = np.tile(build_reference(scenario).at(0.0), (horizon + 1, 1))
    u_prev = model.hover_input()
    peers = {}
    for kind, mode_pairs in (("sqp", ("casadi-ipopt", "casadi-fatrop")), ("rti", ("casadi-rti",))):
        settings = NmpcSettings(solver=kind, horizon=horizon, **CHECK_SETTINGS)
        ocp = SlungLoadOcp.from_settings(model, controller.weights,
                                         controller.planning_constraints,
                                         settings)
        guess = ocp.initial_guess(x0)
        ours = make_solver(ocp, settings).solve(x0, Xref, *guess, u_prev)
        best = ocp.cost(ours.X, ours.U, Xref, u_prev)
        for mode in mode_pairs:
            peer = CasadiPeer(ocp, settings, CASADI_MODES[mode]).solve(x0, Xref, *guess, u_prev)
            row = {"status": int(peer.status), "ours_status": int(ours.status)}
            if kind == "rti":
                row["plan_difference"] = float(max(np.max(np.abs(peer.X - ours.X)),
                                                   np.max(np.abs(peer.U - ours.U))))
                row["step"] = float(np.max(np.abs(ours.U - guess[1])))
                row["ok"] = row["plan_difference"] < RTI_TOLERANCE
            else:
                cost = ocp.cost(peer.X, peer.U, Xref, u_prev)
                row["cost"], row["ours_cost"] = cost, best
                row["relative_cost_difference"] = abs(cost - best) / best
                row["first_input_difference"] = float(np.max(np.abs(peer.U[0] - ours.U[0])))
                row["ok"] = (row["relative_cost_difference"] < COST_TOLERANCE
                             and row["first_input_difference"] < INPUT_TOLERANCE)
            row["ok"] = bool(row["ok"] and peer.status == STATUS_OK and ours.status == STATUS_OK)
            peers[mode] = row
    return {"ok": all(row["ok"] for row in peers.values()), "peers": peers}


def summarise(runs: list[dict[str, np.ndarray]]) -> dict:
    """Statistics over all control steps of all rounds of one mode."""
    ms = np.concatenate([r["ms"] for r in runs])
    return {"steps": int(ms.size), "median_ms": float(np.median(ms)),
            "p95_ms": float(np.percentile(ms, 95)), "p99_ms": float(np.percentile(ms, 99)),
            "max_ms": float(ms.max()),
            "failures": int(sum(np.count_nonzero(r["status"]) for r in runs)),
            "median_iterations": float(np.median(np.concatenate(
                [r["iterations"] for r in runs])))}


def main(argv: list[str] | None = None) -> int:
    modes_all = list(DRAKE_MODES) + list(CASADI_MODES)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=None,
                        help="control steps per mode (default 100, 10 with --quick)")
    parser.add_argument("--rounds", type=int, default=None,
                        help="repeat the modes in turn this many times (default 3, 1 with "
                             "--quick), so a change in machine load hits every mode alike")
    parser.add_argument("--quick", action="store_true", help="few steps, N = 10")
    parser.add_argument("--json", type=Path, help="write the numbers to this file")
    parser.add_argument("--modes", nargs="+", default=modes_all, choices=modes_all)
    parser.add_argument("--no-check", action="store_true",
                        help="skip the same-optimum check of the CasADi peers")
    args = parser.parse_args(argv)
    steps = args.steps or (10 if args.quick else 100)
    rounds = args.rounds or (1 if args.quick else 3)
    horizon = 10 if args.quick else 30
    modes = list(args.modes)
    check = None
    if any(mode in CASADI_MODES for mode in modes):
        try:
            import casadi  # noqa: F401
        except ImportError:
            print("casadi is not installed (pip install casadi): skipping the CasADi peers; "
                  "ratios are not available.")
            modes = [mode for mode in modes if mode not in CASADI_MODES]
        else:
            if not args.no_check:
                check = check_peers(horizon)
                print(f"Same-optimum check of the CasADi peers (N = {horizon}): "
                      + ("passed" if check["ok"] else "FAILED"))
                for mode, row in check["peers"].items():
                    print(f"  {mode}: " + ", ".join(
                        f"{key} {value:.3g}" if isinstance(value, float) else f"{key} {value}"
                        for key, value in row.items()))
                if not check["ok"]:
                    return 1
    runs: dict[str, list] = {mode: [] for mode in modes}
    for _ in range(rounds):
        for mode in modes:
            runs[mode].append(run_mode(mode, steps, horizon))
    results = {mode: summarise(r) for mode, r in runs.items()}
    base = results.get(BASELINE)
    print(f"Scenario 1, N = {horizon}, {rounds} round(s) of {steps} closed-loop control steps "
          f"per mode (step {NmpcSettings().step:g} s, {NmpcSettings().integrator}, "
          f"{NmpcSettings().substeps} substep(s))")
    print(f"{'mode':<20}{'median ms':>10}{'p95 ms':>10}{'ratio med':>10}{'ratio p95':>10}"
          f"{'iters':>7}{'fails':>7}   ratio to peer (median / p95)")
    for mode, r in results.items():
        if base:
            r["ratio_median"] = r["median_ms"] / base["median_ms"]
            r["ratio_p95"] = r["p95_ms"] / base["p95_ms"]
        ratio = (f"{r['ratio_median']:>10.2f}{r['ratio_p95']:>10.2f}" if base
                 else f"{'n/a':>10}{'n/a':>10}")
        peer = results.get(PEERS.get(mode, ""))
        against = ""
        if peer:
            r["peer"] = PEERS[mode]
            r["ratio_to_peer_median"] = r["median_ms"] / peer["median_ms"]
            r["ratio_to_peer_p95"] = r["p95_ms"] / peer["p95_ms"]
            against = (f"   {r['ratio_to_peer_median']:.2f} / {r['ratio_to_peer_p95']:.2f} "
                       f"x {PEERS[mode]}")
        print(f"{mode:<20}{r['median_ms']:>10.2f}{r['p95_ms']:>10.2f}{ratio}"
              f"{r['median_iterations']:>7.0f}{r['failures']:>7d}{against}")
    if args.json:
        args.json.write_text(json.dumps({"horizon": horizon, "steps": steps, "rounds": rounds,
                                         "baseline": BASELINE if base else None,
                                         "check": check, "modes": results}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
