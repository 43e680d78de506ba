"""Shared helpers of the benchmark scripts (each prints JSON with --json)."""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

__all__ = ["bench_main", "machine", "run_quietly", "stats"]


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
