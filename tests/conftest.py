"""Shared builders for small, hand-checkable work cells, the fixtures several test files use,
and ``--order``: run the tests of each file reversed or shuffled, to show that none depends on
another having run first (``pytest tests --order shuffle:7``)."""

import random
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh

from camplace.cell.cellfile import load_cell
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


def pytest_addoption(parser):
    parser.addoption("--order", default="file", metavar="ORDER",
                     help="the order of the tests inside each file: 'file' (as collected), 'reverse', or "
                          "'shuffle[:SEED]'; files keep their order, so module fixtures are set up once")


def pytest_collection_modifyitems(config, items):
    order = config.getoption("--order", "file")
    if order == "file":
        return
    kind, _, seed = order.partition(":")
    if kind not in ("reverse", "shuffle") or (seed and not seed.isdigit()) or (kind == "reverse" and seed):
        raise pytest.UsageError(f"--order {order}: use 'file', 'reverse' or 'shuffle[:SEED]' (SEED a whole number)")
    rng = random.Random(int(seed or 0))
    files = {}
    for item in items:
        files.setdefault(item.path, []).append(item)
    items[:] = [item for group in files.values()
                for item in (group[::-1] if kind == "reverse" else rng.sample(group, len(group)))]


@pytest.fixture(scope="module")
def coarse(request):
    """(cell, prepared, importance) of the module's ``COARSE`` cell file, planned with 2 threads."""
    from camplace.stages import importance_for, prepare

    path = getattr(request.module, "COARSE", None)
    if path is None:
        raise pytest.UsageError(f"{request.module.__name__}: the coarse fixture needs COARSE = <cell file> in the module")
    cell = load_cell(path, {"threads": 2})
    prepared = prepare(cell)
    return cell, prepared, importance_for(prepared)


@pytest.fixture(scope="module")
def planned(coarse):
    """paper-greedy's plan of :func:`coarse`: at most 3 cameras, target coverage 1.0."""
    from camplace.stages import plan

    _, prepared, imp = coarse
    return plan(prepared, imp, max_cameras=3, target_coverage=1.0)


def arm2_variant(tmp_path, old, new, name="cell.toml"):
    """A copy of tests/data/arm2_cell.toml (with its URDF) in ``tmp_path`` with ``old`` replaced by ``new``."""
    text = (DATA / "arm2_cell.toml").read_text()
    assert old in text, old
    shutil.copy(DATA / "arm2.urdf", tmp_path / "arm2.urdf")
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path
