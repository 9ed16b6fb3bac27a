"""``FlightRecord``: one flight's time histories, the single record the plots and the replay draw.

The runner builds one per controller from its
:class:`~slung_drake.simulation.closed_loop.SimulationResult`
(:func:`slung_drake.simulation.flight.flight_record`); :mod:`slung_drake.report.plots` draws its
positions,
commands, wind and drag, :mod:`slung_drake.view.scene` its positions, attitude and the
NMPC's predicted paths. A reference is a record too (:func:`reference_record`): positions only.

Frames and units: the paper's inertial frame I, x forward/north, y right/east, **z down**, SI
units; attitude as ZYX Euler angles ``R_IB = Rz(psi) Ry(theta) Rx(phi)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slung_drake.control.reference import Reference
from slung_drake.layouts import PredictionState
from slung_drake.params import LoadParams, ParameterError, checked_array, checked_times
from slung_drake.physics.dynamics import load_positions

__all__ = ["FlightRecord", "reference_record"]



@dataclass(frozen=True, eq=False)
class FlightRecord:
    """A flight's (or a reference's) histories on one time grid of K samples, in I (z down).

    Attributes:
        t: sample times (K,) [s], strictly increasing.
        quad_position: quad CoG (K, 3) [m].
        load_position: load (K, 3) [m].
        quad_euler: optional (phi, theta, psi) (K, 3) [rad]; the replay needs it.
        inputs: optional top-level commands (K, 3) = (phi_dot, theta_dot [rad/s], T [N]).
        wind_velocity: optional wind (K, 3) [m/s].
        quad_drag: optional drag force on the vehicle (K, 3) [N].
        load_drag: optional drag force on the load (K, 3) [N].
        predicted_quad: optional NMPC-predicted quad positions (K, N + 1, 3) [m] per sample.
        predicted_load: optional NMPC-predicted load positions (K, N + 1, 3) [m] per sample.
        slack: optional (K,) flags, 1 while the cable is slack (the plots shade those
            intervals, the replay draws the cable differently).

    Every array is checked on construction (finite, the shape above); a wrong one raises
    :class:`~slung_drake.params.ParameterError` naming the field and the shape allowed.
    """

    t: np.ndarray
    quad_position: np.ndarray
    load_position: np.ndarray
    quad_euler: np.ndarray | None = None
    inputs: np.ndarray | None = None
    wind_velocity: np.ndarray | None = None
    quad_drag: np.ndarray | None = None
    load_drag: np.ndarray | None = None
    predicted_quad: np.ndarray | None = None
    predicted_load: np.ndarray | None = None
    slack: np.ndarray | None = None

    #: The optional (K, 3) histories.
    HISTORIES = ("quad_euler", "inputs", "wind_velocity", "quad_drag", "load_drag")
    #: The optional (K, N + 1, 3) predicted paths.
    PREDICTIONS = ("predicted_quad", "predicted_load")

    def __post_init__(self) -> None:
        owner = type(self).__name__
        t = checked_times(owner, self.t, 1)
        k = t.size
        fixed = {"t": t}
        for name in ("quad_position", "load_position") + self.HISTORIES:
            value = getattr(self, name)
            if value is not None:
                fixed[name] = checked_array(owner, name, value, (k, 3))
        for name in self.PREDICTIONS:
            value = getattr(self, name)
            if value is not None:
                fixed[name] = checked_array(owner, name, value, (k, None, 3))
                if fixed[name].shape[1] < 2:
                    raise ParameterError(
                        f"{owner}.{name} has {fixed[name].shape[1]} point(s) per sample; "
                        "allowed: at least 2 (N + 1 with N >= 1)", name)
        if self.slack is not None:
            slack = checked_array(owner, "slack", self.slack, (k,))
            if not np.all((slack == 0.0) | (slack == 1.0)):
                raise ParameterError(f"{owner}.slack has values other than 0 and 1; allowed: "
                                     "flags, 1 while the cable is slack", "slack")
            fixed["slack"] = slack
        for name, value in fixed.items():
            object.__setattr__(self, name, value)

    def slack_intervals(self) -> list[tuple[float, float]]:
        """The slack intervals ``(start, end)`` [s] on the sample grid (empty without
        ``slack``): from the first sample slack to the first taut one after it."""
        if self.slack is None or not np.any(self.slack):
            return []
        flags = np.concatenate([[0.0], self.slack, [0.0]])
        starts = np.nonzero(np.diff(flags) > 0)[0]
        ends = np.nonzero(np.diff(flags) < 0)[0]
        t = self.t
        return [(float(t[a]), float(t[min(b, t.size - 1)])) for a, b in zip(starts, ends)]

    @property
    def altitude(self) -> np.ndarray:
        """Quad altitude ``-z`` (K,) [m]."""
        return -self.quad_position[:, 2]

    @property
    def load_altitude(self) -> np.ndarray:
        """Load altitude ``-z_load`` (K,) [m]; 0 is the ground."""
        return -self.load_position[:, 2]

    @property
    def load_offset(self) -> np.ndarray:
        """Load position relative to the quad CoG, ``(r, s, zeta)`` (K, 3) [m]."""
        return self.load_position - self.quad_position


def reference_record(reference: Reference, t: np.ndarray, load: LoadParams = LoadParams()
                     ) -> FlightRecord:
    """The reference's quad and load positions at times ``t`` (K,) [s], as a record.

    The load reference is the quad reference plus ``(r*, s*, zeta*)``
    (:func:`slung_drake.physics.dynamics.load_positions`). A reference that puts the load beyond the
    cable's sphere, ``r*^2 + s*^2 > l^2``, raises ParameterError.
    """
    t = checked_array("reference_record", "t", t, (None,))
    states = np.stack([reference.at(float(tk)) for tk in t])
    r, s = states[:, PredictionState.R], states[:, PredictionState.S]
    if np.any(r * r + s * s > load.cable_length**2):
        raise ParameterError(
            "reference_record: the reference load offset reaches r^2 + s^2 > l^2 = "
            f"{load.cable_length**2:g} m^2; allowed: r^2 + s^2 <= l^2")
    return FlightRecord(t, states[:, PredictionState.POSITION],
                        load_positions(states, load.cable_length))
