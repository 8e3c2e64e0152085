"""Camera classification and coverage, eqs. 6–7 of Oščádal et al. 2023.

Importance and visibility are arrays over support pairs (step, voxel) — see
:class:`core.visibility.method.Support`; voxels outside the support carry no importance, so sums
over pairs equal the paper's sums over the whole grid.
"""

from __future__ import annotations

import numpy as np

from ..visibility.method import Support


def camera_index(weights: np.ndarray, seen: np.ndarray) -> float:
    """Eq. 6 summed over the cycle: Σ_t c(t) = Σ_t Σ_{visible i} k_i(t)."""
    return float(np.dot(weights, seen.astype(np.float64)))


def relative_coverage(weights: np.ndarray, seen: np.ndarray) -> float:
    """Eq. 7 as a fraction 0..1: Σ_t c(t) / Σ_t Σ_i k_i(t) (1.0 when nothing is important)."""
    total = float(weights.sum(dtype=np.float64))
    return camera_index(weights, seen) / total if total > 0 else 1.0


def coverage_per_step(support: Support, weights: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """c(t) / Σ_i k_i(t) for every step (T,), NaN at steps with no importance."""
    steps = np.repeat(np.arange(support.steps), np.diff(support.offsets))
    seen_w = np.bincount(steps, weights=weights * seen, minlength=support.steps)
    total_w = np.bincount(steps, weights=weights, minlength=support.steps)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total_w > 0, seen_w / total_w, np.nan)


def importance_centre(grid, support: Support, weights: np.ndarray) -> np.ndarray | None:
    """Importance-weighted centre of gravity (m) over all steps (paper sec. 4); None if Σk = 0."""
    total = float(weights.sum(dtype=np.float64))
    if total <= 0:
        return None
    per_voxel = np.bincount(support.pair_union, weights=weights, minlength=len(support.union))
    return (grid.centers_of(support.union) * per_voxel[:, None]).sum(axis=0) / total
