"""The sight-line table: which support pairs each candidate *position* has a clear line to.

A voxel is visible when its centre lies in the viewing frustum and the sight line from the
camera to it misses the obstacles. Sight lines depend only on the camera position and the
step, so they are traced once per (position, step) — static geometry once per position, the
hazard once per step for all positions at once — and reused for every orientation, every
greedy round and every change of importance parameters. The frustum test is then a cheap
matrix product per pose.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from .camera import CameraModel, frustum_test
from .obstacles import MeshObstacles
from .progress import report
from .rays import occluded
from .support import Support
from .workcell import Workcell


def _thread_count(threads: int) -> int:
    return threads if threads and threads > 0 else max(1, os.cpu_count() or 1)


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
                    progress=None, geometry: MeshObstacles | None = None, block: int = 64) -> OcclusionTable:
    """Trace every sight line (position → support voxel centre) once per step.

    Static geometry is traced once per position over all support voxels; the hazard scene of
    each step is built once and shared by every position. Work is split into blocks of
    ``block`` positions spread over ``threads`` threads (Embree releases the GIL), which also
    keeps the per-block arrays small enough to stay in cache.
    """
    threads = _thread_count(threads)
    geometry = geometry or MeshObstacles(cell)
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
            hit = occluded(geometry.static, origins32[sl][cand], dirs[sl][cand, pair], dist[sl][cand, pair])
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
                    hit = occluded(scene, origins32[sl][cand], dirs[sl][cand, u], dist[sl][cand, u])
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
                                ok &= ~occluded(sc, origins32[sl][cand], unit, length)
                        clear[cand[ok], pair[ok]] = True
                return np.packbits(clear, axis=1)

            bits.append(np.concatenate(list(pool.map(hazard_block, blocks)), axis=0))
    report(progress, "sight lines", total, total)
    return OcclusionTable(positions, tuple(bits), far)


def frustum_masks(model: CameraModel, poses, points: np.ndarray, half_size: float = 0.0) -> np.ndarray:
    """Bool (P, n): which points each pose has inside its frustum."""
    if not len(poses):
        return np.zeros((0, len(points)), bool)
    return frustum_test(model, [p.position for p in poses], [p.forward for p in poses], [p.up for p in poses], points, half_size)


def seen_sight_lines(cell: Workcell, support: Support, table: OcclusionTable, rows, poses, half_size: float = 0.0) -> np.ndarray:
    """Bool (P, S): support pairs each pose sees; ``rows`` index the table's positions.

    ``half_size`` (m): half edge of the voxel cube tested against the frustum (0: the centre).
    """
    centers_u = cell.grid.centers_of(support.union)
    frus = frustum_masks(cell.camera, poses, centers_u, half_size)
    out = np.zeros((len(poses), support.pairs), bool)
    rows = np.asarray(rows)
    for t in range(support.steps):
        sl = support.step_slice(t)
        count = sl.stop - sl.start
        if count == 0:
            continue
        out[:, sl] = table.step_mask(t, count, rows) & frus[:, support.pair_union[sl]]
    return out


def _frustum_rows(cell: Workcell, poses, valid, points: np.ndarray, half_size: float, chunk: int = 64) -> np.ndarray:
    """Bool (P, n): frustum test of many poses at once (as :func:`camplace.camera.in_frustum`)."""
    out = np.zeros((len(poses), len(points)), bool)
    rows = np.nonzero(valid)[0]
    # Chunks of rows keep the temporaries in cache; one (P, n) float array per term is slow.
    for start in range(0, len(rows), chunk):
        part = [poses[r] for r in rows[start:start + chunk]]
        out[rows[start:start + chunk]] = frustum_test(cell.camera, [p.position for p in part], [p.forward for p in part],
                                                      [p.up for p in part], points, half_size)
    return out


def score_orientations(cell: Workcell, support: Support, table: OcclusionTable, pose_sets, weights,
                       half_size: float = 0.0) -> np.ndarray:
    """Σ_t c(t) (eq. 6) of every table position under each of K orientations: (K, C).

    ``pose_sets[k][c]`` is position c's pose in set k (None: not scored). The sight-line
    table is unpacked once per step for all K sets, so extra orientations cost only their
    frustum test and a matrix product — the occlusion is shared.
    """
    centers_u = cell.grid.centers_of(support.union)
    frus = [_frustum_rows(cell, poses, [p is not None for p in poses], centers_u, half_size) for poses in pose_sets]
    scores = np.zeros((len(pose_sets), len(table.positions)))
    for t in range(support.steps):
        sl = support.step_slice(t)
        w = weights[sl]
        live = np.nonzero(w > 0)[0]
        if len(live) == 0:
            continue
        # Unpack only the bytes that hold live pairs (after a devaluation most pairs are 0).
        live_bytes = np.unique(live >> 3)
        bits = np.unpackbits(table.bits[t][:, live_bytes], axis=1).astype(bool)
        bits = bits[:, np.searchsorted(live_bytes, live >> 3) * 8 + (live & 7)]
        w_live = w[live].astype(np.float32)
        columns = support.pair_union[sl][live]
        for k, f in enumerate(frus):
            scores[k] += (bits & f[:, columns]).astype(np.float32) @ w_live
    return scores
