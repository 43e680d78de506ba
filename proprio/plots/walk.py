"""Figures of a run's searches, after the seed paper's Fig. 3.

``plot(run_dir)`` reads ``searches.jsonl`` (and, when present, ``plan.json``
for the targets and ``summary.json`` for how each transition ended) and
writes these PNGs into the run directory, named after the task (``TASK`` is
the plan's name: a ``shift_cop`` run writes ``shift_cop_cost.png``, ...):

- ``TASK_cost.png`` (Fig. 3a): Eq. 1 cost at each base point, per update, one
  line per transition, on a log axis, the last point marked converged /
  stopped / unfinished;
- ``TASK_cop.png`` (Fig. 3b): top view in the world-tag frame of the shoe
  outlines at their measured poses (start and end of each transition), the
  CoP measured at the base points and the CoP targets;
- ``TASK_feet.png`` (Fig. 3c): x and y of both shoes (world-tag frame) over
  every search of the run, with their targets;
- one figure per cost term that names one (:attr:`proprio.tasks.terms.base.Term.plot`):
  its logged quantity over the searches, e.g. the clearance term's
  ``TASK_gap.png`` (not in the paper), the gap between the two shoe plates
  with the touching line: a foot pressed against the other shoe hangs on it
  and cannot slide, and this is where a stalled slide shows why.  Only for
  runs whose log has the quantity.

The base points are the accepted steps of the search, whatever the
optimizer: the rows of kind ``base`` (the measurement after an update, and
the first one), and the ``trial`` rows the update accepted (Armijo and the
trust region take an accepted trial as the new base point without measuring
it again).  A trial row says ``accepted``; one accepted at update k is the
base point of update k + 1.

Everything is drawn from measurements, never from a model: a shoe outline is
the rig's ``outline_m`` moved by the shoe pose vision measured, and a target
is placed in the world the way the cost places it, in the floating base of
the transition's base foot (its measured pose with yaw only).

Partial runs are the common case on a real robot (a fall, Ctrl-C, a lost tag),
so every input is optional beyond ``searches.jsonl`` itself: a torn last line
is skipped, a run without ``plan.json`` is drawn without targets, one without
``summary.json`` without end-of-search markers, and a search without a CoP or
a foot pose simply leaves a gap.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from proprio.contracts import SIDES, RigLayout, Side
from proprio.plots.style import (
    SIDE_COLORS,
    SIDE_LABELS,
    STATUS_MARKERS,
    TARGET_COLOR,
    new_figure,
    save_figure,
    styled,
    transition_colors,
)
from proprio.sensing.rig import default_rig
from proprio.sensing.transforms import pose_matrix, transform_points, yaw_only
from proprio.tasks.terms import TERMS, TermPlot

__all__ = [
    "FIGURES",
    "RunData",
    "Segment",
    "figure_path",
    "load_run",
    "cop_figure",
    "cost_figure",
    "plot",
    "plot_cop",
    "plot_cost",
    "plot_feet",
    "plot_term",
]

#: The figures every run gets, each written as ``<task>_<figure>.png``
#: (:func:`figure_path`); a cost term with a plot adds its own (``gap``).
FIGURES = ("cost", "cop", "feet")
#: Characters a task name keeps in a file name (others become "_").
_FILE_NAME_UNSAFE = re.compile(r"[^A-Za-z0-9_.-]+")
#: Input files (the runner's names; duplicated here so plotting needs no runner import).
SEARCHES_FILE = "searches.jsonl"
PLAN_FILE = "plan.json"
SUMMARY_FILE = "summary.json"
#: Metres to millimetres: positions are plotted in mm, the unit the errors are reported in.
MM_PER_M = 1000.0
#: Smallest cost drawn on the log axis (an exactly reached target has cost 0).
MIN_LOG_COST = 1e-12
#: A shoe outline is skipped when the shoe is within these of the outline last
#: drawn for it (it would draw over the same place, and fills would pile up).
SAME_POSE_MM = 1.0
SAME_POSE_RAD = np.radians(1.0)
#: Figure sizes (inches).
COST_FIGSIZE = (8.0, 4.8)
COP_FIGSIZE = (8.5, 6.5)
FEET_FIGSIZE = (10.0, 6.2)
TERM_FIGSIZE = (10.0, 4.2)
#: A transition's name is written on the feet plot's name strip only where it
#: keeps this fraction of the x axis from every name already written there
#: (the longest transitions are named first); shorter ones stay unnamed.
NAME_MIN_GAP = 0.028
#: Transition legends switch to two columns beyond this many entries.
LEGEND_ONE_COLUMN_MAX = 14
#: Smallest span of a feet-plot y axis (mm): vision noise of a standing shoe
#: (~0.1 mm) must look flat, not fill the panel as if the shoe were sliding.
MIN_FEET_SPAN_MM = 10.0
#: Height of the transition-name strip of the feet plot, relative to a panel.
NAME_STRIP_RATIO = 0.42
#: Opacity of the every-search line (probes jitter the free foot; base points carry the story).
PROBE_ALPHA = 0.35
#: Opacity of the shading of every other transition on the feet plot.
SPAN_SHADE_ALPHA = 0.07
#: Opacity of the shoe-plate fill in the CoP plot (side colour).
SHOE_FILL_ALPHA = 0.05

Status = Literal["converged", "stopped", "aborted", "unknown"]


@dataclass
class Segment:
    """One attempt at one transition: its rows in log order.

    A resumed run appends to the same log, so a transition stopped mid-search
    and searched again appears twice; the search counter restarting marks the
    new attempt (``attempt`` counts from 1).  ``first_index`` is the position
    of the segment's first row in the whole log (the x axis of the feet plot).
    """

    name: str
    attempt: int
    first_index: int
    rows: list[dict[str, Any]] = field(default_factory=list)
    objective: Mapping[str, Any] | None = None
    cost_threshold: float | None = None
    status: Status = "unknown"
    reason: str | None = None

    @property
    def label(self) -> str:
        return self.name if self.attempt == 1 else f"{self.name} (attempt {self.attempt})"

    @property
    def steps(self) -> list[tuple[int, dict[str, Any]]]:
        """The base points in update order, as (k, row): the accepted steps.

        A ``base`` row is the base point of its update; an accepted ``trial``
        row (Armijo, trust region) is the base point of the update after its
        own.  The last row is kept where an update has several.
        """
        by_update: dict[int, dict[str, Any]] = {}
        for row in self.rows:
            update = row.get("update")
            if not isinstance(update, int):
                continue
            if row.get("kind") == "base":
                by_update[update] = row
            elif row.get("kind") == "trial" and row.get("accepted") is True:
                by_update[update + 1] = row
        return [(k, by_update[k]) for k in sorted(by_update)]

    @property
    def base_rows(self) -> list[dict[str, Any]]:
        """The rows of :attr:`steps`."""
        return [row for _, row in self.steps]

    @property
    def base_side(self) -> Side | None:
        """The floating-base foot: the plan's, else the one the measurements used."""
        if self.objective is not None and self.objective.get("base_side") in SIDES:
            return self.objective["base_side"]
        for row in self.rows:
            side = (row.get("measurement") or {}).get("base_side")
            if side in SIDES:
                return side
        return None


@dataclass
class RunData:
    """What a run directory holds, tolerant of every file but the log being absent."""

    run_dir: Path
    segments: list[Segment]
    n_rows: int
    skipped_lines: int
    has_plan: bool
    summary: Mapping[str, Any] | None
    #: the plan's name (else the summary's task, else the directory's name)
    task: str = ""

    @property
    def title(self) -> str:
        """``task`` plus, for a run that did not complete, where and why it stopped."""
        s = self.summary or {}
        task = s.get("task") or self.run_dir.name
        if not s:
            return f"{task} (no summary.json: run still going or killed)"
        if s.get("completed"):
            return str(task)
        abort = s.get("abort") or {}
        where = (s.get("current") or {}).get("name") or abort.get("transition")
        kind = abort.get("kind") or "stopped"
        return f"{task} (stopped{' in ' + where if where else ''}: {kind})"


# --------------------------------------------------------------------- loading


def _read_json(path: Path) -> Any:
    """A JSON file's content, or None when it is absent or unreadable (partial runs)."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _read_rows(path: Path) -> tuple[list[dict[str, Any]], int]:
    """Rows of a search log and how many lines could not be read (a torn last line)."""
    rows: list[dict[str, Any]] = []
    skipped = 0
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return rows, 0
    for line in text.splitlines():
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except ValueError:
            skipped += 1
            continue
        if isinstance(row, dict) and isinstance(row.get("transition"), str):
            rows.append(row)
        else:
            skipped += 1
    return rows, skipped


def _segments(rows: Sequence[dict[str, Any]]) -> list[Segment]:
    """Split the log into attempts: a new transition name or a restarted search count."""
    segments: list[Segment] = []
    attempts: dict[str, int] = {}
    for i, row in enumerate(rows):
        name = row["transition"]
        search = row.get("search")
        cur = segments[-1] if segments else None
        restarted = (
            cur is not None
            and isinstance(search, int)
            and isinstance(cur.rows[-1].get("search"), int)
            and search <= cur.rows[-1]["search"]
        )
        if cur is None or cur.name != name or restarted:
            attempts[name] = attempts.get(name, 0) + 1
            cur = Segment(name=name, attempt=attempts[name], first_index=i)
            segments.append(cur)
        cur.rows.append(row)
    return segments


def _attach_plan(segments: Iterable[Segment], plan: Any) -> None:
    if not isinstance(plan, dict):
        return
    specs = {t.get("name"): t for t in plan.get("transitions", []) if isinstance(t, dict)}
    for seg in segments:
        spec = specs.get(seg.name)
        if spec is None:
            continue
        objective = spec.get("objective")
        seg.objective = objective if isinstance(objective, dict) else None
        threshold = (spec.get("convergence") or {}).get("cost_threshold")
        seg.cost_threshold = float(threshold) if isinstance(threshold, int | float) else None


def _attach_status(segments: Sequence[Segment], summary: Any) -> None:
    """converged / stopped from summary.json; earlier attempts and the rest are unfinished.

    The summary's entry for a name belongs to that name's last attempt; an
    attempt the summary does not report was cut short by the run stopping.
    """
    if not isinstance(summary, dict):
        return
    results = {r.get("name"): r for r in summary.get("transitions", []) if isinstance(r, dict)}
    last_attempt = {seg.name: seg.attempt for seg in segments}
    for seg in segments:
        result = results.get(seg.name)
        if result is not None and seg.attempt == last_attempt[seg.name]:
            seg.status = "converged" if result.get("converged") else "stopped"
            seg.reason = result.get("reason")
        else:
            seg.status = "aborted"


def load_run(run_dir: Path) -> RunData:
    """Read a run directory; only ``searches.jsonl`` must exist (it may be empty)."""
    run_dir = Path(run_dir)
    rows, skipped = _read_rows(run_dir / SEARCHES_FILE)
    segments = _segments(rows)
    plan = _read_json(run_dir / PLAN_FILE)
    summary = _read_json(run_dir / SUMMARY_FILE)
    _attach_plan(segments, plan)
    _attach_status(segments, summary)
    return RunData(
        run_dir=run_dir,
        segments=segments,
        n_rows=len(rows),
        skipped_lines=skipped,
        has_plan=isinstance(plan, dict),
        summary=summary if isinstance(summary, dict) else None,
        task=_task_name(run_dir, plan, summary),
    )


def _task_name(run_dir: Path, plan: Any, summary: Any) -> str:
    """The plan's name; else the summary's task (a file path when a run failed early)."""
    names = (
        plan.get("name") if isinstance(plan, dict) else None,
        summary.get("task") if isinstance(summary, dict) else None,
    )
    for name in names:
        if isinstance(name, str) and name.strip():
            return Path(name).stem if name.endswith((".yaml", ".yml")) else name
    return run_dir.name or "run"


def figure_path(run: RunData, figure: str) -> Path:
    """``<run_dir>/<task>_<figure>.png`` (``figure`` one of :data:`FIGURES` or a
    cost term's plot)."""
    known = FIGURES + tuple(t.plot.figure for t in TERMS if t.plot is not None)
    if figure not in known:
        raise ValueError(f"unknown figure {figure!r}; one of {', '.join(known)}")
    stem = _FILE_NAME_UNSAFE.sub("_", run.task).strip("_") or "run"
    return run.run_dir / f"{stem}_{figure}.png"


# --------------------------------------------------------------------- geometry


def _as_pose(value: Any) -> np.ndarray | None:
    """A logged shoe pose as 4x4: a 4x4 matrix or an [x, y, z, alpha, beta, gamma] list."""
    if value is None:
        return None
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None
    if a.shape == (4, 4):
        return a if np.all(np.isfinite(a)) else None
    if a.shape == (6,) and np.all(np.isfinite(a)):
        return pose_matrix(a[:3], a[3:])
    return None


def _foot_world(row: Mapping[str, Any], side: Side) -> np.ndarray | None:
    feet = (row.get("measurement") or {}).get("feet_world") or {}
    return _as_pose(feet.get(side))


def _cop_world(row: Mapping[str, Any]) -> np.ndarray | None:
    cop = (row.get("measurement") or {}).get("cop_world")
    if cop is None:
        return None
    try:
        a = np.asarray(cop, dtype=float)
    except (TypeError, ValueError):
        return None
    return a[:2] if a.shape[0] >= 2 and np.all(np.isfinite(a[:2])) else None


def _base_frame(row: Mapping[str, Any], base_side: Side | None) -> np.ndarray | None:
    """The floating base of a row's measurement: the base foot's pose, yaw only."""
    if base_side is None:
        return None
    T = _foot_world(row, base_side)
    return None if T is None else yaw_only(T)


def _term(seg: Segment, name: str) -> Mapping[str, Any]:
    """The spec of cost term ``name`` in the segment's planned objective ({} without it)."""
    terms = (seg.objective or {}).get("terms")
    spec = terms.get(name) if isinstance(terms, Mapping) else None
    return spec if isinstance(spec, Mapping) else {}


def _cop_target_world(seg: Segment) -> np.ndarray | None:
    """The segment's CoP target in the world, placed in the last measured floating base.

    The last base point is used because that is where the reported final CoP
    error is measured; the base foot bears the weight and barely moves.
    """
    target = _term(seg, "cop").get("target_m")
    if target is None:
        return None
    for row in reversed(seg.base_rows or seg.rows):
        T = _base_frame(row, seg.base_side)
        if T is not None:
            return transform_points(T, np.asarray([target[:2]], dtype=float))[0, :2]
    return None


def _foot_target_world(row: Mapping[str, Any], seg: Segment, side: Side) -> np.ndarray | None:
    """A foot's target position in the world, in this row's measured floating base."""
    target = (_term(seg, "feet").get("targets") or {}).get(side)
    T = _base_frame(row, seg.base_side)
    if target is None or T is None:
        return None
    return transform_points(T, np.asarray([target[:3]], dtype=float))[0]


def _outline_world(rig: RigLayout, side: Side, T: np.ndarray) -> np.ndarray:
    """(N+1, 2) closed shoe outline, world x-y in mm."""
    pts = transform_points(T, np.asarray(rig.shoe(side).outline_m, dtype=float))[:, :2]
    return MM_PER_M * np.vstack([pts, pts[:1]])


def _same_pose(a: np.ndarray, b: np.ndarray) -> bool:
    if MM_PER_M * np.linalg.norm(a[:3, 3] - b[:3, 3]) > SAME_POSE_MM:
        return False
    c = (np.trace(a[:3, :3].T @ b[:3, :3]) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0))) <= SAME_POSE_RAD


# --------------------------------------------------------------------- figures


def _colors(segments: Sequence[Segment]) -> dict[int, Any]:
    """One colour per segment, by position (the same in every figure)."""
    return dict(enumerate(transition_colors(len(segments))))


def _title(run: RunData, what: str, *, targets: bool) -> str:
    """``<task (how it stopped)>: <what>``, plus a line on missing inputs, if any."""
    notes = []
    if targets and not run.has_plan:
        notes.append("no plan.json: targets not drawn")
    if run.skipped_lines:
        notes.append(f"{run.skipped_lines} unreadable log line(s) skipped")
    return f"{run.title}: {what}" + (f"\n({'; '.join(notes)})" if notes else "")


def plot_cost(run: RunData, path: Path) -> Path | None:
    """Fig. 3a: cost at the base point of each update, per transition (log axis)."""
    with styled():
        fig = cost_figure(run)
        return None if fig is None else save_figure(fig, path)


def cost_figure(run: RunData) -> Figure | None:
    """The figure of :func:`plot_cost` (None: no base point to draw); one line
    per transition, labelled with its name, one point per accepted step."""
    segments = [s for s in run.segments if s.base_rows]
    if not segments:
        return None
    colors = _colors(run.segments)
    with styled():
        fig = new_figure(COST_FIGSIZE)
        ax = fig.add_subplot()
        for i, seg in enumerate(run.segments):
            steps = seg.steps
            if not steps:
                continue
            k = [update for update, _ in steps]
            cost = np.maximum([float(r.get("cost") or 0.0) for _, r in steps], MIN_LOG_COST)
            ax.plot(k, cost, color=colors[i], marker=".", markersize=4, label=seg.label)
            end = STATUS_MARKERS.get(seg.status)
            if end is not None:
                style = {key: v for key, v in end.items() if key != "label"}
                style.setdefault("markerfacecolor", colors[i])
                ax.plot(
                    k[-1],
                    cost[-1],
                    linestyle="none",
                    color=colors[i],
                    markeredgecolor=colors[i],
                    markeredgewidth=1.5,
                    **style,
                )
        thresholds = {s.cost_threshold for s in segments if s.cost_threshold is not None}
        if len(thresholds) == 1:
            (threshold,) = thresholds
            ax.axhline(threshold, color=TARGET_COLOR, linestyle=":", linewidth=1.0)
            ax.annotate(
                f"cost threshold {threshold:g}",
                (1.0, threshold),
                xycoords=("axes fraction", "data"),
                xytext=(-4, 3),
                textcoords="offset points",
                ha="right",
                va="bottom",
                fontsize=7.5,
                color=TARGET_COLOR,
            )
        ax.set_yscale("log")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("update k (an accepted step)")
        ax.set_ylabel("cost f(q_k) at the base point (Eq. 1)")
        ax.set_title(_title(run, "cost per update", targets=False))
        handles, labels = ax.get_legend_handles_labels()
        statuses = {s.status for s in segments}
        for status, spec in STATUS_MARKERS.items():
            if status in statuses:
                handles.append(
                    Line2D(
                        [],
                        [],
                        linestyle="none",
                        color="0.3",
                        markerfacecolor=spec.get("markerfacecolor", "0.3"),
                        marker=spec["marker"],
                        markersize=7,
                    )
                )
                labels.append(spec["label"])
        _legend(fig, handles, labels, len(segments))
        return fig


def plot_cop(run: RunData, path: Path, rig: RigLayout | None = None) -> Path | None:
    """Fig. 3b: shoes, measured CoP at the base points and CoP targets, top view (mm)."""
    with styled():
        fig = cop_figure(run, rig)
        return None if fig is None else save_figure(fig, path)


def cop_figure(run: RunData, rig: RigLayout | None = None) -> Figure | None:
    """The figure of :func:`plot_cop` (None: nothing measured to draw); the CoP
    path of a transition is the line labelled with its name, one point per
    accepted step, the last one also marked."""
    rig = rig or default_rig()
    if not any(
        _cop_world(r) is not None or _foot_world(r, "left") is not None
        for s in run.segments
        for r in s.rows
    ):
        return None
    colors = _colors(run.segments)
    with styled():
        fig = new_figure(COP_FIGSIZE)
        ax = fig.add_subplot()
        ended: dict[Side, np.ndarray] = {}  # the last end-of-transition outline per shoe
        any_target = any_start = False
        for i, seg in enumerate(run.segments):
            base = seg.base_rows or seg.rows  # the accepted steps (any row, without one)
            for side in SIDES:
                for T, linestyle in _outlines(base, side, ended.get(side)):
                    xy = _outline_world(rig, side, T)
                    solid = linestyle == "-"
                    any_start = any_start or not solid
                    ax.plot(
                        xy[:, 0],
                        xy[:, 1],
                        color=colors[i],
                        linestyle=linestyle,
                        linewidth=1.2 if solid else 1.0,
                    )
                    if solid:
                        ax.fill(
                            xy[:, 0],
                            xy[:, 1],
                            color=SIDE_COLORS[side],
                            alpha=SHOE_FILL_ALPHA,
                            linewidth=0,
                        )
                        ended[side] = T
            cops = [c for c in (_cop_world(r) for r in seg.base_rows) if c is not None]
            if cops:
                xy = MM_PER_M * np.array(cops)
                ax.plot(
                    xy[:, 0],
                    xy[:, 1],
                    color=colors[i],
                    marker="o",
                    markersize=2.5,
                    linewidth=1.0,
                    label=seg.label,
                    zorder=3,
                )
                ax.plot(
                    xy[-1, 0],
                    xy[-1, 1],
                    color=colors[i],
                    marker="o",
                    markersize=6,
                    markeredgecolor="black",
                    markeredgewidth=0.6,
                    zorder=4,
                )
            target = _cop_target_world(seg)
            any_target = any_target or target is not None
            if target is not None:
                ax.plot(
                    MM_PER_M * target[0],
                    MM_PER_M * target[1],
                    linestyle="none",
                    marker="x",
                    markersize=10,
                    markeredgewidth=2.2,
                    color=colors[i],
                    zorder=5,
                )
        _label_shoes(ax, run, rig)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x, world-tag frame [mm] (forward)")
        ax.set_ylabel("y, world-tag frame [mm] (left)")
        ax.set_title(_title(run, "CoP over the shoes (top view)", targets=True))
        handles, labels = ax.get_legend_handles_labels()
        keys = [
            (
                Line2D([], [], color="0.3", marker="o", markersize=2.5, linewidth=1.0),
                "measured CoP, per update",
            ),
            (
                Line2D(
                    [],
                    [],
                    color="0.3",
                    marker="o",
                    markersize=6,
                    linestyle="none",
                    markeredgecolor="black",
                    markeredgewidth=0.6,
                ),
                "CoP at the last update",
            ),
            (
                Line2D(
                    [],
                    [],
                    color="0.3",
                    marker="x",
                    markersize=9,
                    markeredgewidth=2.2,
                    linestyle="none",
                ),
                "CoP target" if any_target else None,
            ),
            (
                Line2D([], [], color="0.3", linestyle=":", linewidth=1.0),
                "shoe at transition start" if any_start else None,
            ),
            (Line2D([], [], color="0.3", linestyle="-", linewidth=1.2), "shoe at transition end"),
        ]
        handles += [h for h, label in keys if label]
        labels += [label for _, label in keys if label]
        _legend(fig, handles, labels, len(run.segments))
        return fig


def _legend(fig: Any, handles: list[Any], labels: list[str], n_transitions: int) -> None:
    """The transition legend beside the axes, in two columns when it is long."""
    ncols = 1 if n_transitions <= LEGEND_ONE_COLUMN_MAX else 2
    fig.legend(handles, labels, loc="outside right upper", title="transition", ncols=ncols)


def _outlines(
    steps: Sequence[Mapping[str, Any]], side: Side, ended: np.ndarray | None
) -> list[tuple[np.ndarray, str]]:
    """The outlines of one shoe for one transition: (pose, linestyle).

    Solid: where the shoe stood at the transition's last step, unless that
    is where the last solid outline already stands (a shoe that stays put is
    drawn once).  Dotted: where it stood at the first step, only when it
    moved from there during the transition and was not there already.
    """
    first, last = _foot_world(steps[0], side), _foot_world(steps[-1], side)
    out: list[tuple[np.ndarray, str]] = []
    if (
        first is not None
        and not (last is not None and _same_pose(first, last))
        and not (ended is not None and _same_pose(first, ended))
    ):
        out.append((first, ":"))
    if last is not None and not (ended is not None and _same_pose(last, ended)):
        out.append((last, "-"))
    return out


def _label_shoes(ax: Axes, run: RunData, rig: RigLayout) -> None:
    """Write "left"/"right" beside each shoe where the run started."""
    for row in run.segments[0].rows[:1] if run.segments else []:
        for side in SIDES:
            T = _foot_world(row, side)
            if T is None:
                continue
            xy = _outline_world(rig, side, T)
            y = xy[:, 1].max() if side == "left" else xy[:, 1].min()
            ax.annotate(
                SIDE_LABELS[side],
                (xy[:, 0].mean(), y),
                xytext=(0, 4 if side == "left" else -4),
                textcoords="offset points",
                ha="center",
                va="bottom" if side == "left" else "top",
                color=SIDE_COLORS[side],
                fontsize=8.5,
                fontweight="bold",
            )


def _feet_panel(ax: Axes, run: RunData, side: Side, axis: int) -> None:
    """One coordinate of one shoe over the searches: every search thin, base points bold."""
    _shade_spans(ax, run)
    for seg in run.segments:
        every: list[tuple[int, float]] = []
        base: list[tuple[int, float]] = []
        target: list[tuple[int, float]] = []
        steps = {id(r) for r in seg.base_rows}
        for j, r in enumerate(seg.rows):
            i = seg.first_index + j
            T = _foot_world(r, side)
            if T is not None:
                every.append((i, MM_PER_M * T[axis, 3]))
                if id(r) in steps:
                    base.append((i, MM_PER_M * T[axis, 3]))
            # the base foot's target is its own pose: met by definition, not drawn
            p = None if side == seg.base_side else _foot_target_world(r, seg, side)
            if p is not None:
                target.append((i, MM_PER_M * p[axis]))
        for points, style in (
            (every, {"linewidth": 0.6, "alpha": PROBE_ALPHA}),
            (base, {"linewidth": 1.4, "marker": ".", "markersize": 3}),
        ):
            if points:
                xs, ys = zip(*points, strict=True)
                ax.plot(xs, ys, color=SIDE_COLORS[side], **style)
        if target:
            xs, ys = zip(*target, strict=True)
            ax.plot(xs, ys, color=TARGET_COLOR, linestyle="--", linewidth=1.0)
    _ensure_span(ax, MIN_FEET_SPAN_MM)


def plot_feet(run: RunData, path: Path) -> Path | None:
    """Fig. 3c: x and y of both shoes over the searches (world-tag frame, mm), with targets."""
    if not any(
        _foot_world(r, s) is not None for seg in run.segments for r in seg.rows for s in SIDES
    ):
        return None
    named = len(run.segments) > 1
    with styled():
        fig = new_figure(FEET_FIGSIZE)
        # a strip above the panels carries the transition names, so they never cover a curve
        grid = fig.subplots(
            3 if named else 2,
            2,
            sharex=True,
            squeeze=False,
            height_ratios=[NAME_STRIP_RATIO, 1, 1] if named else [1, 1],
        )
        axes = grid[1:] if named else grid
        for col, side in enumerate(SIDES):
            for row_i, (axis, name) in enumerate(((0, "x"), (1, "y"))):
                ax = axes[row_i][col]
                _feet_panel(ax, run, side, axis)
                ax.set_ylabel(f"{name} [mm]")
                ax.xaxis.set_major_locator(MaxNLocator(integer=True))
            grid[0][col].set_title(SIDE_LABELS[side], color=SIDE_COLORS[side])
            axes[1][col].set_xlabel("search number in the run (base points, probes, trials)")
            if named:
                _name_strip(grid[0][col], run)
        handles = [
            Line2D([], [], color="0.3", linewidth=1.4, marker=".", markersize=3),
            Line2D([], [], color="0.3", linewidth=0.6, alpha=PROBE_ALPHA),
        ]
        labels = [
            "measured at the base points (accepted steps)",
            "measured at every search (probes and trials too)",
        ]
        if run.has_plan:
            handles.append(Line2D([], [], color=TARGET_COLOR, linestyle="--", linewidth=1.0))
            labels.append("target, in the base foot's floating base (the base foot has none)")
        fig.legend(handles, labels, loc="outside lower center", ncols=len(labels))
        fig.suptitle(_title(run, "shoe positions in the world-tag frame", targets=True))
        return save_figure(fig, path)


def plot_term(run: RunData, spec: TermPlot, path: Path) -> Path | None:
    """A cost term's logged quantity over the searches (``spec``), with its reference line.

    None when no search of the run logged it.
    """
    points = [
        (seg.first_index + j, spec.value(r)) for seg in run.segments for j, r in enumerate(seg.rows)
    ]
    points = [(i, v) for i, v in points if v is not None]
    if not points:
        return None
    named = len(run.segments) > 1
    with styled():
        fig = new_figure(TERM_FIGSIZE)
        grid = fig.subplots(
            2 if named else 1,
            1,
            sharex=True,
            squeeze=False,
            height_ratios=[NAME_STRIP_RATIO, 1] if named else [1],
        )
        ax = grid[-1][0]
        _shade_spans(ax, run)
        xs, ys = zip(*points, strict=True)
        ax.plot(xs, ys, color="0.25", linewidth=1.0, label=spec.label)
        if spec.reference is not None:
            ax.axhline(
                spec.reference,
                color=TARGET_COLOR,
                linestyle="--",
                linewidth=1.0,
                label=spec.reference_label,
            )
        ax.set_ylim(bottom=0.0)
        ax.set_ylabel(spec.ylabel)
        ax.set_xlabel("search number in the run (base points, probes, trials)")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        if named:
            _name_strip(grid[0][0], run)
        fig.legend(loc="outside lower center", ncols=2)
        fig.suptitle(_title(run, spec.title, targets=False))
        return save_figure(fig, path)


def _name_strip(ax: Axes, run: RunData) -> None:
    """The transition names, written upwards from where each transition starts."""
    ax.set_ylim(0.0, 1.0)
    ax.set_yticks([])
    ax.grid(False)
    ax.tick_params(axis="x", length=0)
    for spine in ax.spines.values():
        spine.set_visible(False)
    _shade_spans(ax, run)
    for seg, x in _named_spans(run):
        ax.text(
            x, 0.02, seg.label, rotation=90, ha="center", va="bottom", fontsize=6.5, color="0.3"
        )


def _named_spans(run: RunData) -> list[tuple[Segment, float]]:
    """The transitions whose names fit on the strip, and where (the middle of each span).

    Longest transitions first; a name closer than :data:`NAME_MIN_GAP` of the
    axis to one already placed is left out, so names never overlap.
    """
    total = max(1, sum(len(s.rows) for s in run.segments))
    gap = NAME_MIN_GAP * total
    placed: list[tuple[Segment, float]] = []
    for seg in sorted(run.segments, key=lambda s: -len(s.rows)):
        x = seg.first_index - 0.5 + 0.5 * len(seg.rows)
        if all(abs(x - other) >= gap for _, other in placed):
            placed.append((seg, x))
    return sorted(placed, key=lambda p: p[1])


def _shade_spans(ax: Axes, run: RunData) -> None:
    """Shade every other transition's searches, so neighbouring transitions read apart."""
    if len(run.segments) < 2:
        return
    for seg in run.segments[1::2]:
        ax.axvspan(
            seg.first_index - 0.5,
            seg.first_index + len(seg.rows) - 0.5,
            color="0.5",
            alpha=SPAN_SHADE_ALPHA,
            linewidth=0,
        )


def _ensure_span(ax: Axes, span: float) -> None:
    """Show at least ``span`` of y around the data (not matplotlib's +-5 % of a flat line)."""
    lo, hi = (float(v) for v in ax.dataLim.intervaly)
    if np.isfinite(lo) and np.isfinite(hi) and hi - lo < span:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - 0.5 * span, mid + 0.5 * span)


def plot(run_dir: Path, rig: RigLayout | None = None) -> list[Path]:
    """Write the figures of a run directory; the paths written (none for an empty log).

    ``rig`` gives the shoe outlines (default: the simulated rig, which the
    run directory does not record).
    """
    run_dir = Path(run_dir)
    run = load_run(run_dir)
    if not run.segments:
        return []
    written = [
        plot_cost(run, figure_path(run, "cost")),
        plot_cop(run, figure_path(run, "cop"), rig),
        plot_feet(run, figure_path(run, "feet")),
        *(
            plot_term(run, t.plot, figure_path(run, t.plot.figure))
            for t in TERMS
            if t.plot is not None
        ),
    ]
    return [p for p in written if p is not None]
