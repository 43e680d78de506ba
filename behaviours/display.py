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

__all__ = ["ascii_tree", "dot_source", "dot_tree", "tree_for_display", "unicode_tree", "write_dot"]

Renderable = py_trees.trees.BehaviourTree | py_trees.behaviour.Behaviour | Plan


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


def unicode_tree(tree: Renderable, *, show_status: bool = False) -> str:
    """The tree with unicode box symbols."""
    return py_trees.display.unicode_tree(_root(tree), show_status=show_status)


def dot_tree(tree: Renderable, *, collapse_decorators: bool = False) -> str:
    """The tree as graphviz DOT text (py_trees' rendering; needs pydot)."""
    graph = py_trees.display.dot_tree(_root(tree), collapse_decorators=collapse_decorators)
    return str(graph.to_string())


#: Alias of :func:`dot_tree`.
dot_source = dot_tree


def write_dot(tree: Renderable, path: Path | str) -> Path:
    """Write :func:`dot_tree` to ``path`` (render with ``dot -Tsvg``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(dot_tree(tree), encoding="utf-8")
    return path
