"""What the page shows, kept by the server: one record, filled live or from a run directory.

:class:`RunRecord` holds plain JSON data only.  Live, it is filled from the
publisher's events (:meth:`RunRecord.apply`, which also returns what to send
to the browsers); for ``proprio view`` it is read from the run's files
(:func:`load_run_dir`).  Both end in the same :meth:`RunRecord.payload`, so
the page has one data model:

- ``meta``: task, source, driver, driver options, run options, run directory;
- ``transitions``: per planned transition its targets in the floating base
  (``cop_target_m``, ``feet_targets``) and its goals (``goals``);
- ``rig``: per shoe its plate outline and cell positions (shoe frame, m) and
  the tag ids, to draw the shoes where vision put them;
- ``tree``: the behaviour tree's nodes in ``proprio show`` order (depth,
  py_trees' ascii symbol, name, the transition it belongs to); ``statuses``
  one letter per node (S, F, R, I) and ``feedback``, node index -> message
  (a ``statuses`` message carries only the messages that changed; live only: a run
  directory holds no node statuses, the page derives the transitions' from
  the records);
- ``rows``: one compact row per search (:func:`compact_row`), in log order;
- ``histories``: cost at each base point of each transition, from the
  blackboard (live only);
- ``results``: the solved transitions (``met``/``misses`` included);
  ``summary``: summary.json once written.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any, Literal

import py_trees

from proprio.behaviours.store import to_jsonable
from proprio.live.errors import NotARunError
from proprio.live.publisher import Event, preorder

__all__ = [
    "PLAN_FILE",
    "SEARCHES_FILE",
    "SUMMARY_FILE",
    "RunRecord",
    "compact_row",
    "load_run_dir",
    "read_rows",
    "rig_view",
    "transition_view",
    "tree_view",
]

#: The run directory's files (the runner's names).
PLAN_FILE = "plan.json"
SEARCHES_FILE = "searches.jsonl"
SUMMARY_FILE = "summary.json"

Mode = Literal["live", "view"]


def compact_row(row: Mapping[str, Any], index: int) -> dict[str, Any]:
    """The fields of one ``searches.jsonl`` row the page draws; ``i`` is its place in the log."""
    m = row.get("measurement") or {}
    extra = m.get("extra") or {}
    return to_jsonable(
        {
            "i": index,
            "transition": row.get("transition"),
            "update": row.get("update"),
            "search": row.get("search"),
            "kind": row.get("kind"),
            "joint": row.get("joint"),
            "sign": row.get("sign"),
            "t": row.get("t"),
            "cost": row.get("cost"),
            "cop_error_mm": row.get("cop_error_mm"),
            "foot_error_mm": row.get("foot_error_mm"),
            "base_side": m.get("base_side"),
            "cop_base": m.get("cop_base"),
            "feet_base": m.get("feet_base"),
            "forces_n": m.get("forces_n"),
            "grf_side_n": m.get("grf_side_n"),
            "tags": m.get("tags_detected"),
            "shoe_gap_m": extra.get("shoe_gap_m"),
        }
    )


def _plain(obj: Any) -> Any:
    """A dataclass (a plan's spec) or a mapping as plain JSON data."""
    if is_dataclass(obj) and not isinstance(obj, type):
        obj = asdict(obj)
    return to_jsonable(obj)


def transition_view(spec: Any) -> dict[str, Any]:
    """A transition's name, joints, targets (floating base) and goals, from a
    :class:`~proprio.tasks.plan.TransitionSpec` or its ``plan.json`` entry."""
    d = _plain(spec)
    objective = d.get("objective") or {}
    convergence = d.get("convergence") or {}
    return {
        "name": d.get("name"),
        "joints": d.get("joints") or [],
        "base_side": objective.get("base_side"),
        "cop_target_m": objective.get("cop_target_m"),
        "feet_targets": objective.get("feet_targets") or {},
        "load_targets": objective.get("load_targets") or {},
        "goals": d.get("goals") or {},
        "cost_threshold": convergence.get("cost_threshold"),
        "max_updates": convergence.get("max_updates"),
    }


def rig_view(rig: Any) -> dict[str, Any]:
    """Shoe outlines and cell positions (shoe frame, m) and tag ids of a rig layout."""
    shoes = {}
    for side in ("left", "right"):
        shoe = rig.shoe(side)
        shoes[side] = {
            "outline": [list(p) for p in shoe.outline_m],
            "cells": shoe.cell_positions().tolist(),
            "cell_names": [c.name for c in shoe.cells],
        }
    return {"name": rig.name, "shoes": shoes, "tags": rig.tag_ids()}


def _symbol(b: py_trees.behaviour.Behaviour) -> str:
    """The ascii symbol ``proprio show`` prints before a node (py_trees' own table)."""
    symbols = py_trees.display.ascii_symbols
    if isinstance(b, py_trees.composites.Parallel):
        return symbols["parallel"]
    if isinstance(b, py_trees.decorators.Decorator):
        return symbols["decorator"]
    if isinstance(b, py_trees.composites.Sequence):
        return symbols["sequence_with_memory" if b.memory else "sequence_without_memory"]
    if isinstance(b, py_trees.composites.Selector):
        return symbols["selector_with_memory" if b.memory else "selector_without_memory"]
    return symbols["behaviour"]


def tree_view(root: py_trees.behaviour.Behaviour, transitions: Iterable[str]) -> list[dict]:
    """The nodes in ``proprio show`` order: depth, symbol, name, and the transition
    each belongs to (the outermost node named after a transition, and its subtree)."""
    names = set(transitions)
    depth: dict[int, int] = {id(root): 0}
    owner: dict[int, str | None] = {id(root): None}
    out = []
    for node in preorder(root):
        d, t = depth[id(node)], owner[id(node)]
        is_transition = t is None and node.name in names and node is not root
        if is_transition:
            t = node.name
        for child in node.children:
            depth[id(child)], owner[id(child)] = d + 1, t
        out.append(
            {
                "name": node.name.replace("\n", " "),
                "depth": d,
                "symbol": _symbol(node),
                "transition": t,
                "is_transition": is_transition,
            }
        )
    return out


def _flat_tree(name: str, transitions: Sequence[str]) -> list[dict]:
    """A root and one node per transition (the task file is gone: no full tree)."""
    root = {"name": name, "depth": 0, "symbol": "{-}", "transition": None, "is_transition": False}
    return [root] + [
        {"name": t, "depth": 1, "symbol": "{-}", "transition": t, "is_transition": True}
        for t in transitions
    ]


def read_rows(path: Path, offset: int | None = None) -> list[dict[str, Any]]:
    """The rows of a search log (the first ``offset`` bytes only, when given);
    a torn or unreadable line is skipped, a missing file has none."""
    try:
        with Path(path).open("rb") as f:
            data = f.read() if offset is None else f.read(offset)
    except OSError:
        return []
    rows = []
    for line in data.decode("utf-8", errors="replace").splitlines():
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except ValueError:
            continue
        if isinstance(row, dict) and isinstance(row.get("transition"), str):
            rows.append(row)
    return rows


class RunRecord:
    """The page's data (see the module docstring); ``apply`` turns an event into
    the messages the browsers get, ``payload`` is everything at once."""

    def __init__(self, mode: Mode, *, run_options: Mapping[str, Any] | None = None):
        self.mode: Mode = mode
        self.meta: dict[str, Any] = {
            "run_options": {
                k: v if v is None or isinstance(v, bool | int | float | str) else str(v)
                for k, v in (run_options or {}).items()
            }
        }
        self.transitions: list[dict[str, Any]] = []
        self.rig: dict[str, Any] | None = None
        self.tree: list[dict[str, Any]] | None = None
        self.statuses: str | None = None
        self.feedback: dict[str, str] = {}
        self.current: dict[str, Any] | None = None
        self.histories: dict[str, list[float]] = {}
        self.rows: list[dict[str, Any]] = []
        self.results: list[dict[str, Any]] = []
        self.summary: dict[str, Any] | None = None
        self.started_t: float | None = None
        self.last_search_t: float | None = None
        self.searches_before = 0
        self.dropped = 0
        #: events the server could not turn into messages (a fault of the view, not the run)
        self.errors: list[str] = []
        self.frame: dict[str, Any] | None = None
        self._spec_id: int | None = None

    # --- live: events -> messages ------------------------------------------
    def apply(self, event: Event) -> list[tuple[str, Any]]:
        """Take one publisher event; the (type, data) messages it makes for the page."""
        handler = getattr(self, "_on_" + event.kind, None)
        return [] if handler is None else handler(event)

    def _on_start(self, event: Event) -> list[tuple[str, Any]]:
        d = event.data
        plan = d["plan"]
        self.started_t = event.t
        self.meta.update(
            {
                "task": plan.name,
                "source": plan.source,
                "description": plan.description,
                "driver": d["driver"],
                "driver_options": to_jsonable(d["options"]),
                "out_dir": d["out_dir"],
            }
        )
        self.transitions = [transition_view(t) for t in plan.transitions]
        self.rig = rig_view(d["rig"])
        self.results = [to_jsonable(r.to_dict()) for r in d["results"]]
        earlier = read_rows(Path(d["log_path"]), d["log_offset"])
        self.rows = [compact_row(r, i) for i, r in enumerate(earlier)]
        self.searches_before = len(self.rows)
        return [("init", self.payload(now=event.t))]

    def _on_tree(self, event: Event) -> list[tuple[str, Any]]:
        self.tree = tree_view(event.data, (t["name"] for t in self.transitions))
        return [("tree", {"tree": self.tree})]

    def _on_search(self, event: Event) -> list[tuple[str, Any]]:
        row = compact_row(event.data, len(self.rows))
        self.rows.append(row)
        self.last_search_t = event.t
        return [("search", {"row": row, "elapsed_s": self._elapsed(event.t)})]

    def _on_statuses(self, event: Event) -> list[tuple[str, Any]]:
        d = event.data
        self.statuses = d["statuses"]
        feedback = {str(k): str(v) for k, v in d["feedback"].items()}
        # only the messages that changed go to the page ("" clears one)
        changed = {k: v for k, v in feedback.items() if self.feedback.get(k) != v}
        changed.update({k: "" for k in self.feedback if k not in feedback})
        self.feedback = feedback
        cur = d["current"]
        messages: list[tuple[str, Any]] = []
        if cur is not None:
            if id(cur["spec"]) != self._spec_id:
                # a transition resolved again as it started (measured parameters)
                self._spec_id = id(cur["spec"])
                view = transition_view(cur["spec"])
                self.transitions = [
                    view if t["name"] == view["name"] else t for t in self.transitions
                ]
                messages.append(("transition", view))
            history = self.histories.setdefault(cur["name"], [])
            del history[cur["history_from"] :]
            history.extend(to_jsonable([float(c) for c in cur["history"]]))
            keys = ("name", "updates", "searches", "converged", "reason")
            self.current = to_jsonable({k: cur[k] for k in keys})
        messages.append(
            (
                "statuses",
                {
                    "statuses": self.statuses,
                    "feedback_changed": changed,
                    "current": self.current,
                    "history": self.histories.get(self.current["name"]) if self.current else None,
                },
            )
        )
        return messages

    def _on_result(self, event: Event) -> list[tuple[str, Any]]:
        result = to_jsonable(event.data.to_dict())
        self.results = [r for r in self.results if r.get("name") != result["name"]] + [result]
        return [("result", result)]

    def _on_summary(self, event: Event) -> list[tuple[str, Any]]:
        self.summary = to_jsonable(event.data)
        return [("summary", {"summary": self.summary, "elapsed_s": self._elapsed(event.t)})]

    def _on_fault(self, event: Event) -> list[tuple[str, Any]]:
        self.errors.append(f"tree: {event.data}")
        return [("fault", {"errors": self.errors[-3:]})]

    def _elapsed(self, t: float | None) -> float | None:
        return None if self.started_t is None or t is None else t - self.started_t

    # --- everything at once -------------------------------------------------
    def payload(self, now: float | None = None) -> dict[str, Any]:
        """The whole record, for a browser that connects (or reloads)."""
        return {
            "mode": self.mode,
            "meta": self.meta,
            "transitions": self.transitions,
            "goals_total": (self.summary or {}).get("goals_total", len(self.transitions)),
            "rig": self.rig,
            "tree": self.tree,
            "statuses": self.statuses,
            "feedback": self.feedback,
            "current": self.current,
            "histories": self.histories,
            "rows": self.rows,
            "searches_before": self.searches_before,
            "results": self.results,
            "summary": self.summary,
            "elapsed_s": self._elapsed(now),
            "dropped": self.dropped,
            "errors": self.errors[-3:],
            "frame": self.frame,
        }


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as e:
        raise NotARunError(f"{path}: unreadable ({e})") from e


def _display_tree(source: str | None, name: str, transitions: Sequence[str]) -> list[dict]:
    """The tree the task file builds (as ``proprio show`` draws it), or a flat one
    when the task file is gone or no longer has the recorded transitions."""
    if source:
        try:
            from proprio.behaviours.display import tree_for_display
            from proprio.runner import plan_for_display

            plan = plan_for_display(source)
            if [t.name for t in plan.transitions] == list(transitions):
                return tree_view(tree_for_display(plan), transitions)
        except Exception:  # noqa: BLE001 - an edited or moved task file: draw what is recorded
            pass
    return _flat_tree(name, transitions)


def load_run_dir(run_dir: Path | str, *, rig: Any | None = None) -> RunRecord:
    """The record of a finished or stopped run, read from its directory.

    A run directory holds ``plan.json`` (written before the first move) or
    ``summary.json`` (written however the run ended); without either it is
    not a run (:class:`~proprio.live.errors.NotARunError`).  The shoe
    outlines come from ``rig`` (default: the simulated rig, which the run
    directory does not record).
    """
    from proprio.sensing.rig import default_rig

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise NotARunError(f"{run_dir}: no such directory")
    plan = _read_json(run_dir / PLAN_FILE)
    summary = _read_json(run_dir / SUMMARY_FILE)
    if not isinstance(plan, dict) and not isinstance(summary, dict):
        raise NotARunError(
            f"{run_dir}: not a run directory (no {PLAN_FILE} or {SUMMARY_FILE}; "
            f"`proprio run TASK --out DIR` makes one)"
        )
    plan = plan if isinstance(plan, dict) else {}
    summary = summary if isinstance(summary, dict) else None
    record = RunRecord("view")
    name = plan.get("name") or (summary or {}).get("task") or run_dir.name
    source = plan.get("source") or (summary or {}).get("source")
    record.meta.update(
        {
            "task": name,
            "source": source,
            "driver": (summary or {}).get("driver"),
            "driver_options": (summary or {}).get("driver_options") or {},
            "out_dir": str(run_dir),
            "wall_s": (summary or {}).get("wall_s"),
        }
    )
    specs = [t for t in plan.get("transitions", []) if isinstance(t, dict)]
    record.transitions = [transition_view(t) for t in specs]
    names = [t["name"] for t in record.transitions]
    if not names and summary:
        names = [t.get("name") for t in summary.get("transitions", []) if t.get("name")]
        record.transitions = [transition_view({"name": n}) for n in names]
    record.rig = rig_view(rig or default_rig())
    record.tree = _display_tree(source, name, names)
    record.rows = [compact_row(r, i) for i, r in enumerate(read_rows(run_dir / SEARCHES_FILE))]
    record.summary = summary
    record.results = [t for t in (summary or {}).get("transitions", []) if isinstance(t, dict)]
    return record
