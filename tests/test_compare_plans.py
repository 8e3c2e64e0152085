"""The checker of the real-Blender tier (tests/blender/compare_plans.py) on hand-made plan files."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent / "blender" / "compare_plans.py"
_spec = importlib.util.spec_from_file_location("compare_plans", SCRIPT)
compare_plans = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("compare_plans", compare_plans)   # dataclasses look their module up there
_spec.loader.exec_module(compare_plans)


def _plan(kind="plan"):
    return {
        "format": f"camplace.{kind}/1",
        "cameras": [
            {"name": "cam1", "position": [0.2, -0.95, 1.2], "forward": [-0.0123522, 0.7794199, -0.6263801],
             "gain": 0.949453439, "coverage": 0.949453439},
            {"name": "cam2", "position": [0.95, 0.3, 1.2], "forward": [-0.7050682, -0.1947650, -0.6818691],
             "gain": 0.047728635, "coverage": 0.997182074},
        ],
        "coverage": 0.997182074,
    }


def _run(tmp_path, ref, cand, evaluation=None):
    files = []
    for name, doc in (("ref.json", ref), ("cand.json", cand), ("eval.json", evaluation)):
        if doc is not None:
            (tmp_path / name).write_text(json.dumps(doc))
            files.append(str(tmp_path / name))
    argv = files[:2] + (["--evaluation", files[2]] if evaluation is not None else [])
    return subprocess.run([sys.executable, str(SCRIPT), *argv], capture_output=True, text=True)


def test_identical_plans_pass(tmp_path):
    assert compare_plans.compare_plans(_plan(), _plan()) == []
    r = _run(tmp_path, _plan(), _plan(), _plan("evaluation"))
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("compare_plans: OK: 2 cameras")


def test_float32_rounding_passes():
    cand = _plan()
    for cam in cand["cameras"]:
        cam["forward"] = [v + 4e-4 for v in cam["forward"]]
        cam["position"] = [v + 5e-7 for v in cam["position"]]
        cam["coverage"] += 5e-7
    assert compare_plans.compare_plans(_plan(), cand) == []


def test_shifted_camera_fails_with_both_numbers(tmp_path):
    cand = _plan()
    cand["cameras"][1]["position"][0] += 1e-5
    errors = compare_plans.compare_plans(_plan(), cand)
    assert len(errors) == 1 and errors[0].startswith("camera 1 (cam2 / cam2) position:"), errors
    assert "0.950000000" in errors[0] and "0.950010000" in errors[0], errors
    r = _run(tmp_path, _plan(), cand)
    assert r.returncode == 1
    assert "FAIL" in r.stderr and "camera 1 (cam2 / cam2) position" in r.stderr, r.stderr


@pytest.mark.parametrize("change, expect", [
    (lambda p: p["cameras"].pop(), "number of cameras: core 2, blender 1"),
    (lambda p: p["cameras"][0]["forward"].__setitem__(2, -0.628), "camera 0 (cam1 / cam1) forward"),
    (lambda p: p.__setitem__("coverage", 0.997184), "plan coverage: core 0.997182074, blender 0.997184"),
    (lambda p: p.__setitem__("format", "camplace.plan/2"), "blender: format is 'camplace.plan/2'"),
])
def test_each_difference_is_named(change, expect):
    cand = _plan()
    change(cand)
    errors = compare_plans.compare_plans(_plan(), cand)
    assert any(e.startswith(expect) for e in errors), errors


def test_evaluation_coverage_must_equal_the_plans(tmp_path):
    ev = _plan("evaluation")
    ev["coverage"] = 0.99
    assert compare_plans.compare_evaluation(_plan(), ev) == [
        "coverage: blender plan 0.997182074, blender evaluation 0.99 (tolerance 1e-06)"]
    assert compare_plans.compare_evaluation(_plan(), _plan()) == [
        "blender evaluation: format is 'camplace.plan/1', expected 'camplace.evaluation/1'"]
    r = _run(tmp_path, _plan(), _plan(), ev)
    assert r.returncode == 1 and "/eval.json: coverage: blender plan 0.997182074, blender evaluation 0.99" in r.stderr, r.stderr


def test_evaluation_of_the_first_cameras():
    """An evaluation of the first n cameras must give the plan's cumulative coverage after camera n."""
    ev = _plan("evaluation")
    ev["cameras"].pop()
    ev["coverage"] = 0.949453439
    assert compare_plans.compare_evaluation(_plan(), ev) == []
    ev["coverage"] = 0.997182074
    assert compare_plans.compare_evaluation(_plan(), ev) == [
        "coverage of the first 1 of 2 cameras: blender plan 0.949453439, blender evaluation 0.997182074 (tolerance 1e-06)"]
    ev["cameras"][0]["position"][1] = -0.9
    assert any(e.startswith("camera 0 position") for e in compare_plans.compare_evaluation(_plan(), ev))


def test_unreadable_file_exits_2(tmp_path):
    r = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path / "missing.json"), str(tmp_path / "x.json")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "cannot read" in r.stderr
