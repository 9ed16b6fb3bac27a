"""Read back what a Drake ``Meshcat`` was sent (the msgpack a browser would receive).

Drake's own Meshcat tests read ``_GetPackedTransform`` / ``_GetPackedProperty`` the same way.
"""

from __future__ import annotations

import struct

import numpy as np
from pydrake.math import RigidTransform


def trailing_doubles(packed: bytes, count: int) -> np.ndarray:
    """The last ``count`` msgpack float64 values (0xcb + 8 bytes big-endian) of a message."""
    tail = packed[-9 * count:]
    assert all(tail[9 * i] == 0xCB for i in range(count)), "not a float64 array"
    return np.array([struct.unpack(">d", tail[9 * i + 1: 9 * i + 9])[0] for i in range(count)])


def sent_pose(meshcat, path: str) -> RigidTransform:
    """The pose last sent to Meshcat for ``path`` (relative to its parent)."""
    matrix = trailing_doubles(meshcat._GetPackedTransform(path), 16).reshape(4, 4).T
    return RigidTransform(matrix)


def sent_scale(meshcat, path: str) -> np.ndarray:
    return trailing_doubles(meshcat._GetPackedProperty(path, "scale"), 3)
