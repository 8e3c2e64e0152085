"""The zips `make -f mk/blender.mk extension` builds: content, wheel split, manifest in sync."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from .helpers import REPO, WHEELS_LOCK, blender_ext_cli, ensure_built_zip

PLATFORMS = ("linux-x64", "windows-x64", "macos-arm64", "macos-x64")


def load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def fetch_wheels():
    return load(REPO / "scripts" / "fetch_wheels.py", "camplace_fetch_wheels")


@pytest.fixture(scope="module")
def blender_ext():
    return load(blender_ext_cli(), "camplace_blender_ext")


@pytest.fixture(scope="module")
def lock() -> dict:
    return json.loads(WHEELS_LOCK.read_text())


def test_manifest_and_wheels_match_the_lock(extension_zip):
    proc = subprocess.run([sys.executable, "scripts/fetch_wheels.py", "--check"], cwd=REPO,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_our_platform_split_is_blenders(fetch_wheels, blender_ext, lock):
    for name in lock["wheels"]:
        platform_tag = name[:-len(".whl")].split("-")[-1]
        theirs = {p for p in PLATFORMS
                  if blender_ext.blender_platform_compatible_with_wheel_platform(p, platform_tag)}
        assert fetch_wheels.wheel_blender_platforms(name) == theirs, name


def expected_sources() -> set[str]:
    names = {"__init__.py", "blender_manifest.toml", "LICENSE"}
    for package in ("camplace_addon", "core"):
        for path in (REPO / package).rglob("*"):
            rel = path.relative_to(REPO)
            if (path.is_file() and "__pycache__" not in rel.parts and path.suffix != ".pyc"
                    and not any(part.startswith(".") for part in rel.parts)):
                names.add(rel.as_posix())
    return names


@pytest.mark.parametrize("platform", PLATFORMS)
def test_zip_holds_exactly_the_sources_and_its_wheels(platform, lock):
    zip_path = ensure_built_zip(platform)
    with zipfile.ZipFile(zip_path) as zf:
        names = set(zf.namelist())
    wheels = {f"wheels/{n}" for n, info in lock["wheels"].items()
              if any(t.startswith(platform + "/") for t in info["targets"])}
    assert names == expected_sources() | wheels
    # One wheel per distribution and Python version: pure wheels once, binary ones per Python.
    for python in lock["python_versions"]:
        per_python = [n for n, info in lock["wheels"].items() if f"{platform}/{python}" in info["targets"]]
        dists = [n.split("-")[0].lower() for n in per_python]
        assert sorted(dists) == sorted({d.lower().replace("-", "_") for d in lock["pins"]}), (platform, python)


def test_exclude_patterns_leave_out_caches_and_hidden_files():
    """The manifest's patterns, through the builder's own matcher: byte-code caches and hidden
    files inside the packages stay out whatever is lying in the tree."""
    import importlib.util
    import tomllib

    spec = importlib.util.spec_from_file_location("camplace_blender_ext", blender_ext_cli())
    ext = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ext)
    patterns = tomllib.loads((REPO / "blender_manifest.toml").read_text())["build"]["paths_exclude_pattern"]
    match = ext.PathPatternMatch(patterns)
    kept = ["__init__.py", "LICENSE", "core/", "core/visibility/sight_lines.py", "camplace_addon/", "camplace_addon/live.py",
            "camplace_addon/font_atlas.npz"]
    dropped = ["core/__pycache__/", "core/__pycache__/sight_lines.cpython-311.pyc", "camplace_addon/__pycache__/",
               "camplace_addon/x.pyc", "core/.hidden", "tests/", "README.md", "benchmarks/", ".git/", "dist/"]
    assert [p for p in kept if match.test_path(p)] == []
    assert [p for p in dropped if not match.test_path(p)] == []
