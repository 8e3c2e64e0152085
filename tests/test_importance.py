"""Eqs. 1, 2, 3 and 5 of Oščádal et al. 2023 against values computed by hand."""

import math

import numpy as np
import pytest

from camplace.geometry.grid import Grid
from camplace.importance import (access_weight, builtin_registry, compute_importance, position_classification,
                             register, ClassificationFunction, velocity_classification)
from camplace.geometry.occupancy import compute_occupancy
from camplace.cell.workcell import AccessPlane, ClassificationTerm, ImportanceParams, WorkerZone

from conftest import box_body, box_mesh, make_cell


def one_voxel(shape=(9, 9, 9), at=(4, 4, 4)):
    occ = np.zeros((1,) + shape, bool)
    occ[(0,) + at] = True
    return occ


def test_eq1_position_single_obstacle_voxel():
    k = position_classification(one_voxel(), l_d=0.2, voxel_size=0.05)[0]
    # Face neighbour at 0.05 m: 0.2 - 0.05; diagonal at sqrt(2)*0.05; 0.2 m away: excluded (>= L).
    assert k[5, 4, 4] == pytest.approx(0.15)
    assert k[5, 5, 4] == pytest.approx(0.2 - math.sqrt(2) * 0.05)
    assert k[5, 5, 5] == pytest.approx(0.2 - math.sqrt(3) * 0.05)
    assert k[8, 4, 4] == 0.0 and k[4, 4, 0] == 0.0
    assert k[7, 4, 4] == pytest.approx(0.05)


def test_eq1_sums_over_obstacle_voxels():
    occ = one_voxel()
    occ[0, 6, 4, 4] = True
    k = position_classification(occ, 0.2, 0.05)[0]
    assert k[5, 4, 4] == pytest.approx(2 * 0.15)           # 0.05 m from both
    assert k[3, 4, 4] == pytest.approx(0.15 + 0.05)        # 0.05 and 0.15 m


def test_eq2_velocity_direction_and_magnitude():
    vel = np.zeros((1, 9, 9, 9, 3))
    vel[0, 4, 4, 4] = (2.0, 0.0, 0.0)                      # 2 m/s along +x
    k = velocity_classification(one_voxel(), vel, l_v=0.4, voxel_size=0.1)[0]
    # Ahead (cos = 1): |v|/2 * 2 * (0.4 - 0.1) = 0.6; behind (cos = -1): 0; beside (cos = 0): 1 * 0.3.
    assert k[5, 4, 4] == pytest.approx(0.6)
    assert k[3, 4, 4] == pytest.approx(0.0, abs=1e-12)
    assert k[4, 5, 4] == pytest.approx(0.3)
    # 45° ahead at sqrt(2)*0.1 m: 1 * (1 + cos45) * (0.4 - 0.1414)
    assert k[5, 5, 4] == pytest.approx((1 + math.sqrt(0.5)) * (0.4 - math.sqrt(2) * 0.1))
    assert k[8, 4, 4] == 0.0                               # 0.4 m: outside L^v


def test_eq3_access_plane_weight():
    grid = Grid.from_bounds((0, 0, 0), (1, 0.1, 0.1), 0.1)
    plane = AccessPlane("front", (0, 0, 0), (1, 0, 0), 0.5)
    fw = access_weight(grid, [plane])[:, 0, 0]
    # voxel centres at x = 0.05, 0.15, ...: (0.5 - x) / 0.5, 0 beyond 0.5 m
    expected = np.clip((0.5 - (np.arange(10) * 0.1 + 0.05)) / 0.5, 0, None)
    np.testing.assert_allclose(fw, expected)
    assert np.all(access_weight(grid) == 1.0)              # no planes, no zones: f^w = 1
    two = access_weight(grid, [plane, AccessPlane("back", (1, 0, 0), (-1, 0, 0), 0.5)])[:, 0, 0]
    np.testing.assert_allclose(two, expected + expected[::-1])   # eq. 3 sums over planes


def test_worker_zone_weight_is_distance_to_box():
    grid = Grid.from_bounds((0, 0, 0), (1, 0.1, 0.1), 0.1)
    zone = WorkerZone("bench", (0.0, 0.0, 0.0), (0.2, 0.1, 0.1), 0.4)
    fw = access_weight(grid, zones=[zone])[:, 0, 0]
    assert fw[0] == fw[1] == 1.0                           # inside the box
    assert fw[2] == pytest.approx((0.4 - 0.05) / 0.4)      # centre 0.25: 0.05 m outside
    assert fw[6] == 0.0


def test_eq5_weighted_sum_scaled_by_access_weight():
    grid = Grid.from_bounds((0, 0, 0), (0.9, 0.9, 0.9), 0.1)
    # A static cube exactly filling voxel (4, 4, 4).
    hazard = box_body("cube", (0.45, 0.45, 0.45), (0.06, 0.06, 0.06))
    plane = AccessPlane("p", (0.0, 0.45, 0.45), (1, 0, 0), 1.0)
    params = ImportanceParams(l_d=0.25, l_v=0.4, w_d=2.0, w_v=1.0)
    cell = make_cell([hazard], grid=grid, access_planes=(plane,), importance=params)
    occ = compute_occupancy(cell)
    assert occ.occupied.sum() == 1 and occ.occupied[0, 4, 4, 4]
    k = compute_importance(cell, occ).importance[0]
    # Static hazard: k^v = 0. At (5, 4, 4): d = 0.1 → k^d = 0.15; f^w = (1 - 0.55) / 1.
    assert k[5, 4, 4] == pytest.approx(0.45 * 2.0 * 0.15, rel=1e-5)
    assert k[4, 4, 4] == 0.0                               # occupied voxels carry no importance


def test_registry_adds_a_weighted_function():
    grid = Grid.from_bounds((0, 0, 0), (0.5, 0.5, 0.5), 0.1)
    cell = make_cell([box_body("c", (0.25, 0.25, 0.25), (0.05, 0.05, 0.05))], grid=grid,
                     importance=ImportanceParams(w_d=0.0, w_v=0.0, extra=(ClassificationTerm("heat", 3.0, (("value", 2.0),)),)))
    heat = ClassificationFunction("heat", lambda inp, p: np.full(inp.occupancy.occupied.shape, p["value"]), lambda p: 0.3)
    registry = register(builtin_registry(), heat)
    assert "heat" not in builtin_registry()                 # the default registry is untouched
    k = compute_importance(cell, compute_occupancy(cell), registry).importance[0]
    assert k[0, 0, 0] == pytest.approx(6.0) and k[2, 2, 2] == 0.0


def test_moving_voxel_velocity_from_motion():
    grid = Grid.from_bounds((0, 0, 0), (1.0, 0.2, 0.2), 0.1)
    steps = 4
    motion = [(0.1 * t, 0, 0) for t in range(steps)]
    # Moves +x 0.1 m per step; the wrap step jumps back, so only interior steps have clean velocity.
    cell = make_cell([box_body("b", (0.25, 0.15, 0.15), (0.06, 0.06, 0.06), steps, motion)], grid=grid, steps=steps, period=4.0)
    occ = compute_occupancy(cell)
    v = occ.velocity[1][occ.occupied[1]]
    np.testing.assert_allclose(v, [[0.1, 0.0, 0.0]], atol=1e-6)    # 0.1 m per 1 s step
    assert not occ.velocity[~occ.occupied].any()                   # eq. 2 relies on it: v = 0 off the hazard
    assert occ.occupied[1, 3, 1, 1] and occ.occupied[1].sum() == 1


def test_closed_mesh_fills_its_interior():
    grid = Grid.from_bounds((0, 0, 0), (1, 1, 1), 0.1)
    cell = make_cell([box_body("big", (0.5, 0.5, 0.5), (0.5, 0.5, 0.5))], grid=grid)
    occ = compute_occupancy(cell).occupied[0]
    assert occ[5, 5, 5] and occ[4, 4, 4]                   # centre voxels, far from the surface
    assert occ.sum() == 6 ** 3                             # x in [0.25, 0.75] touches voxels 2..7


def test_solid_face_on_a_voxel_boundary_marks_only_its_own_side():
    from camplace.geometry.occupancy import static_occupancy

    grid = Grid.from_bounds((0, 0, 0), (1, 1, 1), 0.1)
    below = box_mesh("floor", (0, 0, -0.5), (1, 1, 0.0))          # top face is the grid's floor
    block = box_mesh("block", (0, 0, 0), (1, 1, 0.3))              # 0.3 / 0.1 rounds either way
    assert static_occupancy(grid, [below]).sum() == 0
    layers = static_occupancy(grid, [block]).sum(axis=(0, 1))
    assert layers.tolist() == [100, 100, 100] + [0] * 7


# --- Brute force: every voxel of random fields against eqs. 1, 2, 3 and 5 written as loops ----------------------
#
# The references below follow the paper's definitions literally (a sum over the obstacle voxels o_i
# of each voxel p) with the project's documented decisions (docs/method.md):
# - strict thresholds: obstacle voxels with ||p - o_i|| >= L contribute nothing;
# - eq. 2's range is L^v; v is the velocity of the obstacle voxel o_i (a zero velocity contributes
#   nothing: its direction is undefined);
# - f^w sums over access planes and worker zones, each term clipped at 0; with neither it is 1;
# - eq. 5 is zero in occupied voxels (hazard at that step, or static).
# One convention the docs leave implicit: at p = o_i (distance 0, an occupied voxel) the angle of
# eq. 2 is undefined and the implementation takes cos = 0, i.e. ||v||/2 * L^v. That only matters in
# occupied voxels, which eq. 5 sets to 0 anyway.

SHAPE = (9, 8, 7)
SIZE = 0.05
ORIGIN = (-0.2, 0.1, 0.3)


def _random_fields(seed, steps=3, density=0.06):
    """Random occupancy (T, 9, 8, 7) and velocities on the occupied voxels only (zero elsewhere, as
    :class:`camplace.geometry.occupancy.Occupancy` has them); a few occupied voxels stand still."""
    rng = np.random.default_rng(seed)
    occ = rng.random((steps,) + SHAPE) < density
    vel = np.where(occ[..., None], rng.uniform(-1.5, 1.5, occ.shape + (3,)), 0.0)
    still = occ & (rng.random(occ.shape) < 0.2)
    vel[still] = 0.0
    vel = vel.astype(np.float32).astype(np.float64)   # Occupancy stores float32 velocities
    assert occ.sum() > 20 and still.any()
    return occ, vel


def _centres():
    grid = Grid.from_bounds(ORIGIN, np.add(ORIGIN, np.multiply(SHAPE, SIZE)), SIZE)
    assert grid.shape == SHAPE
    return grid, grid.centers()


def _brute_eq1_eq2(occ, vel, centres, l_d, l_v):
    kd = np.zeros(occ.shape)
    kv = np.zeros(occ.shape)
    for t in range(occ.shape[0]):
        obstacles = [tuple(o) for o in np.argwhere(occ[t])]
        for p in np.ndindex(SHAPE):
            sum_d = sum_v = 0.0
            for o in obstacles:
                r = centres[p] - centres[o]
                d = math.sqrt(float(r @ r))
                if d < l_d:
                    sum_d += l_d - d
                v = vel[(t,) + o]
                speed = math.sqrt(float(v @ v))
                if d < l_v and speed > 0:
                    cos = float(r @ v) / (d * speed) if d > 0 else 0.0
                    sum_v += speed / 2 * (1 + cos) * (l_v - d)
            kd[(t,) + p] = sum_d
            kv[(t,) + p] = sum_v
    return kd, kv


@pytest.mark.parametrize("seed", [0, 1])
def test_eq1_eq2_match_brute_force_on_random_fields(seed):
    occ, vel = _random_fields(seed)
    _, centres = _centres()
    l_d, l_v = 0.2, 0.4                                    # the paper's values: L^v reaches past the grid
    kd_ref, kv_ref = _brute_eq1_eq2(occ, vel, centres, l_d, l_v)
    kd = position_classification(occ, l_d, SIZE)
    kv = velocity_classification(occ, vel, l_v, SIZE)
    assert kd.shape == kv.shape == occ.shape
    np.testing.assert_allclose(kd, kd_ref, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(kv, kv_ref, rtol=1e-9, atol=1e-9)
    # The fields are not trivial: most voxels get something, and the direction term matters.
    assert (kd_ref > 0).mean() > 0.5 and (kv_ref > 0).mean() > 0.5
    assert kd_ref.max() > 0.5 and kv_ref.max() > 0.5
    # The comparison sees the direction of motion: reversed velocities give another field.
    assert np.abs(velocity_classification(occ, -vel, l_v, SIZE) - kv_ref).max() > 0.1


def test_eq1_eq2_brute_force_with_thresholds_off_the_lattice():
    # 0.17 / 0.05 and 0.33 / 0.05 are no lattice distance: no voxel sits on a threshold.
    occ, vel = _random_fields(7, steps=2, density=0.04)
    _, centres = _centres()
    kd_ref, kv_ref = _brute_eq1_eq2(occ, vel, centres, 0.17, 0.33)
    np.testing.assert_allclose(position_classification(occ, 0.17, SIZE), kd_ref, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(velocity_classification(occ, vel, 0.33, SIZE), kv_ref, rtol=1e-9, atol=1e-9)


def test_eq5_matches_brute_force_with_weights_planes_and_zones():
    from camplace.geometry.occupancy import Occupancy

    occ, vel = _random_fields(3, steps=4)
    grid, centres = _centres()
    rng = np.random.default_rng(11)
    static = (rng.random(SHAPE) < 0.05) & ~occ.any(axis=0)
    static[0, 0, 0] = True
    planes = (AccessPlane("front", (0.0, 0.15, 0.0), (0.0, 1.0, 0.0), 0.2),
              AccessPlane("slanted", (0.1, 0.3, 0.4), (1.0, -2.0, 0.5), 0.1))       # not a unit normal
    zones = (WorkerZone("bench", (-0.25, 0.2, 0.2), (-0.1, 0.3, 0.4), 0.2),
             WorkerZone("spot", (0.2, 0.4, 0.5), (0.2, 0.4, 0.5), 0.15))              # a point
    params = ImportanceParams(l_d=0.2, l_v=0.4, w_d=2.5, w_v=0.7,
                              extra=(ClassificationTerm("impact_energy", 0.3, (("l_max", 0.22),)),))
    cell = make_cell([box_body("c", (0.0, 0.3, 0.45), (0.05, 0.05, 0.05))], grid=grid, steps=4,
                     access_planes=planes, worker_zones=zones, importance=params)
    k = compute_importance(cell, Occupancy(occ, vel.astype(np.float32), static)).importance

    kd, kv = _brute_eq1_eq2(occ, vel, centres, 0.2, 0.4)
    energy = np.zeros(occ.shape)                       # impact_energy: Σ ||v_i||² (L − d)/L within L
    for t in range(occ.shape[0]):
        for o in map(tuple, np.argwhere(occ[t])):
            v = vel[(t,) + o]
            for p in np.ndindex(SHAPE):
                d = float(np.linalg.norm(centres[p] - centres[o]))
                if d < 0.22:
                    energy[(t,) + p] += float(v @ v) * (0.22 - d) / 0.22
    fw = np.zeros(SHAPE)
    for p in np.ndindex(SHAPE):
        c = centres[p]
        for plane in planes:
            n = np.asarray(plane.normal) / np.linalg.norm(plane.normal)
            d = abs(float((c - plane.point) @ n))
            fw[p] += max(0.0, (plane.l_max - d) / plane.l_max)
        for zone in zones:
            nearest = np.clip(c, zone.min, zone.max)
            d = float(np.linalg.norm(c - nearest))
            fw[p] += max(0.0, (zone.l_max - d) / zone.l_max)
    ref = fw * (2.5 * kd + 0.7 * kv + 0.3 * energy)
    ref[occ] = 0.0
    ref[:, static] = 0.0
    assert (fw == 0).any() and (fw > 1).any()          # some voxels out of reach, some under two terms
    assert k.dtype == np.float32
    np.testing.assert_allclose(k, ref, rtol=2e-6, atol=1e-9 * ref.max())
    assert (ref > 0).sum() > 0.3 * ref.size
