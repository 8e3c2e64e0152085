"""The voxel grid: an axis-aligned box cut into cubes.

Voxel ``(i, j, k)`` has centre ``origin + (idx + 0.5) * voxel_size``; arrays over the grid are
indexed ``[i, j, k]`` (``[t, i, j, k]`` over time) with ``i`` along world x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..budget import check_grid, grid_shape
from ..errors import CellError


@dataclass(frozen=True)
class Grid:
    """Axis-aligned voxel grid. ``origin`` is the min corner (m), ``voxel_size`` the edge (m)."""

    origin: tuple
    voxel_size: float
    shape: tuple

    @staticmethod
    def from_bounds(min_corner, max_corner, voxel_size: float) -> "Grid":
        """Grid covering [min, max] (m); the max side is rounded up to whole voxels.

        The voxel counts are computed with Python integers and refused above
        :data:`core.budget.MAX_VOXELS` before anything is allocated.
        """
        try:
            voxel_size = float(voxel_size)
            lo = tuple(float(v) for v in min_corner)
            hi = tuple(float(v) for v in max_corner)
        except (TypeError, ValueError):
            raise CellError("grid.min / grid.max / grid.voxel_size: need numbers ([x, y, z] in metres, voxel edge in metres)") from None
        if not math.isfinite(voxel_size) or voxel_size <= 0:
            raise CellError(f"grid.voxel_size = {voxel_size}: must be a positive length in metres (e.g. 0.05)")
        if len(lo) != 3 or len(hi) != 3:
            raise CellError("grid.min / grid.max: need three numbers each ([x, y, z] in metres)")
        if not all(math.isfinite(v) for v in lo + hi):
            raise CellError(f"grid: min {list(lo)} / max {list(hi)} must be finite numbers (m)")
        if any(h <= l for l, h in zip(lo, hi)):
            raise CellError(f"grid: max {list(hi)} must exceed min {list(lo)} on every axis; swap or fix the corners")
        shape = grid_shape(lo, hi, voxel_size)
        check_grid(shape, voxel_size)
        return Grid(lo, voxel_size, tuple(int(n) for n in shape))

    @property
    def origin_array(self) -> np.ndarray:
        return np.asarray(self.origin, float)

    @property
    def size(self) -> int:
        """Number of voxels."""
        return math.prod(int(n) for n in self.shape)

    @property
    def max_corner(self) -> np.ndarray:
        return self.origin_array + np.asarray(self.shape) * self.voxel_size

    def centers(self) -> np.ndarray:
        """Voxel centres (m), shape (nx, ny, nz, 3)."""
        axes = [self.origin[a] + (np.arange(self.shape[a]) + 0.5) * self.voxel_size for a in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)

    def flat_centers(self) -> np.ndarray:
        """Voxel centres (m), shape (N, 3), in C order of ``[i, j, k]``."""
        return self.centers().reshape(-1, 3)

    def centers_of(self, flat_index: np.ndarray) -> np.ndarray:
        """Centres (m) of the voxels with the given flat indices, shape (n, 3)."""
        ijk = np.stack(np.unravel_index(flat_index, self.shape), axis=-1)
        return self.origin_array + (ijk + 0.5) * self.voxel_size

    def index_of(self, points: np.ndarray):
        """Integer voxel indices (n, 3) of points (n, 3) and a mask of those inside the grid."""
        idx = np.floor((np.asarray(points, float) - self.origin_array) / self.voxel_size).astype(np.int64)
        inside = np.all((idx >= 0) & (idx < np.asarray(self.shape)), axis=1)
        return idx, inside
