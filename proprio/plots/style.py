"""The look shared by every figure family of ``proprio plot``.

One place for sizes, colours and the rc settings, so that the figures of a
run read as one set (the same foot is the same colour everywhere, the same
transition keeps its colour from the cost plot to the CoP plot).  Figures are
built with :class:`matplotlib.figure.Figure` directly, never through pyplot:
no global figure state, no GUI backend, safe to call from tests and tools.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import matplotlib as mpl
from matplotlib.figure import Figure

__all__ = [
    "DPI",
    "RC",
    "SIDE_COLORS",
    "SIDE_LABELS",
    "STATUS_MARKERS",
    "TARGET_COLOR",
    "new_figure",
    "save_figure",
    "styled",
    "transition_colors",
]

#: PNG resolution: sharp on a laptop screen and in a README without being heavy.
DPI = 150
#: Feet keep these colours in every figure (left blue, right red: port/starboard-ish).
SIDE_COLORS: dict[str, str] = {"left": "#1f77b4", "right": "#d62728"}
SIDE_LABELS: dict[str, str] = {"left": "left foot", "right": "right foot"}
#: Colour of targets that belong to no transition colour (e.g. a threshold line).
TARGET_COLOR = "#333333"
#: End-of-transition markers in the cost plot: how the search ended.
STATUS_MARKERS: dict[str, dict[str, Any]] = {
    "converged": {"marker": "o", "markersize": 8, "label": "converged"},
    "stopped": {"marker": "X", "markersize": 9, "label": "stopped (update budget)"},
    "aborted": {
        "marker": "D",
        "markersize": 7,
        "markerfacecolor": "white",
        "label": "unfinished (run stopped)",
    },
}
#: rc settings applied while a figure is built (rcParams are read when an
#: artist is created, so the whole drawing runs inside :func:`styled`).
RC: dict[str, Any] = {
    "font.size": 9.0,
    "axes.titlesize": 10.5,
    "axes.labelsize": 9.5,
    "legend.fontsize": 8.0,
    "legend.framealpha": 0.9,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "lines.linewidth": 1.4,
    "savefig.dpi": DPI,
    "savefig.bbox": "tight",
    "savefig.pad_inches": 0.1,
}
#: Up to this many transitions get tab10's strong colours, more get tab20's.
_TAB10_MAX = 10


@contextmanager
def styled() -> Iterator[None]:
    """Draw inside this context so every artist picks up :data:`RC`."""
    with mpl.rc_context(RC):
        yield


def transition_colors(n: int) -> list[tuple[float, float, float, float]]:
    """``n`` distinguishable colours, one per transition, stable for a given n."""
    cmap = mpl.colormaps["tab10" if n <= _TAB10_MAX else "tab20"]
    return [cmap(i % cmap.N) for i in range(max(n, 0))]


def new_figure(figsize: tuple[float, float]) -> Figure:
    """A pyplot-free figure with constrained layout (labels never overlap)."""
    return Figure(figsize=figsize, layout="constrained")


def save_figure(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as PNG at :data:`DPI` and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=DPI)
    return path
