"""The kinetostatic danger field (KSDF) of Stähr et al. 2014, eqs. 18–19 (after Lacevic and Rocco 2010).

Eq. 18, the field one point source of danger ``r_t`` moving with velocity ``v_t`` makes at ``r``::

    DF(r, r_t, v_t) = k2 |v_t| (γ + cos∠(r − r_t, v_t)) / |r − r_t|² + k1 / |r − r_t|

Eq. 19 sums it over every sample of the hazard's surface, re-sampled at one fixed resolution
(5 cm in the paper) so the field does not depend on how finely each mesh was modelled.

Decisions the paper leaves open:
- A source at zero speed has no direction; its dynamic term is 0 (the limit of eq. 18 as
  |v| → 0), so only the static term k1/d remains.
- The field diverges at the source. Distances are clamped to ``min_distance`` (default: half a
  cell), so a cell that the hazard passes through gets a large but finite value.
- Velocities are those of the surface samples themselves (central finite differences of their
  positions through the motion, :func:`sample_velocities`), which equals the paper's
  Jacobian-based velocity to second order in the time step.

The field is also a classification function (:func:`classification_function`) so it can
replace or be added to the first paper's importance through ``[[importance.functions]]``
(register it with :func:`camplace.importance.register`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import CellError


@dataclass(frozen=True)
class DangerParams:
    """Constants of eq. 18: ``k1`` (static, m), ``k2`` (dynamic, m·s), ``gamma`` ≥ 1;
    ``resolution`` (m) the hazard surface sample spacing; ``min_distance`` (m) the clamp of
    |r − r_t| (0: half a cell, chosen by the caller)."""

    k1: float = 1.0
    k2: float = 1.0
    gamma: float = 1.0
    resolution: float = 0.05
    min_distance: float = 0.0


def check_danger(params: DangerParams, where: str = "danger") -> DangerParams:
    """``params`` if valid, else CellError naming the key: k1, k2 ≥ 0, γ ≥ 1, resolution > 0."""
    for key in ("k1", "k2", "gamma", "resolution", "min_distance"):
        value = getattr(params, key)
        if not np.isfinite(value):
            raise CellError(f"{where}.{key} = {value}: must be a finite number")
    if params.k1 < 0 or params.k2 < 0:
        raise CellError(f"{where}: k1 = {params.k1:g}, k2 = {params.k2:g}: must both be >= 0 (eq. 18)")
    if params.k1 == 0 and params.k2 == 0:
        raise CellError(f"{where}: k1 and k2 are both 0, so the danger field is 0 everywhere; make one of them > 0")
    if params.gamma < 1:
        raise CellError(f"{where}.gamma = {params.gamma:g}: must be >= 1, or the dynamic term changes sign (eq. 18)")
    if params.resolution <= 0:
        raise CellError(f"{where}.resolution = {params.resolution:g}: must be > 0 m (the paper uses 0.05)")
    if params.min_distance < 0:
        raise CellError(f"{where}.min_distance = {params.min_distance:g}: must be >= 0 m")
    return params


def danger_field(points: np.ndarray, sources: np.ndarray, velocities: np.ndarray, params: DangerParams,
                 min_distance: float | None = None, chunk: int = 512) -> np.ndarray:
    """KSDF (n,) at ``points`` (n, 3) m from the point sources ``sources`` (m, 3) m moving
    with ``velocities`` (m, 3) m/s: eq. 19, the sum of eq. 18 over the sources.

    Distances are clamped to ``min_distance`` (m; default ``params.min_distance``, and 1e-6 m
    if that is 0). See :func:`danger_fields` for the arithmetic.
    """
    return danger_fields(points, sources, np.asarray(velocities, float)[None], params, min_distance, chunk)[0]


def danger_fields(points: np.ndarray, sources: np.ndarray, velocity_sets: np.ndarray, params: DangerParams,
                  min_distance: float | None = None, chunk: int = 512) -> np.ndarray:
    """KSDF (S, n) at ``points`` (n, 3) for S motions of the same sources (m, 3): ``velocity_sets``
    (S, m, 3) m/s — one pass over the (n × m) distances serves every motion (robot states with
    the same geometry, e.g. a platform driving with its arm still).

    The work is (n × m) in chunks of ``chunk`` points, float32 with sums in float64 (relative
    error ~1e-6).
    """
    points = np.asarray(points, float).reshape(-1, 3)
    sources = np.asarray(sources, float).reshape(-1, 3)
    vel = np.asarray(velocity_sets, float).reshape(-1, len(sources), 3)
    out = np.zeros((len(vel), len(points)))
    if len(sources) == 0 or len(points) == 0:
        return out
    d_min = float(min_distance if min_distance is not None else params.min_distance) or 1e-6
    speed = np.linalg.norm(vel, axis=2)                               # (S, m)
    src = sources.astype(np.float32)
    sv = np.einsum("mj,smj->sm", sources, vel)                        # (S, m) r_t · v
    # Sums over the sources as matrix products of 1/d, 1/d², 1/d³ (float32; sums in float64):
    #   Σ k1/d + Σ k2 γ|v|/d² + k2 [r · Σ v/d³ − Σ (r_t·v)/d³],
    # since (r − r_t)·v / d³ is eq. 18's k2|v| cos/d² term.
    w_static = np.full(len(sources), params.k1, np.float32)
    w_speed = np.ascontiguousarray((params.k2 * params.gamma * speed).T.astype(np.float32))      # (m, S)
    w_cubic = np.ascontiguousarray(np.concatenate([params.k2 * vel.transpose(1, 0, 2).reshape(len(sources), -1),
                                                   -params.k2 * sv.T], axis=1).astype(np.float32))  # (m, 4S)
    n_s = len(vel)
    floor2 = np.float32(d_min * d_min)
    for start in range(0, len(points), chunk):
        p = points[start:start + chunk]
        pf = p.astype(np.float32)
        # Coordinate by coordinate: BLAS is slow for the (n, 3) @ (3, m) product.
        d2 = np.subtract.outer(pf[:, 0], src[:, 0])
        d2 *= d2
        for axis in (1, 2):
            diff = np.subtract.outer(pf[:, axis], src[:, axis])
            diff *= diff
            d2 += diff
        np.maximum(d2, floor2, out=d2)
        inv = np.sqrt(d2, out=d2)
        np.reciprocal(inv, out=inv)
        total = np.repeat((inv @ w_static).astype(float)[None], n_s, axis=0)
        inv2 = inv * inv
        total += _products(inv2, w_speed).T
        inv2 *= inv                                          # 1/d³
        cubic = _products(inv2, w_cubic)                     # (c, 4S): Σ v_x/d³, Σ v_y/d³, Σ v_z/d³ per motion, then −Σ r_t·v/d³
        for k in range(n_s):
            total[k] += cubic[:, 3 * k] * p[:, 0] + cubic[:, 3 * k + 1] * p[:, 1] + cubic[:, 3 * k + 2] * p[:, 2]
            total[k] += cubic[:, 3 * n_s + k]
        out[:, start:start + chunk] = total
    return out


def _products(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` (float64 result) as matrix-vector products when ``b`` has few columns: BLAS is
    slow for an (n, m) @ (m, k) product with small k here."""
    if b.shape[1] > 8:
        return (a @ b).astype(float)
    return np.column_stack([(a @ b[:, k]).astype(float) for k in range(b.shape[1])])


def surface_points(vertices: np.ndarray, faces: np.ndarray, resolution: float):
    """A mesh surface re-sampled at ``resolution`` (m): (face index (m,), barycentric weights (m, 3)).

    Points of the per-face lattices of :func:`camplace.geometry.occupancy.surface_samples` (at most
    ``resolution`` apart), thinned to one per cube of edge ``resolution`` (the one nearest its
    cube's centre, ties by index) so shared edges and dense meshes do not count twice.
    ``vertices`` may be (V, 3) or (T, V, 3); the thinning uses the first step.
    """
    from ..geometry.occupancy import surface_samples

    faces = np.asarray(faces, np.int64)
    verts = np.asarray(vertices, float)
    face_ids, weights = surface_samples(verts, faces, resolution)
    first = verts if verts.ndim == 2 else verts[0]
    pts = np.einsum("mk,mkj->mj", weights, first[faces[face_ids]])
    keep = thin_points(pts, resolution)
    return face_ids[keep], weights[keep]


def thin_points(points: np.ndarray, spacing: float) -> np.ndarray:
    """Indices (sorted) of one point per cube of edge ``spacing`` (m): the one nearest the
    cube's centre, the lowest index on ties. Deterministic."""
    points = np.asarray(points, float)
    if len(points) == 0:
        return np.zeros(0, np.int64)
    cube = np.floor(points / spacing).astype(np.int64)
    off = np.linalg.norm(points - (cube + 0.5) * spacing, axis=1)
    order = np.lexsort((np.arange(len(points)), off, cube[:, 2], cube[:, 1], cube[:, 0]))
    c = cube[order]
    first = np.ones(len(order), bool)
    first[1:] = np.any(c[1:] != c[:-1], axis=1)
    return np.sort(order[first])


def sample_velocities(positions_before: np.ndarray, positions_after: np.ndarray, dt: float) -> np.ndarray:
    """Central-difference velocities (m, 3) m/s of samples at t − dt/2 and t + dt/2 (m)."""
    if dt <= 0:
        raise ValueError("sample_velocities: dt must be > 0")
    return (np.asarray(positions_after, float) - np.asarray(positions_before, float)) / dt


def _classification(inputs, params: dict) -> np.ndarray:
    """KSDF over the grid per step from the occupied hazard voxels as sources (their mean
    velocity), cut to 0 beyond ``radius``: the danger field as a classification function."""
    occ = inputs.occupancy
    grid = inputs.grid
    dp = DangerParams(k1=params["k1"], k2=params["k2"], gamma=params["gamma"],
                      min_distance=grid.voxel_size / 2.0)
    check_danger(dp, "importance.functions (danger_field)")
    centers = grid.flat_centers()
    out = np.zeros(occ.occupied.shape, np.float32)
    radius = params["radius"]
    for t in range(occ.occupied.shape[0]):
        idx = np.flatnonzero(occ.occupied[t].ravel())
        if len(idx) == 0:
            continue
        src = centers[idx]
        vel = occ.velocity[t].reshape(-1, 3)[idx].astype(float)
        lo, hi = src.min(axis=0) - radius, src.max(axis=0) + radius
        near = np.flatnonzero(np.all((centers >= lo) & (centers <= hi), axis=1))
        values = danger_field(centers[near], src, vel, dp)
        # Cells beyond ``radius`` of every source get 0, so the support stays bounded.
        nearest = np.full(len(near), np.inf)
        for start in range(0, len(idx), 2048):
            s = src[start:start + 2048]
            d2 = (np.einsum("ij,ij->i", centers[near], centers[near])[:, None] + np.einsum("ij,ij->i", s, s)[None, :]
                  - 2.0 * centers[near] @ s.T)
            nearest = np.minimum(nearest, np.sqrt(np.maximum(d2.min(axis=1), 0.0)))
        values[nearest > radius] = 0.0
        values[occ.occupied[t].ravel()[near] | occ.static_occupied.ravel()[near]] = 0.0
        out[t].reshape(-1)[near] = values
    return out


def classification_function():
    """The KSDF as a :class:`camplace.importance.ClassificationFunction` named ``danger_field``
    (params k1, k2, gamma, radius m), for ``importance.register(builtin_registry(), ...)``."""
    from ..importance import ClassificationFunction, Param

    return ClassificationFunction(
        "danger_field", _classification, lambda p: float(p["radius"]),
        "kinetostatic danger field, eqs. 18-19 of Stähr et al. 2014 (params k1, k2, gamma, radius m)",
        (Param("k1", 1.0, True, "static constant"), Param("k2", 1.0, True, "dynamic constant"),
         Param("gamma", 1.0, True, ">= 1"), Param("radius", 0.5, True, "range, m")))
