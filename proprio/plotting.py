"""``proprio plot DIR``: draw every figure a run (or sweep) directory has data for.

Each figure family lives in its own module under :mod:`proprio.plots` and
returns the PNG paths it wrote; a family whose input file is absent is skipped.
"""

from __future__ import annotations

import importlib
from pathlib import Path

import matplotlib

from proprio.errors import UserError

matplotlib.use("Agg")

__all__ = ["FIGURE_FAMILIES", "plot_run"]

#: (module under proprio.plots, file in the run directory it needs)
FIGURE_FAMILIES: tuple[tuple[str, str], ...] = (
    ("walk", "searches.jsonl"),
    ("calibration", "calibration.json"),
    ("sweep", "sweep.json"),
)


class PlotError(UserError, RuntimeError):
    """The directory holds no run to plot."""


def plot_run(run_dir: Path) -> list[Path]:
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise PlotError(f"{run_dir}: no such run directory")
    written: list[Path] = []
    for module, needed in FIGURE_FAMILIES:
        if (run_dir / needed).exists():
            mod = importlib.import_module(f"proprio.plots.{module}")
            written += mod.plot(run_dir)
    if not written:
        names = ", ".join(n for _, n in FIGURE_FAMILIES)
        raise PlotError(f"{run_dir}: nothing to plot (expected one of: {names})")
    return written
