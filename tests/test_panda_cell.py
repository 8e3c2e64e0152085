"""The Panda sample cell (sample_scenes/panda_cell): waypoints, solids, tool, mount volumes, plan.

Plans ``cell_coarse.toml`` (0.10 m voxels, 20 steps, 84 candidates); takes a few seconds.
"""

import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from camplace.cell.cellfile import load_cell
from camplace.stages import candidate_positions

SCENE = Path(__file__).resolve().parents[1] / "sample_scenes" / "panda_cell"
sys.path.insert(0, str(SCENE))
import panda_waypoints  # noqa: E402

COARSE = SCENE / "cell_coarse.toml"
if not panda_waypoints.urdf_path().is_file():
    pytest.skip("the Panda cell needs example-robot-data (pip install '.[test]')", allow_module_level=True)


def test_waypoints_reach_the_beads():
    rows = panda_waypoints.check_waypoints(COARSE)
    assert [r[0] for r in rows] == [c[0] for c in panda_waypoints.CYCLE]
    for label, err, axis_err in rows:
        assert err < panda_waypoints.POS_TOL, (label, err)
        assert axis_err < panda_waypoints.AXIS_TOL_DEG, (label, axis_err)


def test_links_are_closed_stl_solids_and_hold_no_importance(coarse):
    cell, prepared, imp = coarse
    links = [b for b in cell.hazards if b.name.startswith("panda_link")]
    assert len(links) == 8
    for body in links:                       # STL: three vertices per triangle, closed once merged
        assert body.vertices.shape[1] == 3 * len(body.faces)
        assert trimesh.Trimesh(body.vertices[0], body.faces, process=True).is_watertight
    k = imp.importance
    occ = prepared.occupancy.occupied
    assert not k[occ].any()
    centres = cell.grid.flat_centers()
    inside = np.zeros(occ.shape, bool).reshape(cell.steps, -1)
    for body in links:
        for t in range(cell.steps):
            inside[t] |= trimesh.Trimesh(body.vertices[t], body.faces, process=True).contains(centres)
    inside = inside.reshape(occ.shape)
    assert inside.any() and not (inside & ~occ).any()


def test_nozzle_is_a_hazard(coarse):
    cell, prepared, _ = coarse
    nozzle = [b for b in cell.hazards if b.name == "nozzle"]
    assert len(nozzle) == 1
    body = nozzle[0]
    # It rides on the hand: at the step nearest F1_start (t = 2.1 s) its lowest point is within a
    # few cm of the bead's start (smooth motion, so 0.1 s away it has barely moved).
    tip = panda_waypoints.tip_target("F1_start")
    t = int(np.argmin(np.abs(cell.times - 2.1)))
    lowest = body.vertices[t][np.argmin(body.vertices[t][:, 2])]
    assert np.linalg.norm(lowest - tip) < 0.03, (lowest, tip)
    idx, ok = cell.grid.index_of(body.vertices[t])
    assert ok.any() and prepared.occupancy.occupied[t][tuple(idx[ok].T)].all()


def test_candidates_in_both_mount_volumes(coarse, planned):
    cell, prepared, _ = coarse
    assert [v.name for v in cell.mount_volumes] == ["ceiling", "wall"]
    candidates, owner = candidate_positions(cell)
    assert len(candidates) == 84 and np.bincount(owner).tolist() == [42, 42]
    assert {int(prepared.candidate_volume[c.candidate]) for c in planned.cameras} <= {0, 1}


def test_plan_rises_to_the_target(coarse, planned):
    cumulative = [c.coverage for c in planned.cameras]
    assert 1 <= len(cumulative) <= 3
    assert all(c.gain > 0 for c in planned.cameras)
    assert all(a < b for a, b in zip(cumulative, cumulative[1:]))
    assert cumulative[-1] <= 1.0 + 1e-12
    # Measured on the coarse cell: 0.954, 0.9995, 1.000. One ceiling/wall camera leaves ~5 %
    # unseen; three reach the target within 0.5 % (margin for the planner's tie-breaking).
    assert 0.85 < cumulative[0] < 0.995
    assert planned.coverage >= 0.995
    cps = planned.coverage_per_step
    assert np.all((cps >= 0) & (cps <= 1.0 + 1e-12))
    # the coverage is the per-step coverage weighted by each step's importance
    per_step = coarse[2].importance.reshape(len(cps), -1).sum(axis=1, dtype=np.float64)
    assert np.dot(cps, per_step) / per_step.sum() == pytest.approx(planned.coverage, abs=1e-9)


def test_full_cell_size():
    cell = load_cell(SCENE / "cell.toml")
    assert cell.steps == 50 and cell.grid.voxel_size == pytest.approx(0.05)
    candidates, owner = candidate_positions(cell)
    assert np.bincount(owner).tolist() == [286, 156]
