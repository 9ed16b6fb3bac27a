"""``TeamRecord``: a team flight's time histories, what its plots and its replay draw.

Frames and units: the paper's inertial frame I (x forward, y right, **z down**), SI; the
payload's attitude as ZYX roll-pitch-yaw, ``R = Rz(psi) Ry(theta) Rx(phi)`` body to I.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slung_drake.params import PayloadParams

__all__ = ["TeamRecord"]


@dataclass(frozen=True, eq=False)
class TeamRecord:
    """One team flight (or its reference) on one time grid of K samples, N vehicles.

    Attributes:
        t: (K,) sample times [s].
        payload_position: (K, 3) the payload's centre [m].
        payload_rpy: (K, 3) its roll, pitch, yaw [rad] (zero for a point payload).
        vehicle_position: (K, N, 3) each vehicle's CoG [m].
        vehicle_euler: (K, N, 3) each vehicle's (phi, theta, psi) [rad].
        attachment_position: (K, N, 3) each cable's end on the payload [m] in I.
        tension: (K, N) each cable's tension [N].
        slack: (K, N) 1 while a cable is slack.
        inputs: (K, N, 3) each vehicle's command (phi_dot, theta_dot, T).
        reference: (K, 4) the payload's reference (x, y, z, yaw) [m, rad].
        wind_velocity: (K, 3) [m/s].
        payload: what the payload is (shape and size, for the view).
    """

    t: np.ndarray
    payload_position: np.ndarray
    payload_rpy: np.ndarray
    vehicle_position: np.ndarray
    vehicle_euler: np.ndarray
    attachment_position: np.ndarray
    tension: np.ndarray
    slack: np.ndarray
    inputs: np.ndarray
    reference: np.ndarray
    wind_velocity: np.ndarray
    payload: PayloadParams

    @property
    def num_vehicles(self) -> int:
        return self.vehicle_position.shape[1]
