"""Candidate camera positions: a grid inside each mount volume (Oščádal et al. 2023, sec. 4)."""

from __future__ import annotations

import numpy as np

from ..cell.workcell import Workcell
from ..errors import CellError


def candidate_positions(cell: Workcell):
    """Candidate camera positions (C, 3) m on each mount volume's grid, and their volume index.

    Each axis gets floor(extent / spacing) + 1 points, centred in the box; a flat box gives a
    single layer. Order is volume, then x, y, z — the stable tie-break of the greedy search.
    The boxes were checked by :func:`camplace.cell.workcell.validate_workcell` when the cell was built.
    """
    pts, owner = [], []
    for v, vol in enumerate(cell.mount_volumes):
        lo, hi = np.asarray(vol.min, float), np.asarray(vol.max, float)
        axes = []
        for a in range(3):
            n = int(np.floor((hi[a] - lo[a]) / vol.spacing + 1e-9)) + 1
            start = lo[a] + (hi[a] - lo[a] - (n - 1) * vol.spacing) / 2.0
            axes.append(start + np.arange(n) * vol.spacing)
        grid_pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        pts.append(grid_pts)
        owner.append(np.full(len(grid_pts), v))
    if not pts:
        raise CellError("the cell has no mount volume; add at least one box where cameras may be mounted")
    return np.concatenate(pts), np.concatenate(owner)
