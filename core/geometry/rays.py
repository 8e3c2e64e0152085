"""Occlusion queries of line segments against triangle meshes: Embree, or a slower fallback.

Embree (``embreex``) is the fast path. Where it has no wheel (e.g. linux-arm64) the same
queries run on trimesh's pure-numpy triangle intersector (with its R-tree broad phase),
much slower but giving the same answers; :func:`backend_name` tells which is in use and
:func:`fallback_warning` returns the one warning a front end shows.

All scenes of one :class:`RayEngine` share one Embree device. embreex otherwise makes a
device per scene, and a process with more than about 1,020 of them crashes (measured:
segmentation fault), which a cycle of 1,021 steps with one hazard scene per step hit.
"""

from __future__ import annotations

import importlib.util

import numpy as np

#: Sight lines stop this far (m) before their end point, so a surface through a voxel centre
#: does not hide its own voxel.
END_TOLERANCE = 1e-4


def embree_available() -> bool:
    """Whether the embreex extension can be imported."""
    try:
        return importlib.util.find_spec("embreex") is not None and _import_embree() is not None
    except ImportError:
        return False


def _import_embree():
    from embreex import rtcore, rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    return rtcore, rtcore_scene, TriangleMesh


def backend_name() -> str:
    """``"embree"`` or ``"numpy"`` (trimesh's triangle intersector)."""
    return "embree" if embree_available() else "numpy"


def fallback_warning() -> str | None:
    """The one-line warning to show when the slow fallback is in use, else None."""
    if embree_available():
        return None
    return ("embreex is not installed for this platform: sight lines use trimesh's numpy ray tests, "
            "about 100x slower; install embreex (pip install embreex) where a wheel exists")


class _NumpyScene:
    """The fallback scene: first hits from trimesh's RayMeshIntersector."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        import trimesh
        from trimesh.ray.ray_triangle import RayMeshIntersector

        self.mesh = trimesh.Trimesh(vertices=np.asarray(vertices, float), faces=np.asarray(faces, np.int64), process=False)
        self.intersector = RayMeshIntersector(self.mesh)

    def occluded(self, origins, dirs, lengths) -> np.ndarray:
        out = np.zeros(len(origins), bool)
        # Chunks bound the (rays x candidate triangles) work arrays of the intersector.
        for start in range(0, len(origins), 20000):
            sl = slice(start, start + 20000)
            o, d, length = np.asarray(origins[sl], float), np.asarray(dirs[sl], float), np.asarray(lengths[sl], float)
            tri, ray, loc = self.intersector.intersects_id(o, d, return_locations=True, multiple_hits=True)
            if len(ray):
                along = np.einsum("ij,ij->i", loc - o[ray], d[ray])
                hit = (along > 0) & (along < length[ray])
                out[start + ray[hit]] = True
        return out


class _EmbreeScene:
    def __init__(self, device, vertices: np.ndarray, faces: np.ndarray):
        _, rtcore_scene, TriangleMesh = _import_embree()
        self.scene = rtcore_scene.EmbreeScene(device)
        TriangleMesh(self.scene, np.ascontiguousarray(vertices, dtype=np.float32),
                     np.ascontiguousarray(faces, dtype=np.int32))

    def occluded(self, origins, dirs, lengths) -> np.ndarray:
        return self.scene.run(np.ascontiguousarray(origins, dtype=np.float32), np.ascontiguousarray(dirs, dtype=np.float32),
                              dists=np.ascontiguousarray(lengths, dtype=np.float32), query="OCCLUDED") != -1


class RayEngine:
    """Builds occlusion scenes on one shared Embree device (or the numpy fallback)."""

    def __init__(self, backend: str | None = None):
        self.backend = backend or backend_name()
        if self.backend not in ("embree", "numpy"):
            raise ValueError(f"unknown ray backend {self.backend!r}")
        self._device = None
        if self.backend == "embree":
            rtcore, _, _ = _import_embree()
            self._device = rtcore.EmbreeDevice()

    def scene(self, parts):
        """A scene of the triangle meshes ``parts`` [(vertices (V, 3), faces (F, 3)), ...], or None if empty."""
        parts = [(v, f) for v, f in parts if len(f)]
        if not parts:
            return None
        verts = np.concatenate([np.asarray(v, float) for v, _ in parts])
        offsets = np.cumsum([0] + [len(v) for v, _ in parts[:-1]])
        faces = np.concatenate([np.asarray(f, np.int64) + o for (_, f), o in zip(parts, offsets)])
        if self.backend == "embree":
            return _EmbreeScene(self._device, verts, faces)
        return _NumpyScene(verts, faces)


def occluded(scene, origins, dirs, lengths) -> np.ndarray:
    """Bool (n,): whether each segment origin + s·dir, 0 < s < length − END_TOLERANCE, hits ``scene``."""
    if scene is None or len(origins) == 0:
        return np.zeros(len(origins), bool)
    tfar = np.maximum(np.asarray(lengths, np.float32) - np.float32(END_TOLERANCE), np.float32(0.0))
    return scene.occluded(origins, dirs, tfar)
