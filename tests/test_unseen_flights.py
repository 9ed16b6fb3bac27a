"""Flights the paper never tried: other loads and cables, other load circles, a side gust, a
figure-eight. With default settings on the detailed plant, the NMPC must fly each to the end
inside Table 1, with at most 1 % failed steps and no ground contact, wherever the feasibility
check says the motors allow it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from slung_drake.layouts import PredictionState
from slung_drake.scenario import load_scenario
from slung_drake.simulation.feasibility import feasibility_warnings, thrust_needs
from slung_drake.simulation.flight import fly

#: name -> scenario file text (defaults elsewhere: X-4, Table 1, Table 4, rti N = 30 / 0.1 s).
UNSEEN = {
    # A light load on a short cable, displaced diagonally (pendulum 4.8 rad/s).
    "light_short_cable": """
        duration = 6.0
        [load]
        mass = 0.5
        cable_length = 0.75
        [initial]
        load_offset = [0.4, 0.2]
        [reference]
        kind = "hover"
        """,
    # The issue's hard case: 2 kg on 1 m, hover at 94 % of the motors' thrust, displaced.
    "heavy_load_little_margin": """
        duration = 6.0
        [load]
        mass = 2.0
        cable_length = 1.0
        [initial]
        load_offset = [0.7, 0.0]
        [reference]
        kind = "hover"
        """,
    # A long cable swinging wide, higher up.
    "long_cable": """
        duration = 6.0
        [load]
        mass = 1.0
        cable_length = 2.0
        [initial]
        position = [0.0, 0.0, -3.0]
        load_offset = [-1.2, 0.5]
        [reference]
        kind = "hover"
        position = [0.0, 0.0, -3.0]
        """,
    # 2 kg on a 2 m cable swung 1.2 m out, higher up (the LQR touches the ground here).
    "heavy_long_cable": """
        duration = 6.0
        [load]
        mass = 2.0
        cable_length = 2.0
        [initial]
        position = [0.0, 0.0, -3.0]
        load_offset = [1.2, 0.0]
        [reference]
        kind = "hover"
        position = [0.0, 0.0, -3.0]
        """,
    # A load circle on a long cable, slower than the paper's.
    "long_cable_circle": """
        duration = 8.0
        [load]
        cable_length = 2.0
        [initial]
        position = [0.0, 0.0, -3.0]
        [reference]
        kind = "load_circle"
        position = [0.0, 0.0, -3.0]
        radius = 0.8
        period = 3.5
        """,
    # A smaller, slower load circle (the LQR loses this one on the paper-era loop).
    "small_slow_circle": """
        duration = 8.0
        [reference]
        kind = "load_circle"
        radius = 0.5
        period = 4.0
        """,
    # A fast circle on a short cable with a lighter load.
    "fast_circle": """
        duration = 6.0
        [load]
        mass = 1.0
        cable_length = 1.0
        [reference]
        kind = "load_circle"
        radius = 0.6
        period = 2.0
        """,
    # A gust from the side and a little from the front, rising in 1 s.
    "side_gust": """
        duration = 6.0
        [reference]
        kind = "hover"
        [gust]
        start_time = 1.0
        amplitude = [1.0, -5.0, 0.0]
        rise_time = 1.0
        """,
    # A 6 m figure-eight in 10 s (peak speed 1.9 m/s), 1.2 kg on 1.2 m.
    "figure_eight": """
        duration = 12.0
        [load]
        mass = 1.2
        cable_length = 1.2
        [initial]
        position = [0.0, 0.0, -2.5]
        [reference]
        kind = "figure_eight"
        centre = [0.0, 0.0, -2.5]
        size = 6.0
        period = 10.0
        start_time = 1.0
        """,
}


def _scenario(tmp_path: Path, name: str, text: str):
    path = tmp_path / f"{name}.toml"
    path.write_text("\n".join(line.strip() for line in text.splitlines()) + "\n")
    return load_scenario(path)


@pytest.mark.parametrize("name", sorted(UNSEEN))
def test_nmpc_flies_an_unseen_scenario_to_the_end_within_table_1(tmp_path: Path,
                                                                  name: str) -> None:
    scenario = _scenario(tmp_path, name, UNSEEN[name])
    # Every case is one the motors allow (the check's own verdict, not an assumption).
    assert all(need.needed <= need.motors for need in thrust_needs(scenario))
    run = fly(scenario, "nmpc", progress=False)
    m = run.metrics
    assert run.stopped is None, run.stopped
    steps = len(run.solve_times)
    assert steps >= scenario.duration / scenario.nmpc.control_period - 1
    assert m["solver_failures"] <= 0.01 * steps
    assert m["constraint_violations"] == 0
    assert m["ground_contact_s"] is None
    assert m["min_cable_tension_n"] > 0.0 and m["slack_events"] == 0


def test_feasibility_check_names_what_the_motors_cannot_give(tmp_path: Path) -> None:
    # 3 kg on the X-4: hover needs (4 + 3) 9.81 = 68.7 N, the motors give 62.9 N.
    heavy = _scenario(tmp_path, "too_heavy", UNSEEN["heavy_load_little_margin"].replace(
        "mass = 2.0", "mass = 3.0"))
    warnings = feasibility_warnings(heavy)
    assert len(warnings) == 1 and "68.7 N" in warnings[0] and "no controller" in warnings[0]
    # The paper's scenario 4 needs 62.1 N (99 % of the motors): flyable, but beyond the NMPC's
    # planned bound that keeps the torque reserve, so it is told it will fall short.
    circle = _scenario(tmp_path, "circle", """
        duration = 9.0
        [reference]
        kind = "load_circle"
        radius = 1.0
        period = 3.0
        """)
    (warning,) = feasibility_warnings(circle)
    assert "62.1 N" in warning and "torque reserve" in warning
    # The unseen cases above draw no warning at all.
    for name, text in UNSEEN.items():
        assert feasibility_warnings(_scenario(tmp_path, name, text)) == [], name


@pytest.mark.parametrize("radius, period, cable", [(1.0, 3.0, 1.5), (0.5, 4.0, 1.5),
                                                   (0.6, 2.0, 1.0)])
def test_load_circle_thrust_is_the_prediction_models_steady_circle(model, radius, period,
                                                                   cable) -> None:
    """On the steady circle the check assumes (quad and load in phase, thrust tilted in the
    plane of the cable), the prediction model's accelerations are the circle's centripetal
    ones: an independent check of the conical-pendulum algebra in feasibility.py."""
    import dataclasses
    import math

    import numpy as np

    from slung_drake.simulation.feasibility import load_circle_thrust

    model = dataclasses.replace(model, cable_length=cable)
    M, m, g = model.quad_mass, model.load_mass, model.gravity
    w = 2.0 * math.pi / period
    thrust = load_circle_thrust(M, m, cable, g, radius, period)
    load_radius = g * radius / math.sqrt(cable**2 - radius**2) / w**2
    quad_radius = load_radius - radius
    pitch = math.asin(math.sqrt(thrust**2 - ((M + m) * g) ** 2) / thrust)
    # At angle 0 of the circle: quad at (R_q, 0), moving +y; load offset (rho, 0), moving +y.
    P = PredictionState
    x = np.zeros(P.SIZE)
    x[P.X], x[P.VY], x[P.THETA] = quad_radius, w * quad_radius, pitch
    x[P.R], x[P.S_DOT] = radius, w * radius
    xdot = model.derivatives(x, np.array([0.0, 0.0, -thrust]))
    # Round-off only (a handful of float operations on O(1-60) numbers).
    np.testing.assert_allclose(xdot[P.VELOCITY], [-w**2 * quad_radius, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(xdot[P.LOAD_RATE], [-w**2 * radius, 0.0], atol=1e-9)
