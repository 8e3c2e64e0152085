"""The disk cache keeps a cell's meshes and robot transforms (``<key>.meshes.npz``).

A re-plan from the CLI then skips the URDF, the mesh files and the forward kinematics. The
cell it builds must be the one a fresh load builds, bit for bit, and any change to a file the
meshes came from (or damage to the entry) must send it back to the files.
"""

import os
import shutil

import numpy as np
import pytest

from conftest import arm2_variant

from camplace.cell import cellfile
from camplace.io.cache import DiskCache
from camplace.cell.cellfile import load_cell
from camplace.errors import CellError


def _same_cell(a, b):
    assert [h.name for h in a.hazards] == [h.name for h in b.hazards]
    for x, y in zip(a.hazards, b.hazards):
        assert np.array_equal(x.vertices, y.vertices) and np.array_equal(x.faces, y.faces)
    assert [m.name for m in a.static] == [m.name for m in b.static]
    for x, y in zip(a.static, b.static):
        assert np.array_equal(x.vertices, y.vertices) and np.array_equal(x.faces, y.faces)
    assert np.array_equal(a.times, b.times)


def _count_reads(monkeypatch):
    reads = []
    real = cellfile.robot_parts

    def counting(*args, **kw):
        reads.append(1)
        return real(*args, **kw)

    monkeypatch.setattr(cellfile, "robot_parts", counting)
    return reads


def test_warm_load_gives_the_same_cell(tmp_path, data_dir, monkeypatch):
    reads = _count_reads(monkeypatch)
    cache = DiskCache(tmp_path / "cache")
    cold = load_cell(data_dir / "arm2_cell.toml", cache=cache)
    (entry,) = (tmp_path / "cache").glob("*.meshes.npz")
    warm = load_cell(data_dir / "arm2_cell.toml", cache=DiskCache(tmp_path / "cache"))
    assert len(reads) == 1
    _same_cell(cold, warm)
    _same_cell(cold, load_cell(data_dir / "arm2_cell.toml"))
    assert entry.is_file()


def test_ur3_warm_load_gives_the_same_cell(tmp_path, monkeypatch):
    from pathlib import Path

    cell_path = Path(__file__).parents[1] / "sample_scenes" / "ur3_cell" / "cell.toml"
    reads = _count_reads(monkeypatch)
    cold = load_cell(cell_path, cache=DiskCache(tmp_path / "c"))
    warm = load_cell(cell_path, cache=DiskCache(tmp_path / "c"))
    assert len(reads) == 1
    _same_cell(cold, warm)


def test_an_edited_urdf_is_read_again(tmp_path, monkeypatch):
    cell = arm2_variant(tmp_path, "step = 0.5", "step = 0.5")
    reads = _count_reads(monkeypatch)
    first = load_cell(cell, cache=DiskCache(tmp_path / "cache"))
    urdf = tmp_path / "arm2.urdf"
    text = urdf.read_text()
    assert 'length="0.4"' in text or "0.4" in text
    # Same size, new contents and mtime: a cache that only looked at sizes would miss this.
    urdf.write_text(text.replace("0.4", "0.5", 1))
    st = os.stat(urdf)
    os.utime(urdf, ns=(st.st_atime_ns, st.st_mtime_ns + 10 ** 9))
    second = load_cell(cell, cache=DiskCache(tmp_path / "cache"))
    assert len(reads) == 2
    _same_cell(second, load_cell(cell))
    assert any(not np.array_equal(a.vertices, b.vertices) for a, b in zip(first.hazards, second.hazards))


def test_a_changed_cell_file_uses_another_entry(tmp_path, monkeypatch):
    one = arm2_variant(tmp_path, "step = 0.5", "step = 0.5", name="one.toml")
    two = arm2_variant(tmp_path, "step = 0.5", "step = 0.25", name="two.toml")
    reads = _count_reads(monkeypatch)
    cache = tmp_path / "cache"
    a = load_cell(one, cache=DiskCache(cache))
    b = load_cell(two, cache=DiskCache(cache))
    assert len(reads) == 2 and a.steps != b.steps
    assert len(list(cache.glob("*.meshes.npz"))) == 2


@pytest.mark.parametrize("damage", ["truncated", "garbage", "bit_flipped"])
def test_a_damaged_entry_is_read_from_the_files(damage, tmp_path, data_dir, monkeypatch):
    cache = tmp_path / "cache"
    cold = load_cell(data_dir / "arm2_cell.toml", cache=DiskCache(cache))
    (entry,) = cache.glob("*.meshes.npz")
    data = entry.read_bytes()
    if damage == "truncated":
        entry.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        entry.write_bytes(b"PK\x03\x04" + os.urandom(2048))
    else:
        flipped = bytearray(data)
        flipped[len(data) // 2] ^= 0x04
        entry.write_bytes(bytes(flipped))
    reads = _count_reads(monkeypatch)
    disk = DiskCache(cache)
    again = load_cell(data_dir / "arm2_cell.toml", cache=disk)
    assert len(reads) == 1 and disk.rejected == 1
    _same_cell(cold, again)
    # The miss stored a good entry again.
    assert DiskCache(cache).get_meshes(entry.name[: -len(".meshes.npz")]) is not None


def test_a_lower_memory_limit_still_refuses_on_a_hit(tmp_path, data_dir):
    cache = tmp_path / "cache"
    load_cell(data_dir / "arm2_cell.toml", cache=DiskCache(cache))
    with pytest.raises(CellError, match="memory"):
        load_cell(data_dir / "arm2_cell.toml", overrides={"memory_limit_gb": 1e-6}, cache=DiskCache(cache))


def test_a_read_only_cache_still_loads(tmp_path, data_dir):
    cache = tmp_path / "ro"
    cache.mkdir()
    os.chmod(cache, 0o555)
    try:
        if os.access(cache / "x", os.W_OK) or os.geteuid() == 0:
            # root writes anyway; make the folder unusable another way
            shutil.rmtree(cache)
            cache.write_text("a file, not a folder")
        disk = DiskCache(cache, warn=lambda m: None)
        disk.check()
        cell = load_cell(data_dir / "arm2_cell.toml", cache=disk)
        _same_cell(cell, load_cell(data_dir / "arm2_cell.toml"))
    finally:
        if cache.is_dir():
            os.chmod(cache, 0o755)


def test_a_camera_count_change_reuses_the_importance_map(tmp_path, data_dir, monkeypatch):
    """plan → the same cell with fewer cameras: eqs. 1–5 are not computed again, and the plan is
    the one computed without any cache; a changed importance setting computes them anew."""
    from camplace import pipeline
    from camplace.cli import main

    computed = []
    real = pipeline.importance_for

    def counting(*args, **kw):
        computed.append(1)
        return real(*args, **kw)

    monkeypatch.setattr(pipeline, "importance_for", counting)
    cell = data_dir / "arm2_cell.toml"
    cache = tmp_path / "cache"
    assert main(["plan", str(cell), "--out", str(tmp_path / "a"), "--cache-dir", str(cache), "--quiet"]) == 0
    assert main(["plan", str(cell), "--out", str(tmp_path / "b"), "--cache-dir", str(cache), "--quiet",
                 "--max-cameras", "1"]) == 0
    assert len(computed) == 1
    assert main(["plan", str(cell), "--out", str(tmp_path / "c"), "--no-cache", "--quiet", "--max-cameras", "1"]) == 0
    import json

    cached = json.loads((tmp_path / "b" / "plan.json").read_text())
    fresh = json.loads((tmp_path / "c" / "plan.json").read_text())
    assert cached["cameras"] == fresh["cameras"] and cached["coverage"] == fresh["coverage"]
    changed = arm2_variant(tmp_path, "[importance]", "[importance]\nw_v = 2.5")
    assert main(["plan", str(changed), "--out", str(tmp_path / "d"), "--cache-dir", str(cache), "--quiet"]) == 0
    assert len(computed) == 3                     # the --no-cache run and the changed weights
    assert len(list(cache.glob("*.importance.npz"))) == 2
