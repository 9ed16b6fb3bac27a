"""The state a team should be in along its payload's reference: the hover at the spread,
carried along the reference's position and velocity and yawed with it
(docs/controllers.md#team-lqr, #team-nmpc).

Frames, units and signs: the paper's inertial frame I (x forward, y right, **z down**),
gravity ``+g e3``, thrust ``T < 0`` lifting, SI units; states in the layout of
:class:`~slung_drake.layouts.TeamPredictionLayout` (the payload's block, then each vehicle's
``(x, y, z, vx, vy, vz, phi, theta)``); the flat reference is a team's ``"flat_reference"``
(:func:`~slung_drake.control.reference.team_flat_reference`: the payload's position and its
derivatives 1..5 row-major, then ``(psi, psi', psi'')``), of which the position, velocity,
yaw and yaw rate are read.

The hover (:meth:`~slung_drake.physics.team_model.TeamPredictionModel.hover`) is not yaw
invariant in its coordinates (the vehicles' roll and pitch are about I's axes), but the
physics is invariant under a rotation about the vertical: the hover at payload yaw ``psi`` is
the hover at yaw 0 with every position and every thrust force turned by ``Rz(psi)``, the
tensions and thrust magnitudes unchanged, and each vehicle's roll and pitch read off its
turned thrust direction (:func:`yawed_hover`).
"""

from __future__ import annotations

import numpy as np

from slung_drake.layouts import Input, PayloadState
from slung_drake.physics.team_model import TeamPredictionModel

__all__ = ["team_reference_state", "yawed_hover", "team_reference_trajectory"]

#: Where a flat reference keeps the payload's velocity, and the yaw and its rate (from its end).
_VELOCITY = slice(3, 6)
_YAW, _YAW_RATE = -3, -2


def team_reference_state(hover_x: np.ndarray, model: TeamPredictionModel,
                         flat_reference: np.ndarray) -> np.ndarray:
    """``x_ref``: the hover ``hover_x`` (payload at the origin, yawed to the reference's yaw
    if rigid) moved to the reference's payload position, every body moving at the reference's
    velocity, a rigid payload turning at the reference's yaw rate about its body z."""
    X = np.array(hover_x, float)[None]
    _carry(model, X, np.atleast_2d(np.asarray(flat_reference, float)))
    return X[0]


def _carry(model: TeamPredictionModel, X: np.ndarray, flats: np.ndarray) -> None:
    """Move hovers ``X`` (M, n) with the payload at the origin, in place, along the flat
    references ``flats`` (M, ...) (:func:`team_reference_state`)."""
    layout = model.layout
    X[:, layout.payload_position] += flats[:, 0:3]
    X[:, layout.payload_velocity] = flats[:, _VELOCITY]
    if model.rigid:
        X[:, PayloadState.ANGULAR_VELOCITY] = 0.0
        X[:, PayloadState.OMEGA_Z] = flats[:, _YAW_RATE]
    for i in range(model.num_vehicles):
        start = layout.vehicle(i).start
        X[:, start:start + 3] += flats[:, 0:3]
        X[:, start + 3:start + 6] = flats[:, _VELOCITY]


def yawed_hover(model: TeamPredictionModel, hover_x: np.ndarray, hover_u: np.ndarray,
                yaws: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The hover ``(hover_x, hover_u)`` (payload at the origin, yaw 0) turned about the
    vertical by each of ``yaws`` (M,) [rad] (module docstring): states (M, n), inputs (M, 3N).
    A point payload's hover is returned unturned (its cables' directions do not follow a yaw)."""
    layout, count = model.layout, model.num_vehicles
    yaws = np.atleast_1d(np.asarray(yaws, float))
    X = np.tile(np.asarray(hover_x, float), (yaws.size, 1))
    U = np.tile(np.asarray(hover_u, float), (yaws.size, 1))
    if not model.rigid:
        return X, U
    c, s = np.cos(yaws)[:, None], np.sin(yaws)[:, None]
    X[:, PayloadState.PSI] = hover_x[PayloadState.PSI] + yaws
    for i in range(count):
        start = layout.vehicle(i).start
        x, y = hover_x[start], hover_x[start + 1]
        X[:, start], X[:, start + 1] = (c * x - s * y)[:, 0], (s * x + c * y)[:, 0]
        phi, theta = hover_x[start + 6], hover_x[start + 7]
        # the thrust force's direction, -e (T < 0): e = (cos phi sin theta, -sin phi, ...)
        fx, fy, fz = -np.cos(phi) * np.sin(theta), np.sin(phi), -np.cos(phi) * np.cos(theta)
        gx, gy = (c * fx - s * fy)[:, 0], (s * fx + c * fy)[:, 0]
        X[:, start + 6] = np.arcsin(np.clip(gy, -1.0, 1.0))
        X[:, start + 7] = np.arctan2(-gx, -fz)
    U[:, Input.PHI_DOT::3] = 0.0
    U[:, Input.THETA_DOT::3] = 0.0
    return X, U


def team_reference_trajectory(model: TeamPredictionModel, hover_x: np.ndarray,
                              hover_u: np.ndarray, flats: np.ndarray
                              ) -> tuple[np.ndarray, np.ndarray]:
    """The reference states (M, n) and inputs (M, 3N) at the flat references ``flats``
    (M, :data:`~slung_drake.control.reference.TEAM_FLAT_REFERENCE_SIZE`): the yaw-0 hover
    ``(hover_x, hover_u)`` turned to each sample's yaw (:func:`yawed_hover`) and carried along
    (:func:`team_reference_state`)."""
    flats = np.atleast_2d(np.asarray(flats, float))
    X, U = yawed_hover(model, hover_x, hover_u, flats[:, _YAW])
    _carry(model, X, flats)
    return X, U
