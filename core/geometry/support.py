"""The support: the (step, voxel) pairs worth watching.

Only free voxels closer than the largest classification radius to the hazard at a step can
carry importance, so visibility and coverage work on arrays over these *pairs*,
concatenated step by step, instead of on the dense (T, nx, ny, nz) grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..importance import within_distance
from .grid import Grid
from .occupancy import Occupancy


@dataclass(frozen=True, eq=False)
class Support:
    """Voxels worth watching: ``voxels[offsets[t]:offsets[t+1]]`` are the flat indices at step t."""

    offsets: np.ndarray
    voxels: np.ndarray
    union: np.ndarray          # sorted unique flat indices over all steps
    pair_union: np.ndarray     # index into ``union`` of each pair
    radius: float

    @property
    def steps(self) -> int:
        return len(self.offsets) - 1

    @property
    def pairs(self) -> int:
        return int(self.offsets[-1])

    def step_slice(self, t: int) -> slice:
        return slice(int(self.offsets[t]), int(self.offsets[t + 1]))

    def gather(self, fields: np.ndarray) -> np.ndarray:
        """Values of a (T, nx, ny, nz) field at every pair: (S,)."""
        flat = fields.reshape(fields.shape[0], -1)
        steps = np.repeat(np.arange(self.steps), np.diff(self.offsets))
        return flat[steps, self.voxels]


def build_support(grid: Grid, occupancy: Occupancy, radius: float) -> Support:
    """Free voxels closer than ``radius`` (m) to the hazard, per step."""
    near = within_distance(occupancy.occupied, radius, grid.voxel_size)
    near &= ~occupancy.occupied
    near &= ~occupancy.static_occupied[None]
    flat = near.reshape(near.shape[0], -1)
    per_step = [np.nonzero(flat[t])[0] for t in range(flat.shape[0])]
    offsets = np.concatenate([[0], np.cumsum([len(p) for p in per_step])]).astype(np.int64)
    voxels = np.concatenate(per_step).astype(np.int64) if per_step else np.zeros(0, np.int64)
    union, inverse = np.unique(voxels, return_inverse=True)
    return Support(offsets, voxels, union, inverse.astype(np.int64), float(radius))
