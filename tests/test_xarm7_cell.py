"""The xArm7 wall cell of the optimizer benchmarks (benchmarks/cells/xarm7_wall): its waypoints
reach the stations and the file has the size its README states. No planning (the benchmark plans
it); a few seconds."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from camplace.cell.cellfile import load_cell
from camplace.stages import candidate_positions

CELL_DIR = Path(__file__).resolve().parents[1] / "benchmarks" / "cells" / "xarm7_wall"
_spec = importlib.util.spec_from_file_location("camplace_bench_xarm7_waypoints", CELL_DIR / "make_waypoints.py")
xarm7 = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(xarm7)

if not xarm7.urdf_path().is_file():
    pytest.skip("the xArm7 cell needs example-robot-data (pip install '.[test]')", allow_module_level=True)


def test_waypoints_reach_the_stations():
    rows = xarm7.check_waypoints(CELL_DIR / "cell.toml")
    assert [r[0] for r in rows] == [c[0] for c in xarm7.CYCLE]
    for label, err, axis_err in rows:
        assert err < xarm7.POS_TOL and axis_err < xarm7.AXIS_TOL_DEG, (label, err, axis_err)


def test_cell_size():
    cell = load_cell(CELL_DIR / "cell.toml")
    assert cell.steps == 56 and tuple(cell.grid.shape) == (36, 22, 26)
    _, owner = candidate_positions(cell)
    assert np.bincount(owner).tolist() == [156, 189]
    # the arm's seven links and its base, plus the suction cup
    assert {b.name for b in cell.hazards} >= {"link_base", *(f"link{i}" for i in range(1, 8)), "suction_cup"}
