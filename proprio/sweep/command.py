"""``proprio sweep TASK --out DIR``: one task over a grid of worlds and seeds, on Ray.

Everything the command line can get wrong is refused here, before Ray
starts: the seeds, the grid (:mod:`proprio.sweep.grid`), the task file and
its includes (:class:`~proprio.sweep.bundle.TaskBundle`), the workers and the
timeout, and a ``DIR`` that holds other runs.

Layout of ``DIR``: ``sweep.json``; ``task/<digest>/`` (the task's files as
run); ``runs/<condition>/seed<N>/`` (each run's usual files plus
``sweep_run.json``).  Exit status: 0 every run met every goal; 3 every run
completed, some goals missed; 1 a run stopped (a fall), failed or timed out;
2 bad input, nothing ran; 130 Ctrl-C (finished runs kept: call again to
continue).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from proprio.errors import (
    EXIT_GOALS_MISSED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_STOPPED,
)
from proprio.errors import UsageError as CliError
from proprio.sweep.bundle import TaskBundle
from proprio.sweep.grid import (
    SEED_OPTION,
    Condition,
    GridError,
    check_grid,
    conditions,
    dirname,
    option_types,
    parse_seeds,
    parse_set,
)
from proprio.sweep.runner import RunResult, RunSpec, SweepError, run_sweep

__all__ = ["RUNS_FOLDER", "add_arguments", "cmd_sweep", "exit_status", "specs_for"]

#: Table width (characters) when the output is not a terminal.
NON_TERMINAL_WIDTH = 120
#: Under ``DIR``: one folder per condition, one per seed inside it.
RUNS_FOLDER = "runs"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``proprio sweep`` options (registered by :mod:`proprio.cli`)."""
    p.add_argument("task", help="task file path or shipped task name")
    p.add_argument("--out", type=Path, required=True, help="sweep directory (created)")
    p.add_argument(
        "--seeds", default="0:1", help="simulator seeds A:B (A to B-1) or one seed (default 0)"
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=V1,V2,...",
        help="world option values, repeatable: the grid is every combination",
    )
    p.add_argument(
        "--workers", type=int, help="runs at once (default: the machine's or cluster's CPUs)"
    )
    p.add_argument(
        "--address", help="an existing Ray cluster (default: a local Ray, stopped after the sweep)"
    )
    p.add_argument("--run-timeout", type=float, metavar="S", help="cancel a run after S seconds")
    p.add_argument("--quiet", action="store_true", help="no progress bar or per-run lines")


def specs_for(
    bundle: TaskBundle, conds: Sequence[Condition], seeds: Sequence[int]
) -> list[RunSpec]:
    """Every condition on every seed, in ``DIR/runs/<condition>/seed<N>``."""
    return [
        RunSpec(
            path=f"{RUNS_FOLDER}/{dirname(c.name)}/seed{seed}",
            bundle=bundle,
            options={**c.options, SEED_OPTION: str(seed)},
            condition=c.name,
            seed=seed,
        )
        for c in conds
        for seed in seeds
    ]


def exit_status(results: Sequence[RunResult]) -> int:
    """0 all goals met; 3 all completed, goals missed; 1 any run stopped or failed."""
    if any(r.status != "completed" for r in results):
        return EXIT_STOPPED
    if any(r.reason for r in results):  # a completed run's reason: the goals it missed
        return EXIT_GOALS_MISSED
    return EXIT_OK


def cmd_sweep(args: argparse.Namespace) -> int:
    from rich.console import Console

    from proprio.sweep.report import SweepProgress, print_report

    try:
        seeds = parse_seeds(args.seeds)
        grid = parse_set(args.set)
        check_grid(grid, option_types("sim"))
    except GridError as exc:
        raise CliError(str(exc)) from None
    if args.workers is not None and args.workers < 1:
        raise CliError(f"--workers {args.workers}: expected at least 1")
    if args.run_timeout is not None and not args.run_timeout > 0:
        raise CliError(f"--run-timeout {args.run_timeout:g}: expected seconds > 0")
    bundle = TaskBundle.from_task(args.task)
    conds = conditions(grid)
    specs = specs_for(bundle, conds, seeds)
    description = {
        "task": str(args.task),
        "seeds": seeds,
        "set": grid,
        "conditions": [{"name": c.name, "options": dict(c.options)} for c in conds],
    }
    progress = SweepProgress(quiet=args.quiet)
    try:
        with progress:
            outcome = run_sweep(
                specs,
                args.out,
                grid=description,
                workers=args.workers,
                address=args.address,
                run_timeout_s=args.run_timeout,
                on_start=progress.start,
                on_result=progress.ended,
            )
    except SweepError as exc:
        raise CliError(str(exc)) from None
    console = Console()
    if not console.is_terminal:  # a log or a pipe: no terminal to fit, keep the columns whole
        console = Console(width=NON_TERMINAL_WIDTH)
    print_report(console, outcome.results)
    print(f"wrote {Path(args.out) / 'sweep.json'}; `proprio plot {args.out}` draws the heatmap")
    if outcome.interrupted:
        kept = sum(1 for r in outcome.results if r.finished)
        print(
            f"proprio sweep: interrupted; {kept} finished runs kept in {args.out}: "
            "the same command continues the sweep",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    return exit_status(outcome.results)
