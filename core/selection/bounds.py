"""Upper bounds on the best coverage, and the robustness figures (single failure, k-coverage) of a plan."""

from __future__ import annotations

import time

import numpy as np

from . import maxcover
from .base import PlannedCamera
from .matrix import CandidatePoses, CoverageMatrix, coverage_matrix


def ordered_cameras(m: CoverageMatrix, rows, total_weights) -> list:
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


#: Within this of the bound a plan is "optimal over its candidates" (the issue's 1e-6).
OPTIMAL_WITHIN = 1e-6


def _bound_entry(value, kind, coverage, over, seconds) -> dict:
    value = min(1.0, max(float(value), float(coverage)))
    if value - coverage <= OPTIMAL_WITHIN:
        kind = f"optimal over its candidates ({kind})"
    within = 100.0 * (value - coverage) / value if value > 0 else 0.0
    return {"value": value, "kind": kind, "within_pct": within, "over": over, "seconds": seconds}


def matrix_details(m: CoverageMatrix, rows, k, over, redundancy=1, use_lp=True, memory_limit_bytes=None,
                   time_limit=5.0, known=None) -> dict:
    """upper_bound (over the rows of ``m``), single-failure and redundant coverage of ``rows``.

    ``known``: (bound, proven) the optimizer already has (the exact search's); otherwise
    :func:`camplace.selection.maxcover.upper_bound` with ``time_limit`` s for its search."""
    mc = maxcover
    t0 = time.perf_counter()
    cov = m.coverage(rows)
    if known is not None:
        value, kind = known[0], maxcover.OPTIMUM if known[1] else "branch and bound"
    else:
        value, kind = mc.upper_bound(m, list(rows), k, use_lp=use_lp, memory_limit_bytes=memory_limit_bytes,
                                     time_limit=time_limit)
    out = {"upper_bound": _bound_entry(value, kind, cov, over, time.perf_counter() - t0),
           "single_failure_coverage": float(mc.single_failure_coverage(m, list(rows))),
           "matrix": {"rows": int(m.size[0]), "groups": int(m.size[1])}}
    if redundancy > 1:
        out["redundant_coverage"] = {"k": redundancy, "value": float(mc.redundant_coverage(m, list(rows), redundancy))}
    return out


def pose_set_bound(prepared, weights, cameras, pose_sets, time_limit=5.0, plan_seen=None) -> tuple:
    """(bound, kind, proven): an upper bound on the best coverage of ``len(cameras)`` poses
    among ``pose_sets`` (lists of orientation sets as ``prepared.score`` takes them), r = 1.

    One camera: every pose scored, the largest score (widened by its float32 rounding) — exact
    over the set. More: constraint generation over the support pairs. Over the pairs C that the
    plan leaves unseen, a coverage matrix of every pose is cheap (few pairs are live), and the
    least weight any k of its rows leave unseen over C (:func:`camplace.selection.maxcover.search_bound`)
    is a lower bound on what they leave unseen over all pairs. While the best k poses found
    over C miss pairs outside C, those join C; when they miss nothing outside it, they are the
    optimum. The bound is the best proven within ``time_limit`` s (at least one round).
    ``plan_seen``: the support pairs the plan sees (bool), if the caller has them.
    """
    mc = maxcover
    t0 = time.perf_counter()
    weights = np.asarray(weights, np.float64)
    total = float(weights.sum())
    k = len(cameras)
    flat = [(pose, c) for sets in pose_sets for s in sets for c, pose in enumerate(s) if pose is not None]
    if total <= 0 or k == 0 or not flat:
        return 1.0, "none", False
    if k == 1:
        scores = prepared.score([s for sets in pose_sets for s in sets], weights).ravel()
        best = float(np.max(scores)) / total
        # float32 sums of positive terms: relative error below 1e-6 at these sizes
        return min(1.0, best * (1 + 1e-6)), "every pose scored", True
    cands = CandidatePoses(np.array([c for _, c in flat] + [c.candidate for c in cameras], np.int64),
                           tuple(p for p, _ in flat) + tuple(c.pose for c in cameras),
                           tuple("pose set" for _ in flat) + tuple("plan" for _ in cameras))
    plan_rows = list(range(len(flat), len(flat) + k))
    if plan_seen is None:
        plan_seen = prepared.seen([c.pose for c in cameras], rows=[c.candidate for c in cameras]).any(axis=0)
    in_c = ~plan_seen & (weights > 0)
    lower = 0.0
    best_unseen = float(weights[in_c].sum())
    start = plan_rows
    proven = best_unseen <= 0
    seen_c = np.zeros((len(cands), 0), bool)           # columns over C, grown by each round's new pairs
    w_cols = np.zeros(0)
    no_pair_map = np.full(len(weights), -1, np.int64)  # the search reads only seen, weights and total
    new = in_c
    while not proven:
        # only the pairs new to C are scored; the matrix over C is the old one with their columns
        part = coverage_matrix(prepared, np.where(new, weights, 0.0), cands, total=total)
        seen_c = np.hstack([seen_c, part.seen])
        w_cols = np.concatenate([w_cols, part.weights])
        m = CoverageMatrix(cands, seen_c, w_cols, total, no_pair_map)
        left = max(0.0, time_limit - (time.perf_counter() - t0))
        rows, _, upper, done, _ = mc.best_rows(m, k, start, left, best_first=True, generate=False)
        # over C at least w(C) - upper * total stays unseen, so over all pairs no less
        lower = max(lower, float(weights[in_c].sum()) - upper * total)
        seen = prepared.seen([cands.poses[r] for r in rows], rows=[int(cands.position_index[r]) for r in rows])
        missed = ~seen.any(axis=0) & (weights > 0)
        best_unseen = min(best_unseen, float(weights[missed].sum()))
        new = missed & ~in_c
        if best_unseen - lower <= 1e-12 * total or (done and not new.any()):
            proven = True
        if proven or not done or time.perf_counter() - t0 >= time_limit:
            break
        in_c |= new
        start = list(rows)
    value = min(1.0, (total - lower) / total * (1 + 1e-12))
    return value, "branch and bound over the pose set", proven


def bound_seconds(prepared, started: float) -> float:
    """The time a plan's bound may take: a tenth of what the plan has spent so far (the
    prepared stages' timings and the selection since ``started``, a perf_counter value), at
    least a second."""
    spent = sum(float(v) for v in prepared.timings.values() if isinstance(v, (int, float)))
    return max(1.0, 0.1 * (spent + time.perf_counter() - started))


def residual_bound(prepared, weights, cameras, pose_sets, over, redundancy=1, time_limit=None) -> dict:
    """Upper bound, single-failure and redundant coverage of a plan, without a candidate matrix.

    For any k poses T among ``pose_sets`` (lists of orientation sets as ``prepared.score``
    takes them), f(T) ≤ f(S ∪ T) ≤ f(S) + Σ_{t∈T} g_S(t) by submodularity, S the plan's
    cameras and g_S(t) what pose t sees of the importance S leaves unseen. So f(S) plus the
    k largest single gains on that residual bounds the best k-camera coverage over those
    poses — one scoring call over every set, on the few pairs the plan leaves unseen. With
    r = 1 the tighter :func:`pose_set_bound` (``time_limit`` s; None: 5 s) replaces it where
    it is lower.
    """
    mc = maxcover
    t0 = time.perf_counter()
    total = float(weights.sum())
    k = len(cameras)
    own = CandidatePoses(np.array([c.candidate for c in cameras], np.int64), tuple(c.pose for c in cameras),
                         tuple("plan" for _ in cameras))
    m_own = coverage_matrix(prepared, weights, own)
    cov = m_own.coverage(range(k))
    plan_seen = m_own.seen_pairs(range(k))
    residual = np.where(plan_seen, 0.0, weights)
    # One scoring call over every set: the residual has few pairs left, and many sets share
    # one pass over the steps per position (sight_lines.score_orientations_shared).
    gains = prepared.score([s for sets in pose_sets for s in sets], residual).ravel() / total
    top = float(np.sort(gains)[::-1][:k].sum())
    value, kind = cov + top, "submodular (f(S) + k largest residual gains)"
    if redundancy == 1:
        searched, how, proven = pose_set_bound(prepared, weights, cameras, pose_sets,
                                               5.0 if time_limit is None else time_limit, plan_seen)
        if searched <= value:
            value = searched
            kind = f"{how}: the optimum" if proven else how
    out = {"upper_bound": _bound_entry(value, kind, cov, over, time.perf_counter() - t0),
           "single_failure_coverage": float(mc.single_failure_coverage(m_own, list(range(k))))}
    if redundancy > 1:
        out["redundant_coverage"] = {"k": redundancy, "value": float(mc.redundant_coverage(m_own, list(range(k)),
                                                                                          redundancy))}
    return out
