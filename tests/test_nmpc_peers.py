"""The CasADi peers of benchmarks/nmpc_speed.py solve the project's OCP: same optimum, same
RTI step.

casadi is in the ``test`` extra (as well as ``bench``), so this runs wherever the suite runs;
it is imported unconditionally: without casadi the module fails to collect (an error, never a
silent skip).
"""

from __future__ import annotations

import sys
from pathlib import Path

import casadi  # noqa: F401  (required: see module docstring)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import nmpc_speed  # noqa: E402


def test_every_casadi_peer_solves_the_benchmark_problem():
    """Scenario 1 at N = 30 from the cold guess, tolerances ``CHECK_SETTINGS`` (1e-8 step /
    KKT, 1e-9 constraints): casadi-ipopt and casadi-fatrop reach our converged sqp optimum
    (cost to 1e-6 relative, first input to 1e-4; measured 3e-14 / 3e-9 and 3e-11 / 6e-8), and
    one casadi-rti step (HPIPM) equals one of our rti steps (the whole plan to 1e-6 SI, for a
    step of ~1.7; measured 5e-9)."""
    check = nmpc_speed.check_peers(horizon=30)
    peers = check["peers"]
    assert set(peers) == {"casadi-ipopt", "casadi-fatrop", "casadi-rti"}
    for mode, row in peers.items():
        assert row["status"] == 0 and row["ours_status"] == 0, (mode, row)
    for mode in ("casadi-ipopt", "casadi-fatrop"):
        assert peers[mode]["relative_cost_difference"] < nmpc_speed.COST_TOLERANCE, peers[mode]
        assert peers[mode]["first_input_difference"] < nmpc_speed.INPUT_TOLERANCE, peers[mode]
    rti = peers["casadi-rti"]
    assert rti["step"] > 0.1  # a real step, not a fixed point: the comparison means something
    assert rti["plan_difference"] < nmpc_speed.RTI_TOLERANCE, rti
    assert check["ok"]
