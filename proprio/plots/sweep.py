"""The figure of a sweep: conditions by seeds, coloured by the share of goals met.

``plot(sweep_dir)`` reads ``sweep.json`` (:mod:`proprio.sweep.runner`) and
writes ``sweep_goals.png``: one row per condition (in the grid's order), one
column per seed, each cell coloured by ``goals_met / goals_total`` from red
(none) to green (all) and labelled ``met/total``.  A run that fell is framed
in black and labelled ``fell``; a run that failed, timed out or has not run is grey, labelled
with its status.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.patches import Rectangle

from proprio.plots.style import new_figure, save_figure, styled

#: Statuses of a run with a result (``proprio.sweep.runner.FINISHED``; not
#: imported, so drawing a sweep needs no Ray and no runner).
FINISHED = ("completed", "stopped")

__all__ = ["HEATMAP_FILE", "goals_matrix", "plot"]

HEATMAP_FILE = "sweep_goals.png"
#: Colour of a cell without a result (failed, timed out, not run).
NO_RESULT_COLOR = "#c8c8c8"
#: A run that fell: a frame of this colour and width (points) around its cell.
FELL_COLOR = "black"
FELL_FRAME_PT = 3.0
#: Above this many cells a row or column, the cells carry no text (it would not fit).
MAX_LABELLED = 30
#: Cell size (inches) and the figure's margins for titles and the colour bar.
CELL_IN = 0.55
MARGIN_W_IN = 3.5
MARGIN_H_IN = 1.6


def _seed_label(seed: Any) -> str:
    return "default" if seed is None else str(seed)


def goals_matrix(
    runs: Sequence[Mapping[str, Any]], condition_order: Sequence[str] = ()
) -> tuple[list[str], list[Any], np.ndarray, list[list[Mapping[str, Any] | None]]]:
    """``(conditions, seeds, share, cells)``: share is NaN where a run has no result."""
    conds = list(condition_order)
    for r in runs:
        if r["condition"] not in conds:
            conds.append(r["condition"])
    seeds = sorted({r.get("seed") for r in runs}, key=lambda s: (s is not None, s or 0))
    share = np.full((len(conds), len(seeds)), np.nan)
    cells: list[list[Mapping[str, Any] | None]] = [[None] * len(seeds) for _ in conds]
    for r in runs:
        i, j = conds.index(r["condition"]), seeds.index(r.get("seed"))
        cells[i][j] = r
        if r.get("status") in FINISHED and r.get("goals_total"):
            share[i, j] = float(r["goals_met"] or 0) / float(r["goals_total"])
    return conds, seeds, share, cells


def plot(sweep_dir: Path) -> list[Path]:
    sweep_dir = Path(sweep_dir)
    data = json.loads((sweep_dir / "sweep.json").read_text())
    order = [c["name"] for c in (data.get("grid") or {}).get("conditions", [])]
    runs = data.get("runs") or []
    if not runs:
        return []
    conds, seeds, share, cells = goals_matrix(runs, order)
    n_rows, n_cols = len(conds), len(seeds)
    label = n_rows <= MAX_LABELLED and n_cols <= MAX_LABELLED
    with styled():
        fig = new_figure((MARGIN_W_IN + CELL_IN * n_cols, MARGIN_H_IN + CELL_IN * max(n_rows, 2)))
        ax = fig.add_subplot()
        cmap = mpl.colormaps["RdYlGn"].with_extremes(bad=NO_RESULT_COLOR)
        im = ax.imshow(np.ma.masked_invalid(share), cmap=cmap, vmin=0.0, vmax=1.0, aspect="auto")
        ax.grid(False)
        ax.set_xticks(range(n_cols), [_seed_label(s) for s in seeds])
        ax.set_yticks(range(n_rows), conds)
        ax.set_ylabel("condition")
        ax.set_xticks(np.arange(-0.5, n_cols, 1.0), minor=True)
        ax.set_yticks(np.arange(-0.5, n_rows, 1.0), minor=True)
        ax.grid(which="minor", color="white", linewidth=2.0, alpha=1.0)
        ax.tick_params(which="minor", length=0)
        falls = 0
        for i in range(n_rows):
            for j in range(n_cols):
                r = cells[i][j]
                if r is None:
                    text = "not run"
                elif r.get("status") in FINISHED:
                    text = f"{r.get('goals_met')}/{r.get('goals_total')}"
                else:
                    text = str(r.get("status"))
                if r is not None and r.get("fell"):
                    falls += 1
                    text += "\nfell"
                    ax.add_patch(
                        Rectangle(
                            (j - 0.5, i - 0.5),
                            1.0,
                            1.0,
                            fill=False,
                            edgecolor=FELL_COLOR,
                            linewidth=FELL_FRAME_PT,
                            zorder=3,
                        )
                    )
                if label:
                    ax.text(j, i, text, ha="center", va="center", fontsize=8.5, color="black")
        ax.set_xlabel("seed" + ("   (black frame: the run fell)" if falls else ""))
        fig.colorbar(im, ax=ax, label="goals met (share of transitions)", shrink=0.9)
        task = ", ".join(t.get("source", "?") for t in (data.get("tasks") or {}).values())
        done = [r for r in runs if r.get("status") in FINISHED]
        met = sum(int(r.get("goals_met") or 0) for r in done)
        total = sum(int(r.get("goals_total") or 0) for r in done)
        no_result = len(runs) - len(done)
        ax.set_title(
            f"{task}: goals met {met}/{total}, {falls} fell, "
            f"{no_result} without a result, of {len(runs)} runs",
            loc="left",
        )
        return [save_figure(fig, sweep_dir / HEATMAP_FILE)]
