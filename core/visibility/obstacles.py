"""Obstacles that block sight lines: the real meshes, or the paper's obstacle voxels.

:class:`MeshObstacles` holds the static scene and one hazard scene per step, built on
demand and kept in a bounded least-recently-used set, so any number of steps works
within a fixed number of live scenes. :class:`VoxelObstacles` is the same with the faces
of obstacle voxels instead of the meshes (the paper's obstacle model at Embree speed).

Both also give :meth:`~MeshObstacles.hazard_spheres`: spheres that contain the hazard's
triangles at a step, which :func:`camplace.visibility.sight_lines.occlusion_table` uses to skip the
sight lines that cannot reach the hazard (most of them) before any ray is cast.
"""

from __future__ import annotations

import threading
import weakref
from collections import OrderedDict

import numpy as np

from ..cell.workcell import Workcell
from ..geometry.grid import Grid
from ..geometry.occupancy import Occupancy
from ..geometry.rays import RayEngine

#: At most this many hazard scenes stay built (each about 100 bytes per triangle).
MAX_LIVE_SCENES = 128


#: Slack (m) added to every bounding sphere, plus this fraction of the coordinates' size: far
#: above the float32 rounding of Embree's rays and triangles, so a sight line the spheres
#: rule out is one Embree could not report as blocked.
SPHERE_MARGIN = 1e-3
SPHERE_MARGIN_REL = 1e-5


def _compact(vertices: np.ndarray, faces: np.ndarray):
    """(kept vertex indices or None, faces over them): coincident vertices merged when they
    coincide at every step.

    Mesh files often repeat each vertex per triangle (STL), and embreex copies vertices in a
    slow loop, so fewer vertices make every per-step scene build shorter. The triangles
    are the same floats, so every ray gives the same answer. Checked step by step, so no
    (T, V, 3) temporary is made for a big mesh.
    """
    _, first, inverse = np.unique(vertices[0], axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    if len(first) == vertices.shape[1]:
        return None, faces
    rep = first[inverse]
    for t in range(vertices.shape[0]):
        if not np.array_equal(vertices[t, rep], vertices[t]):
            return None, faces
    return first, inverse[faces]


def _halves(vertices: np.ndarray, faces: np.ndarray) -> list:
    """Vertex indices of a body's two halves along its longest principal axis at step 0 (one
    group for tiny bodies): two spheres bound a long link far tighter than one. A face goes
    to the half holding its centroid and brings all three of its corners, so each triangle
    lies wholly inside its half's sphere (a sphere is convex)."""
    v = vertices[0]
    if len(faces) < 4:
        return [np.unique(faces)]
    centred = v - v.mean(axis=0)
    axis = np.linalg.svd(centred, full_matrices=False)[2][0]
    along = centred[faces].mean(axis=1) @ axis
    cut = np.median(along)
    groups = [np.unique(faces[along <= cut]), np.unique(faces[along > cut])]
    return [g for g in groups if len(g)]


def bounding_spheres(points_per_group) -> np.ndarray:
    """(G, 4) spheres (centre m, radius m) containing each group of points (n_g, 3), margin included."""
    out = np.zeros((len(points_per_group), 4))
    for g, pts in enumerate(points_per_group):
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        centre = (lo + hi) / 2.0
        radius = float(np.sqrt(((pts - centre) ** 2).sum(axis=1).max()))
        size = float(np.abs(centre).max()) + radius
        out[g, :3] = centre
        out[g, 3] = radius + SPHERE_MARGIN + SPHERE_MARGIN_REL * size
    return out


class MeshObstacles:
    """The cell's own meshes: one static scene, one hazard scene per step.

    Hazard bodies that stand still over the whole cycle (a robot's base) block sight the same
    way at every step, so they join the static scene, traced once per sight line instead of
    once per step; the per-step scenes hold only what moves.
    """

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
        self._building: dict = {}      # step -> Event set when its scene is built
        #: Per support (weakly keyed), how its sight lines are grouped (sight_lines._LineLayout).
        self.line_layouts = weakref.WeakKeyDictionary()
        self._spheres = None
        self._split = False
        self._static_scene = None
        self._static_built = False

    @property
    def static(self):
        """The static scene (static meshes and hazard bodies that never move), or None.

        Built on first use: a re-plan whose sight-line table comes from the cache never casts
        a ray, so it does not pay for merging and building the meshes."""
        with self._lock:
            if not self._static_built:
                self._ensure_split()
                self._static_scene = self.engine.scene(self._static_parts())
                self._static_built = True
            return self._static_scene

    def _ensure_split(self) -> None:
        """Sort the hazard bodies into still and moving ones, once (callers hold the lock)."""
        if not self._split:
            self._split_bodies()
            self._split = True

    def _split_bodies(self) -> None:
        self._still_parts, self._moving = [], []
        for body in self.cell.hazards:
            kept, faces = _compact(body.vertices, body.faces)
            if body.still:
                self._still_parts.append((body.vertices[0] if kept is None else body.vertices[0, kept], faces))
            else:
                self._moving.append((body.vertices, kept, faces, _halves(body.vertices, body.faces)))

    def _static_parts(self):
        return [(m.vertices, m.faces) for m in self.cell.static] + self._still_parts

    def _hazard_parts(self, t: int):
        with self._lock:
            self._ensure_split()
        return [(v[t] if kept is None else v[t, kept], f) for v, kept, f, _ in self._moving]

    def _sphere_groups(self, t: int) -> list:
        """Point groups whose spheres contain the hazard scene of step t."""
        with self._lock:
            self._ensure_split()
        return [v[t, g] for v, _, _, groups in self._moving for g in groups]

    def hazard_spheres(self, t: int) -> np.ndarray:
        """(G, 4) spheres (centre, radius; m) that together contain step t's hazard scene;
        (0, 4) when nothing moves. A segment that misses every sphere is not blocked by it."""
        with self._lock:
            if self._spheres is None:
                self._spheres = {}
            cached = self._spheres.get(t)
        if cached is not None:
            return cached
        groups = self._sphere_groups(t)
        spheres = bounding_spheres(groups) if groups else np.zeros((0, 4))
        with self._lock:
            self._spheres[t] = spheres
        return spheres

    def hazard_scene(self, t: int):
        """The hazard's scene at step t. With ``keep`` the last ``max_live`` scenes are kept,
        so repeated evaluations skip their BVH builds without holding every step's scene."""
        while True:
            with self._lock:
                scene = self._hazard.get(t)
                if scene is not None:
                    self._hazard.move_to_end(t)
                    return scene
                pending = self._building.get(t)
                if pending is None:
                    pending = self._building[t] = threading.Event()
                    break
            # Another thread is building this step (a caller beside the tracer's prefetch, such
            # as Blender's live coverage): wait for it, not build it twice.
            pending.wait()
            if not self.keep:
                break
        try:
            scene = self.engine.scene(self._hazard_parts(t))
            if self.keep:
                with self._lock:
                    self._hazard[t] = scene
                    while len(self._hazard) > self.max_live:
                        self._hazard.popitem(last=False)
        finally:
            with self._lock:
                if self._building.get(t) is pending:
                    del self._building[t]
            pending.set()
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

    def _split_bodies(self) -> None:
        # The obstacle voxels of a step already hold every hazard body, moving or not.
        self._still_parts, self._moving = [], []

    def _static_parts(self):
        return [voxel_boundary_mesh(self.occupancy.static_occupied, self.cell.grid)]

    def _hazard_parts(self, t: int):
        return [voxel_boundary_mesh(self.occupancy.occupied[t], self.cell.grid)]

    def _sphere_groups(self, t: int) -> list:
        """The corners of step t's obstacle voxels, grouped by blocks of 4 × 4 × 4 voxels."""
        ijk = np.argwhere(self.occupancy.occupied[t])
        if len(ijk) == 0:
            return []
        _, block = np.unique(ijk // 4, axis=0, return_inverse=True)
        block = block.reshape(-1)
        corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
        grid = self.cell.grid
        order = np.argsort(block, kind="stable")
        cuts = np.nonzero(np.diff(block[order]))[0] + 1
        out = []
        for members in np.split(order, cuts):
            pts = (ijk[members][:, None, :] + corners[None]).reshape(-1, 3)
            out.append(grid.origin_array + pts * grid.voxel_size)
        return out
