"""Visibility (paper and embree), coverage (eqs. 6–7) and the greedy planner."""

import dataclasses

import numpy as np
import pytest

from camplace.camera import CameraModel, camera_model, look_at, in_frustum, pose_from_quaternion
from camplace.coverage import relative_coverage
from camplace.grid import Grid
from camplace.planner import evaluate, importance_for, plan, prepare
from camplace.paper_visibility import paper_visible_voxels
from camplace.workcell import MountVolume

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
    assert np.all(np.nan_to_num(result.coverage_per_step, nan=1.0) == pytest.approx(1.0))


def test_greedy_second_camera_gains_only_unseen_importance():
    cell = _two_box_cell()
    prepared = prepare(cell)
    result = plan(prepared, max_cameras=2, target_coverage=1.0)
    first, second = result.cameras
    weights = prepared.support.gather(importance_for(prepared).importance)
    seen = evaluate(prepared, [first.pose, second.pose])
    seen1 = evaluate(prepared, [first.pose]).seen
    seen2 = evaluate(prepared, [second.pose]).seen
    unseen_gain = weights[seen2 & ~seen1].sum() / weights.sum()
    assert second.gain == pytest.approx(unseen_gain)
    assert second.gain < weights[seen2].sum() / weights.sum() or not (seen1 & seen2).any()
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
    from camplace.obstacles import voxel_boundary_mesh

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
