"""The human (Stähr et al. 2014, section 2): a rigid stick figure of vertical cylinders with a
position and heading, q_h = [x, y, θ] (eq. 3), posed along its own path.

The body (legs, torso, arms, head) is built from a height and a few widths; its cells H are the
cells whose centres lie inside a cylinder. Inside is tested against the cylinder's inscribed
polygon (the mesh the rays hit), so every ray towards a human cell's centre enters the body
surface before it: eq. 14's H_DM ≤ depth(X) holds for every human cell X.

Configurations are the pairs of robot and human states (P_rh = P_r × P_h, section 5); pairs in
which the human overlaps the robot or the environment are skipped (:func:`configurations`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import CellError

#: Sides of the polygon that stands for each cylinder.
SECTIONS = 16


@dataclass(frozen=True)
class HumanSpec:
    """The stick figure and its path: ``height`` (m), ``waypoint_times`` (W,) s and
    ``waypoints`` (W, 3) [x m, y m, heading rad] in the world, a state every ``step`` s."""

    height: float = 1.75
    shoulder_width: float = 0.45
    waypoint_times: tuple = (0.0,)
    waypoints: tuple = ((2.5, 0.0, math.pi),)
    step: float = 1.0


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder: axis at ``xy`` (m), from ``z0`` to ``z1`` (m), ``radius`` (m)."""

    name: str
    xy: tuple
    z0: float
    z1: float
    radius: float


def check_human(spec: HumanSpec, where: str = "human") -> HumanSpec:
    if not 0.5 <= spec.height <= 2.5:
        raise CellError(f"{where}.height = {spec.height:g}: must be between 0.5 and 2.5 m")
    if not 0.1 <= spec.shoulder_width <= 1.0:
        raise CellError(f"{where}.shoulder_width = {spec.shoulder_width:g}: must be between 0.1 and 1.0 m")
    if spec.step <= 0:
        raise CellError(f"{where}.step = {spec.step:g}: must be > 0 s")
    return spec


def body(spec: HumanSpec, state) -> tuple:
    """The cylinders (world frame) of the figure at state [x, y, heading]: two legs, torso,
    two arms and the head, proportioned from the height and shoulder width."""
    x, y, heading = (float(v) for v in state)
    h, sw = spec.height, spec.shoulder_width
    side = np.array([-math.sin(heading), math.cos(heading)])        # the figure's left
    centre = np.array([x, y])

    def at(offset):
        return tuple((centre + offset * side).tolist())

    leg_r, arm_r = 0.07 * h / 1.75, 0.05 * h / 1.75
    return (
        Cylinder("leg_left", at(0.1 * sw / 0.45), 0.0, 0.48 * h, leg_r),
        Cylinder("leg_right", at(-0.1 * sw / 0.45), 0.0, 0.48 * h, leg_r),
        Cylinder("torso", at(0.0), 0.48 * h, 0.82 * h, 0.3 * sw),
        Cylinder("arm_left", at(0.5 * sw - arm_r), 0.45 * h, 0.8 * h, arm_r),
        Cylinder("arm_right", at(-0.5 * sw + arm_r), 0.45 * h, 0.8 * h, arm_r),
        Cylinder("head", at(0.0), 0.85 * h, h, 0.065 * h),
    )


def to_frame(cylinders, matrix: np.ndarray) -> tuple:
    """The cylinders moved by a transform that keeps Z vertical (rotation about Z + shift)."""
    out = []
    for c in cylinders:
        p = matrix[:3, :3] @ np.array([c.xy[0], c.xy[1], 0.0]) + matrix[:3, 3]
        out.append(Cylinder(c.name, (float(p[0]), float(p[1])), c.z0 + float(p[2]), c.z1 + float(p[2]), c.radius))
    return tuple(out)


def mesh(cylinders) -> tuple:
    """Vertices (V, 3) and faces (F, 3) of the figure: a closed polygonal prism per cylinder."""
    verts, faces = [], []
    angles = 2.0 * math.pi * np.arange(SECTIONS) / SECTIONS
    ring = np.column_stack([np.cos(angles), np.sin(angles)])
    n = SECTIONS
    for c in cylinders:
        base = sum(len(v) for v in verts)
        xy = np.asarray(c.xy) + c.radius * ring
        v = np.vstack([np.column_stack([xy, np.full(n, c.z0)]), np.column_stack([xy, np.full(n, c.z1)]),
                       [[c.xy[0], c.xy[1], c.z0], [c.xy[0], c.xy[1], c.z1]]])
        i = np.arange(n)
        j = (i + 1) % n
        side = np.vstack([np.column_stack([i, j, n + j]), np.column_stack([i, n + j, n + i])])
        bottom = np.column_stack([np.full(n, 2 * n), j, i])
        top = np.column_stack([np.full(n, 2 * n + 1), n + i, n + j])
        verts.append(v)
        faces.append(np.vstack([side, bottom, top]) + base)
    return np.vstack(verts), np.vstack(faces).astype(np.int64)


def inside(points: np.ndarray, cylinders) -> np.ndarray:
    """Bool (n,): points (n, 3) m inside any cylinder's inscribed polygon (the mesh's interior,
    with a 1 mm margin so a centre on the surface does not count)."""
    points = np.asarray(points, float)
    out = np.zeros(len(points), bool)
    inscribed = math.cos(math.pi / SECTIONS)
    for c in cylinders:
        r = c.radius * inscribed - 1e-3
        d2 = (points[:, 0] - c.xy[0]) ** 2 + (points[:, 1] - c.xy[1]) ** 2
        out |= (d2 < r * r) & (points[:, 2] > c.z0 + 1e-3) & (points[:, 2] < c.z1 - 1e-3)
    return out


def human_states(spec: HumanSpec) -> np.ndarray:
    """States (H, 3) [x, y, heading] every ``step`` s along the path (linear in between: a
    person walks on without stopping at each waypoint)."""
    from .robot import path_times

    tw = np.asarray(spec.waypoint_times, float)
    wp = np.asarray(spec.waypoints, float).reshape(len(tw), 3)
    times = path_times(tw, spec.step)
    if len(tw) == 1:
        return np.repeat(wp, len(times), axis=0)
    return np.column_stack([np.interp(times, tw, wp[:, k]) for k in range(3)])


def human_cells(grid, cylinders) -> np.ndarray:
    """Flat indices (sorted) of the grid cells whose centres are inside the body (the set H)."""
    lo = np.array([min(c.xy[0] - c.radius for c in cylinders), min(c.xy[1] - c.radius for c in cylinders),
                   min(c.z0 for c in cylinders)])
    hi = np.array([max(c.xy[0] + c.radius for c in cylinders), max(c.xy[1] + c.radius for c in cylinders),
                   max(c.z1 for c in cylinders)])
    origin = grid.origin_array
    i0 = np.clip(np.floor((lo - origin) / grid.voxel_size).astype(int), 0, np.asarray(grid.shape))
    i1 = np.clip(np.ceil((hi - origin) / grid.voxel_size).astype(int) + 1, 0, np.asarray(grid.shape))
    if np.any(i1 <= i0):
        return np.zeros(0, np.int64)
    axes = [np.arange(i0[a], i1[a]) for a in range(3)]
    ijk = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    centres = origin + (ijk + 0.5) * grid.voxel_size
    keep = inside(centres, cylinders)
    return np.sort(np.ravel_multi_index(tuple(ijk[keep].T), grid.shape).astype(np.int64))
