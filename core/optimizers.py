"""Optimizers beyond the paper's greedy, and the bound every plan reports.

- ``orientation-greedy``: greedy with devaluation like ``paper-greedy``, but each round every
  position is scored under a whole orientation set (:mod:`camplace.orientations`, ≥ 64 per
  position) around the current centre of gravity; gains are exact (``prepared.score`` with
  the devalued weights).
- ``lazy-greedy``, ``local-search``, ``anneal``, ``exact``: weighted maximum coverage
  (:mod:`camplace.maxcover`) over a fixed, pruned candidate matrix (:func:`pruned_candidates`,
  :func:`coverage_matrix`).

Every optimizer returns, beside its cameras and stop reason, ``details`` for plan.json: the
upper bound on the best coverage with its candidates, the single-failure coverage and its
options (``planner.Plan.details``, written by :func:`camplace.export.plan_document`).
"""

from __future__ import annotations

import hashlib
import time

import numpy as np

from .coverage import importance_centre
from .orientations import OrientationSpec, all_candidate_poses, candidate_poses, cluster_centres, orientation_sets
from .planner import GreedyOptimizer, PlannedCamera
from .progress import report
from .selection import CandidatePoses, CoverageMatrix, merge_columns


# ---------------------------------------------------------------------------------------------
# The coverage matrix.


def _seen_live(prepared, poses, rows, live_idx) -> np.ndarray:
    """Bool (P, L): which of the pairs ``live_idx`` each pose sees — ``prepared.seen`` restricted
    to those pairs. For the sight-line methods only the table bytes holding them are unpacked."""
    table = prepared.table
    method = prepared.method
    if table is None or not hasattr(method, "half_size"):
        return prepared.seen(list(poses), rows=rows)[:, live_idx]
    from .sight_lines import frustum_masks

    cell, support = prepared.cell, prepared.support
    centers_u = cell.grid.centers_of(support.union)
    frus = frustum_masks(cell.camera, list(poses), centers_u, method.half_size(cell))
    rows = np.asarray(rows)
    out = np.zeros((len(poses), len(live_idx)), bool)
    offsets = support.offsets
    for t in range(support.steps):
        a, b = np.searchsorted(live_idx, [offsets[t], offsets[t + 1]])
        if a == b:
            continue
        local = live_idx[a:b] - offsets[t]
        live_bytes = np.unique(local >> 3)
        bits = np.unpackbits(table.bits[t][rows][:, live_bytes], axis=1).astype(bool)
        bits = bits[:, np.searchsorted(live_bytes, local >> 3) * 8 + (local & 7)]
        out[:, a:b] = bits & frus[:, support.pair_union[offsets[t] + local]]
    return out


def _unique_rows(packed: np.ndarray) -> tuple:
    """(distinct rows, inverse) of a uint8 matrix. Rows of up to 8 bytes (plans of up to 64
    cameras) are compared as one integer each, far faster than ``np.unique(axis=0)``; the row
    order differs, which :func:`camplace.selection.merge_columns` renumbers away."""
    if packed.shape[1] <= 8:
        wide = np.zeros((len(packed), 8), np.uint8)
        wide[:, :packed.shape[1]] = packed
        _, first, inverse = np.unique(wide.view(np.uint64).ravel(), return_index=True, return_inverse=True)
        return packed[first], inverse.reshape(-1)
    sig, inverse = np.unique(packed, axis=0, return_inverse=True)
    return sig, inverse.reshape(-1)


def coverage_matrix(prepared, weights, candidates: CandidatePoses, progress=None, batch: int = 256,
                    total: float | None = None) -> CoverageMatrix:
    """The :class:`CoverageMatrix` of ``candidates`` over the pairs with weight > 0.

    ``prepared.seen`` (for ``embree``/``voxel`` its table bits, only the live pairs unpacked) in
    batches of ``batch`` poses; identical pairs are merged batch-free by their packed
    signatures, then :func:`camplace.selection.merge_columns` numbers the groups. ``total``
    (default Σ weights) is the importance coverage is a fraction of.
    """
    weights = np.asarray(weights, np.float64)
    total = float(weights.sum()) if total is None else float(total)
    live_idx = np.nonzero(weights > 0)[0]
    n = len(candidates)
    if len(live_idx) == 0 or n == 0:
        return CoverageMatrix(candidates, np.zeros((n, 0), bool), np.zeros(0), total, np.full(len(weights), -1, np.int64))
    packed = np.zeros((len(live_idx), (n + 7) // 8), np.uint8)
    for start in range(0, n, batch):
        report(progress, "coverage matrix", start, n)
        stop = min(start + batch, n)
        part = _seen_live(prepared, candidates.poses[start:stop], candidates.position_index[start:stop], live_idx)
        # Bits of row start..stop-1 (start is a multiple of 8 when batch is).
        packed[:, start // 8:(stop + 7) // 8] = np.packbits(part.T, axis=1)
    report(progress, "coverage matrix", n, n)
    # Pairs with the same signature are one column; merge them before unpacking the matrix.
    sig, inverse = _unique_rows(packed)
    w_sig = np.bincount(inverse, weights=weights[live_idx], minlength=len(sig))
    seen_sig = np.unpackbits(sig, axis=1, count=n).T.astype(bool)                # (N, U)
    seen, group_weights, group_of_sig = merge_columns(seen_sig, w_sig)
    group_of_pair = np.full(len(weights), -1, np.int64)
    group_of_pair[live_idx] = group_of_sig[inverse]
    return CoverageMatrix(candidates, seen, group_weights, total, group_of_pair)


def pruned_candidates(prepared, weights, spec: OrientationSpec | None = None, max_rows: int = 2048,
                      per_position: int = 2, extra=()) -> CandidatePoses:
    """Candidate poses for the matrix optimizers, pruned to at most ``max_rows`` (+ ``extra``).

    Every (position, orientation) of :func:`camplace.orientations.all_candidate_poses` is scored
    once with ``prepared.score``; kept are each position's best ``per_position`` orientations,
    then the best remaining pairs overall up to ``max_rows``, then ``extra`` ((pose, position,
    label) — e.g. paper-greedy's picks), in that order.
    """
    sets, labels = all_candidate_poses(prepared, weights, spec)
    scores = prepared.score(sets, weights)                                  # (K, C)
    valid = np.array([[p is not None for p in s] for s in sets])
    scores = np.where(valid, scores, -np.inf)
    _, c_n = scores.shape
    # max_rows is a cap: fewer rows than positions × per_position keep only the best overall.
    per_position = min(per_position, max_rows // max(c_n, 1))
    chosen = np.zeros(scores.shape, bool)
    order = np.argsort(-scores, axis=0, kind="stable")[:per_position]      # best orientations per position
    for c in range(c_n):
        for k in order[:, c]:
            if np.isfinite(scores[k, c]) and scores[k, c] > 0:
                chosen[k, c] = True
    flat = np.argsort(-scores.ravel(), kind="stable")
    budget = max_rows - int(chosen.sum())
    for idx in flat:
        if budget <= 0:
            break
        k, c = divmod(int(idx), c_n)
        if chosen[k, c] or not np.isfinite(scores[k, c]) or scores[k, c] <= 0:
            continue
        chosen[k, c] = True
        budget -= 1
    keep = sorted(zip(*np.nonzero(chosen)), key=lambda kc: (kc[1], kc[0]))
    base = candidate_poses(sets, labels, keep)
    if not extra:
        return base
    return CandidatePoses(np.concatenate([base.position_index, np.array([e[1] for e in extra], np.int64)]),
                          base.poses + tuple(e[0] for e in extra), base.labels + tuple(e[2] for e in extra))


# ---------------------------------------------------------------------------------------------
# Bounds and details.


def _maxcover():
    from . import maxcover
    return maxcover


def _cameras(m: CoverageMatrix, rows, total_weights) -> list:
    """PlannedCameras of matrix rows in greedy order (largest marginal gain first)."""
    rows, ordered = list(rows), []
    while rows:
        gains = m.gains(ordered)
        best = max(rows, key=lambda r: (gains[r], -r))
        ordered.append(best)
        rows.remove(best)
    out = []
    for i, r in enumerate(ordered):
        cov = m.coverage(ordered[:i + 1])
        prev = m.coverage(ordered[:i])
        out.append(PlannedCamera(f"CamPlace_Camera_{i + 1}", m.candidates.poses[r], cov - prev, cov,
                                 int(m.candidates.position_index[r])))
    return out


def _bound_entry(value, kind, coverage, over, seconds) -> dict:
    value = min(1.0, max(float(value), float(coverage)))
    within = 100.0 * (value - coverage) / value if value > 0 else 0.0
    return {"value": value, "kind": kind, "within_pct": within, "over": over, "seconds": seconds}


def matrix_details(m: CoverageMatrix, rows, k, over, redundancy=1, use_lp=True, memory_limit_bytes=None) -> dict:
    """upper_bound (over the rows of ``m``), single-failure and redundant coverage of ``rows``."""
    mc = _maxcover()
    t0 = time.perf_counter()
    cov = m.coverage(rows)
    value, kind = mc.upper_bound(m, list(rows), k, use_lp=use_lp, memory_limit_bytes=memory_limit_bytes)
    out = {"upper_bound": _bound_entry(value, kind, cov, over, time.perf_counter() - t0),
           "single_failure_coverage": float(mc.single_failure_coverage(m, list(rows))),
           "matrix": {"rows": int(m.size[0]), "groups": int(m.size[1])}}
    if redundancy > 1:
        out["redundant_coverage"] = {"k": redundancy, "value": float(mc.redundant_coverage(m, list(rows), redundancy))}
    return out


def residual_bound(prepared, weights, cameras, pose_sets, over, redundancy=1) -> dict:
    """Upper bound, single-failure and redundant coverage of a plan, without a candidate matrix.

    For any k poses T among ``pose_sets`` (lists of orientation sets as ``prepared.score``
    takes them), f(T) ≤ f(S ∪ T) ≤ f(S) + Σ_{t∈T} g_S(t) by submodularity, S the plan's
    cameras and g_S(t) what pose t sees of the importance S leaves unseen. So f(S) plus the
    k largest single gains on that residual bounds the best k-camera coverage over those
    poses — one scoring call over every set, on the few pairs the plan leaves unseen.
    """
    mc = _maxcover()
    t0 = time.perf_counter()
    total = float(weights.sum())
    k = len(cameras)
    own = CandidatePoses(np.array([c.candidate for c in cameras], np.int64), tuple(c.pose for c in cameras),
                         tuple("plan" for _ in cameras))
    m_own = coverage_matrix(prepared, weights, own)
    cov = m_own.coverage(range(k))
    residual = np.where(m_own.seen_pairs(range(k)), 0.0, weights)
    # One scoring call over every set: the residual has few pairs left, and many sets share
    # one pass over the steps per position (sight_lines.score_orientations_shared).
    gains = prepared.score([s for sets in pose_sets for s in sets], residual).ravel() / total
    top = float(np.sort(gains)[::-1][:k].sum())
    out = {"upper_bound": _bound_entry(cov + top, "submodular (f(S) + k largest residual gains)", cov, over,
                                       time.perf_counter() - t0),
           "single_failure_coverage": float(mc.single_failure_coverage(m_own, list(range(k))))}
    if redundancy > 1:
        out["redundant_coverage"] = {"k": redundancy, "value": float(mc.redundant_coverage(m_own, list(range(k)),
                                                                                          redundancy))}
    return out


# ---------------------------------------------------------------------------------------------
# The optimizers.


class _Options:
    def __init__(self, redundancy: int = 1, time_limit: float = 120.0, seed: int = 0, min_cameras: bool = False,
                 max_rows: int = 2048, bound: bool = True, spec: OrientationSpec | None = None):
        self.redundancy = int(redundancy)
        self.time_limit = float(time_limit)
        self.seed = int(seed)
        self.min_cameras = bool(min_cameras)
        self.max_rows = int(max_rows)
        self.bound = bool(bound)
        self.spec = spec or OrientationSpec()

    def options(self) -> dict:
        return {"redundancy": self.redundancy, "time_limit_s": self.time_limit, "seed": self.seed,
                "min_cameras": self.min_cameras, "max_rows": self.max_rows}


class PaperGreedy(_Options, GreedyOptimizer):
    """``paper-greedy`` exactly as :class:`camplace.planner.GreedyOptimizer` (same cameras, same
    stop reason), plus the bound over every pose it considered (each position aimed at each
    round's centre of gravity) and the single-failure coverage."""

    name = "paper-greedy"

    def select(self, prepared, weights, max_cameras, target, progress=None):
        cameras, stop, rounds = self.search(prepared, weights, max_cameras, target, progress)
        details = {"optimizer_options": self.options()}
        if self.bound and cameras and prepared.table is not None:
            # The rounds after the last camera (a search that found no gain) add poses too.
            n_poses = sum(p is not None for poses in rounds for p in poses)
            over = (f"every set of {len(cameras)} of the {n_poses} poses paper-greedy considered "
                    f"({len(prepared.candidates)} positions, each aimed at each of its {len(rounds)} rounds' "
                    f"centres of gravity)")
            details.update(residual_bound(prepared, weights, cameras, [rounds], over, self.redundancy))
        return cameras, stop, details


class OrientationGreedy(_Options):
    """``orientation-greedy``: greedy with devaluation over an orientation set per position.

    Each round the orientation set (:func:`camplace.orientations.orientation_sets`) is built
    around the centre of gravity of what is still unseen, with octant clusters of it, and
    every (position, orientation) is scored with the devalued weights — exact marginal gains.
    Set 0 is the paper's look-at; ties go to the lowest set, then the lowest position.
    """

    name = "orientation-greedy"

    def select(self, prepared, weights, max_cameras, target, progress=None):
        cell, support = prepared.cell, prepared.support
        total = float(weights.sum())
        remaining = np.asarray(weights, np.float64).copy()
        cameras, stop, considered = [], "max_cameras", []
        t_search = 0.0
        for k in range(max_cameras):
            report(progress, "orientation greedy", k, max_cameras)
            t0 = time.perf_counter()
            centre = importance_centre(cell.grid, support, remaining)
            if centre is None:
                stop = "target"
                break
            sets, labels = orientation_sets(prepared.candidates, centre, cell.camera, self.spec,
                                            cluster_centres(cell.grid, support, remaining))
            scores = prepared.score(sets, remaining, progress)
            valid = np.array([[p is not None for p in s] for s in sets])
            scores = np.where(valid, scores, -np.inf)
            best = int(np.argmax(scores))           # row-major: lowest set first, then lowest position
            kb, cb = divmod(best, scores.shape[1])
            t_search += time.perf_counter() - t0
            considered.append((sets, labels, scores))
            if scores[kb, cb] <= 0:
                stop = "no_gain"
                break
            pose = sets[kb][cb]
            seen = prepared.seen([pose], rows=[cb])[0]
            gain = float(remaining[seen].sum()) / total
            remaining[seen] = 0.0
            coverage = 1.0 - float(remaining.sum()) / total
            cameras.append(PlannedCamera(f"CamPlace_Camera_{k + 1}", pose, gain, coverage, cb))
            if coverage >= target - 1e-12:
                stop = "target"
                break
        report(progress, "orientation greedy", max_cameras, max_cameras)
        details = {"optimizer_options": self.options(), "orientations_per_position": len(considered[0][0]) if considered
                   else 0, "search_seconds": t_search}
        if self.bound and cameras:
            # Bound over the orientation sets of every round; rows pruned to each round's best
            # orientation per position would not be a bound, so every considered pose with a
            # residual gain enters (the residual has few pairs: the matrix stays small).
            n_poses = sum(len(sets) * len(sets[0]) for sets, _, _ in considered)
            over = (f"every set of {len(cameras)} of the {n_poses} (position, orientation) poses orientation-greedy "
                    f"scored ({len(considered)} rounds)")
            details.update(residual_bound(prepared, weights, cameras, [sets for sets, _, _ in considered], over,
                                          self.redundancy))
        return cameras, stop, details


class MatrixOptimizer(_Options):
    """What the optimizers over the pruned candidate matrix share: the matrix (kept in
    ``prepared.memo``), the camera count, the stop reason and the details. Each subclass is
    one registered optimizer and defines ``_solve(m, k, target, lazy, highs_limit)``: the rows
    for ``k`` cameras, given the lazy-greedy result ``lazy`` and the bytes HiGHS may use.
    """

    def select(self, prepared, weights, max_cameras, target, progress=None):
        mc = _maxcover()
        t0 = time.perf_counter()
        # One matrix per (prepared cell, weights, size), shared by every matrix optimizer and camera
        # count: built with paper-greedy's picks for the largest count asked so far (its picks for
        # fewer cameras are a prefix of those when it stops at max_cameras).
        key = ("candidate matrix", hashlib.sha256(np.asarray(weights).tobytes()).hexdigest(), self.max_rows, self.spec,
               float(target))
        hit = prepared.memo.get(key)
        if hit is not None and hit[0] >= max_cameras:
            cands, m = hit[1], hit[2]
        else:
            greedy_cams, _, _ = GreedyOptimizer().select(prepared, weights, max_cameras, target)
            extra = [(c.pose, c.candidate, "paper-greedy") for c in greedy_cams]
            cands = pruned_candidates(prepared, weights, self.spec, self.max_rows, extra=extra)
            m = coverage_matrix(prepared, weights, cands, progress)
            # One matrix at a time: a few hundred MB at most.
            for old_key in [k for k in prepared.memo if k[0] == "candidate matrix"]:
                del prepared.memo[old_key]
            prepared.memo[key] = (max_cameras, cands, m)
        t_matrix = time.perf_counter() - t0
        proof = None
        # HiGHS gets half the memory limit: the prepared cell and the matrix hold the rest.
        highs_limit = prepared.cell.planner.memory_limit_gb * 1e9 / 2
        if self.min_cameras:
            count, sel, proof = mc.min_cameras(m, target, max_cameras, time_limit=self.time_limit,
                                               memory_limit_bytes=highs_limit)
            k = len(sel.chosen)
        else:
            # The camera count greedy stops at (the target), then the optimizer for that count.
            lazy = mc.lazy_greedy(m, max_cameras, target=target, redundancy=self.redundancy)
            k = len(lazy.chosen) if lazy.coverage >= target - 1e-12 else max_cameras
            sel = self._solve(m, k, target, lazy, highs_limit)
        cameras = _cameras(m, sel.chosen, weights)
        cov = m.coverage(sel.chosen)
        if cov >= target - 1e-12:
            stop = "target"
        elif len(sel.chosen) < max_cameras:
            stop = "no_gain"
        else:
            stop = "max_cameras"
        if sel.proven_optimal:
            stop += "; optimal"
        elif sel.upper_bound is not None and sel.upper_bound > 0:
            stop += f"; gap {100 * max(0.0, sel.upper_bound - sel.coverage) / sel.upper_bound:.3g} %"
        details = {"optimizer_options": self.options(), "status": sel.status, "proven_optimal": bool(sel.proven_optimal),
                   "evaluations": int(sel.evaluations), "solve_seconds": float(sel.seconds), "matrix_seconds": t_matrix}
        if proof is not None:
            details["min_cameras"] = {"count": count, "target": target, "proof": proof}
        if self.bound and cameras:
            over = (f"every set of {len(sel.chosen)} of the {len(cands)} candidate poses of the pruned matrix "
                    f"({len(prepared.candidates)} positions x orientations, pruned by single-camera score, "
                    f"plus paper-greedy's picks)")
            details.update(matrix_details(m, list(sel.chosen), max(1, len(sel.chosen)), over, self.redundancy,
                                          memory_limit_bytes=highs_limit))
        return cameras, stop, details


def lazy_greedy_poses(prepared, weights, sets, max_cameras, target, progress=None, batch: int = 32):
    """CELF greedy over every pose of ``sets`` (K lists of one pose per position, None: none).

    Exactly the plain greedy with devaluation over that fixed candidate set — each round the
    pose with the largest exact gain Σ remaining[seen], ties to the lowest (set, position) — but
    a pose's gain is recomputed only while its stale value (from an earlier round: never below
    today's gain, coverage being submodular) could still beat the best fresh one. The stale
    values come from one shared scoring pass per round (``prepared.score``), inflated by its
    float32 rounding so they stay upper bounds. Returns ``(cameras, stop, evaluations)``:
    evaluations counts the exact gains computed.
    """
    weights = np.asarray(weights, np.float64)
    total = float(weights.sum())
    n_pos = len(prepared.candidates)
    valid = np.array([[p is not None for p in s] for s in sets]).ravel()
    stale = prepared.score(sets, weights, progress).ravel() * (1.0 + 1e-5) + 1e-12 * total
    stale[~valid] = -np.inf
    fresh = np.full(stale.shape, -1)            # round in which stale[i] was made exact
    remaining = weights.copy()
    cameras, stop, evaluations = [], "max_cameras", 0

    def pose_of(i):
        k, c = divmod(int(i), n_pos)
        return sets[k][c], c

    for r in range(max_cameras):
        report(progress, "lazy greedy", r, max_cameras)
        if r > 0:
            # After the first pick most stale values are far above every fresh gain (one camera
            # often sees most of the importance), so CELF alone would recompute nearly all of
            # them: one shared scoring pass on the residual tightens them all at once (cheap, as
            # little weight is left), and CELF only settles the top few exactly.
            rescored = prepared.score(sets, remaining).ravel() * (1.0 + 1e-5) + 1e-12 * total
            stale = np.where(np.isfinite(stale), np.minimum(stale, rescored), stale)
        while True:
            # Order by value, then index: the first fresh entry wins when nothing stale can beat it.
            order = np.lexsort((np.arange(len(stale)), -stale))
            top = order[0]
            if fresh[top] == r or not np.isfinite(stale[top]):
                break
            todo = [i for i in order[:batch] if fresh[i] != r and np.isfinite(stale[i])]
            poses, rows = zip(*(pose_of(i) for i in todo))
            seen = prepared.seen(list(poses), rows=list(rows))
            # Never above the stale value: rounding must not reorder what submodularity orders.
            stale[todo] = np.minimum(seen @ remaining, stale[todo])
            fresh[todo] = r
            evaluations += len(todo)
        if not np.isfinite(stale[top]) or stale[top] <= 0:
            stop = "no_gain"
            break
        pose, c = pose_of(top)
        seen = prepared.seen([pose], rows=[c])[0]
        gain = float(remaining[seen].sum()) / total
        remaining[seen] = 0.0
        coverage = 1.0 - float(remaining.sum()) / total
        cameras.append(PlannedCamera(f"CamPlace_Camera_{r + 1}", pose, gain, coverage, c))
        stale[top] = -np.inf                    # chosen: seen twice adds nothing
        if coverage >= target - 1e-12:
            stop = "target"
            break
    report(progress, "lazy greedy", max_cameras, max_cameras)
    return cameras, stop, evaluations


class LazyGreedy(MatrixOptimizer):
    """``lazy-greedy``: CELF greedy over every (position, orientation) candidate.

    The orientation sets are those of :func:`camplace.orientations.all_candidate_poses` (around
    the centre of the full importance, fixed for every round). With ``redundancy`` > 1 or
    ``min_cameras`` it runs on the pruned candidate matrix instead, like the other matrix
    optimizers.
    """

    name = "lazy-greedy"

    def select(self, prepared, weights, max_cameras, target, progress=None):
        if self.redundancy > 1 or self.min_cameras:
            return MatrixOptimizer.select(self, prepared, weights, max_cameras, target, progress)
        t0 = time.perf_counter()
        sets, _ = all_candidate_poses(prepared, weights, self.spec)
        cameras, stop, evaluations = lazy_greedy_poses(prepared, weights, sets, max_cameras, target, progress)
        n_poses = sum(p is not None for s in sets for p in s)
        details = {"optimizer_options": self.options(), "evaluations": int(evaluations), "candidates": int(n_poses),
                   "orientations_per_position": len(sets), "search_seconds": time.perf_counter() - t0}
        if self.bound and cameras:
            over = (f"every set of {len(cameras)} of the {n_poses} (position, orientation) poses around the "
                    f"importance centre")
            details.update(residual_bound(prepared, weights, cameras, [sets], over, self.redundancy))
        return cameras, stop, details

    def _solve(self, m, k, target, lazy, highs_limit):
        return lazy if len(lazy.chosen) <= k else _maxcover().lazy_greedy(m, k, target=target, redundancy=self.redundancy)


class LocalSearch(MatrixOptimizer):
    """``local-search``: lazy greedy, then best-improvement swaps."""

    name = "local-search"

    def _solve(self, m, k, target, lazy, highs_limit):
        start = _maxcover().lazy_greedy(m, k, target=1.0, redundancy=self.redundancy)
        return _maxcover().local_search(m, start.chosen, redundancy=self.redundancy)


class Anneal(MatrixOptimizer):
    """``anneal``: simulated annealing from lazy greedy (seeded)."""

    name = "anneal"

    def _solve(self, m, k, target, lazy, highs_limit):
        start = _maxcover().lazy_greedy(m, k, target=1.0, redundancy=self.redundancy)
        return _maxcover().anneal(m, start.chosen, seed=self.seed, redundancy=self.redundancy)


class Exact(MatrixOptimizer):
    """``exact``: the integer programme (HiGHS) with a time limit; the stop reason says optimal
    or the remaining gap."""

    name = "exact"

    def _solve(self, m, k, target, lazy, highs_limit):
        return _maxcover().exact(m, k, time_limit=self.time_limit, redundancy=self.redundancy,
                                 memory_limit_bytes=highs_limit)


def optimizers() -> dict:
    """{name: optimizer} of this module (default options)."""
    return {o.name: o for o in (PaperGreedy(), OrientationGreedy(), LazyGreedy(), LocalSearch(), Anneal(), Exact())}
