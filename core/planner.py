"""Greedy camera placement (Oščádal et al. 2023, sec. 4 and Fig. 9) and evaluation.

:func:`prepare` does everything that depends only on geometry — occupancy, the support,
candidate positions and (for ``embree``) the sight-line table — so :func:`plan` and
:func:`evaluate` can be repeated with new importance parameters, camera counts or targets
in seconds. The CLI also keeps a prepared state on disk (:mod:`core.cache`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .budget import check_dense, check_table
from .camera import CameraPose, frustum_test, look_at
from .coverage import coverage_per_step, importance_centre, relative_coverage
from .errors import CellError
from .importance import ImportanceMap, builtin_registry, compute_importance, support_radius
from .occupancy import Occupancy, compute_occupancy
from .progress import report
from .visibility import (EmbreeGeometry, OcclusionTable, Support, VoxelGeometry, build_support, frustum_half_size, occlusion_table,
                         seen_embree, seen_paper)
from .workcell import ImportanceParams, Workcell


def candidate_positions(cell: Workcell):
    """Candidate camera positions (C, 3) m on each mount volume's grid, and their volume index.

    Each axis gets floor(extent / spacing) + 1 points, centred in the box; a flat box gives a
    single layer. Order is volume, then x, y, z — the stable tie-break of the greedy search.
    """
    pts, owner = [], []
    lo_grid, hi_grid = cell.grid.origin_array, cell.grid.max_corner
    for v, vol in enumerate(cell.mount_volumes):
        lo, hi = np.asarray(vol.min, float), np.asarray(vol.max, float)
        if vol.spacing <= 0:
            raise CellError(f"mount volume {vol.name!r}: spacing = {vol.spacing} must be > 0 m (e.g. 0.05)")
        if np.any(hi < lo):
            raise CellError(f"mount volume {vol.name!r}: max {hi.tolist()} is below min {lo.tolist()} on some axis; the box is empty — swap or fix the corners")
        gap = np.linalg.norm(np.maximum(np.maximum(lo_grid - hi, lo - hi_grid), 0.0))
        if gap > cell.camera.far:
            raise CellError(f"mount volume {vol.name!r} is {gap:.2f} m from the grid, beyond the camera's far limit "
                            f"({cell.camera.far} m): no candidate could see anything; move it closer")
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


@dataclass(eq=False)
class Prepared:
    """Geometry-derived state, reusable while the geometry and candidates stay the same."""

    cell: Workcell
    occupancy: Occupancy
    support: Support
    candidates: np.ndarray
    candidate_volume: np.ndarray
    table: OcclusionTable | None
    timings: dict = field(default_factory=dict)
    geometry: EmbreeGeometry | None = None


def _geometry(cell: Workcell, occupancy: Occupancy) -> EmbreeGeometry:
    if cell.planner.visibility == "voxel":
        return VoxelGeometry(cell, occupancy, keep=True)
    return EmbreeGeometry(cell, keep=True)


def prepare(cell: Workcell, progress=None, registry=None, occupancy: Occupancy | None = None,
            table: OcclusionTable | None = None, radius: float | None = None,
            support: Support | None = None, trace_candidates: bool = True) -> Prepared:
    """Occupancy, support, candidates and (methods ``embree``/``voxel``) the sight-line table.

    ``occupancy``/``table``/``support`` may come from a cache; ``radius`` (m) widens the support so later
    re-plans with larger thresholds can reuse it. ``trace_candidates=False`` skips the candidates'
    sight-line table: enough for :func:`evaluate` of a few given cameras, not for :func:`plan`.
    """
    timings = {}
    t0 = time.perf_counter()
    candidates, owner = candidate_positions(cell)
    need = support_radius(cell.importance, registry)
    check_dense(cell.grid, cell.steps, max(need, radius or 0.0), cell.planner.memory_limit_gb)
    if occupancy is None:
        occupancy = compute_occupancy(cell, progress)
    timings["occupancy"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    if support is None or support.radius + 1e-12 < max(need, radius or 0.0):
        support = build_support(cell.grid, occupancy, max(need, radius or 0.0))
    timings["support"] = time.perf_counter() - t0
    if support.pairs == 0:
        raise CellError("no voxel lies near the hazard: the robot never enters the grid; enlarge grid.min/max around it")
    t0 = time.perf_counter()
    geometry = None
    if cell.planner.visibility in ("embree", "voxel"):
        geometry = _geometry(cell, occupancy)
        if table is None and trace_candidates:
            check_table(len(candidates), support, sum(len(b.faces) for b in cell.hazards), cell.planner.memory_limit_gb)
            table = occlusion_table(cell, support, candidates, cell.planner.threads, progress, geometry)
    timings["sight_lines"] = time.perf_counter() - t0
    return Prepared(cell, occupancy, support, candidates, owner, table, timings, geometry)


def importance_for(prepared: Prepared, params: ImportanceParams | None = None, registry=None) -> ImportanceMap:
    """Eq. 5 importance over the prepared cell; CellError when Σk = 0 or the support is too small."""
    params = params or prepared.cell.importance
    need = support_radius(params, registry)
    if need > prepared.support.radius + 1e-12:
        raise CellError(f"importance thresholds reach {need} m but the prepared support only {prepared.support.radius} m; prepare again")
    imp = compute_importance(prepared.cell, prepared.occupancy, registry or builtin_registry(), params)
    if imp.total <= 0:
        raise CellError("total importance is zero: no voxel near the robot has weight — is every access plane or worker zone "
                        "farther than its l_max from the robot? Move it closer or raise l_max")
    return imp


@dataclass(frozen=True)
class PlannedCamera:
    """A chosen camera: pose, marginal gain and cumulative coverage (fractions 0..1)."""

    name: str
    pose: CameraPose
    gain: float
    coverage: float
    candidate: int = -1


@dataclass(frozen=True, eq=False)
class Plan:
    """Result of planning or evaluating: cameras in order and the coverage of the whole set."""

    cameras: tuple
    coverage: float
    coverage_per_step: np.ndarray
    visibility: str
    stop_reason: str
    seen: np.ndarray            # (S,) bool: pairs seen by the set
    timings: dict


def _seen(prepared: Prepared, poses, rows=None, progress=None) -> np.ndarray:
    cell = prepared.cell
    if cell.planner.visibility == "paper":
        return seen_paper(cell, prepared.occupancy, prepared.support, poses, progress)
    positions = np.array([p.position for p in poses], float).reshape(-1, 3)
    if rows is None:
        if prepared.geometry is None:
            prepared.geometry = _geometry(cell, prepared.occupancy)
        table = occlusion_table(cell, prepared.support, positions, cell.planner.threads, geometry=prepared.geometry)
        rows = np.arange(len(poses))
    else:
        table = prepared.table
    return seen_embree(cell, prepared.support, table, rows, poses)


def _frustum_rows(cell: Workcell, poses, valid, points: np.ndarray, chunk: int = 64) -> np.ndarray:
    """Bool (P, n): frustum test of many poses at once (as :func:`core.camera.in_frustum`)."""
    out = np.zeros((len(poses), len(points)), bool)
    rows = np.nonzero(valid)[0]
    half = frustum_half_size(cell)
    # Chunks of rows keep the temporaries in cache; one (P, n) float array per term is slow.
    for start in range(0, len(rows), chunk):
        part = [poses[r] for r in rows[start:start + chunk]]
        out[rows[start:start + chunk]] = frustum_test(cell.camera, [p.position for p in part], [p.forward for p in part],
                                                      [p.up for p in part], points, half)
    return out


def score_orientations(prepared: Prepared, pose_sets, weights) -> np.ndarray:
    """Σ_t c(t) (eq. 6) of every candidate under each of K orientations: (K, C).

    ``pose_sets[k][c]`` is candidate c's pose in set k (None: not scored). The sight-line
    table is unpacked once per step for all K sets, so extra orientations cost only their
    frustum test and a matrix product — the occlusion is shared.
    """
    cell, support, table = prepared.cell, prepared.support, prepared.table
    centers_u = cell.grid.centers_of(support.union)
    frus = [_frustum_rows(cell, poses, [p is not None for p in poses], centers_u) for poses in pose_sets]
    scores = np.zeros((len(pose_sets), len(prepared.candidates)))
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


def _scores_paper(prepared: Prepared, poses, valid, weights, progress) -> np.ndarray:
    scores = np.zeros(len(poses))
    for c, pose in enumerate(poses):
        report(progress, "paper candidates", c, len(poses))
        if valid[c]:
            scores[c] = float(seen_paper(prepared.cell, prepared.occupancy, prepared.support, [pose])[0] @ weights)
    return scores


def plan(prepared: Prepared, importance: ImportanceMap | None = None, max_cameras: int | None = None,
         target_coverage: float | None = None, progress=None) -> Plan:
    """Greedy selection with devaluation (Fig. 9): best c_rel, zero what it sees, repeat.

    Every candidate is aimed at the importance centre of gravity of what is still unseen,
    recomputed after each devaluation. Stops at the target coverage (fraction), the camera
    limit, or when no candidate adds anything. Ties go to the lowest candidate index.
    """
    cell, support = prepared.cell, prepared.support
    if cell.planner.visibility != "paper" and prepared.table is None:
        raise ValueError("plan() needs the candidates' sight-line table: prepare(..., trace_candidates=True)")
    max_cameras = max_cameras or cell.planner.max_cameras
    target = target_coverage if target_coverage is not None else cell.planner.target_coverage
    t_start = time.perf_counter()
    importance = importance or importance_for(prepared)
    weights = support.gather(importance.importance).astype(np.float64)
    total = float(weights.sum())
    remaining = weights.copy()
    seen_all = np.zeros(support.pairs, bool)
    cameras, stop = [], "max_cameras"
    for k in range(max_cameras):
        report(progress, "greedy selection", k, max_cameras)
        centre = importance_centre(cell.grid, support, remaining)
        if centre is None:
            stop = "target"
            break
        valid = np.linalg.norm(prepared.candidates - centre, axis=1) > 1e-9
        poses = [look_at(p, centre) if ok else None for p, ok in zip(prepared.candidates, valid)]
        if cell.planner.visibility == "paper":
            scores = _scores_paper(prepared, poses, valid, remaining, progress)
        else:
            scores = score_orientations(prepared, [poses], remaining)[0]
        best = int(np.argmax(scores))
        if scores[best] <= 0:
            stop = "no_gain"
            break
        seen = _seen(prepared, [poses[best]], rows=[best])[0]
        gain = float(remaining[seen].sum()) / total
        remaining[seen] = 0.0
        seen_all |= seen
        coverage = 1.0 - float(remaining.sum()) / total
        cameras.append(PlannedCamera(f"CamPlace_Camera_{k + 1}", poses[best], gain, coverage, best))
        if coverage >= target - 1e-12:
            stop = "target"
            break
    report(progress, "greedy selection", max_cameras, max_cameras)
    timings = dict(prepared.timings)
    timings["selection"] = time.perf_counter() - t_start
    return Plan(tuple(cameras), relative_coverage(weights, seen_all), coverage_per_step(support, weights, seen_all),
                cell.planner.visibility, stop, seen_all, timings)


def evaluate(prepared: Prepared, poses, importance: ImportanceMap | None = None, names=None, progress=None) -> Plan:
    """Coverage of a given camera set (e.g. an engineer's), with each camera's marginal gain."""
    if not poses:
        raise CellError("the cameras file holds no camera; give at least one pose")
    cell, support = prepared.cell, prepared.support
    t_start = time.perf_counter()
    importance = importance or importance_for(prepared)
    weights = support.gather(importance.importance).astype(np.float64)
    total = float(weights.sum())
    seen = _seen(prepared, list(poses), progress=progress)
    seen_all = np.zeros(support.pairs, bool)
    cameras = []
    for k, pose in enumerate(poses):
        new = seen[k] & ~seen_all
        seen_all |= seen[k]
        name = names[k] if names else f"Camera_{k + 1}"
        cameras.append(PlannedCamera(name, pose, float(weights[new].sum()) / total, float(weights[seen_all].sum()) / total))
    timings = dict(prepared.timings)
    timings["evaluation"] = time.perf_counter() - t_start
    return Plan(tuple(cameras), relative_coverage(weights, seen_all), coverage_per_step(support, weights, seen_all),
                cell.planner.visibility, "evaluated", seen_all, timings)
