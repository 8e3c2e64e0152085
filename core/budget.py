"""Memory and time estimates, so a run that would not fit refuses before it starts.

The rates are measured on the 2-core reference machine (see README, Performance); they
are estimates, printed as such by ``camplace info``.
"""

from __future__ import annotations

import numpy as np

from .errors import CellError

#: Embree occlusion rays per second per thread (measured: 11–13 M/s; we budget lower).
RAYS_PER_SECOND = 8.0e6
#: Embree BVH build, seconds per triangle.
BVH_SECONDS_PER_TRIANGLE = 1.4e-6
#: Paper traversal: seconds per pixel ray per voxel step (vectorised numpy).
PAPER_SECONDS_PER_RAY_STEP = 2.5e-8


def dense_bytes(grid_size: int, steps: int, kernel_voxels: int) -> int:
    """Bytes of the dense (T, nx, ny, nz) fields and the FFT work space of the importance."""
    per_voxel_step = 1 + 12 + 4 + 8 * 4          # occupancy, velocity, importance, float64 work
    fft = int(grid_size * 1.6 + kernel_voxels) * 16 * 3
    return int(steps * (grid_size * per_voxel_step + fft))


def check_dense(grid, steps: int, radius: float, limit_gb: float) -> int:
    """Raise CellError when the dense fields of this grid would not fit the memory limit."""
    r = int(np.ceil(radius / grid.voxel_size))
    need = dense_bytes(grid.size, steps, (2 * r + 1) ** 3)
    if need > limit_gb * 1e9:
        raise CellError(f"grid {grid.shape[0]}x{grid.shape[1]}x{grid.shape[2]} voxels x {steps} steps needs about "
                        f"{need / 1e9:.1f} GB, above the memory limit of {limit_gb:g} GB; use a larger voxel_size, a "
                        f"smaller grid or fewer steps (or raise planner.memory_limit_gb)")
    return need


def table_bytes(candidates: int, pairs: int, union: int, max_step_pairs: int, triangles: int = 0, steps: int = 0) -> int:
    """Bytes of the sight-line table, its work arrays (directions and lengths per sight line,
    per-round frustum masks and unpacked rows) and the kept hazard scenes (~100 B/triangle)."""
    return int(candidates * pairs / 8 + candidates * union * 17 + candidates * max_step_pairs * 10 + triangles * steps * 100)


def check_table(candidates: int, support, triangles: int, limit_gb: float) -> int:
    """Raise CellError when the sight-line table and scenes would not fit the memory limit."""
    max_step = int(max(support.offsets[1:] - support.offsets[:-1])) if support.steps else 0
    need = table_bytes(candidates, support.pairs, len(support.union), max_step, triangles, support.steps)
    if need > limit_gb * 1e9:
        raise CellError(f"{candidates} candidates x {support.pairs} (step, voxel) pairs need about {need / 1e9:.1f} GB of "
                        f"sight-line table, above the memory limit of {limit_gb:g} GB; use a coarser candidate spacing, "
                        f"fewer steps or a larger voxel_size (or raise planner.memory_limit_gb)")
    return need


def sight_line_seconds(candidates: int, pairs: int, union: int, triangles: int, steps: int, threads: int) -> float:
    """Estimated seconds to trace all sight lines (an upper bound: every pair traced)."""
    rays = candidates * (pairs + union)
    return rays / (RAYS_PER_SECOND * max(1, threads)) + triangles * steps * BVH_SECONDS_PER_TRIANGLE


def paper_seconds(poses: int, steps: int, pixels: int, grid_shape) -> float:
    """Estimated seconds of the paper traversal for ``poses`` × ``steps`` camera images."""
    return poses * steps * pixels * sum(grid_shape) * 0.5 * PAPER_SECONDS_PER_RAY_STEP
