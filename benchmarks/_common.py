"""Shared helpers of the benchmark scripts (each prints JSON with --json)."""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

__all__ = [
    "add_sweep_args",
    "bench_main",
    "finished_run",
    "machine",
    "run_quietly",
    "stats",
    "sweep_runs",
]


def stats(values: list[float] | np.ndarray) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    return {
        "median": float(np.median(a)),
        "mean": float(np.mean(a)),
        "p95": float(np.percentile(a, 95)),
        "max": float(np.max(a)),
    }


def run_quietly(
    task: Path, options: Mapping[str, str], out_dir: Path
) -> tuple[dict[str, Any], dict[str, Any], float]:
    """``proprio run`` without its progress lines: (summary, plan.json, wall seconds)."""
    from proprio.runner import run_task

    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        summary = run_task(str(task), driver_options=dict(options), out_dir=out_dir, quiet=True)
    wall = time.perf_counter() - t0
    return summary, json.loads((out_dir / "plan.json").read_text()), wall


def add_sweep_args(p: argparse.ArgumentParser) -> None:
    """``--workers`` and ``--address``: where the benchmark's runs run (the sweep runner)."""
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="runs at once on the sweep runner (default: the machine's or cluster's CPUs)",
    )
    p.add_argument("--address", default=None, help="an existing Ray cluster (default: local)")


def sweep_runs(
    specs: Sequence[Any],
    root: Path,
    args: argparse.Namespace,
    grid: Mapping[str, Any] | None = None,
) -> list[Any]:
    """Run ``specs`` (:class:`proprio.sweep.RunSpec`) through the sweep runner under
    ``root``, one line per ended run on stderr; returns the results in order.

    Finished runs already under ``root`` are reused.  Ctrl-C keeps the
    finished ones and ends the benchmark.
    """
    from rich.console import Console

    from proprio.sweep import run_sweep
    from proprio.sweep.report import SweepProgress

    progress = SweepProgress(Console(stderr=True))
    with progress:
        outcome = run_sweep(
            specs,
            root,
            grid=grid,
            workers=getattr(args, "workers", None),
            address=getattr(args, "address", None),
            on_start=progress.start,
            on_result=progress.ended,
        )
    if outcome.interrupted:
        raise KeyboardInterrupt
    return outcome.results


def finished_run(result: Any, root: Path) -> tuple[dict[str, Any], dict[str, Any], float]:
    """``(summary, plan.json, wall seconds)`` of a run that finished, as
    :func:`run_quietly` gives them; raises RuntimeError with the reason otherwise."""
    if not result.finished:
        raise RuntimeError(
            f"run {result.spec.path} ({result.spec.condition}, seed {result.spec.seed}) "
            f"{result.status}: {result.reason}"
        )
    run_dir = Path(root) / result.spec.path
    plan = json.loads((run_dir / "plan.json").read_text())
    return result.summary, plan, float(result.summary["wall_s"])


def machine() -> dict[str, Any]:
    return {
        "cpus": os.cpu_count(),
        "python": sys.version.split()[0],
        "mujoco_gl": os.environ.get("MUJOCO_GL"),
    }


def bench_main(
    description: str,
    run: Callable[[argparse.Namespace], dict[str, Any]],
    add_args: Callable[[argparse.ArgumentParser], None] | None = None,
) -> None:
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    if add_args:
        add_args(parser)
    args = parser.parse_args()
    result = run(args)
    result["machine"] = machine()
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for key, value in result.items():
            print(f"{key}: {value}")
