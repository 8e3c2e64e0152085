"""Memory and time estimates, so a run that would not fit refuses before it starts.

The rates are measured on the 2-core reference machine (see README, Performance); they
are estimates, printed as such by ``camplace info``.
"""

from __future__ import annotations

import math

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
    return check_dense_counts(grid.shape, grid.voxel_size, steps, radius, limit_gb)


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


# --- Refusals before allocation --------------------------------------------------------------
# Everything below computes from counts with Python integers and floats (no numpy arrays, no
# overflow), so an absurd cell is refused in microseconds instead of exhausting memory.

#: Hard caps, whatever ``planner.memory_limit_gb`` says: beyond them no machine could hold the
#: arrays, and the counts would no longer fit the int64 indices the core uses.
MAX_VOXELS = 2 ** 32
MAX_STEPS = 1_000_000
MAX_CANDIDATES = 100_000_000
#: Bytes per candidate position while :func:`core.planner.candidate_positions` builds them:
#: 3 meshgrid axes + the stacked (n, 3) copy + the concatenated copy (float64) + owner (int64) x 2.
CANDIDATE_BYTES = 3 * 8 + 3 * 8 + 3 * 8 + 2 * 8
#: Bytes per hazard vertex per step: world positions, velocities and one work copy, (3,) float64 each.
HAZARD_VERTEX_BYTES = 3 * 3 * 8
#: Bytes per hazard link per step: its (4, 4) float64 transform and one product.
HAZARD_LINK_BYTES = 2 * 16 * 8


def _gb(limit_gb: float) -> float:
    return float(limit_gb) * 1e9


def _count(n) -> str:
    """A count for a message, however large (Python ints beyond float range included)."""
    if isinstance(n, int) and n.bit_length() > 1000:
        return f"about 10^{int(n.bit_length() * math.log10(2))}"
    return f"{float(n):.3g}"


def axis_count(lo: float, hi: float, size: float, where: str) -> int:
    """ceil((hi − lo) / size) as a Python int; CellError when the ratio is not finite."""
    ratio = (float(hi) - float(lo)) / float(size)
    if not math.isfinite(ratio):
        raise CellError(f"{where}: the extent {float(hi) - float(lo):g} m / {float(size):g} m is not a finite count; "
                        f"use a larger size or a smaller box")
    return max(1, math.ceil(ratio - 1e-9))


def grid_shape(lo, hi, voxel_size: float, where: str = "grid") -> tuple:
    """Voxel counts per axis of the grid [lo, hi] (Python ints, no overflow)."""
    return tuple(axis_count(lo[a], hi[a], voxel_size, f"{where}.voxel_size = {voxel_size:g}") for a in range(3))


def check_grid(shape, voxel_size: float, where: str = "grid") -> int:
    """Refuse a grid of more than :data:`MAX_VOXELS` voxels; the voxel count otherwise."""
    voxels = math.prod(int(n) for n in shape)
    if voxels > MAX_VOXELS:
        raise CellError(f"{where}.voxel_size = {voxel_size:g}: the grid would have {_count(voxels)} voxels "
                        f"({' x '.join(_count(n) for n in shape)}), above the hard cap of {MAX_VOXELS:,}; "
                        f"use a larger voxel_size or a smaller grid")
    return voxels


def cycle_steps(period: float, step: float, where: str = "robot") -> int:
    """T = max(1, round(period / step)) as a Python int; CellError above :data:`MAX_STEPS`."""
    ratio = float(period) / float(step)
    if not math.isfinite(ratio) or ratio > MAX_STEPS:
        raise CellError(f"{where}.period = {period:g} s / {where}.step = {step:g} s gives {ratio:.3g} steps, above the cap of "
                        f"{MAX_STEPS:,} steps; use a larger step or a shorter period")
    return max(1, int(round(ratio)))


def check_dense_counts(shape, voxel_size: float, steps: int, radius: float, limit_gb: float) -> int:
    """:func:`check_dense` from counts only (no Grid needed): raise CellError above the limit."""
    size = math.prod(int(n) for n in shape)
    ratio = float(radius) / float(voxel_size)
    if not math.isfinite(ratio) or ratio > 1e6:
        raise CellError(f"importance: a classification radius of {radius:g} m is {ratio:.3g} voxels of {voxel_size:g} m; "
                        f"use smaller thresholds (l_d, l_v, l_max) or a larger voxel_size")
    r = math.ceil(ratio)
    need = dense_bytes(size, steps, (2 * r + 1) ** 3)
    if need > _gb(limit_gb):
        raise CellError(f"grid {shape[0]}x{shape[1]}x{shape[2]} voxels x {steps} steps needs about "
                        f"{need / 1e9:.3g} GB, above the memory limit of {limit_gb:g} GB; use a larger voxel_size, a "
                        f"smaller grid or fewer steps (or raise planner.memory_limit_gb)")
    return need


def volume_candidates(lo, hi, spacing: float) -> int:
    """Candidates of one mount volume, as :func:`core.planner.candidate_positions` lays them out:
    floor(extent / spacing) + 1 per axis (Python ints; may be astronomically large, never allocated)."""
    count = 1
    for a in range(3):
        ratio = (float(hi[a]) - float(lo[a])) / float(spacing)
        if not math.isfinite(ratio):
            return math.inf
        count *= max(0, math.floor(ratio + 1e-9)) + 1
    return count


def candidate_count(mount_volumes) -> int:
    """Total candidates of the mount volumes (objects with ``min``, ``max``, ``spacing``)."""
    return sum(volume_candidates(v.min, v.max, v.spacing) for v in mount_volumes)


def check_candidates(mount_volumes, limit_gb: float) -> int:
    """Refuse mount volumes whose candidate positions would not fit the memory limit (or the hard
    cap :data:`MAX_CANDIDATES`) before anything allocates them; the candidate count otherwise.

    Call it before :func:`core.planner.candidate_positions`.
    """
    total = 0
    for i, v in enumerate(mount_volumes):
        where = f"mount_volumes[{i}] ({v.name!r})"
        if not (isinstance(v.spacing, (int, float)) and not isinstance(v.spacing, bool) and math.isfinite(v.spacing)
                and v.spacing > 0):
            raise CellError(f"{where}.spacing = {v.spacing!r}: must be a length > 0 m (e.g. 0.05)")
        n = volume_candidates(v.min, v.max, v.spacing)
        total += n
        need = total * CANDIDATE_BYTES
        if total > MAX_CANDIDATES or need > _gb(limit_gb):
            gb = need / 1e9 if isinstance(need, float) else need // 10 ** 9
            raise CellError(f"{where}.spacing = {v.spacing:g} m gives {_count(n)} candidate positions "
                            f"({_count(total)} in all, about {_count(gb)} GB), above the memory limit of {limit_gb:g} GB "
                            f"or the cap of {MAX_CANDIDATES:,}; use a coarser spacing or a smaller box")
    return int(total)


def hazard_bytes(vertices: int, links: int, steps: int) -> int:
    """Bytes of the sampled hazard: every vertex and link transform at every step."""
    return int(steps) * (int(vertices) * HAZARD_VERTEX_BYTES + int(links) * HAZARD_LINK_BYTES)


def check_hazards(vertices: int, links: int, steps: int, limit_gb: float) -> int:
    """Refuse a cycle whose hazard vertices x steps would not fit, before forward kinematics."""
    need = hazard_bytes(vertices, links, steps)
    if need > _gb(limit_gb):
        raise CellError(f"robot: {vertices} hazard vertices x {steps} steps need about {need / 1e9:.3g} GB, above the "
                        f"memory limit of {limit_gb:g} GB; use a larger robot.step, a shorter period or simpler meshes "
                        f"(or raise planner.memory_limit_gb)")
    return need


# --- Peak memory of a plan ------------------------------------------------------------------
# One estimate, from counts only, used both to refuse a stage before it allocates
# (:func:`check_stage`, called by :func:`core.planner.prepare`) and by ``camplace info``.

#: Work space (bytes) of one block of the occupancy: sample positions of a block of steps and
#: points with their triangle corners, inward nudge and velocities (:mod:`core.occupancy`).
OCCUPANCY_CHUNK_BYTES = 128 * 2 ** 20
#: Bytes per sample point per step inside such a block (measured peak of the block's temporaries).
POINT_STEP_BYTES = 400
#: Bytes per (face, step) while the longest edges are found (corners, edges, lengths).
EDGE_FACE_STEP_BYTES = 200
#: Bytes per (point, face) element of the winding-number inside test.
WINDING_ELEMENT_BYTES = 250


def occupancy_blocks(steps: int, points: int) -> tuple:
    """(steps per block, points per block) for one body's ``points`` samples over ``steps``:
    a block's positions, one step before and after it included, fit :data:`OCCUPANCY_CHUNK_BYTES`."""
    budget = max(1, OCCUPANCY_CHUNK_BYTES // POINT_STEP_BYTES)
    points = max(1, int(points))
    if points * (steps + 2) <= budget:
        return int(steps), points
    s = budget // points - 2
    if s >= 8:
        return int(s), points
    p = budget // (steps + 2)
    if p >= 4096:                       # every step, a slice of the points: no step computed twice
        return int(steps), int(p)
    return min(int(steps), max(1, budget // 4096 - 2)), 4096
