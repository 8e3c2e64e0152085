"""Tier 1 of the Blender tests: Blender as a Python module (``bpy`` from PyPI).

Run with ``.venv-bpy/bin/python -m pytest tests/blender`` (``make -f mk/blender.mk test-blender``).
Where ``bpy`` cannot be imported, each test module of this directory is reported as skipped
without being imported (test modules may ``import bpy`` at the top), so ``pytest`` run with the
core's interpreter stays green (exit 0, "N skipped").

Blender reads and writes its user configuration (preferences, installed extensions, their wheels)
under ``$HOME/.config/blender/<version>``.  Before ``bpy`` is imported, ``HOME`` (and ``XDG_*``)
point to a fresh temporary folder that is removed when the interpreter exits (set
``CAMPLACE_KEEP_BPY_HOME=1`` to keep it); the user's own Blender setup is never touched.
"""

from __future__ import annotations

import atexit
import importlib.util
import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

from .helpers import ADDON_REPO, REPO, Installed, addon_module, ensure_built_zip, locked_wheels

ARM2_CELL = REPO / "tests" / "data" / "arm2_cell.toml"


def _isolate_home() -> str:
    home = tempfile.mkdtemp(prefix="camplace-bpy-home-")
    if not os.environ.get("CAMPLACE_KEEP_BPY_HOME"):
        # Registered before bpy is imported, so it runs after bpy's own exit handlers.
        atexit.register(shutil.rmtree, home, ignore_errors=True)
    os.environ["HOME"] = home
    os.environ["XDG_CONFIG_HOME"] = os.path.join(home, ".config")
    os.environ["XDG_CACHE_HOME"] = os.path.join(home, ".cache")
    os.environ["XDG_DATA_HOME"] = os.path.join(home, ".local", "share")
    for var in [v for v in os.environ if v.startswith("BLENDER_USER_")]:
        del os.environ[var]
    return home


def _import_bpy():
    if importlib.util.find_spec("bpy") is None:
        return None, None, "bpy is not installed in this interpreter"
    if "bpy" in sys.modules:
        raise RuntimeError("bpy was imported before tests/blender/conftest.py could isolate HOME")
    home = _isolate_home()
    try:
        import bpy
    except Exception as ex:  # a bpy wheel that cannot load (missing system libraries, ...)
        return None, None, f"import bpy failed: {ex!r}"
    config = os.path.realpath(bpy.utils.user_resource("CONFIG"))
    if not config.startswith(os.path.realpath(home) + os.sep):
        raise RuntimeError(f"Blender's config folder {config} is outside the temporary HOME {home}")
    return bpy, home, ""


def _drop_repository_root() -> None:
    """Blender never has the repository root on ``sys.path``, so neither do these tests (``python -m
    pytest`` from the root puts it there): ``core`` and ``camplace_addon`` are reachable only as
    the installed extension's subpackages, where the add-on's relative imports resolve."""
    root = os.path.realpath(REPO)
    sys.path[:] = [p for p in sys.path if os.path.realpath(p or os.curdir) != root]


bpy, BPY_HOME, _SKIP_REASON = _import_bpy()
if bpy is not None:
    _drop_repository_root()

if bpy is None:

    class _SkipWithoutBpy(pytest.Item):
        def runtest(self):
            pytest.skip(f"{_SKIP_REASON}; run `make -f mk/blender.mk test-blender`")

        def reportinfo(self):
            return self.path, None, f"{self.path.name}: needs bpy"

    class _ModuleWithoutBpy(pytest.File):
        """A test module of this directory, not imported: one skipped item stands for it."""

        def collect(self):
            yield _SkipWithoutBpy.from_parent(self, name="needs_bpy")

    def pytest_pycollect_makemodule(module_path, parent):
        return _ModuleWithoutBpy.from_parent(parent, path=module_path)

else:

    @pytest.fixture(scope="session")
    def bpy_home() -> str:
        """The temporary HOME of this test session."""
        return BPY_HOME

    @pytest.fixture(scope="session")
    def extension_zip() -> Path:
        """The linux-x64 zip from dist/ (built if missing or older than its sources)."""
        return ensure_built_zip("linux-x64")

    @pytest.fixture(scope="session")
    def installed_extension(extension_zip: Path) -> str:
        """Install and enable the zip as a user would; return the add-on module name.

        The preferences are saved, so a fresh Blender process (same HOME) finds it enabled.
        """
        import addon_utils

        module = addon_module()
        result = bpy.ops.extensions.package_install_files(
            filepath=str(extension_zip), repo=ADDON_REPO, enable_on_install=True
        )
        assert result == {"FINISHED"}, result
        assert addon_utils.check(module) == (True, True)
        assert bpy.ops.wm.save_userpref() == {"FINISHED"}
        return module

    @pytest.fixture(scope="session")
    def bundled_wheels() -> dict[str, str]:
        """{distribution: version} that the linux-x64 zip bundles for this Python."""
        return locked_wheels("linux-x64", "{}.{}".format(*sys.version_info[:2]))

    @pytest.fixture(scope="module")
    def addon(installed_extension: str) -> str:
        """The installed and enabled extension's module name.  A test module whose every test needs
        the add-on registered says so once: ``pytestmark = pytest.mark.usefixtures("addon")``."""
        return installed_extension

    @pytest.fixture
    def arm2(addon):
        """A fresh scene holding the imported arm2 cell (tests/data/arm2_cell.toml), with the add-on's
        session caches empty, so nothing of an earlier test's geometry is reused.  Import Cell
        removes Blender's untouched startup cube (it would hide the cell in renders)."""
        A = Installed("camplace_addon")
        A.compute.clear_cache()
        A.scene.extract._RIGID.clear()
        assert bpy.ops.camplace.import_cell(filepath=str(ARM2_CELL)) == {"FINISHED"}
        assert "Cube" not in bpy.data.objects
        return bpy.context.scene

    @pytest.fixture(autouse=True)
    def fresh_file():
        """Every test starts and ends with the factory startup file."""
        bpy.ops.wm.read_homefile(app_template="")
        yield
        bpy.ops.wm.read_homefile(app_template="")
