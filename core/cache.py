"""On-disk cache of the geometry-derived state (occupancy and sight-line table).

The key hashes everything the state depends on — grid, hazard and static meshes at every
step, candidate positions, support radius and camera far limit — and nothing else, so a
re-plan after changing importance parameters, weights, access planes, camera count or
target hits the cache. Files are written atomically (temp file + rename).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import numpy as np

from .occupancy import Occupancy
from .visibility import OcclusionTable, Support

FORMAT = "camplace.cache/2"


def geometry_key(cell, candidates: np.ndarray, radius: float) -> str:
    """Hex digest of the geometry the occupancy and sight lines depend on."""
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
    h.update(np.asarray([radius, cell.camera.far], float).tobytes())
    # The sight-line table differs between the mesh and voxel obstacle models.
    h.update(cell.planner.visibility.encode())
    return h.hexdigest()[:32]


def load(cache_dir: Path, key: str):
    """(Occupancy, OcclusionTable | None, Support, radius) from the cache, or None on a miss."""
    path = Path(cache_dir) / f"{key}.npz"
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
            return occ, table, support, float(z["radius"])
    except (OSError, KeyError, ValueError):
        return None   # a damaged cache entry is just a miss


def store(cache_dir: Path, key: str, occupancy: Occupancy, table: OcclusionTable | None, support: Support,
          radius: float) -> Path:
    """Write one cache entry atomically; returns its path."""
    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    arrays = {
        "format": np.array(FORMAT), "shape": np.array(occupancy.occupied.shape),
        "occupied": np.packbits(occupancy.occupied.reshape(-1)), "velocity": occupancy.velocity,
        "static_occupied": occupancy.static_occupied, "radius": np.array(radius),
        "steps_with_table": np.array(0 if table is None else len(table.bits)),
        "support_offsets": support.offsets, "support_voxels": support.voxels,
        "support_union": support.union, "support_pair_union": support.pair_union,
    }
    if table is not None:
        arrays.update({"positions": table.positions, "far": np.array(table.far)})
        arrays.update({f"bits_{t}": b for t, b in enumerate(table.bits)})
    fd, tmp = tempfile.mkstemp(dir=cache_dir, suffix=".tmp")
    os.close(fd)
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
        os.replace(tmp, cache_dir / f"{key}.npz")
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return cache_dir / f"{key}.npz"


def prepare_with_cache(cell, cache_dir=None, progress=None, registry=None):
    """:func:`core.planner.prepare`, reusing and refreshing the on-disk cache when given."""
    from .importance import support_radius
    from .planner import candidate_positions, prepare

    if cache_dir is None:
        return prepare(cell, progress, registry)
    candidates, _ = candidate_positions(cell)
    radius = support_radius(cell.importance, registry)
    key = geometry_key(cell, candidates, radius)
    hit = load(cache_dir, key)
    occupancy, table, support = (hit[0], hit[1], hit[2]) if hit else (None, None, None)
    prepared = prepare(cell, progress, registry, occupancy=occupancy, table=table, support=support)
    prepared.timings["cache"] = "hit" if hit and (table is not None or cell.planner.visibility == "paper") else "miss"
    if prepared.timings["cache"] == "miss" or (prepared.table is not None and table is None):
        store(cache_dir, key, prepared.occupancy, prepared.table, prepared.support, radius)
    return prepared
