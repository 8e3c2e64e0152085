"""Camera selection (Oščádal et al. 2023, sec. 4 and Fig. 9) and evaluation.

:func:`prepare` does everything that depends only on geometry — occupancy, the support,
candidate positions and (for ``embree``/``voxel``) the sight-line table — so :func:`plan` and
:func:`evaluate` can be repeated with new importance parameters, camera counts or targets
in seconds. :mod:`camplace.pipeline` adds the cache and is what front ends call.

An optimizer is any object with the :class:`Optimizer` interface; ``paper-greedy``
(:class:`GreedyOptimizer`, the paper's greedy selection with devaluation) is built in.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from typing import Protocol

from .budget import cell_counts, check_stage
from .camera import look_at_all
from .coverage import coverage_per_step, importance_centre, relative_coverage
from .errors import CellError
from .importance import ImportanceMap, builtin_registry, compute_importance, support_radius
from .occupancy import Occupancy, compute_occupancy
from .progress import report
from .sight_lines import OcclusionTable
from .support import Support, build_support
from .visibility import VisibilityMethod, visibility_method
from .workcell import ImportanceParams, Workcell


def candidate_positions(cell: Workcell):
    """Candidate camera positions (C, 3) m on each mount volume's grid, and their volume index.

    Each axis gets floor(extent / spacing) + 1 points, centred in the box; a flat box gives a
    single layer. Order is volume, then x, y, z — the stable tie-break of the greedy search.
    The boxes were checked by :func:`camplace.workcell.validate_workcell` when the cell was built.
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


@dataclass(eq=False)
class Prepared:
    """Geometry-derived state, reusable while the geometry and candidates stay the same.

    ``method`` is the visibility method and ``state`` its per-cell state (scenes); ``table`` the
    candidates' sight-line table (None for ``paper`` or when not traced).
    """

    cell: Workcell
    occupancy: Occupancy
    support: Support
    candidates: np.ndarray
    candidate_volume: np.ndarray
    table: OcclusionTable | None
    timings: dict = field(default_factory=dict)
    method: VisibilityMethod | None = None
    state: object = None
    #: Data optimizers derive from this state (e.g. a pruned candidate matrix), keyed by what it
    #: was derived from; it lives and dies with the prepared state, so nothing is global.
    memo: dict = field(default_factory=dict)

    def seen(self, poses, rows=None, progress=None) -> np.ndarray:
        """Bool (P, S): support pairs each pose sees (``rows``: their candidate indices, if any)."""
        return self.method.seen(self.cell, self.occupancy, self.support, self.table, self.state, poses, rows, progress)

    def score(self, pose_sets, weights, progress=None) -> np.ndarray:
        """(K, C) weighted coverage of every candidate under K orientation sets (eq. 6)."""
        return self.method.score(self.cell, self.occupancy, self.support, self.table, self.state, pose_sets, weights,
                                 progress)


def prepare(cell: Workcell, progress=None, registry=None, occupancy: Occupancy | None = None,
            table: OcclusionTable | None = None, radius: float | None = None,
            support: Support | None = None, trace_candidates: bool = True,
            method: VisibilityMethod | None = None, state=None) -> Prepared:
    """Occupancy, support, candidates and (methods ``embree``/``voxel``) the sight-line table.

    ``occupancy``/``table``/``support`` may come from a cache; ``radius`` (m) widens the support so later
    re-plans with larger thresholds can reuse it. ``trace_candidates=False`` skips the candidates'
    sight-line table: enough for :func:`evaluate` of a few given cameras, not for :func:`plan`.
    ``method`` overrides the visibility method named by ``cell.planner.visibility``; ``state`` is
    that method's per-cell state from an earlier prepare of the same geometry (kept scenes).
    """
    method = method or visibility_method(cell.planner.visibility)
    timings = {}
    t0 = time.perf_counter()
    candidates, owner = candidate_positions(cell)
    need = max(support_radius(cell.importance, registry), radius or 0.0)
    # The memory guard: each large stage is refused before it allocates when the plan's estimate
    # for it (core.budget.plan_memory, the one camplace info prints) exceeds the limit.
    limit = cell.planner.memory_limit_gb
    trace = method.traces_candidates and trace_candidates
    counts = cell_counts(cell, radius=need, trace=trace, registry=registry)
    if occupancy is None:
        check_stage("occupancy", counts, limit)
        occupancy = compute_occupancy(cell, progress)
    timings["occupancy"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    if support is None or support.radius + 1e-12 < need:
        check_stage("support", counts, limit)
        support = build_support(cell.grid, occupancy, need)
        table = None   # a table traced over a narrower support does not cover the new pairs
    timings["support"] = time.perf_counter() - t0
    if support.pairs == 0:
        raise CellError("no voxel lies near the hazard: the robot never enters the grid; enlarge grid.min/max around it")
    counts = cell_counts(cell, support, radius=need, trace=trace and table is None, registry=registry)
    # Dense importance fields and the candidates' selection come after prepare: refused here too,
    # before the sight-line table (the longest stage) is traced.
    for stage in ("sight_lines", "importance", "selection") if counts.trace else ("importance",):
        check_stage(stage, counts, limit)
    t0 = time.perf_counter()
    if state is None:
        state = method.obstacles(cell, occupancy)
    if trace and table is None:
        table = method.trace(cell, support, candidates, state, cell.planner.threads, progress)
    timings["sight_lines"] = time.perf_counter() - t0
    return Prepared(cell, occupancy, support, candidates, owner, table, timings, method, state)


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
    pose: object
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
    optimizer: str = "paper-greedy"
    #: What the optimizer reports beside the cameras (upper bound, single-failure coverage, ...);
    #: see :class:`Optimizer` and docs/formats.md.
    details: dict = field(default_factory=dict)


class Optimizer(Protocol):
    """Chooses cameras among the prepared candidates.

    ``select`` returns the chosen cameras in order, the stop reason (``"target"``: coverage
    reached ``target``, ``"max_cameras"`` or ``"no_gain"``: no candidate adds anything, with
    optional detail after a ``;``) and a dict of details for plan.json (``upper_bound``,
    ``single_failure_coverage``, ... — docs/formats.md; ``{}`` for none). ``weights`` (S,) is
    the importance of every support pair; it must not be modified.
    """

    name: str

    def select(self, prepared: Prepared, weights: np.ndarray, max_cameras: int, target: float,
               progress=None) -> tuple[list, str, dict]:
        ...


class GreedyOptimizer:
    """``paper-greedy``: greedy selection with devaluation (Fig. 9 of Oščádal et al. 2023).

    Every candidate is aimed at the importance centre of gravity of what is still unseen,
    recomputed after each devaluation; the best camera's seen importance is zeroed and the
    search repeats. Ties go to the lowest candidate index.
    """

    name = "paper-greedy"

    def select(self, prepared: Prepared, weights: np.ndarray, max_cameras: int, target: float, progress=None):
        cameras, stop, _ = self.search(prepared, weights, max_cameras, target, progress)
        return cameras, stop, {}

    def search(self, prepared: Prepared, weights: np.ndarray, max_cameras: int, target: float, progress=None):
        """:meth:`select`'s cameras and stop reason, and the pose list of every round (each
        candidate aimed at that round's centre of gravity; None where it sits on the centre)."""
        cell, support = prepared.cell, prepared.support
        total = float(weights.sum())
        remaining = weights.copy()
        cameras, stop, rounds = [], "max_cameras", []
        for k in range(max_cameras):
            report(progress, "greedy selection", k, max_cameras)
            centre = importance_centre(cell.grid, support, remaining)
            if centre is None:
                stop = "target"
                break
            poses = look_at_all(prepared.candidates, centre)
            rounds.append(poses)
            scores = prepared.score([poses], remaining, progress)[0]
            best = int(np.argmax(scores))
            if scores[best] <= 0:
                stop = "no_gain"
                break
            seen = prepared.seen([poses[best]], rows=[best])[0]
            gain = float(remaining[seen].sum()) / total
            remaining[seen] = 0.0
            coverage = 1.0 - float(remaining.sum()) / total
            cameras.append(PlannedCamera(f"CamPlace_Camera_{k + 1}", poses[best], gain, coverage, best))
            if coverage >= target - 1e-12:
                stop = "target"
                break
        report(progress, "greedy selection", max_cameras, max_cameras)
        return cameras, stop, rounds


def builtin_optimizers() -> dict:
    """{name: optimizer} of the built-in optimizers (a fresh dict: callers may add their own).

    ``paper-greedy`` (the default; the same cameras as :class:`GreedyOptimizer`, plus the bound in
    plan.json), ``orientation-greedy``, ``lazy-greedy``, ``local-search``, ``anneal`` and ``exact``
    (:mod:`camplace.optimizers`, imported here to avoid an import cycle).
    """
    from .optimizers import optimizers

    return optimizers()


def optimizer_named(name: str, optimizers: dict | None = None) -> Optimizer:
    """The optimizer called ``name``; CellError naming the choices when there is none."""
    optimizers = optimizers or builtin_optimizers()
    if name not in optimizers:
        raise CellError(f"optimizer {name!r}: use one of {sorted(optimizers)}")
    return optimizers[name]


def plan(prepared: Prepared, importance: ImportanceMap | None = None, max_cameras: int | None = None,
         target_coverage: float | None = None, progress=None, optimizer: Optimizer | None = None) -> Plan:
    """Choose cameras with ``optimizer`` (default ``paper-greedy``) and score the chosen set.

    Stops at the target coverage (fraction), the camera limit, or when no candidate adds anything.
    """
    cell, support = prepared.cell, prepared.support
    if prepared.method.traces_candidates and prepared.table is None:
        raise ValueError("plan() needs the candidates' sight-line table: prepare(..., trace_candidates=True)")
    optimizer = optimizer or GreedyOptimizer()
    max_cameras = max_cameras or cell.planner.max_cameras
    target = target_coverage if target_coverage is not None else cell.planner.target_coverage
    t_start = time.perf_counter()
    importance = importance or importance_for(prepared)
    weights = support.gather(importance.importance).astype(np.float64)
    weights.setflags(write=False)
    cameras, stop, details = optimizer.select(prepared, weights, max_cameras, target, progress)
    seen_all = np.zeros(support.pairs, bool)
    if cameras:
        rows = [c.candidate for c in cameras]
        seen_all = prepared.seen([c.pose for c in cameras], rows=rows if min(rows) >= 0 else None).any(axis=0)
    timings = dict(prepared.timings)
    timings["selection"] = time.perf_counter() - t_start
    return Plan(tuple(cameras), relative_coverage(weights, seen_all), coverage_per_step(support, weights, seen_all),
                prepared.method.name, stop, seen_all, timings, optimizer.name, dict(details))


def evaluate(prepared: Prepared, poses, importance: ImportanceMap | None = None, names=None, progress=None) -> Plan:
    """Coverage of a given camera set (e.g. an engineer's), with each camera's marginal gain."""
    if not poses:
        raise CellError("the cameras file holds no camera; give at least one pose")
    support = prepared.support
    t_start = time.perf_counter()
    importance = importance or importance_for(prepared)
    weights = support.gather(importance.importance).astype(np.float64)
    total = float(weights.sum())
    seen = prepared.seen(list(poses), progress=progress)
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
                prepared.method.name, "evaluated", seen_all, timings, "given")
