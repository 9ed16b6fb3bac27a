"""The CasADi peer of benchmarks/team_nmpc_speed.py solves the team OCP: one casadi-rti step
(sqpmethod, one Gauss-Newton step, HPIPM) equals one of our RTI steps.

casadi is in the ``test`` extra (as well as ``bench``), so this runs wherever the suite runs;
it is imported unconditionally: without casadi the module fails to collect (an error, never a
silent skip).
"""

from __future__ import annotations

import sys
from pathlib import Path

import casadi  # noqa: F401  (required: see module docstring)
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import team_nmpc_speed  # noqa: E402


@pytest.mark.parametrize("n", [2, 3])
def test_casadi_rti_step_equals_ours(n: int) -> None:
    """N = 2 and 3 on the benchmark's rigid disc, K = 6, from the cold guess at the displaced
    figure-eight start (a step of ~14 SI, thrust bounds active): casadi-rti's whole plan
    equals ours with the QP solved to the end to 1e-5 SI (measured 4e-10 and 1e-7), and
    ours at the default QP tolerance is within 2e-2 (measured 2e-5 and 6e-3)."""
    row = team_nmpc_speed.check_peer(n, horizon=6)
    assert row["status"] == 0 and row["ours_status"] == 0, row
    assert row["step"] > 1.0, row  # a real step: the comparison means something
    assert row["plan_difference"] < team_nmpc_speed.RTI_TOLERANCE, row
    assert row["default_plan_difference"] < 2e-2, row
    assert row["ok"], row


def test_the_spread_geometry_keeps_the_vehicles_apart() -> None:
    """The attachments' ring grows with N so that the vehicles at the 30 deg spread are at
    least 1.25 m apart (over the 1.2 m minimum distance): 0.4 m up to N = 4, 0.75 m for 6,
    1.33 m for 9."""
    import math
    for n in team_nmpc_speed.TEAM_SIZES:
        ring = team_nmpc_speed.ring_radius(n)
        reach = ring + math.sin(math.radians(30.0))
        spacing = 2.0 * reach * math.sin(math.pi / n)
        assert spacing >= 1.25 - 1e-12, (n, ring, spacing)
    assert team_nmpc_speed.ring_radius(3) == 0.4
