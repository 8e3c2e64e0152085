"""Ray backends: Embree on one shared device, the numpy fallback, and long cycles.

embreex makes one Embree device per scene unless given one, and a process with more than
about 1,020 devices crashes (segmentation fault, measured): a cycle of that many steps used
to kill ``camplace plan`` with exit 139 and no message.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from conftest import box_body, make_cell

from camplace.visibility.obstacles import MeshObstacles
from camplace.geometry.rays import RayEngine, embree_available, occluded

DATA = Path(__file__).parent / "data"
CAMPLACE = [sys.executable, "-m", "camplace"]

HIDE_EMBREEX = '''
import sys
class _Hide:
    def find_spec(self, name, path=None, target=None):
        if name == "embreex" or name.startswith("embreex."):
            raise ImportError("embreex hidden by the test")
        return None
sys.meta_path.insert(0, _Hide())
'''


def _cell(tmp_path, step):
    text = (DATA / "arm2_cell.toml").read_text().replace("step = 0.5", f"step = {step!r}")
    (tmp_path / "arm2.urdf").write_text((DATA / "arm2.urdf").read_text())
    path = tmp_path / "cell.toml"
    path.write_text(text)
    return path


def _random_segments(rng, n):
    origins = rng.uniform(-2, 2, (n, 3))
    targets = rng.uniform(-1, 1, (n, 3))
    d = targets - origins
    length = np.linalg.norm(d, axis=1)
    return origins, d / length[:, None], length


@pytest.mark.skipif(not embree_available(), reason="embreex is not installed")
def test_numpy_fallback_agrees_with_embree():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.5)
    rng = np.random.default_rng(3)
    origins, dirs, length = _random_segments(rng, 4000)
    fast = occluded(RayEngine("embree").scene([(mesh.vertices, mesh.faces)]), origins, dirs, length)
    slow = occluded(RayEngine("numpy").scene([(mesh.vertices, mesh.faces)]), origins, dirs, length)
    # The sphere blocks a good share of the segments, and not all of them.
    assert 0.2 < fast.mean() < 0.9
    # float32 (Embree) against float64 (numpy) may differ only for grazing segments.
    assert np.count_nonzero(fast != slow) <= 4


def test_segments_ending_before_a_surface_are_clear():
    box = trimesh.creation.box(extents=(1, 1, 1))
    engine = RayEngine()
    scene = engine.scene([(box.vertices, box.faces)])
    origins = np.array([[-2.0, 0, 0], [-2.0, 0, 0], [-2.0, 0, 0]])
    dirs = np.array([[1.0, 0, 0]] * 3)
    # The face is at x = -0.5, 1.5 m away: shorter segments stop before it.
    assert occluded(scene, origins, dirs, np.array([1.4, 1.6, 3.0])).tolist() == [False, True, True]
    assert engine.scene([]) is None and not occluded(None, origins, dirs, np.ones(3)).any()


def test_kept_hazard_scenes_are_bounded():
    small_cell = make_cell([box_body("b", (0.5, 0.5, 0.5), (0.2, 0.2, 0.2), steps=6,
                                     motion=[(0.02 * t, 0, 0) for t in range(6)])], steps=6)
    obstacles = MeshObstacles(small_cell, keep=True, max_live=3)
    scenes = [obstacles.hazard_scene(t) for t in range(small_cell.steps)]
    assert small_cell.steps > 3 and all(s is not None for s in scenes)
    assert obstacles.live_scenes == 3
    # The most recent steps are the ones kept, and a kept one is returned as is.
    assert obstacles.hazard_scene(small_cell.steps - 1) is scenes[-1]


@pytest.mark.skipif(not embree_available(), reason="embreex is not installed")
def test_many_scenes_in_one_process_do_not_crash():
    code = ("import numpy as np, trimesh\n"
            "from camplace.geometry.rays import RayEngine, occluded\n"
            "box = trimesh.creation.box()\n"
            "engine = RayEngine()\n"
            "scenes = [engine.scene([(box.vertices, box.faces)]) for _ in range(1500)]\n"
            "o = np.full((1, 3), -5.0); d = np.full((1, 3), 1 / 3 ** 0.5)\n"
            "print(sum(int(occluded(s, o, d, np.array([20.0]))[0]) for s in scenes))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "1500"


def test_cycle_of_more_than_1020_steps_plans(tmp_path):
    cell = _cell(tmp_path, 6.0 / 1050)
    proc = subprocess.run(CAMPLACE + ["plan", str(cell), "--out", str(tmp_path / "out"), "--no-cache", "--quiet"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"exit {proc.returncode}: {proc.stderr[-2000:]}"
    doc = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert doc["steps"] == 1050 and len(doc["coverage_per_step"]) == 1050
    assert 0.9 < doc["coverage"] <= 1.0


@pytest.mark.skipif(not embree_available(), reason="the comparison needs embreex")
def test_plan_without_embreex_is_the_same_plan_with_one_warning(tmp_path):
    cell = _cell(tmp_path, 0.5)
    (tmp_path / "hide").mkdir()
    (tmp_path / "hide" / "sitecustomize.py").write_text(HIDE_EMBREEX)
    env = dict(os.environ, PYTHONPATH=str(tmp_path / "hide"))
    slow = subprocess.run(CAMPLACE + ["plan", str(cell), "--out", str(tmp_path / "slow"), "--no-cache", "--quiet"],
                          capture_output=True, text=True, timeout=600, env=env)
    assert slow.returncode == 0, slow.stderr
    warnings = [line for line in slow.stderr.splitlines() if line.startswith("camplace: warning:")]
    assert len(warnings) == 1 and "embreex" in warnings[0], slow.stderr
    fast = subprocess.run(CAMPLACE + ["plan", str(cell), "--out", str(tmp_path / "fast"), "--no-cache", "--quiet"],
                          capture_output=True, text=True, timeout=600)
    assert fast.returncode == 0, fast.stderr
    assert "warning" not in fast.stderr
    a = json.loads((tmp_path / "slow" / "plan.json").read_text())
    b = json.loads((tmp_path / "fast" / "plan.json").read_text())
    assert [c["position"] for c in a["cameras"]] == [c["position"] for c in b["cameras"]]
    assert a["coverage"] == pytest.approx(b["coverage"], abs=1e-6)
