"""Helpers of the Blender tests: locating, building and describing the extension zips.

No ``bpy`` import at module level: conftest.py must set HOME before Blender is first imported.
"""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
DIST = REPO / "dist"
MANIFEST = REPO / "blender_manifest.toml"
WHEELS_LOCK = REPO / "scripts" / "wheels.lock.json"
ADDON_REPO = "user_default"


def manifest() -> dict:
    return tomllib.loads(MANIFEST.read_text())


def addon_module() -> str:
    return f"bl_ext.{ADDON_REPO}.{manifest()['id']}"


def installed(module: str):
    """A module of the installed extension, e.g. ``installed("core.pipeline")`` or
    ``installed("camplace_addon.ui.ops")``: the very objects the registered add-on uses (needs the
    ``installed_extension`` fixture)."""
    return importlib.import_module(f"{addon_module()}.{module}")


class Installed:
    """``Installed("core").pipeline`` → :func:`installed` ``("core.pipeline")``."""

    def __init__(self, package: str):
        self._package = package

    def __getattr__(self, name: str):
        module = installed(f"{self._package}.{name}")
        # a subpackage (core.io, core.cell, ...) gives the same accessor one level down
        return Installed(f"{self._package}.{name}") if hasattr(module, "__path__") else module


def blender_ext_cli() -> Path:
    """Blender's extension command line tool, as shipped in the bpy wheel."""
    import bpy

    path = Path(bpy.utils.system_resource("SCRIPTS")) / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"
    assert path.is_file(), path
    return path


def _sources() -> list[Path]:
    files = [REPO / "__init__.py", REPO / "LICENSE", MANIFEST]
    for package in ("camplace_addon", "core"):
        files += [p for p in (REPO / package).rglob("*") if p.is_file() and "__pycache__" not in p.parts]
    files += [REPO / w for w in manifest().get("wheels", [])]
    return files


def ensure_built_zip(platform: str) -> Path:
    """dist/<id>-<version>-<platform>.zip, rebuilt as `make extension` does when missing or stale."""
    m = manifest()
    zip_path = DIST / f"{m['id']}-{m['version']}-{platform.replace('-', '_')}.zip"
    if zip_path.exists() and zip_path.stat().st_mtime >= max(p.stat().st_mtime for p in _sources() if p.exists()):
        return zip_path
    run = dict(check=True, cwd=REPO, capture_output=True, text=True)
    try:
        if subprocess.run([sys.executable, "scripts/fetch_wheels.py", "--check"], cwd=REPO).returncode:
            subprocess.run([sys.executable, "scripts/fetch_wheels.py"], **run)
        DIST.mkdir(exist_ok=True)
        subprocess.run([sys.executable, str(blender_ext_cli()), "build", "--source-dir", str(REPO),
                        "--output-dir", str(DIST), "--split-platforms"], **run)
        subprocess.run([sys.executable, str(blender_ext_cli()), "validate", str(zip_path)], **run)
    except subprocess.CalledProcessError as ex:
        pytest.fail(f"building the extension failed: {ex.cmd}\n{ex.stdout}\n{ex.stderr}")
    return zip_path


def locked_wheels(platform: str, python: str) -> dict[str, str]:
    """{distribution dir name prefix: version} of the wheels bundled for one target."""
    lock = json.loads(WHEELS_LOCK.read_text())
    out = {}
    for name, info in lock["wheels"].items():
        if f"{platform}/{python}" in info["targets"]:
            dist, version = name.split("-")[:2]
            out[dist] = version
    return out
