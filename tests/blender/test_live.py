"""Live coverage (issue 13): a planned camera moved by hand gets its coverage, and the covered
voxels, from the prepared state kept in memory — the same numbers as the core's evaluation of the
same poses, no update while a run is in flight or with the toggle off, the user's objects never
written, and a clear message when the cell changed since the plan.

The handler → timer path runs here by hand: the bpy module has no event loop, so the tests call
``live.update(scene)`` (what the timer calls) after ``view_layer.update()`` (which fires the
depsgraph handler).  The real GUI (G / R keys) is driven by scripts/live_gui.sh.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import bpy
from mathutils import Euler

from .helpers import Installed

REPO = Path(__file__).resolve().parents[2]
CELL = REPO / "tests" / "data" / "arm2_cell.toml"
A = Installed("camplace_addon")
C = Installed("core")


pytestmark = pytest.mark.usefixtures("addon")


@pytest.fixture
def planned():
    A.compute.clear_cache()
    A.live.forget()
    assert bpy.ops.camplace.import_cell(filepath=str(CELL)) == {"FINISHED"}
    scene = bpy.context.scene
    assert bpy.ops.camplace.plan() == {"FINISHED"}
    scene.camplace.live_coverage = True
    _settle(scene)
    yield scene
    A.compute.ACTIVE_JOBS.clear()
    A.live.forget()


def _settle(scene):
    """Let the depsgraph handler see the changes, then run what the timer runs."""
    bpy.context.view_layer.update()
    return A.live.update(scene)


def _cams(scene):
    return A.scene.results.result_cameras(scene)


def _turn(obj, degrees_z=70.0, dx=0.1):
    """Move and turn a camera as G / R would (location and rotation channels)."""
    obj.location.x += dx
    q = obj.rotation_quaternion.copy()
    q.rotate(Euler((0.0, 0.0, math.radians(degrees_z))))
    obj.rotation_quaternion = q


def _core_evaluation(scene):
    """The core's evaluation of the result cameras' current poses on a freshly extracted cell,
    without any cache (nothing shared with the live state)."""
    cams = _cams(scene)
    poses, names = A.scene.extract.camera_poses(cams)
    cell = A.scene.extract.extract_workcell(bpy.context)
    return C.pipeline.evaluate_cell(cell, poses, names, cache=None)


def test_a_move_gives_the_cores_evaluation_of_the_new_poses(planned):
    scene = planned
    before = A.live.STATE.coverage
    # straight after the plan the live numbers are the plan's (stored as float32 in the scene)
    assert before == pytest.approx(scene.camplace.coverage, abs=1e-6)
    _turn(_cams(scene)[0])
    bpy.context.view_layer.update()
    assert A.live.STATE.pending_since is not None, "the depsgraph handler did not note the move"
    assert A.live.update(scene)
    state = A.live.STATE
    core = _core_evaluation(scene).plan
    assert abs(state.coverage - before) > 1e-3, "the move should change the coverage"
    assert state.coverage == pytest.approx(core.coverage, abs=1e-9)
    assert [n for n, _, _ in state.cameras] == [c.name for c in core.cameras]
    for (_, gain, cumulative), c in zip(state.cameras, core.cameras):
        assert gain == pytest.approx(c.gain, abs=1e-9)
        assert cumulative == pytest.approx(c.coverage, abs=1e-9)
    assert np.array_equal(state.seen, core.seen)
    assert 0 < state.compute_seconds <= state.latency < 1.0


def test_the_voxel_display_follows_the_move(planned):
    scene = planned
    step = A.live.step_of_frame(scene)
    covered0, uncovered0 = A.live.display_voxels(scene, step)
    for cam in _cams(scene):   # every camera turned away: the others no longer fill the gap
        _turn(cam, degrees_z=150.0)
    assert _settle(scene)
    covered, uncovered = A.live.display_voxels(scene, step)
    run = _core_evaluation(scene)
    support = run.prepared.support
    sl = support.step_slice(step)
    keep = support.gather(run.importance.importance)[sl] > 0
    want_red = run.cell.grid.centers_of(support.voxels[sl][keep][~run.plan.seen[sl][keep]])
    assert len(uncovered) > len(uncovered0), "turning a camera away should uncover voxels"
    assert np.allclose(np.sort(uncovered, axis=0), np.sort(want_red, axis=0))
    assert len(covered) + len(uncovered) == len(covered0) + len(uncovered0) == int(keep.sum())
    # the overlay's triangles: 36 corners a cube, centred on the voxels
    tris = A.live.cube_triangles(uncovered, 0.04)
    assert tris.shape == (36 * len(uncovered), 3)
    assert np.allclose(tris.reshape(-1, 36, 3).mean(axis=1), uncovered, atol=1e-5)


def test_toggle_off_stops_updates(planned):
    scene = planned
    state = A.live.STATE
    scene.camplace.live_coverage = False
    n, coverage = state.updates, state.coverage
    _turn(_cams(scene)[0])
    assert not _settle(scene)
    assert state.updates == n and state.coverage == coverage
    scene.camplace.live_coverage = True
    assert _settle(scene)
    assert state.updates == n + 1 and state.coverage != coverage


def test_no_update_while_a_run_is_in_flight(planned):
    scene = planned
    state = A.live.STATE
    A.compute.ACTIVE_JOBS["Plan Cameras"] = object()
    n, coverage = state.updates, state.coverage
    _turn(_cams(scene)[0])
    assert not _settle(scene)
    assert state.updates == n and state.coverage == coverage
    assert state.pending_since is not None, "the move must wait for the run, not be dropped"
    A.compute.ACTIVE_JOBS.clear()
    assert A.live.update(scene)
    assert state.updates == n + 1 and state.coverage != coverage


def _snapshot():
    """Everything a live update could touch in the file: every object's transform, data, custom
    properties, CamPlace settings; the number of each kind of data block."""
    objs = {}
    for o in bpy.data.objects:
        objs[o.name] = (tuple(v for row in o.matrix_world for v in row), o.data.name if o.data else None,
                        tuple(sorted((k, str(o[k])) for k in o.keys())), o.camplace.role, o.hide_viewport)
    counts = {k: len(getattr(bpy.data, k)) for k in ("objects", "meshes", "cameras", "materials", "collections",
                                                      "node_groups", "images")}
    s = bpy.context.scene.camplace
    results = [(r.camera, r.gain, r.coverage, tuple(r.matrix)) for r in s.results]
    return objs, counts, results, s.coverage, s.plan_signature


def test_live_updates_write_nothing_into_the_file(planned):
    scene = planned
    cam = _cams(scene)[1]
    _turn(cam)
    bpy.context.view_layer.update()
    before = _snapshot()
    for k in range(4):
        # only the designer's own moves change the scene; the updates between them write nothing
        A.live.mark_pending()
        A.live.STATE.poses_key = b""
        assert A.live.update(scene)
        assert _snapshot() == before, f"update {k} changed the scene"


def test_a_changed_cell_asks_for_a_re_plan(planned):
    scene = planned
    state = A.live.STATE
    mount = next(o for o in scene.objects if A.scene.extract.role(o) == "MOUNT_VOLUME")
    mount.location.z += 0.2
    assert not _settle(scene)
    assert "re-plan" in state.message and state.seen is None
    assert A.live.display_voxels(scene) is None
    mount.location.z -= 0.2
    assert _settle(scene)
    assert state.message == "" and state.seen is not None
    scene.camplace.l_d *= 1.5   # an importance setting: the remembered weights no longer hold
    A.live.mark_pending()       # settings send no depsgraph update: the timer's periodic look
    assert not _settle(scene)
    assert "re-plan" in state.message
    assert bpy.ops.camplace.plan() == {"FINISHED"}
    assert _settle(scene) or state.seen is not None
    assert state.message == "" and state.coverage == pytest.approx(scene.camplace.coverage, abs=1e-6)


def test_without_a_plan_it_says_so():
    A.live.forget()
    assert bpy.ops.camplace.import_cell(filepath=str(CELL)) == {"FINISHED"}
    scene = bpy.context.scene
    scene.camplace.live_coverage = True
    _settle(scene)
    assert "Plan Cameras" in A.live.STATE.message and A.live.STATE.seen is None


def test_handlers_and_numbers_survive_reloading_the_file(planned, tmp_path):
    scene = planned
    _turn(_cams(scene)[0])
    assert _settle(scene)
    coverage = A.live.STATE.coverage
    path = tmp_path / "live.blend"
    assert bpy.ops.wm.save_as_mainfile(filepath=str(path)) == {"FINISHED"}
    assert bpy.ops.wm.open_mainfile(filepath=str(path)) == {"FINISHED"}
    assert A.live._on_depsgraph in bpy.app.handlers.depsgraph_update_post
    assert A.live._on_reset in bpy.app.handlers.undo_post
    assert bpy.app.timers.is_registered(A.live.tick)
    scene = bpy.context.scene
    assert scene.camplace.live_coverage   # saved with the file
    assert A.live.STATE.pending_since is not None   # load_post asked for a fresh evaluation
    assert A.live.update(scene)
    assert A.live.STATE.coverage == pytest.approx(coverage, abs=1e-12)


def test_the_panel_draws_every_state(planned):
    """The sidebar's Live Coverage panel draws with numbers, with a message and while a run is
    in flight (a draw error would only show in the console)."""
    scene = planned
    panel = A.live.CAMPLACE_PT_live

    class Layout:
        def __init__(self):
            self.texts = []

        def __getattr__(self, name):
            return lambda *a, **k: self if name in ("box", "column", "row") else \
                self.texts.append(k.get("text", "")) if name == "label" else None

    def draw():
        layout = Layout()
        fake = type("P", (), {"layout": layout})()
        panel.draw(fake, bpy.context)
        return layout.texts

    assert any(t.startswith("Coverage ") for t in draw())
    A.compute.ACTIVE_JOBS["Plan Cameras"] = object()
    assert draw() == ["Paused while Plan Cameras runs"]
    A.compute.ACTIVE_JOBS.clear()
    scene.camplace.l_d *= 1.5
    A.live.mark_pending()
    _settle(scene)
    assert any("re-plan" in t for t in draw())
