"""The UR3 sample cell (sample_scenes/ur3_cell): waypoints, importance, planner vs baseline.

Runs on ``cell_coarse.toml`` (0.10 m voxels, 20 steps, 54 candidates) so the whole file
takes seconds; ``cell.toml`` is only loaded, to check its size.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

from camplace.cellfile import load_cell
from camplace.planner import candidate_positions, importance_for, plan, prepare

SCENE = Path(__file__).resolve().parents[1] / "sample_scenes" / "ur3_cell"
sys.path.insert(0, str(SCENE))
import baseline  # noqa: E402
import make_waypoints  # noqa: E402

try:
    make_waypoints.package_root()
except FileNotFoundError:
    pytest.skip("the UR3 cell needs example-robot-data (pip install '.[test]')", allow_module_level=True)

COARSE = SCENE / "cell_coarse.toml"


@pytest.fixture(scope="module")
def coarse():
    cell = load_cell(COARSE, {"threads": 2})
    prepared = prepare(cell)
    imp = importance_for(prepared)
    return cell, prepared, imp


@pytest.fixture(scope="module")
def planned(coarse):
    _, prepared, imp = coarse
    return plan(prepared, imp, max_cameras=3, target_coverage=1.0)


def test_tool_reaches_every_station():
    rows = make_waypoints.check_waypoints(COARSE)
    labels = [label for label, _, _ in rows]
    for working in ("C_pick", "A_screw", "C_pick_2", "B_screw"):
        assert working in labels
    for label, pos_err, axis_err in rows:
        assert pos_err < make_waypoints.POS_TOL, (label, pos_err)        # tool tip within 1 mm
        assert axis_err < make_waypoints.AXIS_TOL_DEG, (label, axis_err)  # tool vertical within 1°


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
    assert k[near].mean() > 2 * k[far].mean()
    # Nothing is important beyond l_v = 0.4 m from the arm, and occupied voxels carry no importance.
    assert not k[dist >= cell.importance.l_v + 1e-9].any()
    assert not k[occupied].any()


def test_planner_coverage_rises_with_each_camera(planned):
    assert len(planned.cameras) == 3
    cumulative = [c.coverage for c in planned.cameras]
    assert all(c.gain > 0 for c in planned.cameras)
    assert cumulative[0] < cumulative[1] < cumulative[2] <= 1.0 + 1e-12
    assert planned.coverage == pytest.approx(cumulative[-1])
    cps = planned.coverage_per_step
    assert np.all((cps >= 0) & (cps <= 1.0 + 1e-12))


def test_planner_beats_the_baseline_mean(coarse, planned):
    _, prepared, imp = coarse
    results = baseline.evaluate_baseline(prepared, imp, counts=(1, 2, 3), samples=10)
    for n, (placements, cov) in results.items():
        assert len(placements) == 10 and np.all((cov >= 0) & (cov <= 1))
        assert planned.cameras[n - 1].coverage > cov.mean(), (n, planned.cameras[n - 1].coverage, cov.mean())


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
    assert cell.steps >= 50
    candidates, owner = candidate_positions(cell)
    assert len(candidates) >= 1000
    assert set(owner.tolist()) == {0, 1, 2}
