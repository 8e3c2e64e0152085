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


def _bound_entry(value, kind, coverage, over, seconds) -> dict:
    value = min(1.0, max(float(value), float(coverage)))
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
        value, kind = known[0], "optimal over its candidates" if known[1] else "branch and bound"
    else:
        value, kind = mc.upper_bound(m, list(rows), k, use_lp=use_lp, memory_limit_bytes=memory_limit_bytes,
                                     time_limit=time_limit)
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
    mc = maxcover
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
