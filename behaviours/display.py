"""Render a tree: ASCII for terminals and logs, DOT for graphviz.

Every function takes a :class:`py_trees.trees.BehaviourTree`, a root
behaviour, or a :class:`proprio.tasks.plan.Plan` (built with :func:`tree_for_display`,
calibration steps shown as a placeholder leaf).
"""

from __future__ import annotations

from pathlib import Path

import py_trees

from proprio.behaviours.builder import build_root
from proprio.tasks.plan import CalibrationSpec, Plan

__all__ = [
    "SYMBOL_KEY",
    "ascii_tree",
    "dot_source",
    "dot_tree",
    "symbol_key",
    "tree_for_display",
    "unicode_tree",
    "write_dot",
]

Renderable = py_trees.trees.BehaviourTree | py_trees.behaviour.Behaviour | Plan

#: What each symbol of :func:`ascii_tree` means, in the order a reader meets them.
SYMBOL_KEY: tuple[tuple[str, str], ...] = (
    ("{-}", "sequence: runs its children in order until one fails; resumes where it was"),
    ("[-]", "sequence: runs its children in order until one fails; starts over every tick"),
    ("{o}", "selector: tries its children in order until one succeeds; resumes where it was"),
    ("[o]", "selector: tries its children in order until one succeeds; starts over every tick"),
    ("/_/", "parallel: ticks all its children together"),
    (
        "-^-",
        "decorator: changes what its one child reports (an inverter swaps success and "
        "failure; iterate turns a finished update into: go on)",
    ),
    ("-->", "leaf: one action (a move, a measurement, an update) or one check"),
)


def _placeholder(spec: CalibrationSpec) -> py_trees.behaviour.Behaviour:
    return py_trees.behaviours.Dummy(name=f"Calibration {spec.kind}")


def tree_for_display(plan: Plan) -> py_trees.behaviour.Behaviour:
    """The root of ``plan``'s tree, calibration steps as placeholder leaves."""
    return build_root(plan, calibration_factory=_placeholder)


def _root(x: Renderable) -> py_trees.behaviour.Behaviour:
    if isinstance(x, Plan):
        return tree_for_display(x)
    return x.root if isinstance(x, py_trees.trees.BehaviourTree) else x


def ascii_tree(tree: Renderable, *, show_status: bool = False) -> str:
    """The tree as ASCII art (with each node's status when ``show_status``)."""
    return py_trees.display.ascii_tree(_root(tree), show_status=show_status)


def symbol_key(text: str) -> str:
    """The lines of :data:`SYMBOL_KEY` for the symbols that occur in ``text`` (an ASCII tree)."""
    used = [(sym, meaning) for sym, meaning in SYMBOL_KEY if f"{sym} " in text]
    return "\n".join(["key:"] + [f"  {sym}  {meaning}" for sym, meaning in used])


def unicode_tree(tree: Renderable, *, show_status: bool = False) -> str:
    """The tree with unicode box symbols."""
    return py_trees.display.unicode_tree(_root(tree), show_status=show_status)


def dot_tree(
    tree: Renderable, *, collapse_decorators: bool = False, name: str | None = None
) -> str:
    """The tree as graphviz DOT text (py_trees' rendering; needs pydot).

    ``name``: the graph's name (default: a plan's name, else the root's).
    """
    root = _root(tree)
    graph = py_trees.display.dot_tree(root, collapse_decorators=collapse_decorators)
    graph.set_name(name or (tree.name if isinstance(tree, Plan) else root.name))
    return str(graph.to_string())


#: Alias of :func:`dot_tree`.
dot_source = dot_tree


def write_dot(tree: Renderable, path: Path | str) -> Path:
    """Write :func:`dot_tree` to ``path`` (render with ``dot -Tsvg``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(dot_tree(tree), encoding="utf-8")
    return path
