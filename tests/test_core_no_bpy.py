"""core/ (installed and imported as ``camplace``) never needs Blender: no bpy, mathutils or
bpy_extras import anywhere under core/, it imports with a bpy that refuses to load, and the
source folder name ``core`` is not importable from the project's environment."""

import ast
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CORE = REPO / "core"
BLENDER_MODULES = {"bpy", "mathutils", "bpy_extras", "bmesh", "gpu", "addon_utils"}
CORE_FILES = sorted(CORE.rglob("*.py"))


def _blender_imports(path: Path, root: Path = REPO) -> list[str]:
    """``file:line: statement`` for each import of a Blender module in one source file."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = []
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            # __import__("bpy"), importlib.import_module("bpy")
            func = node.func
            fname = func.id if isinstance(func, ast.Name) else func.attr if isinstance(func, ast.Attribute) else ""
            if fname in ("__import__", "import_module"):
                names = [node.args[0].value]
        for name in names:
            if name.split(".")[0] in BLENDER_MODULES:
                found.append(f"{path.relative_to(root)}:{node.lineno}: {ast.unparse(node)}")
    return found


def test_core_has_python_files():
    assert CORE / "__init__.py" in CORE_FILES and len(CORE_FILES) > 5, CORE_FILES


def test_no_blender_imports_in_core():
    found = [hit for path in CORE_FILES for hit in _blender_imports(path)]
    assert not found, "core/ must not import Blender modules:\n" + "\n".join(found)


def test_the_checker_sees_each_import_form(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text(textwrap.dedent("""\
        import os, bpy
        from mathutils import Vector
        import bpy_extras.io_utils as io
        def f():
            import importlib
            return importlib.import_module("bpy"), __import__("bmesh")
        from .bpy import x   # a relative module of that name is fine
    """))
    found = sorted(_blender_imports(bad, tmp_path), key=lambda h: int(h.split(":")[1]))
    hits = [h.split(": ", 1)[1] for h in found]
    assert hits == ["import os, bpy", "from mathutils import Vector", "import bpy_extras.io_utils as io",
                    "importlib.import_module('bpy')", "__import__('bmesh')"], hits


def _run(code, cwd, env=None):
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300)


def test_camplace_imports_with_a_bpy_that_refuses(tmp_path):
    """Every camplace module imports while bpy, mathutils and bpy_extras raise on import."""
    fake = tmp_path / "fake_blender"
    fake.mkdir()
    for name in ("bpy", "mathutils", "bpy_extras"):
        (fake / f"{name}.py").write_text(f"raise RuntimeError('camplace imported {name}')\n")
    env = dict(os.environ, PYTHONPATH=str(fake))
    code = textwrap.dedent("""\
        import importlib, pkgutil, sys
        try:
            import bpy
        except RuntimeError:
            pass
        else:
            raise SystemExit("the fake bpy did not raise")
        sys.modules.pop("bpy", None)
        import camplace
        names = [m.name for m in pkgutil.walk_packages(camplace.__path__, "camplace.")
                 if m.name != "camplace.__main__"]   # runs the CLI
        for name in names:
            importlib.import_module(name)
        bad = sorted(m for m in ("bpy", "mathutils", "bpy_extras") if m in sys.modules)
        assert not bad, bad
        print(len(names), "modules")
    """)
    r = _run(code, cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert int(r.stdout.split()[0]) >= 10, r.stdout


@pytest.mark.parametrize("cwd", ["/tmp", None])
def test_import_core_fails_and_camplace_works(cwd, tmp_path):
    """From outside the repository (/tmp and a fresh folder) only the installed name works."""
    cwd = cwd or tmp_path
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = _run("import core", cwd=cwd, env=env)
    assert r.returncode != 0 and "ModuleNotFoundError: No module named 'core'" in r.stderr, (r.returncode, r.stderr)
    r = _run("import camplace, pathlib; print(pathlib.Path(camplace.__file__).resolve())", cwd=cwd, env=env)
    assert r.returncode == 0, r.stderr
    assert Path(r.stdout.strip()) == CORE / "__init__.py" or "site-packages" in r.stdout, r.stdout
