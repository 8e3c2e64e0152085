"""The CamPlace add-on inside Blender (bpy module): import-cell, plan, evaluate, CLI, errors.

Registers the add-on straight from the source tree (``camplace_addon`` and ``core`` as top-level
packages).  Works on the small 2-joint arm cell (tests/data/arm2_cell.toml: 0.1 m voxels, 12 steps).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

import bpy

REPO = Path(__file__).resolve().parents[2]
CELL = REPO / "tests" / "data" / "arm2_cell.toml"
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import camplace_addon  # noqa: E402
from camplace_addon import cli, compute, extract, scene_build  # noqa: E402
from core import cli as core_cli  # noqa: E402
from core.cellfile import load_cell  # noqa: E402


@pytest.fixture(scope="module", autouse=True)
def addon():
    camplace_addon.register()
    yield
    camplace_addon.unregister()


@pytest.fixture
def arm2():
    """A fresh scene holding the imported arm2 cell (the conftest resets the file per test)."""
    compute.clear_cache()
    assert bpy.ops.camplace.import_cell(filepath=str(CELL)) == {"FINISHED"}
    return bpy.context.scene


@pytest.fixture(scope="module")
def core_plan(tmp_path_factory):
    out = tmp_path_factory.mktemp("core_plan")
    assert core_cli.main(["plan", str(CELL), "--out", str(out), "--no-cache", "--quiet"]) == 0
    return json.loads((out / "plan.json").read_text()), np.load(out / "importance.npz")


def _results():
    coll = bpy.data.collections.get(scene_build.RESULTS)
    return [] if coll is None else sorted(coll.objects, key=lambda o: o.name)


def _snapshot():
    return sorted((o.name, tuple(round(v, 9) for v in o.matrix_world.translation)) for o in bpy.data.objects)


def core_cell_planner():
    return load_cell(CELL).planner


def test_import_cell_creates_objects(arm2):
    roles = {}
    for obj in arm2.objects:
        roles.setdefault(obj.get("camplace_role"), []).append(obj.get("camplace_name"))
    assert roles["workspace"] == ["Workspace"]
    assert sorted(roles["hazard"]) == ["arm", "base", "gripper", "post"]
    assert roles["static"] == ["table"]
    assert sorted(roles["mount"]) == ["front", "side"]
    assert roles["access_plane"] == ["front"]
    assert all(o.name.startswith("CamPlace ") for o in arm2.objects if o.get("camplace_role"))
    assert (arm2.frame_start, arm2.frame_end) == (1, 12)
    assert arm2.render.fps / arm2.render.fps_base == pytest.approx(2.0)
    s = arm2.camplace
    assert s.steps == 12 and s.voxel_size == pytest.approx(0.1) and s.camera_preset == "d435-depth"
    assert s.max_cameras == 3 and s.target_coverage == pytest.approx(0.999)
    assert s.memory_limit_gb == pytest.approx(core_cell_planner().memory_limit_gb) and s.threads == 0
    # The keyframed rigid transforms reproduce the core's hazard vertices at every step.
    core_cell = load_cell(CELL)
    cell = extract.extract_workcell(bpy.context)
    assert arm2.frame_current == 1
    assert cell.grid == core_cell.grid
    np.testing.assert_allclose(cell.times, core_cell.times, atol=1e-12)
    for a, b in zip(core_cell.hazards, cell.hazards):
        assert a.name == b.name
        np.testing.assert_array_equal(a.faces, b.faces)
        np.testing.assert_allclose(a.vertices, b.vertices, atol=1e-6)
    assert cell.mount_volumes == core_cell.mount_volumes
    assert cell.access_planes == core_cell.access_planes


def test_extraction_restores_frame(arm2):
    arm2.frame_set(5)
    extract.extract_workcell(bpy.context)
    assert arm2.frame_current == 5


def test_plan_creates_cameras_with_model_fov(arm2):
    assert bpy.ops.camplace.plan() == {"FINISHED"}
    cams = _results()
    assert 1 <= len(cams) <= 3
    s = arm2.camplace
    assert s.result_kind == "plan" and len(s.results) == len(cams)
    assert s.coverage >= 0.999 and s.results[-1].coverage == pytest.approx(s.coverage)
    model = extract.camera_model_from(s)
    for cam in cams:
        assert cam.type == "CAMERA" and cam.rotation_mode == "QUATERNION" and cam.name.startswith("CamPlace ")
        frame = [tuple(v) for v in cam.data.view_frame(scene=arm2)]
        x = max(abs(v[0]) for v in frame)
        y = max(abs(v[1]) for v in frame)
        z = abs(frame[0][2])
        assert math.degrees(2 * math.atan(x / z)) == pytest.approx(model.hfov_deg, abs=1e-4)
        assert math.degrees(2 * math.atan(y / z)) == pytest.approx(model.vfov_deg, abs=1e-4)


def test_replan_replaces_only_camplace_objects(arm2):
    assert bpy.ops.camplace.plan() == {"FINISHED"}
    first = [o.name for o in _results()]
    user = bpy.data.objects.new("My Marker", None)
    bpy.data.collections[scene_build.RESULTS].objects.link(user)
    arm2.camplace.max_cameras = 1
    assert bpy.ops.camplace.plan() == {"FINISHED"}
    names = [o.name for o in _results()]
    assert "My Marker" in names
    assert len([n for n in names if n != "My Marker"]) == 1 and names[0] == first[0]
    assert compute.stats["hits"] >= 1   # the second plan reused the session's prepared state


def test_blender_plan_matches_core_cli(arm2, core_plan, tmp_path):
    ref, ref_npz = core_plan
    blend = tmp_path / "arm2.blend"
    assert bpy.ops.wm.save_as_mainfile(filepath=str(blend)) == {"FINISHED"}
    out = tmp_path / "out"
    assert cli.main(["plan", "--out", str(out)]) == 0
    got = json.loads((out / "plan.json").read_text())
    npz = np.load(out / "importance.npz")
    assert got["format"] == "camplace.plan/1" and got["cell"]["source"] == f"blender:{blend}"
    assert got["cell"]["grid"] == ref["cell"]["grid"] and got["times_s"] == ref["times_s"]
    assert got["settings"] == ref["settings"] and got["camera_model"] == ref["camera_model"]
    assert len(got["cameras"]) == len(ref["cameras"])
    for a, b in zip(ref["cameras"], got["cameras"]):
        np.testing.assert_allclose(b["position"], a["position"], atol=1e-6)
        # Hazards pass through Blender's float32 (≤ 5e-7 m): mean voxel velocities and so
        # importance, aim points and per-camera gains differ slightly (see docs/blender_addon.md).
        np.testing.assert_allclose(b["quaternion_wxyz"], a["quaternion_wxyz"], atol=2e-3)
        assert b["coverage"] == pytest.approx(a["coverage"], abs=1e-3)
    assert got["coverage"] == pytest.approx(ref["coverage"], abs=1e-6)
    for key in ("occupied", "static_occupied", "shape", "origin", "times"):
        np.testing.assert_array_equal(npz[key], ref_npz[key])
    np.testing.assert_allclose(npz["importance"], ref_npz["importance"], atol=0.01 * float(ref_npz["importance"].max()))


def test_evaluate_selected_cameras(arm2):
    assert bpy.ops.camplace.plan() == {"FINISHED"}
    planned = arm2.camplace.coverage
    cams = _results()
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj in cams)
    assert bpy.ops.camplace.evaluate() == {"FINISHED"}
    s = arm2.camplace
    assert s.result_kind == "evaluation" and len(s.results) == len(cams)
    assert s.coverage == pytest.approx(planned, abs=1e-6)


@pytest.mark.parametrize("role", ["hazard", "mount"])
def test_bad_input_reported_scene_unchanged(arm2, role):
    for obj in list(arm2.objects):
        if obj.get("camplace_role") == role:
            bpy.data.objects.remove(obj, do_unlink=True)
    arm2.frame_set(4)
    before = _snapshot()
    with pytest.raises(RuntimeError, match="no hazard" if role == "hazard" else "no mount volume") as info:
        bpy.ops.camplace.plan()
    assert "Traceback" not in str(info.value)
    assert _snapshot() == before and arm2.frame_current == 4
    assert bpy.data.collections.get(scene_build.RESULTS) is None


def test_further_classification_functions_round_trip(tmp_path):
    text = CELL.read_text() + '\n[[importance.functions]]\nname = "impact_energy"\nweight = 0.5\nparams = { l_max = 0.3 }\n'
    cell_file = tmp_path / "cell.toml"
    cell_file.write_text(text.replace('urdf = "arm2.urdf"', f'urdf = "{(CELL.parent / "arm2.urdf").as_posix()}"'))
    assert bpy.ops.camplace.import_cell(filepath=str(cell_file)) == {"FINISHED"}
    s = bpy.context.scene.camplace
    assert [(f.name, f.weight) for f in s.functions] == [("impact_energy", 0.5)]
    assert extract.extract_workcell(bpy.context).importance == load_cell(cell_file).importance
    s.functions[0].params = "{not json"
    with pytest.raises(Exception, match="not a JSON object"):
        extract.extract_workcell(bpy.context)
    s.functions[0].params = "{}"
    s.functions[0].name = "heat"
    with pytest.raises(Exception, match="'heat' is not registered"):
        extract.extract_workcell(bpy.context)
    assert bpy.ops.camplace.function_remove(index=0) == {"FINISHED"}
    assert bpy.ops.camplace.function_add() == {"FINISHED"} and len(s.functions) == 1


def test_memory_limit_refuses_with_the_estimate(arm2):
    compute.clear_cache()      # a session-cached plan state would not allocate anything new
    arm2.camplace.memory_limit_gb = 0.001
    before = _snapshot()
    with pytest.raises(RuntimeError, match="above the memory limit of 0.001 GB") as info:
        bpy.ops.camplace.plan()
    assert "Traceback" not in str(info.value)
    assert _snapshot() == before
    assert bpy.data.collections.get(scene_build.RESULTS) is None


def test_cli_empty_scene_fails_clearly(tmp_path, capsys):
    assert bpy.data.filepath == ""
    assert cli.main(["plan", "--out", str(tmp_path / "out")]) == 2
    assert "no .blend file is loaded" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    blend = tmp_path / "empty.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    assert cli.main(["plan", "--out", str(tmp_path / "out")]) == 2
    assert "no CamPlace workspace" in capsys.readouterr().err


def test_cli_import_cell_then_plan_and_evaluate(tmp_path):
    blend = tmp_path / "arm2.blend"
    assert cli.main(["import-cell", str(CELL), "--save", str(blend)]) == 0
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    # A new file starts empty: no factory cube hiding the cell.
    assert not {"Cube", "Light", "Camera"} & set(bpy.data.objects.keys())
    out = tmp_path / "plan"
    saved = tmp_path / "planned.blend"
    assert cli.main(["plan", "--max-cameras", "2", "--out", str(out), "--save", str(saved)]) == 0
    doc = json.loads((out / "plan.json").read_text())
    assert len(doc["cameras"]) <= 2 and saved.is_file()
    assert cli.main(["evaluate", "--cameras", str(out / "plan.json"), "--out", str(tmp_path / "ev")]) == 0
    ev = json.loads((tmp_path / "ev" / "evaluation.json").read_text())
    assert ev["coverage"] == pytest.approx(doc["coverage"], abs=1e-6)


def test_threaded_job_progress_and_cancel(arm2):
    cell = extract.extract_workcell(bpy.context)
    job = compute.Job(lambda progress: compute.run_plan(cell, progress)).start().join(300)
    assert job.done and job.error is None and job.fraction > 0
    compute.clear_cache()
    job = compute.Job(lambda progress: compute.run_plan(cell, progress))
    job.cancel()
    job.start().join(300)
    from core.errors import Cancelled
    assert isinstance(job.error, Cancelled)


def test_compute_importance_objects_follow_timeline(arm2, core_plan):
    _, ref_npz = core_plan
    assert bpy.ops.camplace.compute_importance() == {"FINISHED"}
    coll = bpy.data.collections["CamPlace Importance"]
    objs = sorted(coll.objects, key=lambda o: o["camplace_step"])
    assert len(objs) == 12
    from core.planner import importance_for
    imp = importance_for(compute.prepared_for(extract.extract_workcell(bpy.context)))
    for t, obj in enumerate(objs):
        assert len(obj.data.vertices) == 8 * int((imp.importance[t] > 0).sum()) > 0
        assert len(obj.data.polygons) == 6 * int((imp.importance[t] > 0).sum())
        assert "importance" in obj.data.color_attributes
    # Blender's map is the core's up to float32 hazards (see test_blender_plan_matches_core_cli).
    assert abs(int((imp.importance > 0).sum()) - int((ref_npz["importance"] > 0).sum())) <= 0.02 * (ref_npz["importance"] > 0).sum()
    for frame in (1, 4, 12):
        arm2.frame_set(frame)
        shown = [o["camplace_step"] for o in objs if not o.hide_viewport]
        assert shown == [frame - 1]
    colours = np.empty(len(objs[0].data.vertices) * 4, np.float32)
    objs[0].data.color_attributes["importance"].data.foreach_get("color", colours)
    assert colours.reshape(-1, 4)[:, :3].max() <= 1.0 and (colours.reshape(-1, 4)[:, 0] >= 0).all()
    assert bpy.ops.camplace.compute_importance() == {"FINISHED"}   # re-run replaces, no duplicates
    assert len(bpy.data.collections["CamPlace Importance"].objects) == 12


def test_helper_operators_create_and_tag_objects():
    scene = bpy.context.scene
    for op, role in ((bpy.ops.camplace.add_workspace, "workspace"), (bpy.ops.camplace.add_mount_volume, "mount"),
                     (bpy.ops.camplace.add_access_plane, "access_plane"), (bpy.ops.camplace.add_worker_zone, "worker_zone")):
        assert op() == {"FINISHED"}
        made = [o for o in scene.objects if o.get("camplace_role") == role]
        assert len(made) == 1 and made[0].name.startswith("CamPlace ") and made[0].display_type == "WIRE"
    cube = scene.objects["Cube"]
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj is cube)
    assert bpy.ops.camplace.mark_hazard() == {"FINISHED"} and cube["camplace_role"] == "hazard"
    assert bpy.ops.camplace.mark_static() == {"FINISHED"} and cube["camplace_role"] == "static"


def test_hand_built_scene_plans():
    """A scene made with the helper operators and an animated user mesh (not import-cell)."""
    scene = bpy.context.scene
    scene.camplace.voxel_size, scene.camplace.steps, scene.camplace.candidate_spacing = 0.2, 4, 0.5
    scene.frame_start, scene.frame_end = 1, 8
    cube = scene.objects["Cube"]
    cube.scale = (0.2, 0.2, 0.2)
    cube["camplace_role"] = "hazard"
    for f, x in ((1, -0.5), (5, 0.5), (9, -0.5)):
        cube.location = (x, 0.0, 0.5)
        cube.keyframe_insert("location", frame=f)
    scene.frame_set(1)
    ws = scene_build.box_object(scene, "Workspace", "workspace", (-1.2, -1.2, 0.0), (1.2, 1.2, 1.2))
    scene_build.box_object(scene, "Mount", "mount", (-0.5, -2.0, 1.5), (0.5, -1.8, 1.6))
    cell = extract.extract_workcell(bpy.context)
    assert cell.steps == 4 and cell.period == pytest.approx(8 / 24) and ws.name == "CamPlace Workspace"
    np.testing.assert_allclose(cell.hazards[0].vertices[:, :, 0].mean(axis=1), [-0.5, 0.0, 0.5, 0.0], atol=1e-6)
    assert bpy.ops.camplace.plan() == {"FINISHED"}
    assert len(_results()) >= 1 and scene.camplace.coverage > 0


def test_topology_change_is_a_clear_error():
    scene = bpy.context.scene
    cube = scene.objects["Cube"]
    cube["camplace_role"] = "hazard"
    mod = cube.modifiers.new("sub", "SUBSURF")
    mod.levels = 0
    mod.keyframe_insert("levels", frame=1)
    mod.levels = 1
    mod.keyframe_insert("levels", frame=100)
    scene_build.box_object(scene, "Workspace", "workspace", (-2, -2, -2), (2, 2, 2))
    scene_build.box_object(scene, "Mount", "mount", (-0.5, -3.0, 1.5), (0.5, -2.8, 1.6))
    scene.camplace.steps = 4
    with pytest.raises(Exception, match="topology changes"):
        extract.extract_workcell(bpy.context)
    assert scene.frame_current == 1


def test_active_robot_with_a_plain_active_object():
    """The Robot panel draws with an ordinary object active (seen failing in Blender 4.3's GUI)."""
    from camplace_addon import robot

    bpy.ops.mesh.primitive_cube_add()
    assert bpy.context.active_object.get("camplace_robot") is None
    assert robot.active_root(bpy.context) is None


def test_panel_icons_exist():
    icons = set(bpy.types.UILayout.bl_rna.functions["operator"].parameters["icon"].enum_items.keys())
    import re
    source = (REPO / "camplace_addon" / "panels.py").read_text()
    used = set(re.findall(r'icon="([A-Z_0-9]+)"', source))
    assert used and used <= icons, used - icons


# --------------------------------------------------------------------------------------------
# presentation images

def _scene_state(scene):
    r = scene.render
    return (sorted(o.name for o in bpy.data.objects), sorted(bpy.data.meshes.keys()), sorted(bpy.data.cameras.keys()),
            sorted(bpy.data.materials.keys()), scene.camera.name if scene.camera else None,
            (r.resolution_x, r.resolution_y, r.resolution_percentage, r.pixel_aspect_x, r.pixel_aspect_y),
            r.engine, r.filepath, r.image_settings.file_format, scene.frame_current,
            sorted(o.name for o in scene.objects if o.hide_render))


def _image_pixels(path):
    img = bpy.data.images.load(str(path))
    try:
        size = tuple(img.size)
        px = np.array(img.pixels[:], np.float32).reshape(size[1], size[0], -1)
    finally:
        bpy.data.images.remove(img)
    return size, px


@pytest.mark.parametrize("view", ["importance", "coverage"])
def test_render_image_after_plan(arm2, tmp_path, view):
    bpy.data.objects.remove(bpy.data.objects["Cube"])   # the factory cube would hide the cell
    assert bpy.ops.camplace.plan() == {"FINISHED"}
    arm2.frame_set(4)
    before = _scene_state(arm2)
    out = tmp_path / f"{view}.png"
    assert bpy.ops.camplace.render(filepath=str(out), view=view, width=160, height=90) == {"FINISHED"}
    assert out.is_file()
    size, px = _image_pixels(out)
    assert size == (160, 90) and float(px[..., :3].std()) > 0
    if view == "coverage":   # the plan covers everything: green voxels, no red ones
        rgb = px[..., :3].reshape(-1, 3)
        assert ((rgb[:, 1] > rgb[:, 0] + 0.2) & (rgb[:, 1] > rgb[:, 2] + 0.2)).any()
    assert _scene_state(arm2) == before


def test_render_uses_existing_importance_objects_and_named_camera(arm2, tmp_path):
    assert bpy.ops.camplace.compute_importance() == {"FINISHED"}
    before = _scene_state(arm2)
    out = tmp_path / "imp.png"
    assert bpy.ops.camplace.render(filepath=str(out), view="importance", width=64, height=48, camera="Camera") == {"FINISHED"}
    size, px = _image_pixels(out)
    assert size == (64, 48) and float(px.std()) > 0
    assert _scene_state(arm2) == before


def test_cli_render(tmp_path, capsys):
    blend = tmp_path / "arm2.blend"
    assert cli.main(["import-cell", str(CELL), "--save", str(blend)]) == 0
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    scene = bpy.context.scene
    before = _scene_state(scene)
    out = tmp_path / "img.png"
    assert cli.main(["render", "--out", str(out), "--resolution", "120x80"]) == 0
    assert _image_pixels(out)[0] == (120, 80) and _scene_state(scene) == before
    # coverage needs result cameras: a clear error, no file
    assert cli.main(["render", "--out", str(tmp_path / "c.png"), "--view", "coverage", "--resolution", "120x80"]) == 2
    assert "plan first" in capsys.readouterr().err and not (tmp_path / "c.png").exists()
    assert cli.main(["render", "--out", str(out), "--resolution", "big"]) == 2
    assert _scene_state(scene) == before


# --------------------------------------------------------------------------------------------
# URDF robots

URDF = REPO / "tests" / "data" / "arm2.urdf"


def test_import_urdf_waypoints_animation_and_plan():
    from core import robot as core_robot
    scene = bpy.context.scene
    bpy.data.objects.remove(bpy.data.objects["Cube"])
    scene.frame_start, scene.frame_end = 1, 12
    assert bpy.ops.camplace.import_urdf(filepath=str(URDF)) == {"FINISHED"}
    root = bpy.data.objects["CamPlace Robot arm2"]
    links = {o["camplace_link"]: o for o in bpy.data.objects if "camplace_link" in o}
    assert sorted(links) == ["arm", "base", "post"]
    assert all(o["camplace_role"] == "hazard" and o.parent is None for o in links.values())
    assert list(root["camplace_joints"]) == ["pan", "lift"]
    assert root.id_properties_ui("lift").as_dict()["max"] == pytest.approx(math.degrees(1.6))
    robot = core_robot.load_urdf(URDF)

    def fk_world(q_rad, frame_index=0):
        fk = core_robot.link_transforms(robot, ["pan", "lift"], np.atleast_2d(q_rad), sorted(links))
        return {k: np.array(root.matrix_world) @ v[frame_index] for k, v in fk.items()}

    # apply joints from the properties
    root["pan"], root["lift"] = 30.0, -20.0
    assert bpy.ops.camplace.apply_joints() == {"FINISHED"}
    want = fk_world(np.radians([30.0, -20.0]))
    for k, obj in links.items():
        np.testing.assert_allclose(np.array(obj.matrix_world), want[k], atol=1e-5)
    # two waypoints, animate, compare a middle frame with the core's interpolation + FK
    scene.frame_set(1)
    root["pan"], root["lift"] = 0.0, 0.0
    assert bpy.ops.camplace.add_waypoint() == {"FINISHED"}
    scene.frame_set(6)
    root["pan"], root["lift"] = 90.0, -45.0
    assert bpy.ops.camplace.add_waypoint() == {"FINISHED"}
    assert bpy.ops.camplace.add_waypoint() == {"FINISHED"}   # same frame: replaced
    assert len(scene.camplace.waypoints) == 2
    assert bpy.ops.camplace.animate_cycle() == {"FINISHED"}
    spec = core_robot.RobotSpec(urdf=str(URDF), joints=("pan", "lift"), waypoint_times=(1.0, 6.0),
                                waypoints=((0.0, 0.0), tuple(np.radians([90.0, -45.0]))), period=12.0)
    for frame in (4, 9):
        scene.frame_set(frame)
        q = core_robot.interpolate(spec, np.array([float(frame)]))[0]
        assert 0 < q[0] < math.radians(90)
        want = fk_world(q)
        for k, obj in links.items():
            np.testing.assert_allclose(np.array(obj.matrix_world), want[k], atol=1e-5)
    # a plan on a scene made from it with the helper operators
    scene.camplace.voxel_size, scene.camplace.steps, scene.camplace.max_cameras = 0.1, 6, 2
    scene.cursor.location = (0.0, 0.0, 0.5)
    assert bpy.ops.camplace.add_workspace() == {"FINISHED"}
    scene.cursor.location = (0.0, -1.2, 1.2)
    assert bpy.ops.camplace.add_mount_volume() == {"FINISHED"}
    cell = extract.extract_workcell(bpy.context)
    assert sorted(h.name for h in cell.hazards) == ["arm2 arm", "arm2 base", "arm2 post"]
    compute.clear_cache()
    assert bpy.ops.camplace.plan() == {"FINISHED"}
    assert len(_results()) >= 1 and scene.camplace.coverage > 0


@pytest.mark.parametrize("bad", ["missing_mesh", "malformed"])
def test_import_urdf_errors_leave_scene_unchanged(tmp_path, bad):
    path = tmp_path / "bad.urdf"
    if bad == "missing_mesh":
        path.write_text(URDF.read_text().replace('<box size="0.4 0.06 0.06"/>', '<mesh filename="meshes/nothere.stl"/>'))
    else:
        path.write_text("<robot name='x'><link name='a'>")
    before = _snapshot(), sorted(bpy.data.collections.keys()), sorted(bpy.data.meshes.keys())
    with pytest.raises(RuntimeError, match="nothere.stl' not found" if bad == "missing_mesh" else "not a valid URDF") as info:
        bpy.ops.camplace.import_urdf(filepath=str(path))
    assert "Traceback" not in str(info.value)
    assert (_snapshot(), sorted(bpy.data.collections.keys()), sorted(bpy.data.meshes.keys())) == before


def test_importance_colour_scale():
    shade = scene_build.importance_shade(np.array([0.0, 0.5, 2.0, 8.0]), 8.0)
    np.testing.assert_allclose(shade, [0.0, 0.25, 0.5, 1.0])
    rgba = scene_build.importance_colours(np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(rgba[:, :3], [[1, 1, 1], [0, 1, 0], [1, 0, 0]])   # white → green → red
