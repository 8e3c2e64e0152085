"""Which voxels a camera sees at each step of the cycle — two methods, one interface.

- ``paper`` (the reference, Oščádal et al. 2023 sec. 3): a ray through every pixel centre is
  walked voxel by voxel (Amanatides–Woo, vectorised over all rays); every voxel it enters
  before an obstacle voxel (hazard at that step or static) or the far limit is visible.
  Obstacle voxels themselves are not; the camera's own voxel never blocks.
- ``embree`` (the fast default): a voxel is visible when its centre lies in the viewing
  frustum and the sight line from the camera to it misses the real meshes. Sight lines
  depend only on the camera *position* and the step, so they are traced once per
  (position, step) with Embree — static geometry once per position, the hazard once per
  step for all positions at once — and reused for every orientation, every greedy round
  and every change of importance parameters.

Only voxels that can carry importance are tested: the *support*, all free voxels closer
than the largest classification radius to the hazard at that step. Results are arrays
over support *pairs* (step, voxel), concatenated step by step.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from .camera import CameraModel, CameraPose, frustum_test, pixel_ray_directions
from .grid import Grid
from .importance import within_distance
from .occupancy import Occupancy
from .progress import report
from .workcell import Workcell

#: Sight lines stop this far (m) before the voxel centre, so a surface through the centre
#: itself does not hide its own voxel.
END_TOLERANCE = 1e-4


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


def _thread_count(threads: int) -> int:
    return threads if threads and threads > 0 else max(1, os.cpu_count() or 1)


class EmbreeGeometry:
    """Embree scenes: one for the static meshes, one per step for all hazard bodies."""

    #: Sample points per voxel (offsets from its centre, m); a voxel is visible when any is.
    samples = np.zeros((1, 3))

    def __init__(self, cell: Workcell, keep: bool = False):
        self.cell = cell
        self.keep = keep
        self._hazard = {}
        self.static = self._scene([(m.vertices, m.faces) for m in cell.static])

    @staticmethod
    def _scene(parts):
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        if not parts:
            return None
        verts = np.ascontiguousarray(np.concatenate([np.asarray(v, float) for v, _ in parts]), dtype=np.float32)
        offsets = np.cumsum([0] + [len(v) for v, _ in parts[:-1]])
        faces = np.ascontiguousarray(np.concatenate([np.asarray(f) + o for (_, f), o in zip(parts, offsets)]), dtype=np.int32)
        scene = rtcore_scene.EmbreeScene()
        TriangleMesh(scene, verts, faces)
        return scene

    def _hazard_parts(self, t: int):
        return [(b.vertices[t], b.faces) for b in self.cell.hazards]

    def hazard_scene(self, t: int):
        """The hazard's scene at step t; with ``keep`` it is built once and kept (later
        evaluations then skip the BVH builds, at ~100 bytes per triangle and step)."""
        scene = self._hazard.get(t)
        if scene is None:
            scene = self._scene(self._hazard_parts(t))
            if self.keep:
                self._hazard[t] = scene
        return scene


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


class VoxelGeometry(EmbreeGeometry):
    """The paper's obstacle model for Embree: the faces of obstacle voxels block sight.

    A voxel counts as visible when one of 27 sample points (a 3×3×3 lattice spanning ±0.45
    voxel around the centre) has a clear sight line — a stand-in for the paper's "some pixel
    ray reaches it". Further samples are traced only where the centre is blocked. (Measured
    on the UR3 cell: 9 samples at ±0.4 left 1.2 points of coverage to the paper, 27 leave
    0.4, 64 leave 0.3.)
    """

    def __init__(self, cell: Workcell, occupancy: Occupancy, keep: bool = False):
        self.occupancy = occupancy
        ax = np.array([-0.45, 0.0, 0.45]) * cell.grid.voxel_size
        lattice = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), axis=-1).reshape(-1, 3)
        self.samples = np.vstack([np.zeros((1, 3)), lattice[np.linalg.norm(lattice, axis=1) > 0]])
        self.cell = cell
        self.keep = keep
        self._hazard = {}
        v, f = voxel_boundary_mesh(occupancy.static_occupied, cell.grid)
        self.static = self._scene([(v, f)]) if len(f) else None

    def _hazard_parts(self, t: int):
        v, f = voxel_boundary_mesh(self.occupancy.occupied[t], self.cell.grid)
        return [(v, f)] if len(f) else []


@dataclass(frozen=True, eq=False)
class OcclusionTable:
    """Per candidate position, which support pairs have a clear sight line (packed bits).

    ``bits[t]`` is (C, ceil(S_t / 8)) uint8 for step t. Depth beyond ``far`` counts as blocked.
    """

    positions: np.ndarray
    bits: tuple
    far: float

    def step_mask(self, t: int, count: int, rows=None) -> np.ndarray:
        b = self.bits[t] if rows is None else self.bits[t][rows]
        return np.unpackbits(b, axis=1, count=count).astype(bool)


def occlusion_table(cell: Workcell, support: Support, positions: np.ndarray, threads: int = 0,
                    progress=None, geometry: EmbreeGeometry | None = None, block: int = 64) -> OcclusionTable:
    """Trace every sight line (position → support voxel centre) once per step.

    Static geometry is traced once per position over all support voxels; the hazard scene of
    each step is built once and shared by every position. Work is split into blocks of
    ``block`` positions spread over ``threads`` threads (Embree releases the GIL), which also
    keeps the per-block arrays small enough to stay in cache.
    """
    threads = _thread_count(threads)
    geometry = geometry or EmbreeGeometry(cell)
    grid = cell.grid
    positions = np.asarray(positions, float).reshape(-1, 3)
    centers_u = grid.centers_of(support.union)
    far = cell.camera.far
    n_pos, n_u = len(positions), len(support.union)
    # Progress in units of one hazard step; the static pass costs about two of them.
    total = support.steps + 2
    # Unit directions and lengths of every sight line, reused by every step.
    dirs = np.empty((n_pos, n_u, 3), np.float32)
    dist = np.empty((n_pos, n_u), np.float32)
    clear_u = np.zeros((n_pos, n_u), bool)
    origins32 = positions.astype(np.float32)
    blocks = [slice(b, min(b + block, n_pos)) for b in range(0, n_pos, block)]

    def static_block(sl):
        d = centers_u[None, :, :] - positions[sl, None, :]
        length = np.linalg.norm(d, axis=2)
        dirs[sl] = d / np.maximum(length, 1e-12)[..., None]
        dist[sl] = length
        reach = length <= far
        cand, pair = np.nonzero(reach)
        ok = np.zeros(reach.shape, bool)
        if geometry.static is None:
            ok = reach
        elif len(cand):
            hit = _run_occluded(geometry.static, origins32[sl][cand], dirs[sl][cand, pair], dist[sl][cand, pair])
            ok[cand[~hit], pair[~hit]] = True
        clear_u[sl] = ok

    with ThreadPoolExecutor(threads) as pool:
        for k, _ in enumerate(pool.map(static_block, blocks)):
            report(progress, "sight lines", (2 * (k + 1)) // len(blocks), total)
        bits = []
        for t in range(support.steps):
            report(progress, "sight lines", 2 + t, total)
            sl_t = support.step_slice(t)
            pu = support.pair_union[sl_t]
            scene = geometry.hazard_scene(t)

            def hazard_block(sl, pu=pu, scene=scene):
                clear = clear_u[sl][:, pu]
                cand, pair = np.nonzero(clear)
                if len(cand) and scene is not None:
                    u = pu[pair]
                    hit = _run_occluded(scene, origins32[sl][cand], dirs[sl][cand, u], dist[sl][cand, u])
                    clear[cand[hit], pair[hit]] = False
                if len(geometry.samples) > 1:
                    reach = dist[sl][:, pu] <= far
                    for offset in geometry.samples[1:]:
                        cand, pair = np.nonzero(reach & ~clear)
                        if len(cand) == 0:
                            break
                        target = centers_u[pu[pair]] + offset
                        d = target - positions[sl][cand]
                        length = np.linalg.norm(d, axis=1)
                        unit = (d / length[:, None]).astype(np.float32)
                        length = length.astype(np.float32)
                        ok = np.ones(len(cand), bool)
                        for sc in (geometry.static, scene):
                            if sc is not None:
                                ok &= ~_run_occluded(sc, origins32[sl][cand], unit, length)
                        clear[cand[ok], pair[ok]] = True
                return np.packbits(clear, axis=1)

            bits.append(np.concatenate(list(pool.map(hazard_block, blocks)), axis=0))
    report(progress, "sight lines", total, total)
    return OcclusionTable(positions, tuple(bits), far)


def _run_occluded(scene, origins, dirs, dist) -> np.ndarray:
    """Embree occlusion query for float32 rays ending END_TOLERANCE before ``dist``."""
    tfar = np.maximum(dist - np.float32(END_TOLERANCE), np.float32(0.0))
    return scene.run(np.ascontiguousarray(origins), np.ascontiguousarray(dirs),
                     dists=np.ascontiguousarray(tfar), query="OCCLUDED") != -1


def frustum_half_size(cell: Workcell) -> float:
    """Half edge (m) of the voxel cube tested against the frustum: the ``voxel`` method, like
    the paper's pixel rays, counts a voxel that reaches into the view; ``embree`` its centre."""
    return cell.grid.voxel_size / 2.0 if cell.planner.visibility == "voxel" else 0.0


def frustum_masks(model: CameraModel, poses, points: np.ndarray, half_size: float = 0.0) -> np.ndarray:
    """Bool (P, n): which points each pose has inside its frustum."""
    if not len(poses):
        return np.zeros((0, len(points)), bool)
    return frustum_test(model, [p.position for p in poses], [p.forward for p in poses], [p.up for p in poses], points, half_size)


def seen_embree(cell: Workcell, support: Support, table: OcclusionTable, rows, poses) -> np.ndarray:
    """Bool (P, S): support pairs each pose sees; ``rows`` index the table's positions."""
    centers_u = cell.grid.centers_of(support.union)
    frus = frustum_masks(cell.camera, poses, centers_u, frustum_half_size(cell))
    out = np.zeros((len(poses), support.pairs), bool)
    rows = np.asarray(rows)
    for t in range(support.steps):
        sl = support.step_slice(t)
        count = sl.stop - sl.start
        if count == 0:
            continue
        out[:, sl] = table.step_mask(t, count, rows) & frus[:, support.pair_union[sl]]
    return out


def paper_visible_voxels(grid: Grid, blocked: np.ndarray, model: CameraModel, pose: CameraPose) -> np.ndarray:
    """Bool (nx, ny, nz): voxels some pixel ray of ``pose`` passes through before an obstacle.

    Exact grid traversal (Amanatides & Woo 1987) of one ray per pixel centre, vectorised:
    all rays advance one voxel per iteration. Depth limits apply along the optical axis.
    """
    shape = np.asarray(grid.shape)
    size = grid.voxel_size
    lo = grid.origin_array
    hi = lo + shape * size
    origin = np.asarray(pose.position, float)
    dirs = pixel_ray_directions(model, pose)          # point = origin + s * dir, depth = s
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(dirs != 0, 1.0 / dirs, np.inf)
        t1 = (lo - origin) * inv
        t2 = (hi - origin) * inv
    t1 = np.where(np.isnan(t1), -np.inf, t1)
    t2 = np.where(np.isnan(t2), np.inf, t2)
    s_start = np.maximum(np.max(np.minimum(t1, t2), axis=1), 0.0)
    s_end = np.minimum(np.min(np.maximum(t1, t2), axis=1), model.far)
    live = s_start < s_end
    dirs, inv, s_start, s_end = dirs[live], inv[live], s_start[live], s_end[live]
    visible = np.zeros(grid.size, bool)
    if len(dirs) == 0:
        return visible.reshape(grid.shape)
    entry = origin + dirs * s_start[:, None]
    cell = np.clip(np.floor((entry - lo) / size).astype(np.int64), 0, shape - 1)
    step = np.sign(dirs).astype(np.int64)
    boundary = lo + (cell + (step > 0)) * size
    big = 1e30   # finite stand-in for "never crosses this axis" keeps 0 * big == 0
    with np.errstate(invalid="ignore", over="ignore"):
        t_max = np.where(step != 0, (boundary - origin) * inv, big)
        t_delta = np.where(step != 0, size * np.abs(inv), big)
    cam_idx = np.floor((origin - lo) / size).astype(np.int64)
    cam_flat = int(np.ravel_multi_index(cam_idx, grid.shape)) if np.all((cam_idx >= 0) & (cam_idx < shape)) else -1
    blocked_flat = blocked.reshape(-1)
    strides = np.array([grid.shape[1] * grid.shape[2], grid.shape[2], 1], np.int64)
    # Column-wise state: per-axis contiguous arrays are much faster than (n, 3) rows.
    ix, iy, iz = (np.ascontiguousarray(cell[:, a]) for a in range(3))
    tx, ty, tz = (np.ascontiguousarray(t_max[:, a]) for a in range(3))
    dx, dy, dz = (np.ascontiguousarray(t_delta[:, a]) for a in range(3))
    sx, sy, sz = (np.ascontiguousarray(step[:, a]) for a in range(3))
    flat = ix * strides[0] + iy * strides[1] + iz
    nx, ny, nz = (int(n) for n in shape)
    while len(flat):
        hit = blocked_flat[flat]
        if cam_flat >= 0:
            hit &= flat != cam_flat
        s_out = np.minimum(np.minimum(tx, ty), tz)
        seen = ~hit & (s_out >= model.near)
        visible[flat[seen]] = True
        ax = (tx <= ty) & (tx <= tz)
        ay = ~ax & (ty <= tz)
        az = ~ax & ~ay
        mx, my, mz = sx * ax, sy * ay, sz * az
        ix += mx
        iy += my
        iz += mz
        flat += mx * strides[0] + my * strides[1] + mz
        tx += dx * ax
        ty += dy * ay
        tz += dz * az
        keep = (~hit & (s_out < s_end) & (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny) & (iz >= 0) & (iz < nz))
        if not keep.all():
            ix, iy, iz, tx, ty, tz = ix[keep], iy[keep], iz[keep], tx[keep], ty[keep], tz[keep]
            dx, dy, dz, sx, sy, sz = dx[keep], dy[keep], dz[keep], sx[keep], sy[keep], sz[keep]
            flat, s_end = flat[keep], s_end[keep]
    return visible.reshape(grid.shape)


def seen_paper(cell: Workcell, occupancy: Occupancy, support: Support, poses, progress=None) -> np.ndarray:
    """Bool (P, S): support pairs each pose sees, by per-pixel voxel traversal."""
    out = np.zeros((len(poses), support.pairs), bool)
    total = len(poses) * support.steps
    for t in range(support.steps):
        blocked = occupancy.occupied[t] | occupancy.static_occupied
        sl = support.step_slice(t)
        vox = support.voxels[sl]
        for p, pose in enumerate(poses):
            report(progress, "paper visibility", t * len(poses) + p, total)
            vis = paper_visible_voxels(cell.grid, blocked, cell.camera, pose).reshape(-1)
            out[p, sl] = vis[vox]
    report(progress, "paper visibility", total, total)
    return out
