"""Obstacles that block sight lines: the real meshes, or the paper's obstacle voxels.

:class:`MeshObstacles` holds the static scene and one hazard scene per step, built on
demand and kept in a bounded least-recently-used set, so any number of steps works
within a fixed number of live scenes. :class:`VoxelObstacles` is the same with the faces
of obstacle voxels instead of the meshes (the paper's obstacle model at Embree speed).
"""

from __future__ import annotations

import threading
from collections import OrderedDict

import numpy as np

from .grid import Grid
from .occupancy import Occupancy
from .rays import RayEngine
from .workcell import Workcell

#: At most this many hazard scenes stay built (each about 100 bytes per triangle).
MAX_LIVE_SCENES = 128


class MeshObstacles:
    """The cell's own meshes: one static scene, one hazard scene per step (all hazard bodies)."""

    #: Sample points per voxel (offsets from its centre, m); a voxel is visible when any is.
    samples = np.zeros((1, 3))

    def __init__(self, cell: Workcell, keep: bool = False, engine: RayEngine | None = None,
                 max_live: int = MAX_LIVE_SCENES):
        self.cell = cell
        self.keep = keep
        self.max_live = max(1, int(max_live))
        self.engine = engine or RayEngine()
        self._hazard: OrderedDict = OrderedDict()
        self._lock = threading.Lock()
        self.static = self.engine.scene(self._static_parts())

    def _static_parts(self):
        return [(m.vertices, m.faces) for m in self.cell.static]

    def _hazard_parts(self, t: int):
        return [(b.vertices[t], b.faces) for b in self.cell.hazards]

    def hazard_scene(self, t: int):
        """The hazard's scene at step t. With ``keep`` the last ``max_live`` scenes are kept,
        so repeated evaluations skip their BVH builds without holding every step's scene."""
        with self._lock:
            scene = self._hazard.get(t)
            if scene is not None:
                self._hazard.move_to_end(t)
                return scene
        scene = self.engine.scene(self._hazard_parts(t))
        if self.keep:
            with self._lock:
                self._hazard[t] = scene
                while len(self._hazard) > self.max_live:
                    self._hazard.popitem(last=False)
        return scene

    @property
    def live_scenes(self) -> int:
        return len(self._hazard)


def voxel_boundary_mesh(mask: np.ndarray, grid: Grid):
    """Triangles (V, 3), (F, 3) of the faces between set and unset voxels of ``mask``."""
    padded = np.pad(mask, 1)
    size = grid.voxel_size
    verts, faces, n = [], [], 0
    for axis in range(3):
        for sign in (1, -1):
            exposed = (padded & ~np.roll(padded, -sign, axis=axis))[1:-1, 1:-1, 1:-1]
            idx = np.argwhere(exposed)
            if len(idx) == 0:
                continue
            corner = grid.origin_array + idx * size
            corner[:, axis] += size if sign > 0 else 0.0
            e1, e2 = np.zeros(3), np.zeros(3)
            e1[(axis + 1) % 3] = size
            e2[(axis + 2) % 3] = size
            quad = np.stack([corner, corner + e1, corner + e1 + e2, corner + e2], axis=1).reshape(-1, 3)
            first = n + 4 * np.arange(len(idx))
            faces += [np.stack([first, first + 1, first + 2], 1), np.stack([first, first + 2, first + 3], 1)]
            verts.append(quad)
            n += len(quad)
    if not verts:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    return np.concatenate(verts), np.concatenate(faces)


class VoxelObstacles(MeshObstacles):
    """The paper's obstacle model: the faces of obstacle voxels block sight.

    A voxel counts as visible when one of 27 sample points (a 3×3×3 lattice spanning ±0.45
    voxel around the centre) has a clear sight line — a stand-in for the paper's "some pixel
    ray reaches it". Further samples are traced only where the centre is blocked. (Measured
    on the UR3 cell: 9 samples at ±0.4 left 1.2 points of coverage to the paper, 27 leave
    0.4, 64 leave 0.3.)
    """

    def __init__(self, cell: Workcell, occupancy: Occupancy, keep: bool = False, engine: RayEngine | None = None,
                 max_live: int = MAX_LIVE_SCENES):
        self.occupancy = occupancy
        ax = np.array([-0.45, 0.0, 0.45]) * cell.grid.voxel_size
        lattice = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), axis=-1).reshape(-1, 3)
        self.samples = np.vstack([np.zeros((1, 3)), lattice[np.linalg.norm(lattice, axis=1) > 0]])
        super().__init__(cell, keep, engine, max_live)

    def _static_parts(self):
        return [voxel_boundary_mesh(self.occupancy.static_occupied, self.cell.grid)]

    def _hazard_parts(self, t: int):
        return [voxel_boundary_mesh(self.occupancy.occupied[t], self.cell.grid)]
