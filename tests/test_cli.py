"""The camplace command line: outputs, schemas, determinism and every bad input."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import arm2_variant

from camplace.cli import main

DATA = Path(__file__).parent / "data"
CELL = DATA / "arm2_cell.toml"


def run(args, capsys):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_plan_writes_schema_files(tmp_path, capsys):
    code, out, err = run(["plan", CELL, "--out", tmp_path / "o", "--no-cache", "--quiet"], capsys)
    assert code == 0, err
    doc = json.loads((tmp_path / "o" / "plan.json").read_text())
    for key in ("format", "cell", "settings", "visibility", "camera_model", "cameras", "coverage",
                "coverage_per_step", "steps", "timings_s", "versions"):
        assert key in doc
    assert doc["format"] == "camplace.plan/1" and doc["visibility"] == "embree"
    assert set(doc["camera_model"]) == {"name", "hfov_deg", "vfov_deg", "width", "height", "near", "far"}
    cams = doc["cameras"]
    # arm2 (max 3 cameras, target 0.999): two cameras leave 0.3 % unseen, the third reaches the target
    assert len(cams) == 3 and doc["stop_reason"] == "target"
    assert sum(c["gain"] for c in cams) == pytest.approx(doc["coverage"], abs=1e-8)
    for cam in cams:
        assert set(cam) >= {"name", "position", "forward", "up", "quaternion_wxyz", "gain", "coverage"}
        assert np.linalg.norm(cam["quaternion_wxyz"]) == pytest.approx(1.0)
    assert cams[-1]["coverage"] == pytest.approx(doc["coverage"])
    assert 0 < doc["coverage"] <= 1 and len(doc["coverage_per_step"]) == doc["steps"] == 12
    with np.load(tmp_path / "o" / "importance.npz") as z:
        shape = tuple(z["shape"])
        assert z["importance"].shape == (12,) + shape and z["importance"].dtype == np.float32
        assert z["occupied"].shape == (12,) + shape and z["occupied"].dtype == bool
        assert z["velocity"].shape == (12,) + shape + (3,)
        assert z["static_occupied"].shape == shape and z["access_weight"].shape == shape
        assert np.all(z["importance"][z["occupied"]] == 0)
        assert np.all(z["velocity"][~z["occupied"]] == 0)
        assert z["times"].shape == (12,) and z["origin"].shape == (3,)
        # the coverage is the per-step coverage weighted by each step's importance
        per_step = z["importance"].reshape(12, -1).sum(axis=1, dtype=np.float64)
    assert np.dot(doc["coverage_per_step"], per_step) / per_step.sum() == pytest.approx(doc["coverage"], abs=1e-6)


def _strip(doc):
    doc.pop("timings_s")
    return doc


def test_plan_is_deterministic_and_cache_gives_same_plan(tmp_path, capsys):
    args = ["plan", CELL, "--quiet", "--cache-dir", tmp_path / "cache"]
    assert run(args + ["--out", tmp_path / "a"], capsys)[0] == 0
    assert run(args + ["--out", tmp_path / "b"], capsys)[0] == 0          # from the cache
    assert run(["plan", CELL, "--quiet", "--no-cache", "--out", tmp_path / "c", "--threads", "1"], capsys)[0] == 0
    docs = [_strip(json.loads((tmp_path / d / "plan.json").read_text())) for d in "abc"]
    assert docs[0] == docs[1] == docs[2]
    assert list((tmp_path / "cache").glob("*.npz"))


def test_evaluate_round_trips_a_plan(tmp_path, capsys):
    assert run(["plan", CELL, "--quiet", "--no-cache", "--out", tmp_path / "p"], capsys)[0] == 0
    plan_doc = json.loads((tmp_path / "p" / "plan.json").read_text())
    code, out, err = run(["evaluate", CELL, "--cameras", tmp_path / "p" / "plan.json", "--out", tmp_path / "e"], capsys)
    assert code == 0, err
    ev = json.loads((tmp_path / "e" / "evaluation.json").read_text())
    assert ev["format"] == "camplace.evaluation/1"
    assert ev["coverage"] == pytest.approx(plan_doc["coverage"], abs=1e-9)
    # A list of poses in the other accepted forms.
    poses = [{"position": c["position"], "forward": c["forward"], "up": c["up"]} for c in plan_doc["cameras"]]
    (tmp_path / "poses.json").write_text(json.dumps(poses))
    code, out, _ = run(["evaluate", CELL, "--cameras", tmp_path / "poses.json"], capsys)
    assert code == 0 and f"{100 * plan_doc['coverage']:.2f}%" in out


def test_info_reports_sizes(capsys):
    code, out, _ = run(["info", CELL, "--quiet"], capsys)
    assert code == 0
    assert "16 x 16 x 10" in out and "12 steps" in out and "candidates      22" in out and "memory (est.)" in out


BAD = {
    "missing_file": (None, None, "no such cell file"),
    "malformed_toml": ("[grid]", "[grid", "malformed TOML"),
    "unknown_key": ("voxel_size = 0.1", "voxel_size = 0.1\nvoxelsize = 0.1", "unknown key(s) ['voxelsize']"),
    "zero_voxel": ("voxel_size = 0.1", "voxel_size = 0.0", "voxel_size"),
    "negative_spacing": ("spacing = 0.2\n\n[[mount_volumes]]", "spacing = -0.2\n\n[[mount_volumes]]", "spacing"),
    "grid_too_large": ("voxel_size = 0.1", "voxel_size = 0.002", "above the memory limit"),
    "empty_mount": ("min = [-0.4, -1.0, 1.2]\nmax = [0.4, -0.9, 1.4]", "min = [0.4, -1.0, 1.2]\nmax = [-0.4, -0.9, 1.4]", "empty"),
    "mount_out_of_reach": ("min = [0.9, -0.3, 0.8]\nmax = [1.0, 0.3, 1.2]", "min = [90, -0.3, 0.8]\nmax = [91, 0.3, 1.2]", "far limit"),
    "missing_urdf": ('urdf = "arm2.urdf"', 'urdf = "nope.urdf"', "does not exist"),
    "wrong_joint_count": ("joints_deg = [-60.0, 0.0]", "joints_deg = [-60.0, 0.0, 5.0]", "3 joint values, the robot has 2"),
    "joint_limit": ("joints_deg = [60.0, 20.0]", "joints_deg = [60.0, 120.0]", "outside its limits"),
    "zero_importance": ("point = [0.0, -0.6, 0.0]", "point = [0.0, -60.0, 0.0]", "total importance is zero"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_gives_one_clear_line_and_exit_2(case, tmp_path, capsys):
    old, new, message = BAD[case]
    cell = tmp_path / "missing.toml" if old is None else arm2_variant(tmp_path, old, new)
    out_dir = tmp_path / "out"
    code, out, err = run(["plan", cell, "--out", out_dir, "--no-cache", "--quiet"], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("camplace: error:"), err
    assert message in lines[0]
    assert "Traceback" not in err
    assert not out_dir.exists()                                   # no partial output
    assert not list(tmp_path.glob(".out.partial-*"))


def test_malformed_urdf_and_missing_mesh(tmp_path, capsys):
    cell = arm2_variant(tmp_path, 'urdf = "arm2.urdf"', 'urdf = "broken.urdf"')
    (tmp_path / "broken.urdf").write_text("<robot name='x'><link name='a'>")
    code, _, err = run(["plan", cell, "--out", tmp_path / "o", "--no-cache", "--quiet"], capsys)
    assert code == 2 and "not a valid URDF" in err
    urdf = (DATA / "arm2.urdf").read_text().replace('<geometry><box size="0.4 0.06 0.06"/></geometry>',
                                                    '<geometry><mesh filename="meshes/arm.stl"/></geometry>')
    (tmp_path / "broken.urdf").write_text(urdf)
    code, _, err = run(["plan", cell, "--out", tmp_path / "o", "--no-cache", "--quiet"], capsys)
    assert code == 2 and "arm.stl" in err and "not found" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("content,message", [
    ("{not json", "not valid JSON"),
    ("[]", "non-empty list"),
    ('[{"position": [0, 0]}]', "'position' must be a list of 3 numbers"),
    ('[{"position": [0, 0, 1]}]', "give 'quaternion_wxyz'"),
    ('{"cams": []}', "'cameras' list"),
])
def test_malformed_cameras_file(content, message, tmp_path, capsys):
    path = tmp_path / "cams.json"
    path.write_text(content)
    code, _, err = run(["evaluate", CELL, "--cameras", path, "--quiet"], capsys)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1


def test_console_script_exit_codes(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "camplace", "plan", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "no such cell file" in proc.stderr and "Traceback" not in proc.stderr
