"""Caches of the geometry-derived state (occupancy, support and sight-line table).

One key for every front end: :func:`geometry_key` hashes everything that state depends on —
grid, the cycle's times, hazard and static meshes at every step, candidate positions, the
camera's far limit and the visibility method — and nothing else. Importance parameters,
access planes, worker zones, camera count and target are not in it, so re-planning after
changing only those hits the cache. The support radius is not in it either: an entry
records the radius its support was built with and serves any request up to it.

Two stores with one interface (``get(key)`` / ``put(key, state)``): :class:`DiskCache` for
the command lines (files under ``~/.cache/camplace``) and :class:`MemoryCache` for a Blender
session (which also keeps the built scenes).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import threading
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .occupancy import Occupancy
from .sight_lines import OcclusionTable
from .support import Support

FORMAT = "camplace.cache/3"


@dataclass(frozen=True, eq=False)
class CachedState:
    """What a cache keeps for one geometry. ``table`` may be None (not traced yet); ``state`` is
    the visibility method's per-cell state (kept in memory only)."""

    occupancy: Occupancy
    support: Support
    table: OcclusionTable | None = None
    state: object = None

    @property
    def radius(self) -> float:
        return self.support.radius


def geometry_key(cell, candidates: np.ndarray) -> str:
    """Hex digest of the geometry the occupancy, support and sight lines depend on."""
    h = hashlib.sha256(FORMAT.encode())
    g = cell.grid
    h.update(np.asarray(g.origin + (g.voxel_size,) + g.shape, float).tobytes())
    h.update(np.asarray(cell.times, float).tobytes())
    for body in cell.hazards:
        h.update(body.name.encode())
        h.update(np.ascontiguousarray(body.vertices, np.float32).tobytes())
        h.update(np.ascontiguousarray(body.faces, np.int64).tobytes())
    for mesh in cell.static:
        h.update(np.ascontiguousarray(mesh.vertices, np.float32).tobytes())
        h.update(np.ascontiguousarray(mesh.faces, np.int64).tobytes())
    h.update(np.ascontiguousarray(candidates, float).tobytes())
    h.update(np.asarray([cell.camera.far], float).tobytes())
    # The sight-line table differs between the mesh and voxel obstacle models.
    h.update(cell.planner.visibility.encode())
    return h.hexdigest()[:32]


class MemoryCache:
    """The last ``size`` states in memory (thread-safe), for a Blender session."""

    def __init__(self, size: int = 2):
        self.size = max(1, int(size))
        self._entries: OrderedDict = OrderedDict()
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def get(self, key: str) -> CachedState | None:
        with self._lock:
            entry = self._entries.get(key)
            if entry is None:
                self.misses += 1
                return None
            self._entries.move_to_end(key)
            self.hits += 1
            return entry

    def put(self, key: str, state: CachedState) -> None:
        with self._lock:
            self._entries[key] = state
            self._entries.move_to_end(key)
            while len(self._entries) > self.size:
                self._entries.popitem(last=False)

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()


class DiskCache:
    """One ``<key>.npz`` file per geometry under ``folder``, written atomically."""

    def __init__(self, folder):
        self.folder = Path(folder)

    def path(self, key: str) -> Path:
        return self.folder / f"{key}.npz"

    def get(self, key: str) -> CachedState | None:
        path = self.path(key)
        if not path.is_file():
            return None
        try:
            with np.load(path) as z:
                if str(z["format"]) != FORMAT:
                    return None
                shape = tuple(int(v) for v in z["shape"])
                occupied = np.unpackbits(z["occupied"], count=int(np.prod(shape))).astype(bool).reshape(shape)
                occ = Occupancy(occupied, z["velocity"], z["static_occupied"])
                table = None
                if int(z["steps_with_table"]) > 0:
                    bits = tuple(z[f"bits_{t}"] for t in range(int(z["steps_with_table"])))
                    table = OcclusionTable(z["positions"], bits, float(z["far"]))
                support = Support(z["support_offsets"], z["support_voxels"], z["support_union"], z["support_pair_union"],
                                  float(z["radius"]))
                return CachedState(occ, support, table)
        except (OSError, KeyError, ValueError):
            return None   # a damaged cache entry is just a miss

    def put(self, key: str, state: CachedState) -> Path:
        occupancy, support, table = state.occupancy, state.support, state.table
        self.folder.mkdir(parents=True, exist_ok=True)
        arrays = {
            "format": np.array(FORMAT), "shape": np.array(occupancy.occupied.shape),
            "occupied": np.packbits(occupancy.occupied.reshape(-1)), "velocity": occupancy.velocity,
            "static_occupied": occupancy.static_occupied, "radius": np.array(support.radius),
            "steps_with_table": np.array(0 if table is None else len(table.bits)),
            "support_offsets": support.offsets, "support_voxels": support.voxels,
            "support_union": support.union, "support_pair_union": support.pair_union,
        }
        if table is not None:
            arrays.update({"positions": table.positions, "far": np.array(table.far)})
            arrays.update({f"bits_{t}": b for t, b in enumerate(table.bits)})
        fd, tmp = tempfile.mkstemp(dir=self.folder, suffix=".tmp")
        os.close(fd)
        try:
            with open(tmp, "wb") as fh:
                np.savez(fh, **arrays)
            os.replace(tmp, self.path(key))
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        return self.path(key)
