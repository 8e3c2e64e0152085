"""Hazard and static occupancy of the voxel grid, and the mean hazard velocity per voxel.

A voxel is occupied when any part of a mesh lies in it: the surface is sampled densely
(points at most half a voxel apart) and, for closed meshes, the interior is filled with a
lattice of points. Sample points are fixed on the material (barycentric on faces, rigidly
carried interior points), so finite differences of their positions give true velocities.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .grid import Grid
from .workcell import HazardBody, Workcell, hazard_velocities


@dataclass(frozen=True, eq=False)
class Occupancy:
    """Occupancy fields over the grid.

    ``occupied`` (T, nx, ny, nz) bool: hazard at each step; ``velocity`` (T, nx, ny, nz, 3)
    float32 m/s, the mean velocity of the hazard material in each occupied voxel (zero
    elsewhere); ``static_occupied`` (nx, ny, nz) bool.
    """

    occupied: np.ndarray
    velocity: np.ndarray
    static_occupied: np.ndarray


def _barycentric_lattice(n: int) -> np.ndarray:
    """Barycentric weights (m, 3) of a triangle cut into n² small triangles."""
    ij = [(i, j) for i in range(n + 1) for j in range(n + 1 - i)]
    a = np.array(ij, float) / n
    return np.column_stack([1.0 - a[:, 0] - a[:, 1], a[:, 0], a[:, 1]])


def surface_samples(vertices: np.ndarray, faces: np.ndarray, spacing: float):
    """Sample points fixed on a mesh surface, at most ``spacing`` apart.

    ``vertices`` may be (V, 3) or (T, V, 3); the subdivision uses the longest edge over all
    steps. Returns (faces index (m,), barycentric weights (m, 3)).
    """
    verts = vertices if vertices.ndim == 3 else vertices[None]
    tri = verts[:, faces]                                  # (T, F, 3, 3)
    edges = np.stack([tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 1], tri[:, :, 0] - tri[:, :, 2]], axis=2)
    longest = np.linalg.norm(edges, axis=-1).max(axis=(0, 2))   # (F,)
    n_sub = np.maximum(1, np.ceil(longest / spacing).astype(int))
    face_ids, weights = [], []
    for n in np.unique(n_sub):
        ids = np.nonzero(n_sub == n)[0]
        lat = _barycentric_lattice(int(n))
        face_ids.append(np.repeat(ids, len(lat)))
        weights.append(np.tile(lat, (len(ids), 1)))
    return np.concatenate(face_ids), np.concatenate(weights)


def _points_from_barycentric(vertices: np.ndarray, faces: np.ndarray, face_ids, weights) -> np.ndarray:
    tri = vertices[..., faces[face_ids], :]                # (..., m, 3, 3)
    return np.einsum("...mkc,mk->...mc", tri, weights)


def _is_closed(vertices: np.ndarray, faces: np.ndarray) -> bool:
    """Every edge shared by exactly two faces (a watertight surface)."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return bool(np.all(counts == 2))


def _nudge_inward(vertices, faces, face_ids, points, distance: float):
    """Move surface points ``distance`` (m) against their face's outward normal, and a millionth
    of the way to their face's centroid (so points on edges and corners leave the edge too)."""
    tri = vertices[:, faces]                                      # (T, F, 3, 3)
    centroid = tri.mean(axis=2)[:, face_ids]
    normal = np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0])
    # Signed volume tells whether the faces wind outward (positive) or inward.
    volume = np.einsum("tfk,tfk->t", tri[:, :, 0], normal) / 6.0
    length = np.linalg.norm(normal, axis=-1, keepdims=True)
    unit = np.where(length > 0, normal / np.maximum(length, 1e-300), 0.0) * np.sign(volume)[:, None, None]
    return points + 1e-6 * (centroid - points) - distance * unit[:, face_ids]


def interior_lattice(vertices: np.ndarray, faces: np.ndarray, spacing: float) -> np.ndarray:
    """Points (m, 3) of a cubic lattice of ``spacing`` inside a closed mesh (V, 3).

    Inside-ness is decided by ray parity with trimesh (which uses Embree when installed).
    """
    import trimesh

    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    axes = [np.arange(lo[a] + spacing / 2, hi[a], spacing) for a in range(3)]
    if any(len(ax) == 0 for ax in axes):
        return np.zeros((0, 3))
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return pts[mesh.contains(pts)]


def rigid_fit(src: np.ndarray, dst: np.ndarray):
    """Least-squares rotation R and translation t with dst ≈ src @ R.T + t (Kabsch)."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    h = (src - cs).T @ (dst - cd)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return rot, cd - cs @ rot.T


def hazard_material_points(body: HazardBody, spacing: float):
    """Material sample points of a hazard over the cycle: (T, m, 3) positions in m.

    Surface points are barycentric on faces; interior points (closed meshes only) follow the
    body's best rigid motion from step 0 (exact for rigid links).
    """
    face_ids, weights = surface_samples(body.vertices, body.faces, spacing)
    surface = _points_from_barycentric(body.vertices, body.faces, face_ids, weights)
    if not _is_closed(body.vertices[0], body.faces):
        return surface
    # A closed surface lying exactly on a voxel face (a table top at the grid's floor) would
    # otherwise mark the free voxel on its far side, and float rounding would do so only at
    # some points of the face; moving samples a hair inside the solid settles it.
    surface = _nudge_inward(body.vertices, body.faces, face_ids, surface, 1e-4 * spacing)
    inner0 = interior_lattice(body.vertices[0], body.faces, spacing)
    if len(inner0) == 0:
        return surface
    inner = np.empty((body.steps, len(inner0), 3))
    for t in range(body.steps):
        rot, trans = rigid_fit(body.vertices[0], body.vertices[t])
        inner[t] = inner0 @ rot.T + trans
    return np.concatenate([surface, inner], axis=1)


def static_occupancy(grid: Grid, meshes) -> np.ndarray:
    """Voxels (nx, ny, nz) bool touched by, or inside, any static mesh."""
    occ = np.zeros(grid.shape, bool)
    spacing = grid.voxel_size / 2.0
    for mesh in meshes:
        body = HazardBody(mesh.name, np.asarray(mesh.vertices, float)[None], np.asarray(mesh.faces))
        pts = hazard_material_points(body, spacing)[0]
        idx, inside = grid.index_of(pts)
        idx = idx[inside]
        occ[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    return occ


def compute_occupancy(cell: Workcell, progress=None) -> Occupancy:
    """Hazard occupancy and mean velocity per voxel at every step, plus static occupancy."""
    from .progress import report

    grid = cell.grid
    t_steps = cell.steps
    n = grid.size
    spacing = grid.voxel_size / 2.0
    count = np.zeros((t_steps, n), np.float64)
    vel_sum = np.zeros((t_steps, n, 3), np.float64)
    total = len(cell.hazards) + 1
    for b, body in enumerate(cell.hazards):
        report(progress, "occupancy", b, total)
        pts = hazard_material_points(body, spacing)          # (T, m, 3)
        vel = hazard_velocities(pts, cell.dt)
        for t in range(t_steps):
            idx, inside = grid.index_of(pts[t])
            flat = np.ravel_multi_index(idx[inside].T, grid.shape)
            count[t] += np.bincount(flat, minlength=n)
            for c in range(3):
                vel_sum[t, :, c] += np.bincount(flat, weights=vel[t, inside, c], minlength=n)
    occupied = count > 0
    velocity = np.zeros((t_steps, n, 3), np.float32)
    velocity[occupied] = (vel_sum[occupied] / count[occupied][:, None]).astype(np.float32)
    static = static_occupancy(grid, cell.static)
    report(progress, "occupancy", total, total)
    shape = (t_steps,) + tuple(grid.shape)
    return Occupancy(occupied.reshape(shape), velocity.reshape(shape + (3,)), static)
