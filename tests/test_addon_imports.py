"""The add-on's module layers, read from its source with ``ast`` (no Blender needed).

- No import cycle between the add-on's modules (function-level imports count too): a newcomer can
  read them bottom-up.
- ``scene/`` never imports the operators, panels, renders, the job runner or live coverage: those
  build on the scene, not the other way round.
- ``ui/base.py`` imports nothing else of the add-on (everything may import it), and
  ``scene/timeline.py`` and ``render/data.py`` import no ``bpy`` (plain arithmetic; worker thread).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "camplace_addon"


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(("camplace_addon",) + parts)


def _is_module(dotted: str) -> bool:
    rel = Path(*dotted.split(".")[1:]) if "." in dotted else Path()
    return (ROOT / rel).with_suffix(".py").is_file() or (ROOT / rel / "__init__.py").is_file()


def _imports(path: Path) -> tuple[set, set]:
    """(add-on modules, top-level absolute modules) that ``path`` imports, anywhere in the file."""
    name = _module_name(path)
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    inside, outside = set(), set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package[:len(package) - (node.level - 1)]
            target = ".".join(base + ([node.module] if node.module else []))
            if not target.startswith("camplace_addon"):
                continue   # the core (``...core``): not an add-on module
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                inside.add(sub if _is_module(sub) else target)
        elif isinstance(node, ast.ImportFrom):
            outside.add(node.module.split(".")[0])
        elif isinstance(node, ast.Import):
            outside.update(a.name.split(".")[0] for a in node.names)
    inside.discard(name)
    return inside, outside


GRAPH = {_module_name(p): _imports(p) for p in sorted(ROOT.rglob("*.py"))}


def _cycle() -> list | None:
    """One import cycle as a list of modules, or None."""
    state, stack = {}, []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for n in sorted(GRAPH.get(m, (set(), set()))[0]):
            if state.get(n) == "open":
                return stack[stack.index(n):] + [n]
            if n not in state:
                found = visit(n)
                if found:
                    return found
        stack.pop()
        state[m] = "done"
        return None

    for m in sorted(GRAPH):
        if m not in state:
            found = visit(m)
            if found:
                return found
    return None


def test_the_graph_is_read():
    # the parser sees the imports it must: a wrong reading would make the tests below pass vacuously
    assert "camplace_addon.jobs" in GRAPH["camplace_addon.ui.ops"][0]
    assert "camplace_addon.scene.timeline" in GRAPH["camplace_addon.scene.extract"][0]
    assert "bpy" in GRAPH["camplace_addon.scene.extract"][1]
    assert len(GRAPH) > 25


def test_no_import_cycle():
    cycle = _cycle()
    assert cycle is None, "import cycle: " + " → ".join(cycle)


def test_scene_builds_on_nothing_above_it():
    above = ("camplace_addon.ui.ops", "camplace_addon.ui.panels", "camplace_addon.ui.mobile", "camplace_addon.jobs",
             "camplace_addon.live", "camplace_addon.render", "camplace_addon.cli")
    for module, (inside, _) in GRAPH.items():
        if module.startswith("camplace_addon.scene"):
            bad = sorted(m for m in inside if m.startswith(above))
            assert not bad, f"{module} imports {', '.join(bad)}"


def test_leaves():
    assert GRAPH["camplace_addon.ui.base"][0] == set()
    for module in ("camplace_addon.scene.timeline", "camplace_addon.render.data"):
        assert not {"bpy", "mathutils", "bpy_extras"} & GRAPH[module][1], module
