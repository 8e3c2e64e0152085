"""core.pipeline.importance_cell (no sight lines) and no_camera_reasons (why a plan is empty)."""

import dataclasses
from pathlib import Path

import numpy as np

from camplace import pipeline
from camplace.cell.cellfile import load_cell
from camplace.cell.workcell import MountVolume

CELL = Path(__file__).parent / "data" / "arm2_cell.toml"


def _with_mounts(cell, *mounts):
    return dataclasses.replace(cell, mount_volumes=tuple(MountVolume(*m) for m in mounts))


def test_importance_cell_is_the_plans_importance_without_sight_lines():
    cell = load_cell(CELL)
    prepared, imp = pipeline.importance_cell(cell)
    assert prepared.table is None   # nothing traced
    run = pipeline.plan_cell(cell)
    np.testing.assert_array_equal(imp.importance, run.importance.importance)
    assert float(imp.importance.max()) > 0


def test_a_mount_volume_inside_the_table_is_named_with_the_table():
    # table: x, y in ±0.6, z 0 … 0.2; the box holds 5 × 1 × 1 candidates at 0.2 m spacing
    cell = _with_mounts(load_cell(CELL), ("front", (-0.4, -0.5, 0.05), (0.4, -0.4, 0.15), 0.2))
    run = pipeline.plan_cell(cell)
    assert len(run.plan.cameras) == 0
    assert pipeline.no_camera_reasons(run) == [
        "none of the 5 candidates of 'front' sees any importance: they lie inside 'table'"]
    assert pipeline.no_camera_reasons(run, {"front": "Mount front", "table": "Table"}) == [
        "none of the 5 candidates of 'Mount front' sees any importance: they lie inside 'Table'"]


def test_partly_inside_and_out_of_range_volumes_say_so():
    # 'low': x from -0.8 to 0.8 at 0.4 m, 5 candidates, the 3 with |x| < 0.6 inside the table; the
    # two outside see the arm with the D435's 10 m range, nothing with 0.11 m
    cell = load_cell(CELL)
    cell = _with_mounts(dataclasses.replace(cell, camera=dataclasses.replace(cell.camera, far=0.11)),
                        ("low", (-0.8, 0.0, 0.1), (0.8, 0.0, 0.1), 0.4))
    run = pipeline.plan_cell(cell)
    assert len(run.plan.cameras) == 0
    assert pipeline.no_camera_reasons(run) == [
        "none of the 5 candidates of 'low' sees any importance: 3 lie inside 'table', the others' sight lines "
        "are blocked or the hazard lies beyond the camera's 0.11 m depth range"]
