"""A hazard body that never moves is counted once for all steps (core.geometry.occupancy); the result
must be what the per-step path gives: the same voxels at every step and zero velocity."""

import numpy as np

from conftest import box_body, make_cell

from camplace.geometry import occupancy as occ_mod
from camplace.geometry.grid import Grid
from camplace.geometry.occupancy import compute_occupancy, hazard_material_points


def test_still_body_counts_the_same_voxels_at_every_step(monkeypatch):
    steps = 5
    still = box_body("base", (0.42, 0.5, 0.13), (0.33, 0.27, 0.21), steps)
    moving = box_body("arm", (0.5, 0.5, 0.6), (0.4, 0.1, 0.1), steps, [[0.03 * t, 0.0, 0.02 * t] for t in range(steps)])
    grid = Grid.from_bounds((0, 0, 0), (1, 1, 1), 0.05)
    cell = make_cell([still, moving], grid=grid, steps=steps)
    calls = []
    real = occ_mod._accumulate_still
    monkeypatch.setattr(occ_mod, "_accumulate_still", lambda *a: (calls.append(1), real(*a)))
    got = compute_occupancy(cell)
    assert calls == [1]                       # the base took the shortcut, the arm did not
    spacing = grid.voxel_size / 2.0
    for body, moves in ((still, False), (moving, True)):
        points = hazard_material_points(body, spacing)            # (T, m, 3), the general path
        for t in range(steps):
            idx, inside = grid.index_of(points[t])
            idx = idx[inside]
            assert got.occupied[t][idx[:, 0], idx[:, 1], idx[:, 2]].all()
    base_points = hazard_material_points(still, spacing)[0]
    idx, inside = grid.index_of(base_points)
    idx = idx[inside]
    base_mask = np.zeros(grid.shape, bool)
    base_mask[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    arm_points = hazard_material_points(moving, spacing)
    for t in range(steps):
        aidx, ain = grid.index_of(arm_points[t])
        arm_mask = np.zeros(grid.shape, bool)
        arm_mask[tuple(aidx[ain].T)] = True
        assert np.array_equal(got.occupied[t], base_mask | arm_mask)
        # Voxels only the base fills have zero velocity.
        only_base = base_mask & ~arm_mask
        assert np.all(got.velocity[t][only_base] == 0.0)
        assert np.any(got.velocity[t][arm_mask & ~base_mask] != 0.0)
