"""Visibility (paper and embree), coverage (eqs. 6–7) and the greedy planner."""

import dataclasses

import numpy as np
import pytest

from camplace.cell.camera import CameraModel, camera_model, look_at, in_frustum, pose_from_quaternion
from camplace.selection.coverage import relative_coverage
from camplace.geometry.grid import Grid
from camplace.stages import evaluate, importance_for, plan, prepare
from camplace.visibility.paper import paper_visible_voxels
from camplace.cell.workcell import MountVolume

from conftest import box_body, box_mesh, make_cell

WIDE = CameraModel("wide", 120.0, 120.0, 200, 200, 0.0, 10.0)


def test_paper_shadow_behind_obstacle_voxel():
    grid = Grid.from_bounds((0, 0, 0), (1.0, 0.1, 1.0), 0.1)      # one slice, 10 x 1 x 10
    blocked = np.zeros(grid.shape, bool)
    blocked[5, 0, 5] = True
    pose = look_at((0.55, 0.05, 1.55), (0.55, 0.05, 0.0))          # straight down over the obstacle
    vis = paper_visible_voxels(grid, blocked, WIDE, pose)
    assert not vis[5, 0, 5]                                        # obstacle voxels are not visible
    assert not vis[5, 0, :5].any()                                 # the column behind it is shadowed
    assert vis[5, 0, 6:].all()                                     # in front of it: visible
    assert vis[0, 0, 0] and vis[9, 0, 0]                           # rays past the edge reach the floor


def test_paper_near_and_far_limits():
    grid = Grid.from_bounds((0, 0, 0), (0.1, 0.1, 1.0), 0.1)
    blocked = np.zeros(grid.shape, bool)
    pose = look_at((0.05, 0.05, 1.05), (0.05, 0.05, 0.0))
    model = CameraModel("m", 10.0, 10.0, 8, 8, 0.3, 0.62)
    vis = paper_visible_voxels(grid, blocked, model, pose)[0, 0]
    # Depth of voxel k spans [1.05 - 0.1(k+1), 1.05 - 0.1k]: visible iff that overlaps [0.3, 0.62].
    lo = 1.05 - 0.1 * (np.arange(10) + 1)
    hi = 1.05 - 0.1 * np.arange(10)
    expected = (hi >= 0.3) & (lo <= 0.62)
    np.testing.assert_array_equal(vis, expected)


def test_paper_frustum_edges():
    grid = Grid.from_bounds((-1, -1, 0), (1, 1, 0.1), 0.1)
    blocked = np.zeros(grid.shape, bool)
    model = CameraModel("m", 53.13010235415598, 53.13010235415598, 64, 64, 0.0, 10.0)   # tan(half) = 0.5
    pose = look_at((0.0, 0.0, 1.05), (0.0, 0.0, 0.0))
    vis = paper_visible_voxels(grid, blocked, model, pose)[:, :, 0]
    # Footprint on the slab at depth 0.95..1.05: |x| <= 0.5 * depth → up to 0.525 m from the axis.
    centres = grid.centers()[:, :, 0, :2]
    assert vis[np.all(np.abs(centres) < 0.4, axis=-1)].all()
    assert not vis[np.any(np.abs(centres) > 0.6, axis=-1)].any()


def _two_box_cell(**kw):
    grid = Grid.from_bounds((-0.5, -0.5, 0.0), (0.5, 0.5, 0.8), 0.05)
    steps = 6
    motion = [(0.25 * np.sin(2 * np.pi * t / steps), 0.0, 0.0) for t in range(steps)]
    hazard = box_body("slider", (0.0, 0.0, 0.3), (0.12, 0.12, 0.12), steps, motion)
    kw.setdefault("mount_volumes", (MountVolume("top", (-0.3, -0.9, 1.0), (0.3, -0.7, 1.2), 0.1),
                                    MountVolume("side", (0.8, -0.2, 0.5), (0.9, 0.2, 0.9), 0.1)))
    kw.setdefault("static", (box_mesh("table", (-0.5, -0.5, 0.0), (0.5, 0.5, 0.1)),))
    return make_cell([hazard], grid=grid, steps=steps, period=3.0, **kw)


def test_fast_and_paper_agree_on_coverage():
    cell = _two_box_cell()
    fast = prepare(cell)
    result = plan(fast, max_cameras=2)
    paper_cell = dataclasses.replace(cell, planner=dataclasses.replace(cell.planner, visibility="paper"))
    paper = prepare(paper_cell, occupancy=fast.occupancy)
    poses = [c.pose for c in result.cameras]
    a = evaluate(fast, poses).coverage
    b = evaluate(paper, poses).coverage
    assert abs(a - b) < 0.03, (a, b)
    # Voxel-wise, the methods agree on most of the important pairs.
    sa, sb = evaluate(fast, poses).seen, evaluate(paper, poses).seen
    assert np.mean(sa == sb) > 0.9


def test_camera_that_sees_everything_has_full_coverage():
    cell = _two_box_cell(static=(), camera=WIDE)
    prepared = prepare(cell)
    # High above, looking down with a 120° view: every support voxel is in view and unshadowed
    # except those under the box — so put the box's shadow out of reach with a second camera below.
    top = look_at((0.0, 0.0, 3.0), (0.0, 0.0, 0.0))
    under = pose_from_quaternion((0.0, 0.0, -2.0), (1.0, 0.0, 0.0, 0.0))   # identity: looks down −Z … away
    assert evaluate(prepared, [under]).coverage == 0.0
    below = look_at((0.0, 0.0, -3.0), (0.0, 0.0, 0.0))
    sides = [look_at((3.0, 0.0, 0.3), (0, 0, 0.3)), look_at((-3.0, 0.0, 0.3), (0, 0, 0.3)),
             look_at((0.0, 3.0, 0.3), (0, 0, 0.3)), look_at((0.0, -3.0, 0.3), (0, 0, 0.3))]
    result = evaluate(prepared, [top, below] + sides)
    assert result.coverage == pytest.approx(1.0)
    assert result.seen.all()
    assert not np.isnan(result.coverage_per_step).any()         # the box matters at every step
    np.testing.assert_allclose(result.coverage_per_step, 1.0, rtol=1e-12)


def test_greedy_second_camera_gains_only_unseen_importance():
    cell = _two_box_cell()
    prepared = prepare(cell)
    result = plan(prepared, max_cameras=2, target_coverage=1.0)
    first, second = result.cameras
    weights = prepared.support.gather(importance_for(prepared).importance).astype(np.float64)   # as plan() sums
    seen = evaluate(prepared, [first.pose, second.pose])
    seen1 = evaluate(prepared, [first.pose]).seen
    seen2 = evaluate(prepared, [second.pose]).seen
    unseen_gain = weights[seen2 & ~seen1].sum() / weights.sum()
    assert second.gain == pytest.approx(unseen_gain, rel=1e-12)
    # Meaningful only if the two views overlap on important pairs: then the second camera's own
    # coverage exceeds its gain by exactly the importance the first already saw.
    overlap = weights[seen1 & seen2].sum() / weights.sum()
    assert overlap > 0.01, overlap
    own = weights[seen2].sum() / weights.sum()
    assert own - second.gain == pytest.approx(overlap, rel=1e-9)
    assert first.gain == pytest.approx(weights[seen1].sum() / weights.sum(), rel=1e-12)
    assert second.coverage == pytest.approx(first.coverage + second.gain)
    assert seen.coverage == pytest.approx(second.coverage)


def test_stops_at_target_and_at_limit():
    cell = _two_box_cell()
    prepared = prepare(cell)
    limited = plan(prepared, max_cameras=1, target_coverage=1.0)
    assert len(limited.cameras) == 1 and limited.stop_reason == "max_cameras"
    low = plan(prepared, max_cameras=5, target_coverage=limited.coverage * 0.5)
    assert len(low.cameras) == 1 and low.stop_reason == "target"
    assert low.coverage >= limited.coverage * 0.5


def test_coverage_never_decreases_and_never_exceeds_one():
    cell = _two_box_cell()
    prepared = prepare(cell)
    result = plan(prepared, max_cameras=4, target_coverage=1.0)
    cov = [c.coverage for c in result.cameras]
    assert all(b >= a for a, b in zip(cov, cov[1:]))
    assert all(0.0 <= c <= 1.0 for c in cov)
    assert all(c.gain >= 0 for c in result.cameras)
    # Adding any camera to a set never lowers its coverage.
    poses = [c.pose for c in result.cameras]
    extra = look_at((0.0, 0.9, 1.0), (0.0, 0.0, 0.3))
    assert evaluate(prepared, poses + [extra]).coverage >= evaluate(prepared, poses).coverage


def test_frustum_matches_fov():
    model = camera_model("d435-depth")
    pose = look_at((0, 0, 0), (0, 1, 0))
    half_h = np.radians(87 / 2)
    inside = [np.sin(half_h - 0.01), np.cos(half_h - 0.01), 0]
    outside = [np.sin(half_h + 0.01), np.cos(half_h + 0.01), 0]
    assert in_frustum(model, pose, np.array([inside, outside])).tolist() == [True, False]


def test_quaternion_matches_blender_camera_convention():
    pose = look_at((1.0, 2.0, 3.0), (1.0, 2.0, 0.0))            # straight down
    back = pose_from_quaternion(pose.position, pose.quaternion_wxyz())
    np.testing.assert_allclose(back.forward, pose.forward, atol=1e-12)
    np.testing.assert_allclose(back.up, pose.up, atol=1e-12)
    rot = pose.rotation_matrix()
    np.testing.assert_allclose(rot @ [0, 0, -1], [0, 0, -1], atol=1e-12)   # local −Z is the view
    assert np.linalg.det(rot) == pytest.approx(1.0)


def test_relative_coverage_is_eq7():
    w = np.array([1.0, 2.0, 3.0, 4.0])
    assert relative_coverage(w, np.array([True, False, True, False])) == pytest.approx(0.4)


def test_voxel_boundary_mesh_counts_exposed_faces():
    from camplace.visibility.obstacles import voxel_boundary_mesh

    grid = Grid.from_bounds((0, 0, 0), (0.4, 0.4, 0.4), 0.1)
    mask = np.zeros(grid.shape, bool)
    mask[1, 1, 1] = True
    v, f = voxel_boundary_mesh(mask, grid)
    assert len(f) == 12                                           # 6 faces, 2 triangles each
    np.testing.assert_allclose(v.min(axis=0), [0.1, 0.1, 0.1])
    np.testing.assert_allclose(v.max(axis=0), [0.2, 0.2, 0.2])
    mask[2, 1, 1] = True                                          # the shared face is not exposed
    assert len(voxel_boundary_mesh(mask, grid)[1]) == 20


def test_voxel_method_tracks_paper_closer_than_centre_lines():
    cell = _two_box_cell()
    fast = prepare(cell)
    poses = [c.pose for c in plan(fast, max_cameras=2).cameras]
    by_method = {}
    for method in ("voxel", "paper"):
        c = dataclasses.replace(cell, planner=dataclasses.replace(cell.planner, visibility=method))
        by_method[method] = evaluate(prepare(c, occupancy=fast.occupancy), poses)
    by_method["embree"] = evaluate(fast, poses)
    paper = by_method["paper"].coverage
    assert abs(by_method["voxel"].coverage - paper) <= abs(by_method["embree"].coverage - paper) + 1e-9
    assert abs(by_method["voxel"].coverage - paper) < 0.01
    # The voxel method blocks sight only with obstacle voxels, as the paper does.
    assert np.mean(by_method["voxel"].seen == by_method["paper"].seen) > 0.97


def test_cube_frustum_includes_voxels_reaching_into_the_view():
    model = camera_model("custom", hfov_deg=90.0, vfov_deg=90.0, width=8, height=8, near=0.0, far=10.0)
    pose = look_at((0, 0, 0), (0, 1, 0))
    # A point 0.02 m outside the right frustum plane (x = y) at depth 1: its 0.05 m cube reaches in.
    p = np.array([[1.02, 1.0, 0.0]])
    assert not in_frustum(model, pose, p)[0]
    assert in_frustum(model, pose, p, half_size=0.05)[0]
    assert not in_frustum(model, pose, np.array([[1.2, 1.0, 0.0]]), half_size=0.05)[0]


# --- Invariants on random camera sets (arm2 cell) ----------------------------------------------------------------

def _random_poses(rng, n, lo=(-1.5, -1.5, 0.3), hi=(1.5, 1.5, 2.0)):
    """Cameras outside the arm2 grid's footprint or above it, each aimed at a random point of the cell."""
    poses = []
    while len(poses) < n:
        p = rng.uniform(lo, hi)
        if np.all(np.abs(p[:2]) < 0.9) and p[2] < 1.1:
            continue                                              # inside the grid: no camera there
        target = rng.uniform((-0.5, -0.5, 0.2), (0.5, 0.5, 0.9))
        poses.append(look_at(p, target))
    return poses


def test_coverage_of_random_sets_is_monotone_and_at_most_one(data_dir):
    from camplace.cell.cellfile import load_cell
    from camplace.pipeline import evaluate_cell, prepare_cell

    cell = load_cell(data_dir / "arm2_cell.toml", {"threads": 1})
    prepared = prepare_cell(cell, trace_candidates=False)
    imp = importance_for(prepared)
    weights = prepared.support.gather(imp.importance).astype(np.float64)
    rng = np.random.default_rng(2023)
    nonzero = 0
    for trial in range(6):
        poses = _random_poses(rng, 5)
        result = evaluate(prepared, poses, imp)
        cumulative = [c.coverage for c in result.cameras]
        assert all(0.0 <= c <= 1.0 + 1e-12 for c in cumulative)
        assert all(b >= a - 1e-15 for a, b in zip(cumulative, cumulative[1:])), cumulative
        assert all(c.gain >= 0.0 for c in result.cameras)
        assert sum(c.gain for c in result.cameras) == pytest.approx(result.coverage, abs=1e-12)
        assert result.coverage == pytest.approx(cumulative[-1], abs=1e-12)
        per_step = result.coverage_per_step
        assert np.all((per_step >= 0) & (per_step <= 1 + 1e-12))
        # Adding a camera never loses a seen pair, and coverage is the weight of the seen pairs (eq. 7).
        seen = prepared.seen(poses)
        for k in range(1, len(poses)):
            assert np.all(seen[:k + 1].any(axis=0) >= seen[:k].any(axis=0))
        assert result.coverage == pytest.approx(weights[seen.any(axis=0)].sum() / weights.sum(), rel=1e-12)
        # The set's coverage does not depend on the order of its cameras.
        assert evaluate(prepared, poses[::-1], imp).coverage == pytest.approx(result.coverage, rel=1e-12)
        nonzero += result.coverage > 0.05
    assert nonzero >= 3                                            # the random sets do see the arm
    # The pipeline entry point gives the same numbers as the planner's evaluate.
    run = evaluate_cell(cell, poses)
    assert run.plan.coverage == pytest.approx(result.coverage, rel=1e-12)
    assert [c.gain for c in run.plan.cameras] == pytest.approx([c.gain for c in result.cameras], rel=1e-12, abs=1e-15)


# --- Visibility methods against brute-force references -------------------------------------------------------

TINY = CameraModel("tiny", 70.0, 55.0, 40, 30, 0.2, 3.0)


def _segment_hits(origin, ends, tris, tol=1e-4):
    """Bool (n,): does the segment origin → end (shortened by ``tol`` m at the end, as the tracer does)
    cross any triangle (m, 3, 3)? Möller–Trumbore over every (segment, triangle)."""
    d = ends - origin
    length = np.linalg.norm(d, axis=1)
    d = d / length[:, None]
    e1, e2 = tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    h = np.cross(d[:, None, :], e2[None])                       # (n, m, 3)
    a = np.einsum("mk,nmk->nm", e1, h)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = 1.0 / a
        s = origin - tris[:, 0]                                  # (m, 3)
        u = f * np.einsum("mk,nmk->nm", s, h)
        q = np.cross(s, e1)                                      # (m, 3)
        v = f * np.einsum("nk,mk->nm", d, q)
        t = f * np.einsum("mk,mk->m", e2, q)[None]
    hit = (np.abs(a) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < (length - tol)[:, None])
    return hit.any(axis=1)


def _brute_frustum(model, pose, points):
    rel = points - np.asarray(pose.position)
    depth = rel @ np.asarray(pose.forward)
    x, y = rel @ np.asarray(pose.right), rel @ np.asarray(pose.up)
    half_h, half_v = np.radians(model.hfov_deg / 2), np.radians(model.vfov_deg / 2)
    return ((depth >= model.near) & (depth <= model.far)
            & (np.abs(np.arctan2(x, depth)) <= half_h) & (np.abs(np.arctan2(y, depth)) <= half_v))


def test_embree_matches_brute_force_sight_lines_and_frustum():
    cell = _two_box_cell(camera=TINY)
    prepared = prepare(cell, trace_candidates=False)
    # Positions off the voxel lattice: no sight line grazes a box edge exactly (e.g. (0.9, -0.8, 1.1)
    # puts voxel centres right behind the slider's top edge, where either answer is right).
    poses = [look_at((0.913, -0.787, 1.093), (0.0, 0.0, 0.3)), look_at((-0.353, -0.947, 0.451), (0.1, 0.1, 0.25)),
             look_at((0.051, 0.023, 1.61), (0.0, 0.0, 0.0))]
    seen = prepared.seen(poses)
    support, grid = prepared.support, cell.grid
    static = [m.vertices[m.faces] for m in cell.static]
    shadowed = 0
    for k, pose in enumerate(poses):
        for t in range(cell.steps):
            sl = support.step_slice(t)
            centres = grid.flat_centers()[support.voxels[sl]]
            hazard = [h.vertices[t][h.faces] for h in cell.hazards]
            tris = np.concatenate(static + hazard)
            inside = _brute_frustum(TINY, pose, centres)
            blocked = _segment_hits(np.asarray(pose.position), centres, tris)
            expected = inside & ~blocked
            shadowed += int((inside & blocked).sum())
            np.testing.assert_array_equal(seen[k, sl], expected, err_msg=f"camera {k}, step {t}")
    assert seen.any(axis=1).all() and shadowed > 50                # the cameras see, and shadows occur


def _brute_paper(grid, blocked, model, pose, step=2e-4):
    """Walk every pixel ray in steps of ``step`` of depth: voxels it is in at a depth in [near, far]
    before it first enters an obstacle voxel (the camera's own voxel excepted)."""
    from camplace.cell.camera import pixel_ray_directions

    dirs = pixel_ray_directions(model, pose)                    # unit depth per unit s
    origin = np.asarray(pose.position)
    shape = np.array(grid.shape)
    lo = np.asarray(grid.origin, float)
    own = tuple(np.floor((origin - lo) / grid.voxel_size).astype(int))
    s = np.arange(0.0, model.far + step, step)
    vis = np.zeros(grid.shape, bool)
    for d in dirs:
        idx = np.floor((origin + s[:, None] * d - lo) / grid.voxel_size).astype(int)
        ok = np.all((idx >= 0) & (idx < shape), axis=1)
        hit = np.zeros(len(s), bool)
        hit[ok] = blocked[tuple(idx[ok].T)]
        hit[ok] &= ~np.all(idx[ok] == own, axis=1)
        stop = np.argmax(hit) if hit.any() else len(s)
        take = ok[:stop] & (s[:stop] >= model.near) & (s[:stop] <= model.far)
        vis[tuple(idx[:stop][take].T)] = True
    return vis


def test_paper_traversal_matches_brute_force_ray_walk():
    grid = Grid.from_bounds((0.0, 0.0, 0.0), (0.8, 0.6, 0.5), 0.1)
    blocked = np.random.default_rng(5).random(grid.shape) < 0.12
    model = CameraModel("m", 70.0, 55.0, 24, 18, 0.3, 1.4)
    for pose in (look_at((0.93, -0.41, 0.87), (0.4, 0.3, 0.2)), look_at((-0.31, 0.27, 0.61), (0.5, 0.3, 0.1)),
                 look_at((0.37, 0.28, 0.24), (0.75, 0.05, 0.45))):              # the last from inside the grid
        vis = paper_visible_voxels(grid, blocked, model, pose)
        ref = _brute_paper(grid, blocked, model, pose)
        assert not (vis & blocked).any()
        # A walk in 0.2 mm steps could step over a corner the exact traversal clips; on these poses it does not.
        np.testing.assert_array_equal(vis, ref)
        assert ref.sum() > 20 and (~ref & ~blocked).sum() > 20    # something seen, something shadowed or out of view
