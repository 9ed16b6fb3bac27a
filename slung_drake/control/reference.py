"""Reference trajectories for the top-level controllers, and a Drake source that plays them.

A reference gives the desired 12-state (prediction-model layout,
:class:`slung_drake.layouts.PredictionState`; inertial frame, z down) as a function of time.
The LQR uses one point per instant (``at``); the NMPC uses the whole horizon (``sample``); the
geometric controller the load's flat output, its position and first five derivatives
(``flat_output``, docs/controllers.md#the-flat-reference). All reach their controller through
the diagram only: :class:`ReferenceSource` outputs the point (``"reference"``), for a
controller that plans ahead the samples over its horizon (``"reference_preview"``, on a
:class:`PreviewGrid`), and for a flatness-based one the flat output (``"flat_reference"``).

The flat output is the load position the reference asks for, ``p_L = p + (r, s, zeta)``
(``zeta = sqrt(l^2 - r^2 - s^2)`` on the controller's cable ``l``), and its derivatives 1 to
:data:`FLAT_ORDER`: the quad's attitude depends on the 4th and the commanded rates on the
5th, so it must be C^4. Hover, the load circle and a figure-eight with a ``ramp_time`` are
smooth as they are (the circle from its start on, as the paper flies it); waypoints and the
figure-eight without a ramp, whose velocity jumps at the corners and at the start, are
blended there by convolution with the kernel ``k(tau) = 315 / (256 w) (1 - (tau / w)^2)^4``
on ``|tau| <= w`` (:data:`FLAT_BLEND`): C^3 with unit integral, so the blended path is C^4
with a continuous 5th derivative, equal to the reference wherever it is straight (farther
than w from a corner) and cutting a corner by ``(63 / 512) |dv| w`` [m] at most (|dv| the
velocity jump). Every RMSD is still measured against the reference itself (``at``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from slung_drake.layouts import NUM_PREDICTION_STATES, PredictionState
from slung_drake.physics.dynamics import load_depth

__all__ = ["Reference", "ConstantReference", "WaypointReference", "LoadCircleReference",
           "FigureEightReference", "PreviewGrid", "ReferenceSource", "WAYPOINT_PROFILES",
           "FLAT_ORDER", "FLAT_REFERENCE_SIZE", "FLAT_BLEND", "blend_kernel", "YawSchedule",
           "YAW_ORDER", "TEAM_FLAT_REFERENCE_SIZE", "TeamReferenceSource", "team_flat_reference"]

#: Highest derivative of the load position in a flat output (the commanded rates need it).
FLAT_ORDER = 5
#: Length of the ``"flat_reference"`` port: (p_L, p_L', ..., p_L^(5)), each (x, y, z) in I.
FLAT_REFERENCE_SIZE = 3 * (FLAT_ORDER + 1)
#: Half-width w [s] of the corner blend (module docstring). The flat map turns the blend's
#: 4th derivative (~ |dv| / w^3) into quad acceleration, so w sets the thrust and rates the
#: feed-forward asks for; on the waypoint circuit (1 m/s, 90-degree corners) the strongest
#: planned thrust is 89.6 / 58.6 / 56.0 / 55.4 N for w = 0.5 / 0.75 / 1.0 / 1.25 s:
#: 1.0 s is the shortest of these whose plan stays inside the NMPC's thrust bound with its
#: torque reserve (58.4 N; the X-4's motors give 62.9 N), docs/controllers.md.
FLAT_BLEND = 1.0
_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(7)  # exact to degree 13
_KERNEL = np.polynomial.Polynomial([1.0, 0.0, -1.0]) ** 4 * (315.0 / 256.0)  # in u = tau / w
_KERNEL_DERIVATIVES = tuple(_KERNEL.deriv(k) if k else _KERNEL for k in range(FLAT_ORDER))


def blend_kernel(tau: np.ndarray, order: int, blend: float = FLAT_BLEND) -> np.ndarray:
    """The ``order``-th derivative (0..FLAT_ORDER - 1) of the blend kernel k (module
    docstring) at ``tau`` [s] (0 outside ``|tau| <= blend``) [1/s^(order + 1)]."""
    u = np.asarray(tau, dtype=float) / blend
    values = _KERNEL_DERIVATIVES[order](u) / blend ** (order + 1)
    return np.where(np.abs(u) <= 1.0, values, 0.0)


def _load_point(state: np.ndarray, cable_length: float) -> np.ndarray:
    """The load position [m] of a reference state (12,) on a cable of ``cable_length``."""
    r, s = state[PredictionState.R], state[PredictionState.S]
    return state[PredictionState.POSITION] + np.array([r, s, load_depth(r, s, cable_length)])


class Reference(ABC):
    """The desired state over time."""

    @abstractmethod
    def at(self, t: float) -> np.ndarray:
        """Desired state (12,) at time ``t`` [s]."""

    def sample(self, t0: float, step: float, count: int) -> np.ndarray:
        """Desired states at ``t0 + k step`` for k = 0..count-1, shape (count, 12)."""
        return np.stack([self.at(t0 + k * step) for k in range(count)])

    def knots(self) -> tuple[float, ...]:
        """Times [s] where the reference is not smooth (a jump in a derivative below the
        FLAT_ORDER-th); a reference with knots is blended (:meth:`flat_output`)."""
        return ()

    def positions(self, times: np.ndarray) -> np.ndarray:
        """The reference's positions (K, 3) [m] in I at ``times`` (K,) [s] (a path to draw)."""
        return np.stack([self.at(t)[PredictionState.POSITION] for t in times])

    def flat_output(self, t: float, cable_length: float) -> np.ndarray:
        """The load's flat output at ``t`` [s] (module docstring): (FLAT_ORDER + 1, 3), row k
        the k-th derivative of the load position in I [m/s^k].

        A reference with :meth:`knots` is blended (module docstring) everywhere, so that the
        flat output is one smooth function of time: the convolution by Gauss-Legendre
        quadrature over ``|tau| <= FLAT_BLEND``, split at the knots so that every piece is
        smooth (exact for a piecewise polynomial path up to degree 5): derivative k <= 4 is
        ``p * k^(k)``, the 5th ``p' * k^(4)`` (k in C^3, so boundary terms vanish). One
        without knots gives its own derivatives."""
        knots = self.knots()
        if not knots:
            return self._smooth_flat_output(t, cable_length)
        w = FLAT_BLEND
        out = np.zeros((FLAT_ORDER + 1, 3))
        edges = np.array(sorted({-w, w, *(t - k for k in knots if abs(t - k) < w)}))
        for a, b in zip(edges[:-1], edges[1:]):
            taus = 0.5 * (b - a) * _GAUSS_NODES + 0.5 * (a + b)
            weights = 0.5 * (b - a) * _GAUSS_WEIGHTS
            states = [self.at(t - tau) for tau in taus]
            points = np.array([_load_point(x, cable_length) for x in states])
            rates = np.array([x[PredictionState.VELOCITY] for x in states])
            for order in range(FLAT_ORDER):
                out[order] += (weights * blend_kernel(taus, order, w)) @ points
            out[FLAT_ORDER] += (weights * blend_kernel(taus, FLAT_ORDER - 1, w)) @ rates
        return out

    def _smooth_flat_output(self, t: float, cable_length: float) -> np.ndarray:
        """:meth:`flat_output` of a reference without knots, which must give its own."""
        raise NotImplementedError(f"{type(self).__name__} gives no flat output")


class ConstantReference(Reference):
    """A fixed set point, e.g. hover with the load at rest."""

    def __init__(self, state: Sequence[float]) -> None:
        state = np.asarray(state, dtype=float)
        if state.shape != (NUM_PREDICTION_STATES,) or not np.all(np.isfinite(state)):
            raise ValueError(f"reference state must be {NUM_PREDICTION_STATES} finite numbers, "
                             f"got {state}")
        self._state = state

    def at(self, t: float) -> np.ndarray:
        return self._state.copy()

    def sample(self, t0: float, step: float, count: int) -> np.ndarray:
        return np.tile(self._state, (count, 1))

    def _smooth_flat_output(self, t: float, cable_length: float) -> np.ndarray:
        out = np.zeros((FLAT_ORDER + 1, 3))
        out[0] = _load_point(self._state, cable_length)
        return out


#: Time profiles along each waypoint segment (:class:`WaypointReference`).
WAYPOINT_PROFILES: tuple[str, ...] = ("constant_speed", "minimum_jerk")


class WaypointReference(Reference):
    """Straight segments between waypoints, then hold the last waypoint.

    The quad is at ``waypoints[0]`` until ``start_time``, takes ``segment_time`` seconds per
    segment, and holds the last point afterwards. ``profile`` sets the motion along a segment:

    * ``"constant_speed"``: the paper-era reading, constant velocity along each side, so the
      velocity jumps at every corner (an infinite acceleration no vehicle can follow);
    * ``"minimum_jerk"``: rest to rest along each side, ``s(tau) = 10 tau^3 - 15 tau^4 +
      6 tau^5`` of the side length with ``tau`` the fraction of ``segment_time`` (velocity and
      acceleration continuous, zero at the waypoints; peak speed 1.875 x the mean).

    Velocities are the profile's (zero while holding); the load reference is no swing
    (r = s = 0) and the attitude reference level.
    """

    def __init__(self, waypoints: Sequence[Sequence[float]], segment_time: float,
                 start_time: float = 0.0, profile: str = "constant_speed") -> None:
        points = np.asarray(waypoints, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
            raise ValueError(f"waypoints must be a non-empty list of [x, y, z], got {waypoints}")
        if not (np.all(np.isfinite(points)) and segment_time > 0 and start_time >= 0):
            raise ValueError("waypoints must be finite, segment_time > 0 and start_time >= 0")
        if profile not in WAYPOINT_PROFILES:
            raise ValueError(f"profile = {profile!r} is invalid; allowed: "
                             + ", ".join(map(repr, WAYPOINT_PROFILES)))
        self.waypoints, self.segment_time, self.start_time = points, segment_time, start_time
        self.profile = profile

    @property
    def end_time(self) -> float:
        """Time the last waypoint is reached [s]."""
        return self.start_time + self.segment_time * (len(self.waypoints) - 1)

    def _along(self, tau: float) -> tuple[float, float]:
        """Fraction of the segment covered and its rate [1/s] at segment fraction ``tau``."""
        if self.profile == "constant_speed":
            return tau, 1.0 / self.segment_time
        return (tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2),
                30.0 * tau**2 * (1.0 - tau) ** 2 / self.segment_time)

    def knots(self) -> tuple[float, ...]:
        """The waypoint times (the start, every corner, the end): the velocity (constant
        speed) or the jerk (minimum jerk) jumps there."""
        return tuple(self.start_time + k * self.segment_time for k in range(len(self.waypoints)))

    def at(self, t: float) -> np.ndarray:
        x = np.zeros(NUM_PREDICTION_STATES)
        segments = len(self.waypoints) - 1
        progress = (t - self.start_time) / self.segment_time
        if segments == 0 or progress <= 0:
            x[PredictionState.POSITION] = self.waypoints[0]
        elif progress >= segments:
            x[PredictionState.POSITION] = self.waypoints[-1]
        else:
            k = int(progress)
            a, b = self.waypoints[k], self.waypoints[k + 1]
            covered, rate = self._along(progress - k)
            x[PredictionState.POSITION] = a + covered * (b - a)
            x[PredictionState.VELOCITY] = rate * (b - a)
        return x


class LoadCircleReference(Reference):
    """Quad holds ``position``; the load follows a circle of ``radius`` with ``period``.

    ``r* = R cos(2 pi (t - t0) / P)``, ``s* = R sin(2 pi (t - t0) / P)`` and their rates, from
    ``start_time`` t0 on (load at rest straight below before it).
    """

    def __init__(self, position: Sequence[float], radius: float, period: float,
                 start_time: float = 0.0) -> None:
        position = np.asarray(position, dtype=float)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise ValueError(f"position must be 3 finite numbers, got {position}")
        if not (radius > 0 and period > 0 and start_time >= 0):
            raise ValueError("radius and period must be > 0 and start_time >= 0")
        self.position, self.radius, self.period = position, radius, period
        self.start_time = start_time

    def at(self, t: float) -> np.ndarray:
        x = np.zeros(NUM_PREDICTION_STATES)
        x[PredictionState.POSITION] = self.position
        if t >= self.start_time:
            omega = 2 * np.pi / self.period
            angle = omega * (t - self.start_time)
            x[PredictionState.R] = self.radius * np.cos(angle)
            x[PredictionState.S] = self.radius * np.sin(angle)
            x[PredictionState.R_DOT] = -self.radius * omega * np.sin(angle)
            x[PredictionState.S_DOT] = self.radius * omega * np.cos(angle)
        return x

    def _smooth_flat_output(self, t: float, cable_length: float) -> np.ndarray:
        """The load on its circle, ``position + (R cos, R sin, sqrt(l^2 - R^2))``, and its
        derivatives ``R w^k (cos, sin)(angle + k pi / 2)``; at rest below before the start."""
        out = np.zeros((FLAT_ORDER + 1, 3))
        out[0] = _load_point(self.at(t), cable_length)
        if t >= self.start_time:
            omega = 2 * np.pi / self.period
            angle = omega * (t - self.start_time)
            for k in range(1, FLAT_ORDER + 1):
                out[k, :2] = self.radius * omega**k * np.array(
                    [np.cos(angle + k * np.pi / 2), np.sin(angle + k * np.pi / 2)])
        return out


#: The phase rate's smooth start (:class:`FigureEightReference` with a ``ramp_time``): the
#: smoothstep of order 4, ``S(u) = 126 u^5 - 420 u^6 + 540 u^7 - 315 u^8 + 70 u^9``, rising
#: from 0 to 1 on [0, 1] with its derivatives 1..4 zero at both ends.
_RAMP = np.polynomial.Polynomial([0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0])
_RAMP_INTEGRAL = _RAMP.integ()  # its integral from 0; 1/2 at u = 1
_RAMP_DERIVATIVES = tuple(_RAMP.deriv(k) for k in range(FLAT_ORDER))  # S, S', ..., S^(4)


def _bell(n: int, k: int, x: Sequence[float]) -> float:
    """The partial Bell polynomial ``B_{n,k}(x_1, ..., x_{n-k+1})`` (``x[i - 1]`` = x_i), the
    weights of Faa di Bruno's formula ``(f o g)^(n) = sum_k f^(k)(g) B_{n,k}(g', g'', ...)``."""
    if n == 0 and k == 0:
        return 1.0
    if n == 0 or k == 0:
        return 0.0
    return sum(math.comb(n - 1, i - 1) * x[i - 1] * _bell(n - i, k - 1, x)
               for i in range(1, n - k + 2))


class FigureEightReference(Reference):
    """A figure-eight (lemniscate of Gerono) at constant altitude, the load kept from swinging.

    ``x = c_x + a sin(phi)``, ``y = c_y + a sin(phi) cos(phi)``, ``z = c_z``, ``a`` the
    half-width [m] (``size`` / 2), along the phase ``phi(t)`` [rad]; before ``start_time``
    the quad holds the centre (where the curve starts and crosses itself). The phase runs at
    ``w = 2 pi / period`` [rad/s]; the speed is greatest at the crossing, ``a w sqrt(2)``
    [m/s] (:attr:`peak_speed`). The velocity reference is the curve's derivative; the load
    reference is no swing.

    * ``ramp_time`` = 0: ``phi = w (t - start_time)``, so the velocity jumps from rest to the
      peak speed at the start (a knot, blended in :meth:`flat_output`).
    * ``ramp_time`` T_r > 0: the phase rate rises smoothly, ``phi' = w S((t - start_time) /
      T_r)`` over the ramp (``S`` the smoothstep of order 4, :data:`_RAMP`), then ``w``; the
      ramp covers half a ramp at full rate, ``phi = w (t - start_time - T_r / 2)`` after it.
      The phase is C^5 (its 6th derivative jumps), so is the path, with no knot: the flat
      output is the path's own derivatives (Faa di Bruno's formula on the phase's).
    """

    def __init__(self, centre: Sequence[float], size: float, period: float,
                 start_time: float = 0.0, ramp_time: float = 0.0) -> None:
        centre = np.asarray(centre, dtype=float)
        if centre.shape != (3,) or not np.all(np.isfinite(centre)):
            raise ValueError(f"centre must be 3 finite numbers, got {centre}")
        if not (size > 0 and period > 0 and start_time >= 0 and ramp_time >= 0):
            raise ValueError("size and period must be > 0, start_time and ramp_time >= 0")
        self.centre, self.size, self.period, self.start_time = centre, size, period, start_time
        self.ramp_time = ramp_time

    @property
    def peak_speed(self) -> float:
        """The speed at the crossing once the phase runs at full rate [m/s]."""
        return 0.5 * self.size * 2.0 * np.pi / self.period * math.sqrt(2.0)

    def phase(self, t: float, order: int = 1) -> np.ndarray:
        """The phase and its derivatives 1..``order`` (at most FLAT_ORDER) at ``t`` [rad,
        rad/s^k], (order + 1,); all zero before the start."""
        out = np.zeros(order + 1)
        elapsed = t - self.start_time
        if elapsed <= 0.0:
            return out
        w, ramp = 2.0 * np.pi / self.period, self.ramp_time
        if elapsed >= ramp:
            out[0] = w * (elapsed - 0.5 * ramp) if ramp else w * elapsed
            out[1] = w
            return out
        u = elapsed / ramp
        out[0] = w * ramp * _RAMP_INTEGRAL(u)
        for k in range(1, order + 1):
            out[k] = w * _RAMP_DERIVATIVES[k - 1](u) / ramp ** (k - 1)
        return out

    def at(self, t: float) -> np.ndarray:
        x = np.zeros(NUM_PREDICTION_STATES)
        x[PredictionState.POSITION] = self.centre
        if t > self.start_time:
            a = 0.5 * self.size
            phase, rate = self.phase(t)
            x[PredictionState.X] += a * np.sin(phase)
            x[PredictionState.Y] += a * np.sin(phase) * np.cos(phase)
            x[PredictionState.VX] = a * rate * np.cos(phase)
            x[PredictionState.VY] = a * rate * np.cos(2.0 * phase)
        return x

    def knots(self) -> tuple[float, ...]:
        """The start, where the velocity jumps from rest to the curve's; none with a ramp."""
        return () if self.ramp_time else (self.start_time,)

    def _smooth_flat_output(self, t: float, cable_length: float) -> np.ndarray:
        """The path's derivatives 1..FLAT_ORDER (the load's, which hangs still below):
        ``x^(n) = sum_k a sin^(k)(phi) B_{n,k}``, ``y = (a / 2) sin(2 phi)``: ``y^(n) = sum_k
        (a / 2) 2^k sin^(k)(2 phi) B_{n,k}`` (``sin^(k)(v) = sin(v + k pi / 2)``, ``B_{n,k}``
        the partial Bell polynomials of the phase's derivatives, :func:`_bell`)."""
        out = np.zeros((FLAT_ORDER + 1, 3))
        out[0] = _load_point(self.at(t), cable_length)
        phase = self.phase(t, FLAT_ORDER)
        a, rates = 0.5 * self.size, phase[1:]
        for n in range(1, FLAT_ORDER + 1):
            for k in range(1, n + 1):
                weight = _bell(n, k, rates)
                out[n, 0] += a * math.sin(phase[0] + k * np.pi / 2) * weight
                out[n, 1] += 0.5 * a * 2.0**k * math.sin(2.0 * phase[0] + k * np.pi / 2) * weight
        return out


@dataclass(frozen=True)
class PreviewGrid:
    """The times a reference preview samples: ``t + k step`` for k = 0 .. count - 1, each
    sample ``width`` numbers (a prediction-model state for one vehicle; a team's
    ``"flat_reference"``, :data:`TEAM_FLAT_REFERENCE_SIZE`, for a team)."""

    step: float  #: sample spacing [s], > 0
    count: int   #: number of samples, >= 1
    width: int = NUM_PREDICTION_STATES  #: numbers per sample

    def __post_init__(self) -> None:
        if not (math.isfinite(self.step) and self.step > 0.0):
            raise ValueError(f"PreviewGrid.step = {self.step!r} s is invalid; allowed: > 0")
        if not (isinstance(self.count, int) and self.count >= 1):
            raise ValueError(f"PreviewGrid.count = {self.count!r} is invalid; allowed: an "
                             "integer >= 1")

    @property
    def size(self) -> int:
        """Length of the preview vector: ``count`` samples of ``width``, node-major."""
        return self.count * self.width

    def times(self, t: float) -> np.ndarray:
        """The sample times from ``t`` [s]: ``t + k step``, (count,)."""
        return t + self.step * np.arange(self.count)


class ReferenceSource(LeafSystem):
    """Plays a :class:`Reference` into the diagram.

    .. pydrake_system::

        name: ReferenceSource
        output_ports:
        - reference
        - reference_preview
        - flat_reference

    Outputs ``"reference"`` (12) = ``reference.at(t)`` and, only when built with a ``preview``
    grid, ``"reference_preview"`` (``preview.size``) = ``reference.sample(t, preview.step,
    preview.count)`` flattened node by node: the reference over a planning horizon from now;
    only when built with a ``flat_cable_length`` [m], ``"flat_reference"``
    (:data:`FLAT_REFERENCE_SIZE`) = ``reference.flat_output(t, flat_cable_length)`` flattened
    derivative by derivative. All depend on time only.
    """

    def __init__(self, reference: Reference, preview: PreviewGrid | None = None,
                 flat_cable_length: float | None = None) -> None:
        super().__init__()
        if not isinstance(reference, Reference):
            raise TypeError(f"reference must be a Reference, got {type(reference).__name__}")
        self.reference = reference
        self.preview = preview
        self.DeclareVectorOutputPort("reference", NUM_PREDICTION_STATES, self._calc,
                                     {self.time_ticket()})
        if preview is not None:
            self.DeclareVectorOutputPort("reference_preview", preview.size,
                                         self._calc_preview, {self.time_ticket()})
        self.flat_cable_length = flat_cable_length
        if flat_cable_length is not None:
            self.DeclareVectorOutputPort(
                "flat_reference", FLAT_REFERENCE_SIZE, lambda context, output: output.SetFromVector(
                    reference.flat_output(context.get_time(), flat_cable_length).reshape(-1)),
                {self.time_ticket()})

    def _calc(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self.reference.at(context.get_time()))

    def _calc_preview(self, context: Context, output: BasicVector) -> None:
        grid = self.preview
        output.SetFromVector(
            self.reference.sample(context.get_time(), grid.step, grid.count).reshape(-1))


#: Highest derivative of the payload's yaw a team controller reads (its attitude feed-forward).
YAW_ORDER = 2
#: Length of a team's ``"flat_reference"``: the payload's flat output
#: (:data:`FLAT_REFERENCE_SIZE`) then ``(psi, psi', psi'')`` [rad, rad/s, rad/s^2].
TEAM_FLAT_REFERENCE_SIZE = FLAT_REFERENCE_SIZE + YAW_ORDER + 1


def team_flat_reference(flat_output: np.ndarray, yaw: tuple[float, float, float] = (0.0, 0.0,
                                                                                    0.0)
                        ) -> np.ndarray:
    """The team's ``"flat_reference"`` (:data:`TEAM_FLAT_REFERENCE_SIZE`): the payload's flat
    output ((FLAT_ORDER + 1, 3), :meth:`Reference.flat_output`, row-major) followed by
    ``(psi_d, psi_d', psi_d'')`` [rad, rad/s, rad/s^2]."""
    flat = np.asarray(flat_output, dtype=float)
    if flat.shape != (FLAT_ORDER + 1, 3):
        raise ValueError(f"flat_output must be ({FLAT_ORDER + 1}, 3), got {flat.shape}")
    return np.concatenate([flat.reshape(-1), np.asarray(yaw, dtype=float)])



class YawSchedule:
    """A payload's yaw over time from ``(t, yaw)`` knots [s, rad], smoothed to C^4.

    Linear between knots, held before the first and after the last, then blended like a
    waypoint path (module docstring): the convolution with the kernel ``k`` on ``|tau| <= w``
    (:data:`FLAT_BLEND`), exact by Gauss-Legendre quadrature on each piece between kinks, so
    the yaw has continuous derivatives to the 4th and equals the linear schedule wherever it
    is farther than w from a knot. No knots: yaw 0."""

    def __init__(self, knots: Sequence[tuple[float, float]] = ()) -> None:
        knots = tuple((float(a), float(b)) for a, b in knots)
        if any(b[0] <= a[0] for a, b in zip(knots, knots[1:])):
            raise ValueError(f"yaw knots {knots} must have increasing times")
        self.knots = knots

    def raw(self, t: float) -> float:
        """The unsmoothed, piecewise-linear yaw at ``t`` [rad]."""
        if not self.knots:
            return 0.0
        times, yaws = zip(*self.knots)
        return float(np.interp(t, times, yaws))

    def at(self, t: float) -> np.ndarray:
        """``(psi, psi', psi'')`` at ``t`` [rad, rad/s, rad/s^2]: the smoothed yaw."""
        out = np.zeros(YAW_ORDER + 1)
        if not self.knots:
            return out
        w = FLAT_BLEND
        edges = np.array(sorted({-w, w, *(t - k for k, _ in self.knots if abs(t - k) < w)}))
        for a, b in zip(edges[:-1], edges[1:]):
            taus = 0.5 * (b - a) * _GAUSS_NODES + 0.5 * (a + b)
            weights = 0.5 * (b - a) * _GAUSS_WEIGHTS
            values = np.array([self.raw(t - tau) for tau in taus])
            for order in range(YAW_ORDER + 1):
                out[order] += (weights * blend_kernel(taus, order, w)) @ values
        return out


class TeamReferenceSource(LeafSystem):
    """Plays a team's reference into the diagram: the payload's position from a
    :class:`Reference` (its positions are the payload's) and the yaw from a
    :class:`YawSchedule`.

    .. pydrake_system::

        name: TeamReferenceSource
        output_ports:
        - flat_reference
        - payload_reference
        - reference_preview

    Outputs ``"flat_reference"`` (:data:`TEAM_FLAT_REFERENCE_SIZE`): the payload's position and
    its derivatives 1..5 (``reference.flat_output(t, 0)``, blended at the corners, the cable
    length 0 since the reference's positions are the payload's) flattened derivative by
    derivative, then ``(psi, psi', psi'')``; ``"payload_reference"`` (4): the unblended
    reference ``(x, y, z, psi)`` [m, rad], what the RMSDs are measured against; and, only when
    built with a ``preview`` grid (of width :data:`TEAM_FLAT_REFERENCE_SIZE`),
    ``"reference_preview"`` (``preview.size``): the flat reference at ``t + k step``, node by
    node, for a controller that plans ahead (the team NMPC). All depend on time only.
    """

    def __init__(self, reference: Reference, yaw: YawSchedule,
                 preview: PreviewGrid | None = None) -> None:
        super().__init__()
        self.reference, self.yaw = reference, yaw
        self.DeclareVectorOutputPort("flat_reference", TEAM_FLAT_REFERENCE_SIZE, self._calc_flat,
                                     {self.time_ticket()})
        self.DeclareVectorOutputPort("payload_reference", 4, self._calc_point,
                                     {self.time_ticket()})
        self.preview = preview
        if preview is not None:
            if preview.width != TEAM_FLAT_REFERENCE_SIZE:
                raise ValueError(f"a team preview's width must be {TEAM_FLAT_REFERENCE_SIZE} "
                                 f"(the flat reference), got {preview.width}")
            self.DeclareVectorOutputPort("reference_preview", preview.size,
                                         self._calc_preview, {self.time_ticket()})

    def flat_at(self, t: float) -> np.ndarray:
        """The ``"flat_reference"`` at time ``t`` [s]."""
        return team_flat_reference(self.reference.flat_output(t, 0.0), self.yaw.at(t))

    def _calc_flat(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self.flat_at(context.get_time()))

    def _calc_preview(self, context: Context, output: BasicVector) -> None:
        times = self.preview.times(context.get_time())
        output.SetFromVector(np.concatenate([self.flat_at(t) for t in times]))

    def _calc_point(self, context: Context, output: BasicVector) -> None:
        t = context.get_time()
        point = self.reference.at(t)[PredictionState.POSITION]
        output.SetFromVector(np.append(point, self.yaw.raw(t)))
