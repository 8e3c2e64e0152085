"""The shared-sight-line orientation scorer against the per-step reference, on the arm2 cell.

:func:`camplace.visibility.sight_lines.score_orientations_shared` (one pass over the steps per position,
then a frustum test per orientation) must give the scores of
:func:`camplace.visibility.sight_lines.score_orientations` (one frustum test and one pass per orientation)
for every orientation, for the centre test (``embree``) and the cube test (``voxel``), with
devalued (partly zero) weights, and with poses that are None.
"""

from pathlib import Path

import numpy as np
import pytest

from camplace.cell.camera import look_at, look_at_all
from camplace.cell.cellfile import load_cell
from camplace.selection.coverage import importance_centre
from camplace.selection.orientations import OrientationSpec, cluster_centres, orientation_sets
from camplace.pipeline import plan_cell
from camplace.visibility.sight_lines import frustum_planes, score_orientations, score_orientations_shared

CELL = Path(__file__).parent / "data" / "arm2_cell.toml"


@pytest.fixture(scope="module", params=["embree", "voxel"])
def run(request):
    cell = load_cell(CELL, {"threads": 2, "max_cameras": 1, "visibility": request.param})
    return plan_cell(cell)


def _weights(run, devalue: bool):
    w = run.prepared.support.gather(run.importance.importance).astype(np.float64)
    if devalue:
        # Zero what the plan's camera sees, and a random third of the rest.
        cam = run.plan.cameras[0]
        w[run.prepared.seen([cam.pose], rows=[cam.candidate])[0]] = 0.0
        w[np.random.default_rng(5).random(len(w)) < 0.33] = 0.0
    return w


@pytest.mark.parametrize("devalue", [False, True])
def test_shared_scores_equal_reference(run, devalue):
    prepared, cell = run.prepared, run.cell
    w = _weights(run, devalue)
    centre = importance_centre(cell.grid, prepared.support, w)
    sets, _ = orientation_sets(prepared.candidates, centre, cell.camera, OrientationSpec(),
                               cluster_centres(cell.grid, prepared.support, w))
    sets = [list(s) for s in sets]
    sets[3][0] = None                                  # an undefined pose scores 0
    half = prepared.method.half_size(cell)
    reference = score_orientations(cell, prepared.support, prepared.table, sets, w, half)
    shared = score_orientations_shared(cell, prepared.support, prepared.table, sets, w, half, threads=2, block=7)
    assert reference.shape == shared.shape == (len(sets), len(prepared.candidates))
    assert reference.max() > 0
    # Only the float32 summation order differs; every frustum decision is the same.
    np.testing.assert_allclose(shared, reference, rtol=1e-5, atol=1e-9 * reference.max())
    assert shared[3, 0] == 0.0
    # Through the method interface, many sets take the shared path.
    np.testing.assert_allclose(prepared.score(sets, w), reference, rtol=1e-5, atol=1e-9 * reference.max())


def test_shared_scores_refuse_poses_off_their_position(run):
    prepared, cell = run.prepared, run.cell
    w = _weights(run, False)
    centre = importance_centre(cell.grid, prepared.support, w)
    moved = [look_at(p + np.array([0.0, 0.0, 0.01]), centre) for p in prepared.candidates]
    with pytest.raises(ValueError, match="table position"):
        score_orientations_shared(cell, prepared.support, prepared.table, [moved, moved], w)


def test_frustum_planes_match_frustum_test():
    """A point is inside all six planes exactly when camera.frustum_test says it is in view."""
    from camplace.cell.camera import CameraModel, frustum_test

    model = CameraModel("test", 87.0, 58.0, 848, 480, 0.2, 3.0)
    rng = np.random.default_rng(1)
    pose = look_at([0.3, -0.2, 1.5], [1.0, 0.5, 0.2])
    pts = rng.uniform(-4, 4, size=(20000, 3))
    for half in (0.0, 0.05):
        planes = frustum_planes(model, np.array(pose.forward), np.array(pose.up), half)
        d = np.c_[pts - np.array(pose.position), np.ones(len(pts))]
        inside = (d @ planes.T).max(axis=1) <= 0
        expected = frustum_test(model, pose.position, pose.forward, pose.up, pts, half)[0]
        assert 100 < inside.sum() < len(pts) - 100
        # Points within rounding distance of a plane may differ; none lie there in practice.
        assert np.array_equal(inside, expected)


def test_look_at_all_equals_look_at():
    rng = np.random.default_rng(2)
    positions = rng.uniform(-2, 2, size=(300, 3))
    positions[7] = [0.5, 0.5, 3.0]                      # straight above: the +Y up reference
    target = np.array([0.5, 0.5, 0.5])
    positions[11] = target                              # on the target: None
    poses = look_at_all(positions, target)
    assert poses[11] is None
    for i, p in enumerate(poses):
        if i != 11:
            assert p == look_at(positions[i], target)
