"""The sight-line table: which support pairs each candidate *position* has a clear line to.

A voxel is visible when its centre lies in the viewing frustum and the sight line from the
camera to it misses the obstacles. Sight lines depend only on the camera position and the
step, so they are traced once per (position, step) — static geometry once per position, the
hazard once per step for all positions at once — and reused for every orientation, every
greedy round and every change of importance parameters. The frustum test is then a cheap
matrix product per pose.
"""

from __future__ import annotations

import math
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
                    progress=None, geometry: MeshObstacles | None = None, block: int = 64,
                    steps=None) -> OcclusionTable:
    """Trace every sight line (position → support voxel centre) once per step.

    ``steps`` (step indices, default all) restricts the table to those steps: ``bits[i]`` is
    then step ``steps[i]`` — a shard of the full table, as a distributed run traces it.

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
    steps = list(range(support.steps)) if steps is None else [int(t) for t in steps]
    total = len(steps) + 2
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
        for i, t in enumerate(steps):
            report(progress, "sight lines", 2 + i, total)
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
    # Unpack only the bytes that hold live pairs (after a devaluation most pairs are 0).
    for t, live_bytes, pick, columns, w_live in _live_steps(support, weights):
        bits = np.unpackbits(table.bits[t][:, live_bytes], axis=1).astype(bool)[:, pick]
        for k, f in enumerate(frus):
            scores[k] += (bits & f[:, columns]).astype(np.float32) @ w_live
    return scores


def _live_steps(support: Support, weights) -> list:
    """Per step with weight left: (t, bytes holding live pairs, bit index of each live pair in
    those bytes, the pairs' union voxels, their float32 weights)."""
    out = []
    for t in range(support.steps):
        sl = support.step_slice(t)
        w = weights[sl]
        live = np.nonzero(w > 0)[0]
        if len(live) == 0:
            continue
        live_bytes = np.unique(live >> 3)
        pick = np.searchsorted(live_bytes, live >> 3) * 8 + (live & 7)
        out.append((t, live_bytes, pick, support.pair_union[sl][live], w[live].astype(np.float32)))
    return out


def weighted_sight_lines(support: Support, table: OcclusionTable, weights, rows, steps=None) -> np.ndarray:
    """(len(rows), U) float32: per table position and support voxel, Σ_t of the weight of the
    voxel's pair at step t where that position has a clear sight line to it.

    A camera at a fixed pose sees a pair when its sight line is clear at that step and the
    voxel lies in the frustum, which does not depend on the step; so the weighted coverage of
    any orientation at that position is the frustum-masked sum of this row, the same for every
    orientation — the per-step work is done once per position, not once per orientation.
    ``steps`` is :func:`_live_steps` of ``weights`` when the caller has it already.
    """
    rows = np.asarray(rows)
    out = np.zeros((len(rows), len(support.union)), np.float32)
    for t, live_bytes, pick, cols, w_live in (steps if steps is not None else _live_steps(support, weights)):
        bits = np.unpackbits(table.bits[t][rows[:, None], live_bytes], axis=1)[:, pick]
        # Pairs of one step are distinct voxels, so the fancy-indexed add has no repeats.
        out[:, cols] += bits * w_live
    return out


def _pose_arrays(pose_sets, n_pos: int):
    """(K, C, 3) position/forward/up arrays of the pose sets and a (K, C) validity mask."""
    zero = (0.0, 0.0, 0.0)
    valid = np.array([[p is not None for p in poses] for poses in pose_sets], bool).reshape(len(pose_sets), n_pos)

    def field(name):
        return np.array([[getattr(p, name) if p is not None else zero for p in poses] for poses in pose_sets],
                        float).reshape(len(pose_sets), n_pos, 3)

    return field("position"), field("forward"), field("up"), valid


def frustum_planes(model: CameraModel, forwards: np.ndarray, ups: np.ndarray, half_size: float = 0.0) -> np.ndarray:
    """(..., 6, 4) homogeneous planes (n, o) of each pose's frustum, relative to the camera
    position: a point at offset d from the camera is inside when n·d + o ≤ 0 for all six
    (right, left, top, bottom, near, far) — the same tests as :func:`camplace.camera.frustum_test`,
    including its per-plane cube margins for ``half_size`` > 0 (m)."""
    fwd = np.asarray(forwards, float)
    up = np.asarray(ups, float)
    right = np.cross(fwd, up)
    ah, av = math.atan(model.tan_half_h), math.atan(model.tan_half_v)
    normals = [math.cos(ah) * right - math.sin(ah) * fwd, -math.cos(ah) * right - math.sin(ah) * fwd,
               math.cos(av) * up - math.sin(av) * fwd, -math.cos(av) * up - math.sin(av) * fwd, -fwd, fwd]
    out = np.zeros(fwd.shape[:-1] + (6, 4))
    for p, n in enumerate(normals):
        out[..., p, :3] = n
        out[..., p, 3] = -half_size * np.abs(n).sum(axis=-1)
    out[..., 4, 3] += model.near
    out[..., 5, 3] -= model.far
    return out


def score_orientations_shared(cell: Workcell, support: Support, table: OcclusionTable, pose_sets, weights,
                              half_size: float = 0.0, threads: int = 0, block: int = 128,
                              progress=None) -> np.ndarray:
    """As :func:`score_orientations`, for many orientation sets: (K, C) weighted coverage.

    Each position's weighted sight-line row (:func:`weighted_sight_lines`) is built once and
    every orientation's score is its frustum-masked sum, so K orientations cost one pass over
    the steps plus K frustum tests over the voxels that still carry weight from that
    position. Poses must sit at their table position (``pose_sets[k][c].position`` =
    ``table.positions[c]``), as every orientation set does. Scores are summed in float32 per
    position and may differ from :func:`score_orientations` in the last digits.
    """
    model = cell.camera
    n_pos = len(table.positions)
    pos, fwd, up, valid = _pose_arrays(pose_sets, n_pos)
    off = np.abs(pos - table.positions[None]).max(axis=2)
    if np.any(off[valid] > 1e-9):
        raise ValueError("score_orientations_shared: every pose must sit at its table position")
    n_sets = len(pose_sets)
    # Per position and plane, the (K, 4) rows of all its orientations: (C, 6, K, 4).
    planes = np.ascontiguousarray(frustum_planes(model, fwd, up, half_size).transpose(1, 2, 0, 3))
    planes32 = planes.astype(np.float32)
    centers_u = cell.grid.centers_of(support.union)
    scores = np.zeros((n_sets, n_pos))
    blocks = [np.arange(b, min(b + block, n_pos)) for b in range(0, n_pos, block)]
    weights = np.asarray(weights)
    steps = _live_steps(support, weights)

    def score_block(rows):
        w_rows = weighted_sight_lines(support, table, weights, rows, steps)
        out = np.zeros((n_sets, len(rows)))
        for j, c in enumerate(rows):
            keep = np.nonzero(w_rows[j] > 0)[0]
            if len(keep) == 0:
                continue
            d = np.ones((4, len(keep)))
            d[:3] = (centers_u[keep] - table.positions[c]).T
            d32 = d.astype(np.float32)
            # A voxel is in an orientation's frustum when it lies on the inner side of all six
            # planes: the largest plane value is ≤ 0. float32 halves the memory traffic; values
            # within its rounding error of a plane are decided again in float64, so the result
            # is the float64 test's.
            # einsum without optimize runs its own loop, not a BLAS call: this runs in our worker
            # threads, and a multithreaded BLAS on these small products is ten times slower on
            # a loaded machine (its threads spin against ours).
            worst = np.einsum("ki,in->kn", planes32[c, 0], d32, optimize=False)
            for p in range(1, 6):
                np.maximum(worst, np.einsum("ki,in->kn", planes32[c, p], d32, optimize=False), out=worst)
            tol = np.float32(1e-5 * (1.0 + float(np.abs(d[:3]).max())))
            k_near, v_near = np.nonzero(np.abs(worst) <= tol)
            if len(k_near):
                exact = np.einsum("pmi,im->pm", planes[c][:, k_near], d[:, v_near]).max(axis=0)
                worst[k_near, v_near] = np.where(exact <= 0.0, -1.0, 1.0)
            out[:, j] = np.einsum("kn,n->k", (worst <= 0.0).astype(np.float32), w_rows[j, keep], optimize=False)
        return rows, out

    with ThreadPoolExecutor(_thread_count(threads)) as pool:
        for i, (rows, part) in enumerate(pool.map(score_block, blocks)):
            scores[:, rows] = part
            report(progress, "orientation scores", i + 1, len(blocks))
    scores[~valid] = 0.0
    return scores
