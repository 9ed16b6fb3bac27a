"""The load's trajectory: piecewise Bezier curves in time, and the convex program that fits
one through a fixed sequence of boxes (docs/planning.md#the-smooth-trajectory).

Frames and units: inertial I (z down), metres and seconds. Piece i runs over
``[t_i, t_i + h_i]``; its control points ``P_i`` (order + 1, 3) [m] define
``p(t) = sum_j B_j^n(s) P_ij`` with ``s = (t - t_i) / h_i``. The k-th derivative is the Bezier
curve of the control points ``n! / (n - k)! Delta^k P_i / h_i^k`` (the k-th forward
differences), so by the convex hull property a bound on those control points bounds the
derivative everywhere on the piece.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram
from scipy.linalg import null_space

from slung_drake.control.planning.regions import Box

__all__ = ["PiecewiseBezier", "BezierProgram", "ORDER", "CONTINUITY"]

#: The pieces' Bezier order (8 control points each).
ORDER = 7
#: Derivatives 1..CONTINUITY are continuous between pieces and zero at both ends: the quad's
#: attitude needs the load's 4th, the commanded rates its 5th.
CONTINUITY = 5


def _difference(order: int, k: int) -> np.ndarray:
    """(order + 1 - k, order + 1): the k-th forward differences of the control points,
    times order! / (order - k)! (the k-th derivative's control points for h = 1)."""
    d = np.eye(order + 1)
    for _ in range(k):
        d = d[1:] - d[:-1]
    return d * (math.factorial(order) / math.factorial(order - k))


@dataclass(frozen=True)
class PiecewiseBezier:
    """A piecewise Bezier trajectory: ``points`` (pieces, order + 1, 3) [m], ``durations``
    (pieces,) [s], starting at ``t0`` [s]."""

    points: np.ndarray
    durations: np.ndarray
    t0: float = 0.0

    @property
    def order(self) -> int:
        return self.points.shape[1] - 1

    @property
    def breaks(self) -> np.ndarray:
        """The piece boundaries [s], (pieces + 1,)."""
        return self.t0 + np.concatenate([[0.0], np.cumsum(self.durations)])

    @property
    def duration(self) -> float:
        return float(np.sum(self.durations))

    def piece_at(self, t: float) -> int:
        """The index of the piece that holds ``t`` [s] (the first / last outside)."""
        i = int(np.searchsorted(self.breaks, t, side="right")) - 1
        return min(max(i, 0), len(self.durations) - 1)

    def derivatives(self, t: float, count: int) -> np.ndarray:
        """The position and its derivatives 1..count - 1 at ``t`` [s], (count, 3) [m/s^k];
        held (rest) before the start and after the end."""
        out = np.zeros((count, 3))
        breaks = self.breaks
        if t <= breaks[0] or t >= breaks[-1]:
            out[0] = self.points[0, 0] if t <= breaks[0] else self.points[-1, -1]
            return out
        i = self.piece_at(t)
        h, n = self.durations[i], self.order
        s = (t - breaks[i]) / h
        for k in range(min(count, n + 1)):
            cps = _difference(n, k) @ self.points[i]
            m = n - k
            basis = np.array([math.comb(m, j) * s**j * (1.0 - s) ** (m - j) for j in range(m + 1)])
            out[k] = basis @ cps / h**k
        return out

    def positions(self, times: np.ndarray) -> np.ndarray:
        """Positions (K, 3) [m] at ``times`` (K,) [s]."""
        return np.array([self.derivatives(float(t), 1)[0] for t in times])

    def delayed(self, t0: float) -> PiecewiseBezier:
        """The same trajectory starting at ``t0`` [s]."""
        return PiecewiseBezier(self.points, self.durations, t0)


class BezierProgram:
    """The convex program (an SOCP) of a C^CONTINUITY piecewise Bezier trajectory from
    ``start`` to ``goal`` at rest, piece i inside box ``boxes[i]``, with durations
    ``scale * durations``.

    Inside the boxes by their control points; ``|v| <= max_speed`` and the horizontal
    ``|a_xy| <= max_acceleration`` as Lorentz cones and ``|a_z| <= max_vertical_acceleration``
    as bounds on the velocity's and acceleration's control points; the cost is the snap's
    control points squared, weighted by ``h^-7`` (a proxy for the integral of the squared
    snap). A common time scale cancels from the continuity rows (every derivative of order k
    on both sides scales by ``scale^-k``), so only the cones' radii and the bounds change
    with it: the program is built once and :meth:`solve` re-solves it for each scale."""

    def __init__(self, boxes: Sequence[Box], durations: Sequence[float], start: np.ndarray,
                 goal: np.ndarray, max_speed: float, max_acceleration: float,
                 max_vertical_acceleration: float, order: int = ORDER,
                 continuity: int = CONTINUITY) -> None:
        self.boxes, self.durations = list(boxes), np.asarray(durations, dtype=float)
        self.order, self.continuity = order, continuity
        self.max_speed, self.max_acceleration = max_speed, max_acceleration
        self.max_vertical_acceleration = max_vertical_acceleration
        pieces, n = len(self.boxes), order
        size = (n + 1) * 3
        x_size = pieces * size

        def index(i: int, j: int, axis: int) -> int:
            return (i * (n + 1) + j) * 3 + axis

        # the equalities (rest at the ends, the joints) are the same on every axis: solve
        # them per axis, x_axis = x0_axis + N z_axis (Clarabel is fragile with them kept)
        per_axis = pieces * (n + 1)
        rows, fixed = [], []
        for j in range(continuity + 1):  # rest at both ends
            for k in (j, per_axis - 1 - j):
                row = np.zeros(per_axis)
                row[k] = 1.0
                rows.append(row)
                fixed.append(k)
        for i in range(pieces - 1):
            ha, hb = self.durations[i], self.durations[i + 1]
            for k in range(continuity + 1):
                d = _difference(n, k)
                row = np.zeros(per_axis)
                row[i * (n + 1):(i + 1) * (n + 1)] += d[-1] / ha**k
                row[(i + 1) * (n + 1):(i + 2) * (n + 1)] -= d[0] / hb**k
                rows.append(row / np.max(np.abs(row)))
        equalities = np.array(rows)
        null = null_space(equalities)
        r = null.shape[1]
        basis = np.zeros((x_size, 3 * r))
        x0 = np.zeros(x_size)
        for axis in range(3):
            right = np.zeros(len(rows))
            right[:len(fixed)] = [start[axis] if k < per_axis // 2 else goal[axis]
                                  for k in fixed]
            ids = np.arange(per_axis) * 3 + axis
            x0[ids] = np.linalg.lstsq(equalities, right, rcond=None)[0]
            basis[ids, axis * r:(axis + 1) * r] = null
        self._x0, self._basis = x0, basis
        prog = MathematicalProgram()
        z = prog.NewContinuousVariables(basis.shape[1], "z")
        self.prog, self.z = prog, z
        lo = np.concatenate([np.tile(b[0], n + 1) for b in self.boxes])
        hi = np.concatenate([np.tile(b[1], n + 1) for b in self.boxes])
        slack = 1e-7  # the fixed ends sit on box faces
        prog.AddLinearConstraint(basis, lo - x0 - slack, hi - x0 + slack, z)
        self._speed, self._horizontal, self._vertical = [], [], []
        d1, d2 = _difference(n, 1), _difference(n, 2)
        for i in range(pieces):
            block = slice(i * size, (i + 1) * size)
            for j in range(n):
                a = np.zeros((4, size))
                for axis in range(3):
                    a[1 + axis, [3 * c + axis for c in range(n + 1)]] = d1[j]
                self._add_cone(self._speed, i, a, block)
            for j in range(n - 1):
                a = np.zeros((3, size))
                for axis in range(2):
                    a[1 + axis, [3 * c + axis for c in range(n + 1)]] = d2[j]
                self._add_cone(self._horizontal, i, a, block)
                row = np.zeros((1, size))
                row[0, [3 * c + 2 for c in range(n + 1)]] = d2[j]
                full = row @ basis[block]
                offset = float((row @ x0[block])[0])
                self._vertical.append((i, offset, prog.AddLinearConstraint(full, [-1.0], [1.0],
                                                                           z)))
        d4 = _difference(n, 4)
        q = np.zeros((x_size, x_size))
        for i in range(pieces):
            for axis in range(3):
                ids = [index(i, j, axis) for j in range(n + 1)]
                q[np.ix_(ids, ids)] += 2.0 * d4.T @ d4 / self.durations[i] ** 7
        q /= np.max(np.abs(q))
        prog.AddQuadraticCost(basis.T @ q @ basis, basis.T @ q @ x0, z, is_convex=True)
        self._solver = ClarabelSolver()

    def _add_cone(self, store: list, piece: int, a: np.ndarray, block: slice) -> None:
        """A Lorentz cone on ``a`` times piece ``piece``'s control points, row 0 the radius
        (set by :meth:`solve`), in the reduced variables."""
        matrix = a @ self._basis[block]
        offset = a @ self._x0[block]
        store.append((piece, matrix, offset,
                      self.prog.AddLorentzConeConstraint(matrix, offset, self.z)))

    def solve(self, scale: float) -> PiecewiseBezier | None:
        """The trajectory with durations ``scale * durations``, or None if none fits."""
        for cones, radius in ((self._speed, lambda h: self.max_speed * h),
                              (self._horizontal, lambda h: self.max_acceleration * h * h)):
            for i, matrix, offset, binding in cones:
                b = offset.copy()
                b[0] = radius(scale * self.durations[i])
                binding.evaluator().UpdateCoefficients(matrix, b)
        for i, offset, binding in self._vertical:
            bound = self.max_vertical_acceleration * (scale * self.durations[i]) ** 2
            binding.evaluator().UpdateLowerBound([-bound - offset])
            binding.evaluator().UpdateUpperBound([bound - offset])
        result = self._solver.Solve(self.prog)
        if not result.is_success():
            return None
        x = self._x0 + self._basis @ result.GetSolution(self.z)
        points = x.reshape(len(self.boxes), self.order + 1, 3)
        return PiecewiseBezier(points, scale * self.durations)
