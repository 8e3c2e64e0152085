"""The candidate poses of the matrix optimizers: every (position, orientation) scored once, pruned."""

from __future__ import annotations

import numpy as np

from .matrix import CandidatePoses
from .orientations import OrientationSpec, all_candidate_poses, candidate_poses


def pruned_candidates(prepared, weights, spec: OrientationSpec | None = None, max_rows: int = 2048,
                      per_position: int = 2, extra=()) -> CandidatePoses:
    """Candidate poses for the matrix optimizers, pruned to at most ``max_rows`` (+ ``extra``).

    Every (position, orientation) of :func:`camplace.selection.orientations.all_candidate_poses` is scored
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
