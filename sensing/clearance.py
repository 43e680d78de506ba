"""Clearance between the two shoes, from the measured shoe poses and the rig's plate outlines.

Why it is measured: the shoe plates are wider than the feet, so with both
feet down the plates are only about a centimetre apart (the simulated rig: 12
mm at the start). A foot that is dragged sideways while it unloads ends up
pressed against the other shoe. There the unloaded foot hangs on the other
plate by friction. Every small probe of its leg then only changes how hard it
presses, so a slide's search sees no joint that moves the foot, and it
stalls. The gap makes that state visible in the per-search log and in the
run summary.

The gap is the shortest distance between the two outline polygons (the rig's
``outline_m``, moved by the shoe poses vision measured) on the floor plane
of the world-tag frame. It is 0 when they overlap or touch.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from proprio.contracts import SIDES, RigLayout, Side
from proprio.sensing.transforms import transform_points

__all__ = [
    "SHOES_TOUCH_M",
    "plates_touch",
    "polygon_gap_m",
    "shoe_gap_m",
    "shoe_outline_world",
]

#: A gap at or below this (m) counts as the shoes touching: it is about the
#: spread of the vision's shoe positions, so below it contact cannot be ruled out.
SHOES_TOUCH_M = 0.001


def plates_touch(gap_mm: float | None) -> bool:
    """True when a reported gap (mm, as in ``summary.json``) counts as touching; None: unknown."""
    return gap_mm is not None and gap_mm <= 1000.0 * SHOES_TOUCH_M


def shoe_outline_world(rig: RigLayout, side: Side, T_world_shoe: np.ndarray) -> np.ndarray:
    """(N, 2) plate outline of ``side`` on the floor, in the world-tag frame (m)."""
    outline = np.asarray(rig.shoe(side).outline_m, dtype=float)
    return transform_points(np.asarray(T_world_shoe, dtype=float), outline)[:, :2]


def shoe_gap_m(rig: RigLayout, feet_world: Mapping[Side, np.ndarray]) -> float:
    """The gap (m) between the two shoe plates; 0 when they touch or overlap."""
    left, right = (shoe_outline_world(rig, s, feet_world[s]) for s in SIDES)
    return polygon_gap_m(left, right)


def polygon_gap_m(a: np.ndarray, b: np.ndarray) -> float:
    """Shortest distance between two simple polygons ((N, 2) vertex arrays); 0 if they meet."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != 2 or b.shape[1] != 2:
        raise ValueError(f"polygons must be (N, 2) arrays, got {a.shape} and {b.shape}")
    if len(a) < 3 or len(b) < 3:
        raise ValueError(f"a polygon needs >= 3 vertices, got {len(a)} and {len(b)}")
    edges_a = list(zip(a, np.roll(a, -1, axis=0), strict=True))
    edges_b = list(zip(b, np.roll(b, -1, axis=0), strict=True))
    if any(_segments_cross(p, q, r, s) for p, q in edges_a for r, s in edges_b):
        return 0.0
    if _inside(a[0], b) or _inside(b[0], a):
        return 0.0
    d = min(_point_segment(p, r, s) for p in a for r, s in edges_b)
    return float(min(d, min(_point_segment(p, r, s) for p in b for r, s in edges_a)))


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def _segments_cross(p: np.ndarray, q: np.ndarray, r: np.ndarray, s: np.ndarray) -> bool:
    """True when segments pq and rs share a point (touching counts)."""
    d1, d2 = _cross(r, s, p), _cross(r, s, q)
    d3, d4 = _cross(p, q, r), _cross(p, q, s)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and 0.0 not in (d1, d2, d3, d4):
        return True
    return any(
        d == 0.0 and _point_segment(x, u, v) == 0.0
        for d, x, u, v in ((d1, p, r, s), (d2, q, r, s), (d3, r, p, q), (d4, s, p, q))
    )


def _point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    n = float(ab @ ab)
    t = 0.0 if n == 0.0 else min(1.0, max(0.0, float((p - a) @ ab) / n))
    return float(np.linalg.norm(p - (a + t * ab)))


def _inside(p: np.ndarray, poly: np.ndarray) -> bool:
    """Even-odd rule."""
    x, y = float(p[0]), float(p[1])
    inside = False
    for (x1, y1), (x2, y2) in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside
