"""Human visibility from robot-mounted depth sensors: the cell sets of Stähr et al. 2014,
eqs. 10–17, for every candidate pose and configuration.

Per configuration (a robot state and a human state, in the robot frame) and sensor at focal
centre F_c, with depth(X) = ‖F_c − X‖ (eq. 5) and [d_min, d_max) the sensor's range:

- FA (eq. 13): cells not in R ∪ E ∪ H, in the field of view and range, in front of both depth
  maps (depth(X) < E_DM and depth(X) < H_DM along X's ray).
- HV (eq. 14): human cells in the field of view and range whose ray meets the human before
  the robot or the environment (H_DM ≤ depth(X) holds for every human cell, whose centre is
  inside the body); HS = H \\ HV (eq. 10).
- For a sensor set (eqs. 16–17) the text reads "respectively the union [and] intersection":
  FA_s = ∪ FA_c and HS_s = ∩ HS_c — a human cell is shadowed when no sensor sees it. (The
  typeset equations show ∩ and ∪ the other way round; read so, adding a sensor could only
  shrink what is seen, and the paper's result that two sensors reach full visibility where one
  does not could not happen.)

How the poses share rays (the paper casts every pixel of every pose): the orientations of one
position differ only in where they look, so each position casts ONE ray bundle — a cube map of
6·R² directions fixed in the link frame — and every orientation's image is read from it: the
bins whose directions fall inside that orientation's frustum. A cell is tested against the bin
its own direction falls in (its pixel), so the per-cell work is done once per position and the
per-orientation work is a sum over that orientation's bins. Human cells get one exact ray each
(from F_c to the cell centre) instead of their bin's ray, so no human cell at a silhouette is
missed by bin quantisation. The human's depth map H_DM for the free area is cast only in the
bins the human's bounding box can cover that hold a free cell at least as deep as the box.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from ..progress import report

#: Rays that hit nothing get this distance (embree's miss value is ~1e37).
MISS = np.float32(1e30)


# ----------------------------------------------------------------------------- ray bundle
def bundle_directions(resolution: int) -> np.ndarray:
    """Unit directions (6·R², 3) through the centres of a cube map's bins, R = ``resolution``.

    Bin index = face·R² + iu·R + iv with face = 2·a + (negative side), a the major axis, and
    (u, v) the other two components (axes a+1, a+2 mod 3) divided by the major one's magnitude.
    """
    r = int(resolution)
    c = (np.arange(r) + 0.5) / r * 2.0 - 1.0
    uu, vv = np.meshgrid(c, c, indexing="ij")
    out = np.empty((6, r * r, 3))
    for a in range(3):
        for neg in (0, 1):
            face = 2 * a + neg
            d = np.empty((r * r, 3))
            d[:, a] = -1.0 if neg else 1.0
            d[:, (a + 1) % 3] = uu.ravel()
            d[:, (a + 2) % 3] = vv.ravel()
            out[face] = d
    out = out.reshape(-1, 3)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def direction_bins(directions: np.ndarray, resolution: int) -> np.ndarray:
    """Bin index (n,) int64 of each direction (n, 3) (not necessarily unit) in the cube map."""
    d = np.asarray(directions)
    return _bins_xyz(d[:, 0], d[:, 1], d[:, 2], resolution)


def _bins_xyz(x: np.ndarray, y: np.ndarray, z: np.ndarray, resolution: int) -> np.ndarray:
    """:func:`direction_bins` of directions given as three component arrays (any float type)."""
    r = int(resolution)
    ax, ay, az = np.abs(x), np.abs(y), np.abs(z)
    on_x = (ax >= ay) & (ax >= az)
    on_y = ~on_x & (ay >= az)
    on_z = ~(on_x | on_y)
    major = np.where(on_x, x, np.where(on_y, y, z))
    # (u, v) are the components along axes a+1 and a+2: (y, z) on x, (z, x) on y, (x, y) on z.
    u = np.where(on_x, y, np.where(on_y, z, x))
    v = np.where(on_x, z, np.where(on_y, x, y))
    m = np.abs(major)
    m[m == 0] = 1.0
    scale = 0.5 * r / m
    iu = np.clip(np.floor(u * scale + 0.5 * r).astype(np.int64), 0, r - 1)
    iv = np.clip(np.floor(v * scale + 0.5 * r).astype(np.int64), 0, r - 1)
    face = 2 * (on_y.astype(np.int64) + 2 * on_z) + (major < 0)
    return face * (r * r) + iu * r + iv


_EDGES = np.array([(k, k | (1 << a)) for k in range(8) for a in range(3) if not k & (1 << a)])


def box_bins(local_corners: np.ndarray, resolution: int) -> np.ndarray:
    """Bins whose directions can meet a convex body inside the box with corners ``local_corners``
    (8, 3) (corners k and k | 2^a, for k without bit a, share an edge), seen from the origin.

    Per cube face, the bin rectangle that bounds the central projection of the box clipped to the
    face's side (comp > 0): its corners there and the points where its edges cross comp = ε,
    projected and clipped to the face. A superset of the bins the body can cover.
    """
    r = int(resolution)
    eps = 1e-6
    c = np.asarray(local_corners, float)
    out = []
    for a in range(3):
        a1, a2 = (a + 1) % 3, (a + 2) % 3
        for neg in (0, 1):
            comp = -c[:, a] if neg else c[:, a]
            front = comp > eps
            if not front.any():
                continue
            if front.all():
                u = c[:, a1] / comp
                v = c[:, a2] / comp
            else:
                i, j = _EDGES[:, 0], _EDGES[:, 1]
                cut = front[i] != front[j]
                i, j = i[cut], j[cut]
                t = ((eps - comp[i]) / (comp[j] - comp[i]))[:, None]
                pts = np.vstack([c[front], c[i] + t * (c[j] - c[i])])
                cc = np.maximum(-pts[:, a] if neg else pts[:, a], eps)
                u = pts[:, a1] / cc
                v = pts[:, a2] / cc
            u0, u1, v0, v1 = u.min(), u.max(), v.min(), v.max()
            if u1 < -1.0 or u0 > 1.0 or v1 < -1.0 or v0 > 1.0:
                continue
            iu0, iu1, iv0, iv1 = (min(max(int(math.floor((x + 1.0) * 0.5 * r)), 0), r - 1) for x in (u0, u1, v0, v1))
            face = 2 * a + neg
            out.append((face * r * r + np.arange(iu0, iu1 + 1)[:, None] * r + np.arange(iv0, iv1 + 1)[None, :]).ravel())
    # Different faces never share a bin and one face's rectangle has no repeats.
    return np.concatenate(out) if out else np.zeros(0, np.int64)


def rotate(directions: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """``directions @ rot.T`` (n, 3) float32, written out: BLAS is slow for (n, 3) @ (3, 3)."""
    d = np.asarray(directions, np.float32)
    r = np.asarray(rot, np.float32)
    return (d[:, 0:1] * r[:, 0] + d[:, 1:2] * r[:, 1] + d[:, 2:3] * r[:, 2]).astype(np.float32)


@dataclass(frozen=True, eq=False)
class FrustumIndex:
    """For every orientation, the bundle bins inside its frustum (CSR: ``indptr`` (O+1,),
    ``bins``); and the inverse, for every bin the orientations that see it (``inv_indptr``
    (B+1,), ``inv_orient``)."""

    indptr: np.ndarray
    bins: np.ndarray
    inv_indptr: np.ndarray
    inv_orient: np.ndarray

    def sums(self, values: np.ndarray) -> np.ndarray:
        """(O,) the sum of ``values`` (B,) over each orientation's bins (float64)."""
        gathered = np.asarray(values, float)[self.bins]
        if len(gathered) and np.all(self.indptr[1:] > self.indptr[:-1]):
            return np.add.reduceat(gathered, self.indptr[:-1])
        cs = np.concatenate([[0.0], np.cumsum(gathered)])
        return cs[self.indptr[1:]] - cs[self.indptr[:-1]]

    def sparse_sums(self, bins: np.ndarray, values: np.ndarray, n_orient: int) -> np.ndarray:
        """(O,) like :meth:`sums` for values given only at ``bins`` (k,) (others 0): through
        the inverse index, so the work is the orientations that see those bins."""
        out = np.zeros(n_orient)
        if len(bins) == 0:
            return out
        lo, hi = self.inv_indptr[bins], self.inv_indptr[bins + 1]
        lengths = hi - lo
        owner = np.repeat(np.arange(len(bins)), lengths)
        pos = lo[owner] + np.arange(int(lengths.sum())) - np.repeat(np.cumsum(lengths) - lengths, lengths)
        np.add.at(out, self.inv_orient[pos], np.asarray(values, float)[owner])
        return out

    def mask(self, orientation: int, n_bins: int) -> np.ndarray:
        """Bool (B,): the bins inside one orientation's frustum."""
        m = np.zeros(n_bins, bool)
        m[self.bins[self.indptr[orientation]:self.indptr[orientation + 1]]] = True
        return m


def frustum_index(directions: np.ndarray, rotations: np.ndarray, tan_h: float, tan_v: float) -> FrustumIndex:
    """:class:`FrustumIndex` of bin ``directions`` (B, 3) for sensor ``rotations`` (O, 3, 3)
    (columns: local x = image right, y = up, z = backwards) with half-FOV tangents."""
    bins, counts = [], []
    for start in range(0, len(rotations), 64):
        rot = rotations[start:start + 64]
        fwd = -rot[:, :, 2]
        z = fwd @ directions.T
        x = rot[:, :, 0] @ directions.T
        y = rot[:, :, 1] @ directions.T
        inside = (z > 0) & (np.abs(x) <= z * tan_h) & (np.abs(y) <= z * tan_v)
        for row in inside:
            idx = np.flatnonzero(row)
            bins.append(idx)
            counts.append(len(idx))
    indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    flat = np.concatenate(bins).astype(np.int64) if bins else np.zeros(0, np.int64)
    orient = np.repeat(np.arange(len(rotations)), counts)
    order = np.argsort(flat, kind="stable")
    inv_counts = np.bincount(flat, minlength=len(directions))
    inv_indptr = np.concatenate([[0], np.cumsum(inv_counts)]).astype(np.int64)
    return FrustumIndex(indptr, flat, inv_indptr, orient[order].astype(np.int64))


# ----------------------------------------------------------------------------- ray queries
def first_hits(scene, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Distance (n,) float32 m along unit ``dirs`` (n, 3) from one ``origin`` (3,) to the first
    surface of ``scene`` (a :meth:`camplace.geometry.rays.RayEngine.scene`); :data:`MISS` for none."""
    n = len(dirs)
    if scene is None or n == 0:
        return np.full(n, MISS, np.float32)
    origins = np.broadcast_to(np.asarray(origin, np.float32), (n, 3))
    if hasattr(scene, "scene"):           # embree
        t = scene.scene.run(np.ascontiguousarray(origins), np.ascontiguousarray(dirs, dtype=np.float32),
                            query="DISTANCE")
        return np.where(t > 1e36, MISS, t).astype(np.float32)
    _, ray, loc = scene.intersector.intersects_id(np.asarray(origins, float), np.asarray(dirs, float),
                                                  multiple_hits=False, return_locations=True)
    out = np.full(n, MISS, np.float32)
    if len(ray):
        out[ray] = np.linalg.norm(loc - np.asarray(origin, float), axis=1)
    return out


# ----------------------------------------------------------------------------- prepared data
@dataclass(frozen=True, eq=False)
class RobotStateData:
    """One robot state in the robot frame: ``occupied`` (N,) bool cells of R ∪ E, ``ksdf`` (N,)
    eq. 19 at every cell centre, ``scene`` the robot + environment, ``link_poses`` {link: (4, 4)};
    states with the same geometry in the robot frame (same arm joints, and no static obstacle
    that moves relative to the platform) share a ``group`` and their scene and occupancy."""

    occupied: np.ndarray
    ksdf: np.ndarray
    scene: object
    link_poses: dict
    group: int = 0


@dataclass(frozen=True, eq=False)
class ConfigData:
    """One collision-free configuration (robot state ``robot``, human state ``human``): the
    human cells H (``cells`` flat indices, ``centres`` (h, 3), ``weights`` = KSDF there), the
    human's ``scene`` and bounding-box ``corners`` (8, 3), all in the robot frame; its bits in
    the concatenated human-cell index start at ``bit_offset``."""

    robot: int
    human: int
    cells: np.ndarray
    centres: np.ndarray
    weights: np.ndarray
    scene: object
    corners: np.ndarray
    bit_offset: int
    cylinders: tuple = ()


@dataclass(frozen=True, eq=False)
class Scenes:
    """Everything the set computations need, prepared once per cell."""

    grid: object
    centres: np.ndarray           # (N, 3) cell centres, robot frame
    near: float
    far: float
    resolution: int
    directions: np.ndarray        # (B, 3) bundle bins, link frame
    frustum: FrustumIndex
    states: tuple                 # RobotStateData
    configs: tuple                # ConfigData
    skipped: tuple                # (robot, human, reason)
    candidates: object            # camplace.mobile.mounts.Candidates
    threads: int = 1
    groups: tuple = ()            # (state ids, ...) per geometry group
    group_weights: tuple = ()     # (N,) Σ over a group's states of (configurations) · KSDF
    timings: dict = field(default_factory=dict)

    @property
    def n_bits(self) -> int:
        return int(sum(len(c.cells) for c in self.configs))

    @property
    def bit_weights(self) -> np.ndarray:
        return np.concatenate([c.weights for c in self.configs]) if self.configs else np.zeros(0)

    @property
    def cells(self) -> int:
        return len(self.centres)

    @property
    def centres32(self) -> np.ndarray:
        """The cell centres as float32 (computed once)."""
        c = self.__dict__.get("_c32")
        if c is None:
            c = np.ascontiguousarray(self.centres, dtype=np.float32)
            object.__setattr__(self, "_c32", c)
        return c


def corners_of(cylinders) -> np.ndarray:
    lo = np.array([min(c.xy[0] - c.radius for c in cylinders), min(c.xy[1] - c.radius for c in cylinders),
                   min(c.z0 for c in cylinders)])
    hi = np.array([max(c.xy[0] + c.radius for c in cylinders), max(c.xy[1] + c.radius for c in cylinders),
                   max(c.z1 for c in cylinders)])
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


# ----------------------------------------------------------------------------- one position
@dataclass(frozen=True, eq=False)
class _Mapping:
    """Cell centres seen from one focal centre in one link orientation: the bin and the depth
    (m) of every cell."""

    bins: np.ndarray
    depth: np.ndarray


def _mapping(scenes: Scenes, origin: np.ndarray, rot: np.ndarray) -> _Mapping:
    c = scenes.centres32
    o = origin.astype(np.float32)
    vx, vy, vz = c[:, 0] - o[0], c[:, 1] - o[1], c[:, 2] - o[2]
    depth = np.sqrt(vx * vx + vy * vy + vz * vz)
    r = rot.astype(np.float32)
    # Link-frame components (v @ rot) written out: BLAS is slow for (n, 3) @ (3, 3).
    lx = vx * r[0, 0] + vy * r[1, 0] + vz * r[2, 0]
    ly = vx * r[0, 1] + vy * r[1, 1] + vz * r[2, 1]
    lz = vx * r[0, 2] + vy * r[1, 2] + vz * r[2, 2]
    return _Mapping(_bins_xyz(lx, ly, lz, scenes.resolution), depth)


@dataclass(frozen=True, eq=False)
class PositionResult:
    """What one position contributes, for every orientation: ``fa`` (O,) Σ_j KSDF-weighted FA,
    ``hv`` (O,) Σ_j KSDF-weighted HV, ``hv_count`` (O,) human cells seen (all configurations),
    ``bits`` (k,) the human-cell bits this position can see and ``bit_bins`` (k,) their bins;
    ``rays`` cast; with ``detail``, ``fa_masks`` {config: ((N,) bool free cells seen from here in
    any orientation, (N,) their bins)}."""

    fa: np.ndarray
    hv: np.ndarray
    hv_count: np.ndarray
    bits: np.ndarray
    bit_bins: np.ndarray
    rays: int
    fa_masks: dict | None = None


def position_pass(scenes: Scenes, p: int, detail: bool = False, always: bool = False) -> PositionResult:
    """Eqs. 11–14 for every orientation at candidate position ``p`` and every configuration.

    The free area is left 0 (not computed, and no masks with ``detail``) at a position that sees
    no human cell in any configuration — none of its poses is in P_valid — unless ``always``."""
    from ..geometry.rays import occluded

    cand = scenes.candidates
    link = str(cand.link[p])
    local = cand.points[p]
    n_bins = len(scenes.directions)
    fa_bins = np.zeros(n_bins)
    hv_w = []
    bits, bit_bins = [], []
    rays = 0
    fa_masks = {} if detail else None
    by_state = {}
    for j, cfg in enumerate(scenes.configs):
        by_state.setdefault(cfg.robot, []).append(j)
    frames = []
    for g, members in enumerate(scenes.groups):
        cfg_ids = [j for r in members for j in by_state.get(r, [])]
        if cfg_ids:
            pose = scenes.states[members[0]].link_poses[link]
            frames.append((g, members, cfg_ids, pose[:3, :3], pose[:3, :3] @ local + pose[:3, 3]))
    # HV first (eq. 14): one exact ray per human cell; blocked if R ∪ E is met before the human.
    # A position that sees no human cell in any configuration has no pose in P_valid, and its
    # free area is not needed (section 5: such poses are dropped before the optimisation).
    seen_any = False
    for g, members, cfg_ids, rot, origin in frames:
        st0 = scenes.states[members[0]]
        for j in cfg_ids:
            cfg = scenes.configs[j]
            v = cfg.centres - origin
            dh = np.sqrt(np.einsum("ij,ij->i", v, v))
            hdirs = (v / dh[:, None]).astype(np.float32)
            t_h = first_hits(cfg.scene, origin, hdirs)
            blocked = occluded(st0.scene, np.broadcast_to(origin, hdirs.shape), hdirs, np.minimum(t_h, dh))
            rays += 2 * len(hdirs)
            vis = (~blocked) & (t_h < MISS) & (dh >= scenes.near) & (dh < scenes.far)
            local_dirs = rotate(hdirs[vis], rot.T)
            hb = _bins_xyz(local_dirs[:, 0], local_dirs[:, 1], local_dirs[:, 2], scenes.resolution)
            seen_any |= bool(vis.any())
            hv_w.append(cfg.weights[vis])
            bits.append(cfg.bit_offset + np.flatnonzero(vis))
            bit_bins.append(hb)
    for g, members, cfg_ids, rot, origin in frames if (seen_any or always) else ():
        st0 = scenes.states[members[0]]
        mapping = _mapping(scenes, origin, rot)
        dirs = rotate(scenes.directions, rot)
        t_env = first_hits(st0.scene, origin, dirs)
        rays += len(dirs)
        depth = mapping.depth
        free = (~st0.occupied) & (depth >= scenes.near) & (depth < scenes.far) & (depth < t_env[mapping.bins])
        # Every configuration of the group adds its state's KSDF over the same free cells.
        fa_bins += np.bincount(mapping.bins, weights=np.where(free, scenes.group_weights[g], 0.0), minlength=n_bins)
        # The deepest free cell of each bin: a bin of the human's box is cast only if a free
        # cell lies at least as deep as the box's nearest point (else nothing hides behind it).
        deepest = np.full(n_bins, -np.inf, np.float32)
        np.maximum.at(deepest, mapping.bins[free], depth[free])
        order = start = None
        if len(cfg_ids) >= 4:
            # Cells sorted by bin once, so each configuration touches only the cells behind it.
            order = np.argsort(mapping.bins, kind="stable")
            start = np.searchsorted(mapping.bins[order], np.arange(n_bins + 1))
        scratch = np.zeros(scenes.cells, bool)
        for j in cfg_ids:
            cfg = scenes.configs[j]
            st = scenes.states[cfg.robot]
            # FA (eq. 13) also needs depth(X) < H_DM: the bins the human's box can cover.
            sil = box_bins((cfg.corners - origin) @ rot, scenes.resolution)
            lo, hi = cfg.corners.min(axis=0), cfg.corners.max(axis=0)
            near = float(np.linalg.norm(np.maximum(np.maximum(lo - origin, 0.0), origin - hi)))
            sil = sil[deepest[sil] >= near]
            t_sil = first_hits(cfg.scene, origin, rotate(scenes.directions[sil], rot))
            rays += len(sil)
            hit = t_sil < MISS
            sil, t_sil = sil[hit], t_sil[hit]
            removed = np.zeros(0, np.int64)
            if len(sil):
                if order is None:
                    t_bin = np.full(n_bins, np.inf, np.float32)
                    t_bin[sil] = t_sil
                    removed = np.flatnonzero(free & (depth >= t_bin[mapping.bins]))
                else:
                    lo, hi = start[sil], start[sil + 1]
                    lengths = hi - lo
                    owner = np.repeat(np.arange(len(sil)), lengths)
                    pos = lo[owner] + np.arange(int(lengths.sum())) - np.repeat(np.cumsum(lengths) - lengths, lengths)
                    cells = order[pos]
                    removed = cells[free[cells] & (depth[cells] >= t_sil[owner])]
            # The human's own cells leave the free area too (those not already behind it).
            scratch[removed] = True
            own = cfg.cells[free[cfg.cells] & ~scratch[cfg.cells]]
            scratch[removed] = False
            removed = np.concatenate([removed, own])
            np.subtract.at(fa_bins, mapping.bins[removed], st.ksdf[removed])
            if detail:
                mask = free.copy()
                mask[removed] = False
                fa_masks[j] = (mask, mapping.bins)
    fr = scenes.frustum
    n_o = len(fr.indptr) - 1
    all_bins = np.concatenate(bit_bins) if bit_bins else np.zeros(0, np.int64)
    all_w = np.concatenate(hv_w) if hv_w else np.zeros(0)
    return PositionResult(
        fa=np.maximum(fr.sums(fa_bins), 0.0), hv=fr.sparse_sums(all_bins, all_w, n_o),
        hv_count=np.rint(fr.sparse_sums(all_bins, np.ones(len(all_bins)), n_o)),
        bits=np.concatenate(bits) if bits else np.zeros(0, np.int64),
        bit_bins=np.concatenate(bit_bins) if bit_bins else np.zeros(0, np.int64), rays=rays, fa_masks=fa_masks)


# ----------------------------------------------------------------------------- all candidates
@dataclass(frozen=True, eq=False)
class CandidateTable:
    """Every candidate pose (position-major: pose = p·O + o) scored for one sensor, and P_valid.

    ``hs`` / ``fa`` (P·O,) KSDF-weighted |HS| and |FA| summed over the configurations; ``valid``
    (P·O,) bool, the pose sees the human in at least one configuration (P_valid, section 5);
    ``hv_bits`` (V, ceil(H/8)) uint8 packed HV bits of the valid poses (``valid_index`` (V,)
    their pose numbers), or None when not kept; ``rays`` cast in all; with the bits also, per position, ``position_bits`` (bits, bins) and
    ``fa_packed`` {config: packed (N,) free-area mask over all orientations}."""

    hs: np.ndarray
    fa: np.ndarray
    valid: np.ndarray
    valid_index: np.ndarray
    hv_bits: np.ndarray | None
    rays: int
    orientations: int
    position_bits: list | None = None
    fa_packed: list | None = None


def scan(scenes: Scenes, keep_bits: bool = True, progress=None) -> CandidateTable:
    """:func:`position_pass` for every candidate position (in ``scenes.threads`` threads; Embree
    and the large numpy operations release the GIL), gathered in position order.

    With ``keep_bits`` each position's visible human-cell bits and its free-area masks (packed,
    per configuration) are kept too, so a sensor set's exact sets can be read back later without
    casting again (:func:`pose_sets` with ``table``)."""
    cand = scenes.candidates
    n_o = cand.orientations
    n_bits = scenes.n_bits
    total_hs = float(scenes.bit_weights.sum())
    hs = np.empty(cand.positions * n_o)
    fa = np.empty(cand.positions * n_o)
    valid = np.zeros(cand.positions * n_o, bool)
    rows, idx = [], []
    rays = 0
    fr = scenes.frustum
    done = 0

    position_bits = [None] * cand.positions if keep_bits else None
    fa_packed = [None] * cand.positions if keep_bits else None

    def one(p):
        res = position_pass(scenes, p, detail=keep_bits)
        if keep_bits:
            # Packed here, in the worker: the full masks are N bytes per configuration.
            packed = {j: np.packbits(m) for j, (m, _) in res.fa_masks.items()}
            res = PositionResult(res.fa, res.hv, res.hv_count, res.bits, res.bit_bins, res.rays, packed)
        return p, res

    threads = max(1, int(scenes.threads or os.cpu_count() or 1))
    report(progress, "human visibility", 0, cand.positions)
    with ThreadPoolExecutor(max_workers=threads) as pool:
        for start in range(0, cand.positions, 64):
            for p, res in pool.map(one, range(start, min(cand.positions, start + 64))):
                sl = slice(p * n_o, (p + 1) * n_o)
                hs[sl] = total_hs - res.hv
                fa[sl] = res.fa
                ok = res.hv_count > 0
                valid[sl] = ok
                rays += res.rays
                if keep_bits:
                    position_bits[p] = (res.bits, res.bit_bins)
                    fa_packed[p] = res.fa_masks
                if keep_bits and ok.any():
                    block = np.zeros((n_o, n_bits), bool)
                    for bit, b in zip(res.bits, res.bit_bins):
                        block[fr.inv_orient[fr.inv_indptr[b]:fr.inv_indptr[b + 1]], bit] = True
                    keep = np.flatnonzero(ok)
                    rows.append(np.packbits(block[keep], axis=1))
                    idx.append(p * n_o + keep)
                done += 1
            report(progress, "human visibility", done, cand.positions)
    hv_bits = (np.vstack(rows) if rows else np.zeros((0, (n_bits + 7) // 8), np.uint8)) if keep_bits else None
    vi = np.concatenate(idx) if idx else np.flatnonzero(valid)
    if not keep_bits:
        vi = np.flatnonzero(valid)
    return CandidateTable(hs, np.maximum(fa, 0.0), valid, vi.astype(np.int64), hv_bits, rays, n_o,
                          position_bits, fa_packed)


# ----------------------------------------------------------------------------- exact sets
@dataclass(frozen=True, eq=False)
class PoseSets:
    """The exact sets of one pose: ``hv`` (H,) bool over all human-cell bits; ``fa`` {config:
    (N,) bool} the free area per configuration."""

    hv: np.ndarray
    fa: dict


def pose_sets(scenes: Scenes, pose: int, cache: dict | None = None, table: CandidateTable | None = None) -> PoseSets:
    """HV and FA (eqs. 13–14) of pose number ``pose`` (= p·O + o) in every configuration.

    From ``table``'s kept masks when it has them (only the cell bins are recomputed, no ray is
    cast), else by :func:`position_pass` again; ``cache`` (a dict) keeps the last 256 positions.
    """
    n_o = scenes.candidates.orientations
    p, o = divmod(int(pose), n_o)
    in_view = scenes.frustum.mask(o, len(scenes.directions))
    res = cache.get(p) if cache is not None else None
    if res is None:
        if table is not None and table.fa_packed is not None and table.fa_packed[p]:
            res = _from_table(scenes, table, p)
        else:
            res = position_pass(scenes, p, detail=True, always=True)
        if cache is not None:
            if len(cache) >= 256:
                cache.pop(next(iter(cache)))
            cache[p] = res
    hv = np.zeros(scenes.n_bits, bool)
    hv[res.bits[in_view[res.bit_bins]]] = True
    fa = {j: m & in_view[bins] for j, (m, bins) in res.fa_masks.items()}
    return PoseSets(hv, fa)


def _from_table(scenes: Scenes, table: CandidateTable, p: int) -> PositionResult:
    """A detail :class:`PositionResult` of position ``p`` rebuilt from the table's packed masks."""
    cand = scenes.candidates
    link, local = str(cand.link[p]), cand.points[p]
    bins_of = {}
    masks = {}
    n = scenes.cells
    for j, packed in table.fa_packed[p].items():
        st = scenes.states[scenes.configs[j].robot]
        if st.group not in bins_of:
            pose = st.link_poses[link]
            rot = pose[:3, :3]
            bins_of[st.group] = _mapping(scenes, rot @ local + pose[:3, 3], rot).bins
        masks[j] = (np.unpackbits(packed, count=n).astype(bool), bins_of[st.group])
    bits, bit_bins = table.position_bits[p]
    z = np.zeros(0)
    return PositionResult(z, z, z, bits, bit_bins, 0, masks)


def set_summary(scenes: Scenes, sets: list, w_hs: float, w_fa: float) -> dict:
    """Per configuration |HV_s|, |HS_s|, |FA_s| (cells) and KSDF-weighted sums for a sensor set
    (eqs. 16–17: HV_s = ∪ HV_c, HS_s = H \\ HV_s = ∩ HS_c, FA_s = ∪ FA_c), and the cost J (eq. 20)."""
    rows = []
    cost = 0.0
    n = scenes.cells
    hv_any = np.zeros(scenes.n_bits, bool)
    for s in sets:
        hv_any |= s.hv
    for j, cfg in enumerate(scenes.configs):
        st = scenes.states[cfg.robot]
        seen = hv_any[cfg.bit_offset:cfg.bit_offset + len(cfg.cells)]
        fa = np.zeros(n, bool)
        for s in sets:
            fa |= s.fa[j]
        hs_w = float(cfg.weights[~seen].sum())
        fa_w = float(st.ksdf[fa].sum())
        cost += w_hs * hs_w - w_fa * fa_w
        rows.append({"robot_state": cfg.robot, "human_state": cfg.human, "H": len(cfg.cells),
                     "HV": int(seen.sum()), "HS": int((~seen).sum()), "FA": int(fa.sum()),
                     "HS_ksdf": hs_w, "FA_ksdf": fa_w})
    norm = max(1, len(scenes.configs)) * n
    return {"configurations": rows, "cost": cost / norm}
