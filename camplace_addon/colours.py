# SPDX-License-Identifier: GPL-3.0-or-later
"""The importance colour scale (numpy only: used from worker threads and by the scene builder)."""

from __future__ import annotations

import numpy as np


def importance_colours(x: np.ndarray) -> np.ndarray:
    """White (0) → green (0.5) → red (1): RGBA (n, 4) for values x in [0, 1]."""
    x = np.clip(np.asarray(x, float), 0.0, 1.0)[:, None]
    white, green, red = np.array([1.0, 1.0, 1.0]), np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])
    rgb = np.where(x < 0.5, white + (green - white) * (2 * x), green + (red - green) * (2 * x - 1))
    return np.hstack([rgb, np.ones((len(rgb), 1))])


def importance_shade(values: np.ndarray, peak: float) -> np.ndarray:
    """Colour-scale position 0..1 of importance values: √(k / peak), so the many voxels with a
    small share of the peak do not all look white (the demo's figures use the same scale)."""
    return np.sqrt(np.clip(np.asarray(values, float) / (peak or 1.0), 0.0, 1.0))
