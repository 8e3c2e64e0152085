"""The mobile planner's scan in the shared caches (:mod:`camplace.io.cache`).

The candidate scan (:func:`camplace.mobile.human_visibility.scan`) is the long part of a mobile
plan and depends only on the geometry: the workspace grid, every robot state's occupancy, KSDF
(eq. 19) and link poses, the robot's and the static obstacles' meshes, the floor, every
configuration's human cells and body, the candidate poses, the sensor's range, field of view
and ray bundle. :func:`scan_key` hashes exactly those, so a re-plan after changing only
``sensors.max_sensors``, ``w_fa``, ``w_hs``, ``time_limit``, ``planner.threads`` or
``memory_limit_gb`` finds the scored candidates and skips the scan.

An entry made with the human-visibility bits (``max_sensors`` > 1) serves a plan of any
``max_sensors``; one made without them (``max_sensors`` = 1) serves only such plans, and a
multi-sensor plan scans again and stores the entry with bits in its place.

A :class:`~camplace.io.cache.DiskCache` keeps the table as one checked ``.mobile.npz`` entry
(:meth:`~camplace.io.cache.DiskCache.get_mobile_scan`); a
:class:`~camplace.io.cache.MemoryCache` keeps the table object itself.
"""

from __future__ import annotations

import hashlib

import numpy as np

#: Version of what :func:`scan_key` hashes and of the stored table layout.
SCAN_FORMAT = "camplace.mobile-scan/1"
#: Prefix of a mobile scan's key in a :class:`~camplace.io.cache.MemoryCache`.
MEMORY_PREFIX = "mobile-scan:"


def _update(h, *arrays) -> None:
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())


def scan_key(spec, world, scenes) -> str:
    """Hex digest (32 digits) of everything the scan of ``scenes`` depends on (module docstring)."""
    from ..cell.tables import static_mesh

    h = hashlib.sha256(SCAN_FORMAT.encode())
    g = scenes.grid
    _update(h, np.asarray(tuple(g.origin) + (g.voxel_size,) + tuple(g.shape), float),
            np.asarray([scenes.near, scenes.far, scenes.resolution, spec.sensors.hfov_deg, spec.sensors.vfov_deg,
                        float(spec.floor)], float))
    for link in sorted(world.model.meshes):
        v, f = world.model.meshes[link]
        h.update(link.encode())
        _update(h, np.asarray(v, float), np.asarray(f, np.int64))
    for s in spec.static:
        m = static_mesh(s, spec.base_dir)
        _update(h, m.vertices, m.faces)
    _update(h, world.states.base, world.states.joints)
    for st in scenes.states:
        _update(h, np.packbits(st.occupied), st.ksdf, np.asarray([st.group]))
        for link in sorted(st.link_poses):
            h.update(link.encode())
            _update(h, st.link_poses[link])
    h.update(repr(scenes.groups).encode())
    _update(h, *scenes.group_weights)
    for c in scenes.configs:
        _update(h, np.asarray([c.robot, c.human, c.bit_offset]), c.cells, c.centres, c.weights, c.corners)
        h.update(repr(c.cylinders).encode())
    cand = scenes.candidates
    _update(h, np.asarray([str(x) for x in cand.link]).astype("U"), cand.points, cand.rotations)
    fr = scenes.frustum
    _update(h, fr.indptr, fr.inv_indptr, fr.inv_orient)
    return h.hexdigest()[:32]


def table_arrays(table) -> dict:
    """The arrays of a :class:`~camplace.mobile.human_visibility.CandidateTable`, for a disk entry."""
    out = {"hs": table.hs, "fa": table.fa, "valid": table.valid, "valid_index": table.valid_index,
           "counts": np.asarray([table.rays, table.orientations], np.int64),
           "has_bits": np.asarray(table.hv_bits is not None)}
    if table.hv_bits is not None:
        out["hv_bits"] = table.hv_bits
        bits = [pb[0] for pb in table.position_bits]
        out["bits_indptr"] = np.concatenate([[0], np.cumsum([len(b) for b in bits])]).astype(np.int64)
        out["bits"] = np.concatenate(bits).astype(np.int64) if bits else np.zeros(0, np.int64)
        out["bit_bins"] = (np.concatenate([pb[1] for pb in table.position_bits]).astype(np.int64)
                           if bits else np.zeros(0, np.int64))
        pos, cfg, masks = [], [], []
        for p, d in enumerate(table.fa_packed):
            for j in sorted(d):
                pos.append(p)
                cfg.append(j)
                masks.append(d[j])
        out["fa_position"] = np.asarray(pos, np.int64)
        out["fa_config"] = np.asarray(cfg, np.int64)
        out["fa_masks"] = np.stack(masks) if masks else np.zeros((0, 0), np.uint8)
    return out


def table_from_arrays(z: dict, positions: int):
    """The :class:`~camplace.mobile.human_visibility.CandidateTable` stored by :func:`table_arrays`
    for ``positions`` candidate positions; None when the arrays do not fit that count."""
    from .human_visibility import CandidateTable

    rays, orientations = (int(v) for v in z["counts"])
    if len(z["hs"]) != positions * orientations:
        return None
    if not bool(z["has_bits"]):
        return CandidateTable(z["hs"], z["fa"], z["valid"], z["valid_index"], None, rays, orientations)
    ip = z["bits_indptr"]
    if len(ip) != positions + 1:
        return None
    position_bits = [(z["bits"][ip[p]:ip[p + 1]], z["bit_bins"][ip[p]:ip[p + 1]]) for p in range(positions)]
    fa_packed = [{} for _ in range(positions)]
    for p, j, m in zip(z["fa_position"].tolist(), z["fa_config"].tolist(), z["fa_masks"]):
        fa_packed[p][j] = m
    return CandidateTable(z["hs"], z["fa"], z["valid"], z["valid_index"], z["hv_bits"], rays, orientations,
                          position_bits, fa_packed)


def cached_scan(spec, world, scenes, keep_bits: bool, cache=None, progress=None, before_scan=None):
    """(table, hit): :func:`~camplace.mobile.human_visibility.scan` of ``scenes``, read from
    ``cache`` (a DiskCache, MemoryCache or None) when an entry for this geometry serves
    ``keep_bits``, else scanned and stored there; ``before_scan()`` is called when it scans."""
    from .human_visibility import scan

    if cache is None:
        if before_scan is not None:
            before_scan()
        return scan(scenes, keep_bits=keep_bits, progress=progress), False
    key = scan_key(spec, world, scenes)
    positions = scenes.candidates.positions
    disk = hasattr(cache, "get_mobile_scan")
    if disk:
        z = cache.get_mobile_scan(key)
        table = table_from_arrays(z, positions) if z is not None else None
    else:
        table = cache.get(MEMORY_PREFIX + key)
    if table is not None and (table.hv_bits is not None or not keep_bits):
        return table, True
    if before_scan is not None:
        before_scan()
    table = scan(scenes, keep_bits=keep_bits, progress=progress)
    if disk:
        cache.put_mobile_scan(key, table_arrays(table))
    else:
        cache.put(MEMORY_PREFIX + key, table)
    return table, False
