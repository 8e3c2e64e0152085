"""Small rigid-transform helpers (4×4 homogeneous matrices, metres, radians)."""

from __future__ import annotations

import numpy as np


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF convention: R = Rz(yaw) · Ry(pitch) · Rx(roll), angles in radians (3×3).

    That is trimesh's static-axes ``sxyz`` Euler convention.
    """
    # Imported on use: importing trimesh is slow, and a cached re-plan never needs it.
    from trimesh.transformations import euler_matrix

    return euler_matrix(roll, pitch, yaw, "sxyz")[:3, :3]


def pose_matrix(position=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    """4×4 transform from a position (m) and roll/pitch/yaw (rad)."""
    m = np.eye(4)
    m[:3, :3] = rpy_matrix(*rpy)
    m[:3, 3] = position
    return m


def apply(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Transform points (..., 3) by one 4×4 matrix, or by a stack (T, 4, 4) → (T, ..., 3)."""
    if matrix.ndim == 2:
        return points @ matrix[:3, :3].T + matrix[:3, 3]
    return np.matmul(points[None], np.transpose(matrix[:, :3, :3], (0, 2, 1))) + matrix[:, None, :3, 3]
