"""The geometric controller (docs/controllers.md#geometric): the flatness map against the
prediction model, the blended flat reference, the gains' closed-loop analysis, and flights
on the detailed plant."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from slung_drake.control.flatness import Jet, flat_point
from slung_drake.control.geometric import GeometricGains, closed_loop_poles
from slung_drake.control.reference import (
    FLAT_BLEND,
    ConstantReference,
    FigureEightReference,
    LoadCircleReference,
    WaypointReference,
)
from slung_drake.params import ControlConstraints
from slung_drake.scenario import load_scenario, resolve_scenario
from slung_drake.simulation.flight import fly

#: Round-off bound of the issue: the map's arithmetic is a few hundred float operations on
#: O(1-100) numbers, ~1e-13 at worst; 1e-9 leaves room without hiding a wrong term (a
#: missing term would be O(1)).
TOL = 1e-9


def _assert_flat(model, load: np.ndarray) -> None:
    point = flat_point(model, load)
    np.testing.assert_allclose(model.derivatives(point.state, point.input), point.state_rate,
                               rtol=0.0, atol=TOL)
    # the state is a real one: the load on the cable, hanging below the quad
    assert point.tension > 0.0 and point.state[8] ** 2 + point.state[9] ** 2 < 1.5**2


@pytest.mark.parametrize("t", [0.0, 0.37, 1.1, 2.9])
def test_flatness_map_along_a_load_circle(model, t: float) -> None:
    """The paper's scenario-4 circle on the load itself: radius 1 m, period 3 s."""
    _assert_flat(model, LoadCircleReference([0.0, 0.0, -2.0], 1.0, 3.0).flat_output(t, 1.5))


@pytest.mark.parametrize("t", [0.0, 0.25, 0.5, 1.0])
def test_flatness_map_along_a_polynomial_segment(model, t: float) -> None:
    """A random degree-7 polynomial load path (every derivative 1..5 nonzero)."""
    coefficients = np.random.default_rng(7).normal(scale=0.4, size=(8, 3))
    paths = [np.polynomial.Polynomial(coefficients[:, i]) for i in range(3)]
    load = np.array([[p.deriv(k)(t) if k else p(t) for p in paths] for k in range(6)])
    _assert_flat(model, load)


def test_flatness_map_at_hover_is_the_hover_point(model) -> None:
    flat = ConstantReference(model.hover_state((1.0, 2.0, -3.0))).flat_output(0.0, 1.5)
    point = flat_point(model, flat)
    # M g + m g against (M + m) g: one rounding of a 54 N product apart (~7e-15)
    np.testing.assert_allclose(point.state, model.hover_state((1.0, 2.0, -3.0)), atol=1e-12)
    np.testing.assert_allclose(point.input, model.hover_input(), rtol=0.0, atol=1e-12)


def test_jets_follow_the_chain_rule() -> None:
    """asin, atan2, sqrt and division of jets against closed-form derivatives of
    f(t) = 0.3 + 0.2 t + 0.1 t^2 at t = 0 (exact up to round-off)."""
    f = Jet(np.array([0.3, 0.2, 0.1, 0.0]))
    g = f.asin()  # asin(f)' = f' / sqrt(1 - f^2)
    assert g.derivative(1) == pytest.approx(0.2 / np.sqrt(1 - 0.09), abs=1e-15)
    # (f / sqrt(f))'' = (sqrt f)'' = f''/(2 sqrt f) - f'^2 / (4 f^1.5)
    h = f / f.sqrt()
    assert h.derivative(2) == pytest.approx(0.2 / (2 * np.sqrt(0.3)) - 0.04 / (4 * 0.3**1.5),
                                            abs=1e-14)
    angle = Jet.atan2(f, 1.0 + f * 0.0)  # atan(f)' = f' / (1 + f^2)
    assert angle.derivative(1) == pytest.approx(0.2 / 1.09, abs=1e-15)


def test_blended_waypoints_are_c4_and_cut_corners_as_stated() -> None:
    reference = WaypointReference([[0, 0, -2], [5, 0, -3], [5, 5, -4]], 5.0, 1.0)
    h = 2e-3
    t = np.arange(5.0, 7.0, h)  # the corner at 6 s and both ends of its blend
    flat = np.array([reference.flat_output(s, 1.5) for s in t])
    for order in range(5):  # derivative k+1 is the time derivative of k (central differences)
        slope = (flat[2:, order] - flat[:-2, order]) / (2 * h)
        scale = np.abs(flat[:, order + 1]).max()
        # O(h^2 |p^(k+3)|) truncation; k^(4) has jumps at +-w, so the 5th derivative is only
        # continuous (its difference quotient errs by O(h |jump|))
        bound = 1e-4 * scale if order < 3 else 5e-3 * scale
        assert np.abs(slope - flat[1:-1, order + 1]).max() < bound, order
    # On a straight side farther than w from a corner: the reference itself.
    straight = reference.flat_output(3.5, 1.5)
    np.testing.assert_allclose(straight[0], reference.at(3.5)[:3] + [0, 0, 1.5], atol=1e-12)
    np.testing.assert_allclose(straight[1], [1.0, 0.0, -0.2], atol=1e-12)
    # The corner at t = 6 s (velocity jump |dv| = sqrt(1 + 1)) is cut by (63/512)|dv| w.
    corner = reference.flat_output(6.0, 1.5)[0] - (reference.at(6.0)[:3] + [0, 0, 1.5])
    assert np.linalg.norm(corner) == pytest.approx(63 / 512 * np.sqrt(2) * FLAT_BLEND, rel=1e-9)


def test_blended_figure_eight_starts_from_rest() -> None:
    reference = FigureEightReference([0.0, 0.0, -2.5], 6.0, 10.0, start_time=1.0)
    before = reference.flat_output(1.0 - FLAT_BLEND, 1.2)
    np.testing.assert_allclose(before[1:], 0.0, atol=1e-12)  # at rest until the blend begins
    assert np.abs(reference.flat_output(1.0, 1.2)[1]).max() > 0.1  # moving by the start


def test_gains_give_a_damped_cascade_with_the_attitude_loop(model, vehicle, env) -> None:
    """docs/controllers.md#gains: the documented defaults' least damping ratio and slowest
    decay on the linearised loop, with the attitude loop's 20 rad/s, damping 0.8."""
    constraints = ControlConstraints.for_vehicle(vehicle, env)
    poles = closed_loop_poles(model, GeometricGains(), constraints)
    damping = -poles.real / np.abs(poles)
    assert len(poles) == 16
    assert damping.min() == pytest.approx(0.55, abs=0.01)
    assert -poles.real.max() == pytest.approx(0.92, abs=0.01)
    # the previous analysis step: k_R = 6 /s loses damping through the attitude loop
    faster = closed_loop_poles(model, GeometricGains(attitude_rate=6.0), constraints)
    assert (-faster.real / np.abs(faster)).min() < 0.4


# Flights on the detailed plant ------------------------------------------------------------
@pytest.fixture(scope="module")
def paper_flights():
    """The issue's two targets, flown in full with geometric and the LQR."""
    flights = {}
    for name in ("waypoint_square", "load_circle"):
        scenario = load_scenario(resolve_scenario(name))
        flights[name] = {c: fly(scenario, c, progress=False) for c in ("geometric", "lqr")}
    return flights


def test_geometric_tracks_the_waypoint_circuit_better_than_the_lqr(paper_flights) -> None:
    runs = paper_flights["waypoint_square"]
    assert runs["geometric"].stopped is None
    ours, lqr = (runs[c].metrics for c in ("geometric", "lqr"))
    assert ours["rmsd_quad_m"] < lqr["rmsd_quad_m"]  # measured 0.130 against 0.248 m
    assert ours["ground_contact_s"] is None and ours["constraint_violations"] == 0


def test_geometric_tracks_the_load_circle_better_than_the_lqr(paper_flights) -> None:
    runs = paper_flights["load_circle"]
    assert runs["geometric"].stopped is None
    ours, lqr = (runs[c].metrics for c in ("geometric", "lqr"))
    assert ours["rmsd_load_m"] < lqr["rmsd_load_m"]  # measured 0.732 against 1.063 m
    assert ours["ground_contact_s"] is None


def _unseen() -> dict[str, str]:
    from test_unseen_flights import UNSEEN

    return UNSEEN


@pytest.mark.parametrize("name", [*sorted(_unseen()), "load_displacement", "wind_gust"])
def test_geometric_flies_other_flights_without_ground_contact(tmp_path: Path,
                                                             name: str) -> None:
    """The unseen flights and the other two paper scenarios, their first 3 s (the initial
    swing's worst, the gust's rise; full lengths measured in docs/controllers.md: all fly to
    the end)."""
    if name in _unseen():
        path = tmp_path / f"{name}.toml"
        path.write_text("\n".join(line.strip() for line in _unseen()[name].splitlines()))
        scenario = load_scenario(path)
    else:
        scenario = load_scenario(resolve_scenario(name))
    scenario = dataclasses.replace(scenario, duration=min(scenario.duration, 3.0))
    run = fly(scenario, "geometric", progress=False)
    assert run.stopped is None, run.stopped
    m = run.metrics
    assert m["ground_contact_s"] is None and m["slack_events"] == 0
    assert m["constraint_violations"] == 0
