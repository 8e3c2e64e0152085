"""No module of the core (package ``camplace``, core/) or of the add-on (camplace_addon/) imports
another that imports it back, directly or through others.

Every ``*.py`` is parsed with :mod:`ast` — nothing is imported. Imports at module level and
inside functions or classes both count (a function-level import only hides a cycle until that
function runs); imports under ``if TYPE_CHECKING:`` do not (annotations only, never executed).
An edge goes to the module an import executes: ``from .x import y`` is an edge to ``x.y`` when
``y`` is a submodule and to ``x`` otherwise; ``import a.b.c`` an edge to ``a.b.c``. In the
extension the repository root is the package and core/ its subpackage ``core`` beside
camplace_addon/: the add-on's ``from ..core import x`` reaches the core, so ``core`` maps onto
``camplace``. Dynamic imports (``importlib.import_module``) are not edges.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: (source folder, the package name its modules are imported as)
PACKAGES = {"core": (ROOT / "core", "camplace"), "add-on": (ROOT / "camplace_addon", "camplace_addon")}
#: Names a package is reached by from beside it in the extension (its root package holds both).
ALIASES = {"core": "camplace"}


def module_files(folder: Path, package: str) -> dict:
    """{dotted module name: file} of every ``*.py`` below ``folder`` (``__init__.py`` is its package)."""
    out = {}
    for path in sorted(folder.rglob("*.py")):
        parts = path.relative_to(folder).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join((package, *parts))] = path
    return out


def _type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
           (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(node: ast.AST):
    """Import statements anywhere under ``node``, except in the bodies of ``if TYPE_CHECKING:``
    (their ``else:`` branches run and count)."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, (ast.Import, ast.ImportFrom)):
            yield child
        if isinstance(child, ast.If) and _type_checking(child.test):
            for other in child.orelse:
                if isinstance(other, (ast.Import, ast.ImportFrom)):
                    yield other
                yield from _imports(other)
            continue
        yield from _imports(child)


def _alias(name: str) -> str:
    for prefix, target in ALIASES.items():
        if name == prefix or name.startswith(prefix + "."):
            return target + name[len(prefix):]
    return name


def _known(name: str, modules) -> str | None:
    """The longest prefix of a dotted name that is one of ``modules`` (None: outside them)."""
    name = _alias(name)
    while name:
        if name in modules:
            return name
        name = name.rpartition(".")[0]
    return None


def import_edges(files: dict, others=()) -> dict:
    """{module: {imported module: [line numbers]}} of the modules of ``files`` (see the module
    docstring), into each other and into ``others`` (names of modules parsed elsewhere)."""
    modules = set(files) | set(others)
    edges = defaultdict(lambda: defaultdict(list))
    for module, path in files.items():
        is_package = path.name == "__init__.py"
        package = module if is_package else module.rpartition(".")[0]
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in _imports(tree):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                if node.level:
                    base = package.split(".")
                    # above the top package is the extension's root package, which has no name here
                    base = base[:max(0, len(base) - (node.level - 1))]
                    origin = ".".join(base + ([node.module] if node.module else []))
                else:
                    origin = node.module
                for a in node.names:
                    if not origin:                       # `from ... import core` at the extension root
                        targets.append(a.name)
                        continue
                    sub = _known(f"{origin}.{a.name}", modules)
                    # `from origin import name`: the submodule origin.name when there is one, else origin
                    targets.append(f"{origin}.{a.name}" if sub == _alias(f"{origin}.{a.name}") else origin)
            for target in targets:
                found = _known(target, modules)
                if found is not None and found != module:
                    edges[module][found].append(node.lineno)
    return edges


def cycles(edges: dict) -> list:
    """The strongly connected components of more than one module (each a sorted list), sorted."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):        # Tarjan; the graphs here are a few hundred modules deep at most
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    nodes = sorted(set(edges) | {w for targets in edges.values() for w in targets})
    for v in nodes:
        if v not in index:
            visit(v)
    return sorted(out)


def describe(component: list, edges: dict, files: dict) -> str:
    """One cycle's modules and the import lines that join them (file:line), for the failure message."""
    inside = set(component)
    lines = [f"cycle of {len(component)} modules: {' ↔ '.join(component)}"]
    for module in component:
        for target, linenos in sorted(edges.get(module, {}).items()):
            if target in inside:
                where = files[module].relative_to(ROOT) if files[module].is_relative_to(ROOT) else files[module]
                lines.append(f"    {module} imports {target} ({where}:{', '.join(map(str, linenos))})")
    return "\n".join(lines)


def _check(folder: Path, package: str, others=()):
    files = module_files(folder, package)
    assert len(files) > 10, f"found only {len(files)} modules under {folder}"
    edges = import_edges(files, others)
    found = cycles(edges)
    assert not found, "import cycles:\n" + "\n".join(describe(c, edges, files) for c in found)
    return files, edges


def test_core_has_no_import_cycle():
    files, edges = _check(*PACKAGES["core"])
    # the graph is real: the stages import the greedy selection, the CLI the pipeline
    assert "camplace.selection.greedy" in edges["camplace.stages"]
    assert "camplace.pipeline" in edges["camplace.cli"]


def test_addon_has_no_import_cycle():
    # The core imports nothing of the add-on, so edges into it close no cycle; they are kept to
    # show that ``from ..core import x`` resolves.
    core = module_files(*PACKAGES["core"])
    files, edges = _check(*PACKAGES["add-on"], others=core)
    assert "camplace.pipeline" in edges["camplace_addon.compute"]
    assert "camplace_addon.ui.ops" in edges["camplace_addon"]         # registration


# --- the graph builder itself, on small packages written here


def _package(tmp_path: Path, sources: dict) -> dict:
    for name, text in sources.items():
        path = tmp_path / "pkg" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return module_files(tmp_path / "pkg", "pkg")


def test_detects_a_cycle_through_a_function_level_import(tmp_path):
    files = _package(tmp_path, {
        "__init__.py": "",
        "a.py": "from .b import thing\n",
        "b.py": "def thing():\n    from .sub import c\n    return c\n",
        "sub/__init__.py": "",
        "sub/c.py": "from .. import a\n",
        "d.py": "from .a import thing\n",
    })
    edges = import_edges(files)
    assert dict(edges["pkg.b"]) == {"pkg.sub.c": [2]}          # `from .sub import c`: c is a submodule
    assert dict(edges["pkg.sub.c"]) == {"pkg.a": [1]}          # `from .. import a`: a is a submodule
    assert dict(edges["pkg.a"]) == {"pkg.b": [1]}              # `from .b import thing`: an attribute of b
    assert cycles(edges) == [["pkg.a", "pkg.b", "pkg.sub.c"]]  # d imports into the cycle, is not part of it
    text = describe(cycles(edges)[0], edges, files)
    assert "pkg.b imports pkg.sub.c (" in text and "b.py:2)" in text


def test_type_checking_imports_do_not_count_but_absolute_and_else_do(tmp_path):
    files = _package(tmp_path, {
        "__init__.py": "from . import a\n",
        "a.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .b import B\n",
        "b.py": "import typing\nif typing.TYPE_CHECKING:\n    import pkg.a\nelse:\n    import pkg.c.x\n",
        "c.py": "import pkg.b as b\nimport os, numpy\n",
    })
    edges = import_edges(files)
    assert "pkg.a" not in edges and dict(edges["pkg"]) == {"pkg.a": [1]}
    assert dict(edges["pkg.b"]) == {"pkg.c": [5]}              # pkg.c.x is an attribute: the module is pkg.c
    assert dict(edges["pkg.c"]) == {"pkg.b": [1]}              # os, numpy: outside the package
    assert cycles(edges) == [["pkg.b", "pkg.c"]]


def test_the_addon_core_alias():
    files = module_files(ROOT / "core", "camplace")
    assert _known("core.selection.greedy.PaperGreedy", files) == "camplace.selection.greedy"
    assert _known("numpy.linalg", files) is None

