# SPDX-License-Identifier: GPL-3.0-or-later
"""What a render shows, computed in the worker thread (no ``bpy``): per step the voxels, their
colour-scale positions and whether a camera sees them, and the coverage figures."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import compute
from ..scene.colours import importance_shade


@dataclass
class ViewData:
    """What the renders show: per step (flat voxels, shade 0..1, seen or None), and the figures."""

    steps: dict
    coverage: float | None = None            # c_rel of the cycle
    cameras: list = field(default_factory=list)   # (name, gain, coverage after it)
    step_coverage: dict = field(default_factory=dict)


def importance_data(cell, steps, progress):
    voxels = compute.importance_voxels(cell, steps, progress)
    return ViewData({t: (flat, shade, None) for t, (flat, shade) in voxels.items()})


def coverage_data(cell, poses, names, steps, progress):
    run = compute.evaluate(cell, poses, names, progress)
    support = run.prepared.support
    all_weights = support.gather(run.importance.importance)
    peak = float(all_weights.max()) if all_weights.size else 1.0
    out, share = {}, {}
    for t in steps:
        sl = support.step_slice(t)
        w = all_weights[sl]
        keep = w > 0   # voxels that matter at this step
        seen = np.asarray(run.plan.seen[sl][keep], bool)
        out[t] = (support.voxels[sl][keep], importance_shade(w[keep], peak), seen)
        share[t] = float(w[keep][seen].sum() / w[keep].sum()) if keep.any() else 1.0
    cams = [(c.name, float(c.gain), float(c.coverage)) for c in run.plan.cameras]
    return ViewData(out, float(run.plan.coverage), cams, share)

