"""The mobile-manipulator part of the add-on (bpy module): plan a tiny mobile cell from Blender,
sensors parented to their links ride along, the human moves on the timeline, HV/HS per frame;
the plan runs as a job (bound on the main thread, cancelled by Esc with the scene and the output
folder unchanged, one undo step) and a re-plan after a search-setting change skips the scan."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import bpy
import numpy as np
import pytest

from .helpers import Installed

REPO = Path(__file__).resolve().parents[2]
CELL = REPO / "tests" / "data" / "mobile_tiny" / "cell.toml"
A = Installed("camplace_addon")
C = Installed("core")


pytestmark = pytest.mark.usefixtures("addon")


def _moving_cell(tmp_path: Path) -> Path:
    """The tiny cell with a second waypoint: the platform drives 1 m in x while the mast turns 90°."""
    text = CELL.read_text().replace('urdf = "arm.urdf"', f'urdf = "{CELL.parent / "arm.urdf"}"')
    text = text.replace("[human]", "[[mobile.waypoints]]\ntime = 2.0\nbase = [1.0, 0.0, 0.0]\njoints_deg = [90]\n\n[human]")
    text = text.replace("step = 1.0\n\n[[mobile.waypoints]]", "step = 2.0\n\n[[mobile.waypoints]]", 1)
    path = tmp_path / "cell.toml"
    path.write_text(text)
    return path


def test_plan_from_blender_parents_sensors_to_their_links(tmp_path):
    cell = _moving_cell(tmp_path)
    out = tmp_path / "out"
    assert bpy.ops.camplace.mobile_plan(filepath=str(cell), out_dir=str(out), links="platform,mast") == {"FINISHED"}
    doc = json.loads((out / "plan.json").read_text())
    assert doc["kind"] == "mobile" and len(doc["robot_states"]) == 2
    scene = bpy.context.scene
    cams = [o for o in bpy.data.objects if o.type == "CAMERA" and o.get("camplace_mobile")]
    assert len(cams) == len(doc["sensors"]) >= 1
    for cam, s in zip(sorted(cams, key=lambda o: o.name), doc["sensors"]):
        link = s["mount"]["link"]
        assert cam.parent is not None and cam.parent["camplace_link"] == link
        # The sensor's world pose is base · link · mount at every robot state's frame.
        fps = scene.render.fps / scene.render.fps_base
        for t, state in enumerate(doc["robot_states"]):
            scene.frame_set(int(scene.frame_start + round(state["time_s"] * fps)))
            spec = C.mobile.cell.parse_mobile_cell(cell)
            model = C.mobile.robot.load_robot(spec.mobile, spec.base_dir)
            q = np.radians([state["joints_deg"]])
            base = C.mobile.robot.base_matrix([state["base"][0], state["base"][1], np.radians(state["base"][2])])
            mount = np.eye(4)
            mount[:3, :3] = C.cell.camera.quaternion_to_matrix(s["mount"]["quaternion_wxyz"])
            mount[:3, 3] = s["mount"]["position"]
            expected = base @ C.mobile.robot.link_poses(model, q)[link][0] @ mount
            np.testing.assert_allclose(np.array(cam.matrix_world), expected, atol=1e-5)
            np.testing.assert_allclose(np.array(cam.matrix_basis.translation), s["mount"]["position"], atol=1e-6)
    # The mast turned and the platform drove: its world pose differs between the two frames.
    mast = next(o for o in bpy.data.objects if o.get("camplace_link") == "mast")
    scene.frame_set(scene.frame_start)
    first = np.array(mast.matrix_world)
    scene.frame_set(int(scene.frame_start + round(2.0 * scene.render.fps / scene.render.fps_base)))
    second = np.array(mast.matrix_world)
    np.testing.assert_allclose(second[:3, 3] - first[:3, 3], [1.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(second[:3, 0], [0.0, 1.0, 0.0], atol=1e-6)      # x axis turned 90° about z
    # HV/HS of the frame's configuration, as plan.json has them.
    result = bpy.data.objects["CamPlace Mobile result"]
    scene.frame_set(scene.frame_start)
    row = next(c for c in doc["configurations"] if c["robot_state"] == 0 and c["human_state"] == 0)
    assert result["camplace_HV"] == row["HV"] and result["camplace_HS"] == row["HS"]


def test_loading_again_replaces_only_its_own_objects(tmp_path):
    cell = _moving_cell(tmp_path)
    user = bpy.data.objects.new("my object", None)
    bpy.context.scene.collection.objects.link(user)
    out = tmp_path / "out"
    assert bpy.ops.camplace.mobile_plan(filepath=str(cell), out_dir=str(out)) == {"FINISHED"}
    count = len([o for o in bpy.data.objects if o.get("camplace_mobile")])
    assert bpy.ops.camplace.mobile_load(filepath=str(out / "plan.json")) == {"FINISHED"}
    assert len([o for o in bpy.data.objects if o.get("camplace_mobile")]) == count
    assert "my object" in bpy.data.objects


def test_bad_mobile_cell_is_reported_and_nothing_is_built(tmp_path):
    bad = tmp_path / "cell.toml"
    bad.write_text(CELL.read_text().replace("[sensors]", "[sensors]\nfov = 3"))
    with pytest.raises(RuntimeError, match="unknown key"):
        bpy.ops.camplace.mobile_plan(filepath=str(bad), out_dir=str(tmp_path / "out"))
    assert not [o for o in bpy.data.objects if o.get("camplace_mobile")]
    assert not (tmp_path / "out").exists()


def _objects():
    return sorted(o.name for o in bpy.data.objects)


def _stages(monkeypatch, cancel_at=None):
    """Record the plan's progress stages; with ``cancel_at``, press Esc once that stage reports."""
    stages = []
    original = A.compute.Job.progress

    def progress(job, stage, done, total):
        stages.append(stage)
        if stage == cancel_at and done >= 1:
            job.cancel()
        return original(job, stage, done, total)

    monkeypatch.setattr(A.compute.Job, "progress", progress)
    return stages


def test_the_plan_is_bound_on_the_main_thread_and_is_one_undo_step(tmp_path):
    cls = bpy.types.CAMPLACE_OT_mobile_plan
    assert {"REGISTER", "UNDO"} <= set(cls.bl_options)
    assert issubclass(cls, A.jobs.JobOperator)
    props = type("Props", (), {"filepath": str(CELL), "out_dir": str(tmp_path / "out"), "links": ""})()
    fn = cls.bind(props, bpy.context)                     # nothing of the operator is needed
    assert isinstance(fn, functools.partial) and fn.func.__module__ == A.ui.mobile.__name__
    assert not any(isinstance(v, bpy.types.bpy_struct) for v in fn.args + tuple(fn.keywords.values()))
    job = A.compute.Job(fn).start().join(300)
    assert job.error is None, job.error
    doc, spec, out = job.result
    assert doc["format"] == "camplace.mobile-plan/1" and spec.name == "mobile_tiny" and out == tmp_path / "out"
    assert not out.exists()                               # the worker writes nothing; write() does


def test_a_cancelled_plan_leaves_the_scene_and_the_folder_unchanged(tmp_path, monkeypatch, capfd):
    cell = _moving_cell(tmp_path)
    A.compute.clear_cache()                               # so the run scans
    before = _objects()
    stages = _stages(monkeypatch, cancel_at="human visibility")
    capfd.readouterr()
    out = tmp_path / "out"
    assert bpy.ops.camplace.mobile_plan(filepath=str(cell), out_dir=str(out)) == {"CANCELLED"}
    assert "cancelled; the scene is unchanged" in capfd.readouterr().out
    assert stages[0] == "robot states" and stages[-1] == "human visibility"     # stopped mid-scan
    assert _objects() == before and not out.exists()


def test_a_replan_after_changing_max_sensors_skips_the_scan(tmp_path, monkeypatch):
    cell = _moving_cell(tmp_path)
    A.compute.clear_cache()
    stages = _stages(monkeypatch)
    assert bpy.ops.camplace.mobile_plan(filepath=str(cell), out_dir=str(tmp_path / "a")) == {"FINISHED"}
    first = json.loads((tmp_path / "a" / "plan.json").read_text())
    assert "human visibility" in stages and not first["scan_from_cache"]
    cell.write_text(cell.read_text().replace("max_sensors = 3", "max_sensors = 2"))
    stages.clear()
    assert bpy.ops.camplace.mobile_plan(filepath=str(cell), out_dir=str(tmp_path / "b")) == {"FINISHED"}
    second = json.loads((tmp_path / "b" / "plan.json").read_text())
    assert second["scan_from_cache"] and "human visibility" not in stages and "robot states" in stages
    assert second["settings"]["max_sensors"] == 2 and second["candidates"] == first["candidates"]
