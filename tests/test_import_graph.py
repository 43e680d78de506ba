"""No module-level import cycle among the project's modules.

The graph has an edge A -> B for every module-level ``import``/``from ...
import`` in A that names B (a name imported from a package counts as that
package, or as its submodule when one of that name exists), plus A -> P for
each parent package P of B outside A's own package: importing
``proprio.sensing.rig`` runs ``proprio/sensing/__init__.py`` first.  Imports
under ``if TYPE_CHECKING:`` and inside functions are not edges.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: folder -> the package it installs as
FOLDERS = {
    "proprio": "proprio",
    "behaviours": "proprio.behaviours",
    "drivers": "proprio.drivers",
    "sensing": "proprio.sensing",
    "tasks": "proprio.tasks",
}


def _modules(root: Path) -> dict[str, Path]:
    mods: dict[str, Path] = {}
    for folder, pkg in FOLDERS.items():
        for path in (root / folder).rglob("*.py"):
            parts = list(path.relative_to(root / folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join([pkg, *parts])] = path
    return mods


def _imported(path: Path, name: str) -> set[str]:
    out: set[str] = set()
    is_pkg = path.name == "__init__.py"

    def visit(body: list[ast.stmt]) -> None:
        for node in body:
            if isinstance(node, ast.If):
                if isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
                    continue
                visit(node.body)
                visit(node.orelse)
            elif isinstance(node, ast.Try):
                visit(node.body)
                for handler in node.handlers:
                    visit(handler.body)
                visit(node.orelse)
                visit(node.finalbody)
            elif isinstance(node, ast.Import):
                out.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                module = node.module or ""
                if node.level:
                    base = name.split(".") if is_pkg else name.split(".")[:-1]
                    base = base[: len(base) - node.level + 1]
                    module = ".".join(base + ([node.module] if node.module else []))
                out.add(module)
                out.update(f"{module}.{a.name}" for a in node.names)

    visit(ast.parse(path.read_text()).body)
    return out


def import_graph(root: Path) -> dict[str, set[str]]:
    mods = _modules(root)
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        deps: set[str] = set()
        for target in _imported(path, name):
            while target and target not in mods:
                target = target.rpartition(".")[0]
            if not target or target == name:
                continue
            deps.add(target)
            parent = target.rpartition(".")[0]
            while parent:
                if parent in mods and not name.startswith(parent + "."):
                    deps.add(parent)
                parent = parent.rpartition(".")[0]
        graph[name] = deps - {name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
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
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return found


def test_the_project_has_no_module_level_import_cycle() -> None:
    graph = import_graph(ROOT)
    assert len(graph) > 60, "the scan found too few modules"
    assert cycles(graph) == []


def test_the_scan_finds_a_cycle_through_a_package_init(tmp_path: Path) -> None:
    """Guard against a scan that cannot fail: sensing.sensor -> drivers.base ->
    sensing.rig runs sensing/__init__, which imports sensing.sensor."""
    for folder in FOLDERS:
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "__init__.py").write_text("")
    (tmp_path / "sensing" / "__init__.py").write_text("from proprio.sensing.sensor import S\n")
    (tmp_path / "sensing" / "sensor.py").write_text("from proprio.drivers.base import D\n")
    (tmp_path / "sensing" / "rig.py").write_text("R = 1\n")
    (tmp_path / "drivers" / "base.py").write_text("from proprio.sensing.rig import R\n")
    (found,) = cycles(import_graph(tmp_path))
    assert found == ["proprio.drivers.base", "proprio.sensing", "proprio.sensing.sensor"]
