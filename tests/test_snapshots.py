"""Snapshots: the exact plans of the small test cell and of the UR3 sample cell.

These guard numbers a reader relies on — the arm2 test cell's plan, the coarse UR3 cell the
UR3 tests run on, and the full UR3 cell whose coverage README.md and docs/method.md print
(91.69 / 99.47 / 99.97 % with embree). A change of the occupancy, importance, visibility or
planner that moves any of them fails here with the differences listed.

When the change is intended, regenerate the stored numbers and commit them with the change
(and update README.md / docs if the printed figures moved):

    CAMPLACE_UPDATE_SNAPSHOTS=1 .venv/bin/python -m pytest tests/test_snapshots.py
    git add tests/data/snapshots/

The full UR3 cell is planned for real (about 35 s on 2 free cores, the README's figure; more on a
busy machine). It is marked ``slow``; it runs by default (and in CI), ``-m "not slow"`` skips it.
"""

import json
import math
import sys
from pathlib import Path

import pytest
import snapshot_tools

from camplace.cell.cellfile import load_cell
from camplace.pipeline import plan_cell

ROOT = Path(__file__).resolve().parents[1]
UR3 = ROOT / "sample_scenes" / "ur3_cell"
REGENERATE = ("if this change is intended, regenerate the snapshots with\n"
              "    CAMPLACE_UPDATE_SNAPSHOTS=1 .venv/bin/python -m pytest tests/test_snapshots.py\n"
              "and commit tests/data/snapshots/ (and README.md / docs where they print these numbers)")

# Tolerances: poses to 1e-9 (m, unit vectors), coverage figures to 1e-6 (fractions), the importance
# total to 1e-6 relative; counts, candidate indices and stop reasons exactly.
POSE_TOL = 1e-9
COVERAGE_TOL = 1e-6


def _needs_ur3():
    sys.path.insert(0, str(UR3))
    import make_waypoints
    try:
        make_waypoints.package_root()
    except FileNotFoundError:
        pytest.skip("the UR3 cell needs example-robot-data (pip install '.[test]')")


def fingerprint(run) -> dict:
    """The numbers a snapshot keeps of one plan run."""
    plan, prepared = run.plan, run.prepared
    return {
        "cell": run.cell.name,
        "grid_shape": list(run.cell.grid.shape),
        "steps": run.cell.steps,
        "candidates": int(len(prepared.candidates)),
        "support_pairs": prepared.support.pairs,
        "occupied_voxels": int(prepared.occupancy.occupied.sum()),
        "importance_total": run.importance.total,
        "visibility": plan.visibility,
        "max_cameras": run.cell.planner.max_cameras,
        "target_coverage": run.cell.planner.target_coverage,
        "stop_reason": plan.stop_reason,
        "coverage": plan.coverage,
        "coverage_per_step": [None if math.isnan(c) else float(c) for c in plan.coverage_per_step],
        "cameras": [{"name": c.name, "candidate": int(c.candidate),
                     "volume": run.cell.mount_volumes[prepared.candidate_volume[c.candidate]].name,
                     "position": [float(v) for v in c.pose.position], "forward": [float(v) for v in c.pose.forward],
                     "gain": c.gain, "coverage": c.coverage} for c in plan.cameras],
    }


def _close(key: str, stored: float, actual: float) -> bool:
    if "importance_total" in key:
        return math.isclose(stored, actual, rel_tol=1e-6)
    if ".position." in key or ".forward." in key:
        return abs(stored - actual) <= POSE_TOL
    return abs(stored - actual) <= COVERAGE_TOL          # coverage, gains, per-step coverage, target


def differences(stored, actual) -> list:
    return snapshot_tools.differences(stored, actual, _close)


def check_snapshot(name: str, actual: dict) -> dict:
    return snapshot_tools.check_snapshot(name, actual, _close, REGENERATE)


def test_differences_sees_what_it_should():
    a = {"coverage": 0.5, "cameras": [{"position": [1.0, 2.0, 3.0], "candidate": 4}], "stop_reason": "target"}
    assert differences(a, json.loads(json.dumps(a))) == []
    b = json.loads(json.dumps(a))
    b["coverage"] += 2e-6
    b["cameras"][0]["position"][1] += 1e-8
    b["cameras"][0]["candidate"] = 5
    b["stop_reason"] = "max_cameras"
    assert len(differences(a, b)) == 4
    b = json.loads(json.dumps(a))
    b["coverage"] += 5e-7                     # inside the tolerance
    b["cameras"].append(b["cameras"][0])
    assert [d.split(":")[0] for d in differences(a, b)] == ["cameras"]


def test_arm2_cell_plan_snapshot(data_dir):
    run = plan_cell(load_cell(data_dir / "arm2_cell.toml", {"threads": 2}))
    stored = check_snapshot("arm2_cell", fingerprint(run))
    assert stored["stop_reason"] == "target" and len(stored["cameras"]) >= 1


def test_ur3_coarse_cell_plan_snapshot():
    _needs_ur3()
    # As tests/test_ur3_cell.py plans it: three cameras, no early stop.
    cell = load_cell(UR3 / "cell_coarse.toml", {"threads": 2, "max_cameras": 3, "target_coverage": 1.0})
    stored = check_snapshot("ur3_cell_coarse", fingerprint(plan_cell(cell)))
    # docs/ur3_experiment.md ("Tests"): "On the coarse cell it reaches 94.6 / 99.8 / 100 %."
    assert [round(100 * c["coverage"], 1) for c in stored["cameras"]] == [94.6, 99.8, 100.0]


def _readme_embree_column():
    """The 'ours (embree)' coverage column of README.md's table, in %."""
    rows = [line for line in (ROOT / "README.md").read_text().splitlines() if line.startswith("| ") and " % |" in line]
    return [float(line.split("|")[2].strip().rstrip("%").strip()) for line in rows[:3]]


@pytest.mark.slow
def test_ur3_full_cell_plan_snapshot_and_readme_figures():
    _needs_ur3()
    run = plan_cell(load_cell(UR3 / "cell.toml", {"threads": 2}))   # the cell's own 3 cameras / 99.9 % target
    stored = check_snapshot("ur3_cell", fingerprint(run))
    figures = [round(100 * c["coverage"], 2) for c in stored["cameras"]]
    # README.md and docs/method.md print these (embree, 1 / 2 / 3 cameras).
    assert _readme_embree_column() == figures == [91.69, 99.47, 99.97], (_readme_embree_column(), figures)
