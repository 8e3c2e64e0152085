"""Snapshots of both mobile-manipulator sample scenarios (Stähr et al. 2014): the sensor mounts,
the cost J, the search per sensor count and its proven flags, the stop reason and the candidate
counts. A change of the human visibility, the danger field, the candidates or the search that
moves any of them fails here with the differences listed.

When the change is intended, regenerate the stored numbers and commit them with the change
(and update docs/mobile_manipulator.md where it prints them):

    CAMPLACE_UPDATE_SNAPSHOTS=1 .venv/bin/python -m pytest tests/test_mobile_snapshots.py
    git add tests/data/snapshots/mobile_s1.json tests/data/snapshots/mobile_s2.json

Both plans run for real, without a cache: scenario 1 (two sensors, the pair search) and
scenario 2 (one sensor over 138 configurations, the longer one). Both are marked ``slow``; they
run by default (and in CI), ``-m "not slow"`` skips them.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import snapshot_tools

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "sample_scenes" / "mobile_manipulator"
REGENERATE = ("if this change is intended, regenerate the snapshots with\n"
              "    CAMPLACE_UPDATE_SNAPSHOTS=1 .venv/bin/python -m pytest tests/test_mobile_snapshots.py\n"
              "and commit tests/data/snapshots/mobile_s*.json (and docs/mobile_manipulator.md where it prints them)")

# Tolerances: mount positions to 1e-9 m, angles to 1e-7 degrees, quaternions to 1e-9, costs
# (J and the KSDF-weighted sums, which reach 10^6) to 1e-9 relative; counts, links, methods,
# proven flags and the stop reason exactly.
POSE_TOL = 1e-9
ANGLE_TOL = 1e-7
COST_REL = 1e-9


def fingerprint(doc: dict) -> dict:
    """The numbers a snapshot keeps of one mobile plan.json."""
    c = doc["candidates"]
    return {
        "cell": doc["cell"]["name"],
        "candidates": {"positions": c["positions"], "orientations": c["orientations"], "valid_poses": c["valid_poses"]},
        "configurations_used": doc["configurations_used"],
        "configurations_skipped": len(doc["configurations_skipped"]),
        "sensors": [s["mount"] for s in doc["sensors"]],
        "cost": doc["cost"],
        "full_visibility": doc["full_visibility"],
        "proven_optimal": doc["proven_optimal"],
        "stop_reason": doc["stop_reason"],
        "search": [{k: s[k] for k in ("sensors", "cost", "hs_cells", "proven_optimal", "method")} for s in doc["search"]],
        "weights": {"w_hs": doc["settings"]["w_hs"], "w_fa": doc["settings"]["w_fa"]},
        "configurations": [{k: r[k] for k in ("robot_state", "human_state", "H", "HV", "HS", "FA")}
                           for r in doc["configurations"]],
    }


def _close(key: str, stored: float, actual: float) -> bool:
    if ".position." in key or ".quaternion_wxyz." in key:
        return abs(stored - actual) <= POSE_TOL
    if ".rpy_deg." in key:
        return abs(stored - actual) <= ANGLE_TOL
    return math.isclose(stored, actual, rel_tol=COST_REL, abs_tol=1e-12)


def differences(stored, actual) -> list:
    return snapshot_tools.differences(stored, actual, _close)


def check_snapshot(name: str, actual: dict) -> None:
    snapshot_tools.check_snapshot(name, actual, _close, REGENERATE)


def _needs_ur5():
    from camplace.cell.robot import resolve_uri

    if not resolve_uri("package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf", SCENES).exists():
        pytest.skip("the mobile scenarios need example-robot-data (pip install '.[test]')")


def _plan(cell: str) -> dict:
    from camplace.mobile.cell import parse_mobile_cell
    from camplace.mobile.pipeline import plan_document, plan_mobile

    _needs_ur5()
    return plan_document(plan_mobile(parse_mobile_cell(SCENES / cell)))


def test_differences_sees_a_moved_sensor_and_a_lost_proof():
    doc = {"cost": -54.7, "sensors": [{"link": "platform", "position": [0.1, 0.2, 0.3]}],
           "search": [{"proven_optimal": True}]}
    moved = json.loads(json.dumps(doc))
    moved["sensors"][0]["position"][2] += 2e-9
    moved["search"][0]["proven_optimal"] = False
    moved["cost"] *= 1 + 1e-10                                 # within the tolerance
    diff = differences(doc, moved)
    assert len(diff) == 2 and diff[0].startswith("search.0.proven_optimal") and "sensors.0.position.2" in diff[1]


@pytest.mark.slow
def test_scenario_1_two_sensors_see_the_whole_human():
    doc = _plan("cell.toml")
    fp = fingerprint(doc)
    assert fp["full_visibility"] and len(fp["sensors"]) == 2 and fp["search"][-1]["hs_cells"] == 0
    check_snapshot("mobile_s1", fp)


@pytest.mark.slow
def test_scenario_2_the_best_single_sensor_over_the_paths():
    doc = _plan("scenario2.toml")
    fp = fingerprint(doc)
    assert len(fp["sensors"]) == 1 and fp["configurations_used"] + fp["configurations_skipped"] == 16 * 9
    check_snapshot("mobile_s2", fp)
