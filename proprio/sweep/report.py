"""What a sweep shows a person: a progress bar while it runs, a table per condition after.

Both read :class:`~proprio.sweep.runner.RunResult`\\ s only, so a sweep that
was interrupted or reused whole is shown the same way as a fresh one.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from rich import box
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
)
from rich.table import Table

from proprio.sweep.runner import RunResult

__all__ = [
    "ConditionRow",
    "SweepProgress",
    "condition_rows",
    "goals_share",
    "print_report",
    "run_line",
    "sweep_table",
]


def goals_share(results: Sequence[RunResult]) -> tuple[int, int]:
    """Goals met and goals in total over the finished runs."""
    met = total = 0
    for r in results:
        if r.finished and r.summary:
            met += int(r.summary.get("goals_met") or 0)
            total += int(r.summary.get("goals_total") or 0)
    return met, total


def run_line(result: RunResult) -> str:
    """One line per ended run: condition, seed, how it ended, goals, searches, time."""
    s = result.summary or {}
    seed = "" if result.spec.seed is None else f" seed {result.spec.seed}"
    parts = [f"{result.spec.condition}{seed}: {result.status}"]
    if result.reused:
        parts[0] += " (reused)"
    if result.finished:
        parts.append(f"goals {s.get('goals_met')}/{s.get('goals_total')}")
        parts.append(f"{s.get('total_searches')} searches")
    wall = s.get("wall_s", result.wall_s)
    if wall is not None:
        parts.append(f"{wall:.0f} s")
    line = ", ".join(parts)
    return f"{line}: {result.reason}" if result.reason else line


class SweepProgress:
    """A rich progress bar: runs done of all, failed, and the running goals-met share.

    On a terminal the bar stays at the bottom and one line per ended run
    scrolls above it; elsewhere (a log, CI) only the lines are printed.
    """

    def __init__(self, console: Console | None = None, *, quiet: bool = False) -> None:
        self.console = console or Console(stderr=True)
        self.quiet = quiet
        self._progress: Progress | None = None
        self._task: Any = None

    def __enter__(self) -> SweepProgress:
        if not self.quiet and self.console.is_terminal:
            self._progress = Progress(
                TextColumn("sweep"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[status]}"),
                TimeElapsedColumn(),
                console=self.console,
            )
            self._progress.start()
            self._task = self._progress.add_task("sweep", total=1, status="")
        return self

    def __exit__(self, *exc: object) -> None:
        if self._progress is not None:
            self._progress.stop()

    def _status(self, results: Sequence[RunResult]) -> str:
        failed = sum(1 for r in results if r.status in ("failed", "timeout"))
        met, total = goals_share(results)
        share = f"{100.0 * met / total:.1f} %" if total else "-"
        return f"failed {failed}  goals met {share} ({met}/{total})"

    def _update(self, results: Sequence[RunResult]) -> None:
        if self._progress is None:
            return
        done = sum(1 for r in results if r.status not in ("pending", "running"))
        self._progress.update(
            self._task, total=len(results), completed=done, status=self._status(results)
        )

    def start(self, results: Sequence[RunResult]) -> None:
        """Before any run: the reused ones count as done."""
        reused = sum(1 for r in results if r.reused)
        if reused and not self.quiet:
            self.console.print(f"{reused} of {len(results)} runs already finished: reused")
        self._update(results)

    def ended(self, results: Sequence[RunResult], result: RunResult) -> None:
        """After each run."""
        if not self.quiet:
            self.console.print(run_line(result), highlight=False, markup=False, soft_wrap=True)
        self._update(results)


@dataclass(frozen=True)
class ConditionRow:
    """One condition's runs, summed."""

    condition: str
    runs: int
    completed: int
    fell: int
    failed: int
    goals_met: int
    goals_total: int
    searches_median: float | None
    wall_s_median: float | None

    @property
    def share(self) -> float | None:
        return self.goals_met / self.goals_total if self.goals_total else None


def _median(values: list[float]) -> float | None:
    return float(statistics.median(values)) if values else None


def condition_rows(results: Sequence[RunResult]) -> list[ConditionRow]:
    """One row per condition, in the order the conditions first appear."""
    order: list[str] = []
    by: dict[str, list[RunResult]] = {}
    for r in results:
        if r.spec.condition not in by:
            order.append(r.spec.condition)
            by[r.spec.condition] = []
        by[r.spec.condition].append(r)
    rows = []
    for name in order:
        rs = by[name]
        done = [r for r in rs if r.finished and r.summary]
        met, total = goals_share(done)
        rows.append(
            ConditionRow(
                condition=name,
                runs=len(rs),
                completed=sum(1 for r in done if r.summary.get("completed")),
                fell=sum(1 for r in done if r.summary.get("fell")),
                failed=sum(1 for r in rs if r.status in ("failed", "timeout")),
                goals_met=met,
                goals_total=total,
                searches_median=_median([float(r.summary["total_searches"]) for r in done]),
                wall_s_median=_median([float(r.summary.get("wall_s") or 0.0) for r in done]),
            )
        )
    return rows


def sweep_table(results: Sequence[RunResult]) -> Table:
    """The terminal table: one row per condition."""
    table = Table(
        box=box.SIMPLE_HEAD,
        title="sweep: one row per condition (searches, wall: median over finished runs)",
        title_justify="left",
    )
    table.add_column("condition", overflow="fold", min_width=12)
    for col in ("runs", "done", "fell", "failed", "goals", "share", "searches", "wall s"):
        table.add_column(col, justify="right", no_wrap=True)
    for row in condition_rows(results):
        share = "-" if row.share is None else f"{100.0 * row.share:.1f} %"
        table.add_row(
            row.condition,
            str(row.runs),
            str(row.completed),
            str(row.fell),
            str(row.failed),
            f"{row.goals_met}/{row.goals_total}",
            share,
            "-" if row.searches_median is None else f"{row.searches_median:.0f}",
            "-" if row.wall_s_median is None else f"{row.wall_s_median:.1f}",
        )
    return table


def print_report(console: Console, results: Sequence[RunResult]) -> None:
    """The table, then one line per run that ended without a result, with its reason."""
    console.print(sweep_table(results))
    for r in results:
        if not r.finished and r.status != "pending":
            console.print(run_line(r), highlight=False, markup=False, soft_wrap=True)
    waiting = sum(1 for r in results if r.status == "pending")
    if waiting:
        console.print(f"{waiting} runs not started", highlight=False)
