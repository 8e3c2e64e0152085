"""The UR3 sample cell (sample_scenes/ur3_cell): waypoints, importance, planner vs baseline.

Runs on ``cell_coarse.toml`` (0.10 m voxels, 20 steps, 54 candidates) so the whole file
takes seconds; ``cell.toml`` is only loaded, to check its size. The figures asserted here are
the ones docs/ur3_experiment.md ("Tests") and sample_scenes/ur3_cell/README.md print; the
exact plans are snapshots in tests/test_snapshots.py.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

from camplace.cell.cellfile import load_cell
from camplace.stages import candidate_positions

SCENE = Path(__file__).resolve().parents[1] / "sample_scenes" / "ur3_cell"
sys.path.insert(0, str(SCENE))
import baseline  # noqa: E402
import make_waypoints  # noqa: E402

try:
    make_waypoints.package_root()
except FileNotFoundError:
    pytest.skip("the UR3 cell needs example-robot-data (pip install '.[test]')", allow_module_level=True)

COARSE = SCENE / "cell_coarse.toml"


def test_tool_reaches_every_station():
    rows = make_waypoints.check_waypoints(COARSE)
    labels = [label for label, _, _ in rows]
    # The C-A-C-B cycle, each station approached, worked at, dwelt at and left, in file order.
    assert labels == [f"{s}_{p}" for s, p in [("C", "above"), ("C", "pick"), ("C", "pick_end"), ("C", "retreat"),
                                              ("A", "above"), ("A", "screw"), ("A", "screw_end"), ("A", "retreat"),
                                              ("C", "above_2"), ("C", "pick_2"), ("C", "pick_2_end"), ("C", "retreat_2"),
                                              ("B", "above"), ("B", "screw"), ("B", "screw_end"), ("B", "retreat")]]
    assert make_waypoints.POS_TOL == 1e-3 and make_waypoints.AXIS_TOL_DEG == 1.0     # the documented tolerances
    for label, pos_err, axis_err in rows:
        # The IK solution in the file is far inside them (measured: <= 0.5 µm, <= 1e-4°).
        assert 0.0 <= pos_err < 1e-5, (label, pos_err)
        assert 0.0 <= axis_err < 0.01, (label, axis_err)


def _arm_distance(cell, occupied):
    """Distance (m) of every voxel centre to the nearest occupied voxel centre, per step (T, nx, ny, nz)."""
    centres = cell.grid.flat_centers()
    out = np.empty(occupied.shape)
    for t, occ in enumerate(occupied):
        arm = centres[occ.reshape(-1)]
        d = np.sqrt(((centres[:, None, :] - arm[None, :, :]) ** 2).sum(-1)).min(axis=1)
        out[t] = d.reshape(occ.shape)
    return out


def test_importance_is_highest_next_to_the_arm(coarse):
    cell, prepared, imp = coarse
    k = imp.importance
    occupied = prepared.occupancy.occupied
    dist = _arm_distance(cell, occupied)
    steps = [t for t in range(cell.steps) if k[t].max() > 0]
    assert len(steps) == cell.steps                       # the arm matters at every step
    for t in steps:
        peak = np.unravel_index(np.argmax(k[t]), k[t].shape)
        assert dist[t][peak] <= 0.15 + 1e-9, (t, dist[t][peak])
    near = (dist > 0) & (dist <= 0.1 + 1e-9)
    far = dist >= 0.3 - 1e-9
    assert near.any() and far.any()
    assert k[near].mean() > 50 * k[far].mean()            # docs: about 200 times
    # Nothing is important beyond l_v = 0.4 m from the arm, and occupied voxels carry no importance.
    assert not k[dist >= cell.importance.l_v + 1e-9].any()
    assert not k[occupied].any()
    assert not k[:, prepared.occupancy.static_occupied].any()


def test_importance_centre_lies_over_the_table_inside_the_swept_volume(coarse):
    from camplace.selection.coverage import importance_centre

    cell, prepared, imp = coarse
    weights = prepared.support.gather(imp.importance).astype(np.float64)
    centre = importance_centre(cell.grid, prepared.support, weights)
    table = next(s for s in cell.static if s.name == "table")
    lo, hi = np.asarray(table.vertices).min(axis=0), np.asarray(table.vertices).max(axis=0)
    np.testing.assert_allclose([lo, hi], [(-0.6, -0.4, 0.0), (0.6, 0.4, 0.75)], atol=1e-9)
    assert np.all(centre[:2] > lo[:2]) and np.all(centre[:2] < hi[:2]), centre
    # Inside the robot's swept volume (sample_scenes/ur3_cell/README.md, "Voxel grid"), above the table top.
    swept_lo, swept_hi = np.array([-0.288, -0.290, 0.749]), np.array([0.391, 0.276, 1.250])
    assert np.all(centre > swept_lo) and np.all(centre < swept_hi), centre


def test_planner_coverage_rises_with_each_camera(planned):
    assert len(planned.cameras) == 3
    cumulative = [c.coverage for c in planned.cameras]
    assert all(c.gain > 0 for c in planned.cameras)
    assert cumulative[0] < cumulative[1] < cumulative[2] <= 1.0 + 1e-12
    # docs/ur3_experiment.md: "On the coarse cell it reaches 94.6 / 99.8 / 100 %."
    assert [round(100 * c, 1) for c in cumulative] == [94.6, 99.8, 100.0], cumulative
    assert [c.gain for c in planned.cameras] == pytest.approx(np.diff([0.0] + cumulative), abs=1e-12)
    assert planned.coverage == pytest.approx(cumulative[-1])
    cps = planned.coverage_per_step
    assert cps.shape == (20,)
    assert np.all((cps >= 0) & (cps <= 1.0 + 1e-12))
    assert cps.min() > 0.99                                   # three cameras watch every step


def test_first_camera_sits_in_the_front_bar_looking_down_at_the_arm(coarse, planned):
    cell, prepared, imp = coarse
    first = planned.cameras[0]
    volume = cell.mount_volumes[prepared.candidate_volume[first.candidate]]
    assert volume.name == "front"                             # the bar above the operator's edge
    np.testing.assert_allclose(first.pose.position, prepared.candidates[first.candidate])
    assert np.all(np.asarray(first.pose.position) >= volume.min) and np.all(np.asarray(first.pose.position) <= volume.max)
    forward = np.asarray(first.pose.forward)
    assert forward[2] < -0.5 and forward[1] > 0               # down and into the cell
    # It looks at the importance centre of gravity of the whole map.
    from camplace.selection.coverage import importance_centre
    centre = importance_centre(cell.grid, prepared.support, prepared.support.gather(imp.importance).astype(np.float64))
    aim = centre - np.asarray(first.pose.position)
    np.testing.assert_allclose(forward, aim / np.linalg.norm(aim), atol=1e-9)
    # The other two take the side columns, one each.
    assert sorted(cell.mount_volumes[prepared.candidate_volume[c.candidate]].name for c in planned.cameras[1:]) == ["left", "right"]


def test_planner_beats_the_baseline_mean(coarse, planned):
    _, prepared, imp = coarse
    results = baseline.evaluate_baseline(prepared, imp, counts=(1, 2, 3), samples=10)
    assert sorted(results) == [1, 2, 3]
    for n, (placements, cov) in results.items():
        assert len(placements) == 10 and np.all((cov >= 0) & (cov <= 1))
        assert planned.cameras[n - 1].coverage > cov.mean(), (n, planned.cameras[n - 1].coverage, cov.mean())
    # docs/ur3_experiment.md: "The baseline means on the coarse cell are 82.5 / 95.8 / 99.8 %."
    assert [round(100 * results[n][1].mean(), 1) for n in (1, 2, 3)] == [82.5, 95.8, 99.8]


def test_baseline_generator_is_seeded_and_follows_its_plan(coarse):
    cell = coarse[0]
    volumes = {v.name: v for v in cell.mount_volumes}
    for n in (1, 2, 3):
        ten = baseline.intuitive_placements(cell, n, 10)
        three = baseline.intuitive_placements(cell, n, 3)
        assert [p.poses for p in three] == [p.poses for p in ten[:3]]        # a prefix of a longer run
        for p in ten:
            assert len(p.poses) == n
            if n == 2:
                assert p.volumes == ("left", "right")
            if n == 3:
                assert p.volumes == ("left", "front", "right")
            for pose, name, target in zip(p.poses, p.volumes, p.targets):
                v = volumes[name]
                assert np.all(np.asarray(pose.position) >= v.min) and np.all(np.asarray(pose.position) <= v.max)
                assert np.all(np.asarray(target) >= baseline.AIM_BOX[0]) and np.all(np.asarray(target) <= baseline.AIM_BOX[1])
                aim = np.asarray(target) - np.asarray(pose.position)
                assert np.allclose(np.asarray(pose.forward), aim / np.linalg.norm(aim))
                assert abs(pose.right[2]) < 1e-9                                   # level: no roll
    assert baseline.intuitive_placements(cell, 2, 3, seed=1)[0].poses != baseline.intuitive_placements(cell, 2, 3)[0].poses


def test_full_cell_has_enough_steps_and_candidates():
    cell = load_cell(SCENE / "cell.toml")
    # sample_scenes/ur3_cell/README.md: 0.2 s steps over a 14 s cycle, a 30 x 28 x 18 grid of 5 cm voxels,
    # candidates 375 / 459 / 459 = 1293 at 0.05 m.
    assert cell.steps == 70 and cell.steps >= 50             # the paper's guidance: at least 50 steps
    assert cell.period == pytest.approx(14.0)
    assert cell.grid.shape == (30, 28, 18) and cell.grid.voxel_size == pytest.approx(0.05)
    candidates, owner = candidate_positions(cell)
    assert [v.name for v in cell.mount_volumes] == ["front", "left", "right"]
    assert np.bincount(owner).tolist() == [375, 459, 459]
    for i, v in enumerate(cell.mount_volumes):
        inside = (candidates[owner == i] >= np.asarray(v.min) - 1e-9) & (candidates[owner == i] <= np.asarray(v.max) + 1e-9)
        assert inside.all(), v.name
