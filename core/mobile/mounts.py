"""Depth sensors mounted on the robot (Stähr et al. 2014, section 3.1, eqs. 6–9).

A candidate sensor position is a point on a chosen link's surface (the paper: a vertex of the
robot mesh), pushed ``offset`` m out along the surface normal so the focal centre sits on the
hull rather than in it. Orientations sample roll, pitch and yaw over (−π, π) — the paper's 10
per rotational degree of freedom — and are fixed in the link's frame, so a sensor rides with
its link (eq. 9: mr_T_c = mr_T_link · link_T_c).

Camera convention as everywhere in CamPlace: the sensor looks along its local −Z with +Y up.
A full rpy grid names every rotation twice ((r, p, y) and (r + π, π − p, y + π) are the same
rotation); the duplicates are dropped, the first in grid order kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import CellError


@dataclass(frozen=True)
class MountSpec:
    """Where sensors may go: ``links`` (names), ``sampling`` ``"surface"`` (points at most
    ``spacing`` m apart, thinned to one per cube of that edge) or ``"vertices"`` (mesh vertices,
    thinned the same way), ``offset`` (m) along the outward normal, ``orientations_per_dof``."""

    links: tuple
    sampling: str = "surface"
    spacing: float = 0.05
    offset: float = 0.01
    orientations_per_dof: int = 10


@dataclass(frozen=True, eq=False)
class Candidates:
    """Candidate sensor positions: ``link`` (P,) names, ``points`` (P, 3) m and ``normals``
    (P, 3) in the link frame; ``rotations`` (O, 3, 3) the orientation set (columns: the
    sensor's local x, y, z in the link frame) and ``rpy`` (O, 3) rad that produced them."""

    link: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    rotations: np.ndarray
    rpy: np.ndarray

    @property
    def positions(self) -> int:
        return len(self.points)

    @property
    def orientations(self) -> int:
        return len(self.rotations)

    @property
    def poses(self) -> int:
        return self.positions * self.orientations


def orientation_set(per_dof: int) -> tuple:
    """Rotations (O, 3, 3) and their (roll, pitch, yaw) (O, 3) rad: ``per_dof`` samples of each
    angle at −π + (k + ½)·2π/n, URDF order R = Rz(yaw)·Ry(pitch)·Rx(roll), duplicates dropped."""
    from ..geometry.transforms import rpy_matrix

    if per_dof < 1:
        raise CellError(f"sensors.orientations_per_dof = {per_dof}: must be >= 1")
    angles = -math.pi + (np.arange(per_dof) + 0.5) * 2.0 * math.pi / per_dof
    rpy, mats, seen = [], [], set()
    for r in angles:
        for p in angles:
            for y in angles:
                m = rpy_matrix(r, p, y)
                key = tuple(np.round(m, 9).ravel() + 0.0)
                if key in seen:
                    continue
                seen.add(key)
                rpy.append((r, p, y))
                mats.append(m)
    return np.asarray(mats), np.asarray(rpy)


def _link_points(verts, faces, mount: MountSpec):
    import trimesh

    from .danger import surface_points, thin_points

    tm = trimesh.Trimesh(vertices=verts, faces=faces, process=False)
    if mount.sampling == "vertices":
        pts = np.asarray(tm.vertices, float)
        normals = np.asarray(tm.vertex_normals, float)
        keep = thin_points(pts, mount.spacing)
        return pts[keep], normals[keep]
    fid, w = surface_points(verts, faces, mount.spacing)
    pts = np.einsum("mk,mkj->mj", w, verts[faces[fid]])
    return pts, np.asarray(tm.face_normals, float)[fid]


def candidates(model, mount: MountSpec) -> Candidates:
    """Candidate positions on ``mount.links`` of ``model`` (:class:`camplace.mobile.robot.RobotModel`)
    and the orientation set; CellError for an unknown link or an empty result."""
    unknown = [name for name in mount.links if name not in model.meshes]
    if unknown:
        raise CellError(f"sensors.links: {unknown} are not links with geometry; choose from {list(model.links)}")
    if not mount.links:
        raise CellError("sensors.links: empty; name at least one link sensors may be mounted on")
    links, points, normals = [], [], []
    for name in mount.links:
        verts, faces = model.meshes[name]
        pts, nrm = _link_points(np.asarray(verts, float), np.asarray(faces, np.int64), mount)
        norm = np.linalg.norm(nrm, axis=1, keepdims=True)
        nrm = np.where(norm > 1e-12, nrm / np.where(norm > 1e-12, norm, 1.0), 0.0)
        links += [name] * len(pts)
        points.append(pts + mount.offset * nrm)
        normals.append(nrm)
    rotations, rpy = orientation_set(mount.orientations_per_dof)
    out = Candidates(np.asarray(links), np.vstack(points), np.vstack(normals), rotations, rpy)
    if out.positions == 0:
        raise CellError(f"sensors: no candidate positions on {list(mount.links)}; use a smaller spacing")
    return out


def sensor_pose(link_pose: np.ndarray, point, rotation: np.ndarray):
    """The :class:`camplace.cell.camera.CameraPose` (robot frame) of a sensor at ``point`` (link
    frame, m) with ``rotation`` (3, 3, link frame) on a link at ``link_pose`` (4, 4)."""
    from ..cell.camera import CameraPose

    r = link_pose[:3, :3] @ rotation
    p = link_pose[:3, :3] @ np.asarray(point, float) + link_pose[:3, 3]
    return CameraPose(tuple(p.tolist()), tuple((-r[:, 2]).tolist()), tuple(r[:, 1].tolist()))
