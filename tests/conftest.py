"""Shared builders for small, hand-checkable work cells."""

import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh

from camplace.geometry.grid import Grid
from camplace.cell.workcell import HazardBody, MountVolume, PlannerSettings, TriMesh, Workcell

DATA = Path(__file__).parent / "data"


def box_body(name, centre, size, steps=1, motion=None):
    """A box hazard, optionally moving: centre(t) = centre + motion[t]."""
    box = trimesh.creation.box(extents=size)
    verts = np.asarray(box.vertices, float) + np.asarray(centre, float)
    offsets = np.zeros((steps, 3)) if motion is None else np.asarray(motion, float)
    return HazardBody(name, verts[None] + offsets[:, None], np.asarray(box.faces))


def box_mesh(name, lo, hi):
    box = trimesh.creation.box(extents=np.subtract(hi, lo))
    box.apply_translation((np.asarray(lo) + np.asarray(hi)) / 2)
    return TriMesh(name, np.asarray(box.vertices, float), np.asarray(box.faces))


def make_cell(hazards, grid=None, steps=1, period=1.0, **kw):
    grid = grid or Grid.from_bounds((0, 0, 0), (1, 1, 1), 0.1)
    kw.setdefault("mount_volumes", (MountVolume("m", (0.5, -1.0, 0.5), (0.5, -1.0, 0.5), 0.1),))
    kw.setdefault("planner", PlannerSettings(threads=1))
    return Workcell("test", grid, np.arange(steps) * period / steps, period, tuple(hazards), **kw)


@pytest.fixture
def data_dir():
    return DATA


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: a test of 30 s or more (runs by default; -m 'not slow' skips it)")


def arm2_variant(tmp_path, old, new, name="cell.toml"):
    """A copy of tests/data/arm2_cell.toml (with its URDF) in ``tmp_path`` with ``old`` replaced by ``new``."""
    text = (DATA / "arm2_cell.toml").read_text()
    assert old in text, old
    shutil.copy(DATA / "arm2.urdf", tmp_path / "arm2.urdf")
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path
