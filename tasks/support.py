"""The support polygon of a planned stance, from the shoe outlines of the rig.

A CoP target outside the support polygon can never be reached: the search
would push the robot over.  The loader therefore checks every CoP target
against the convex hull of the shoe plates that are planned to be on the
floor, placed at their target x, y and yaw in the floating base (roll and
pitch of a flat-standing plate are ~0 and are ignored).  Only the rig's
sensor layout (plate outlines) is used, never a robot model.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from proprio.contracts import RigLayout, Side

__all__ = ["SupportPolygon", "convex_hull", "support_polygon"]

Point = tuple[float, float]


def _cross(o: Point, a: Point, b: Point) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def convex_hull(points: Iterable[Point]) -> list[Point]:
    """Counter-clockwise convex hull (Andrew's monotone chain), no repeated end point."""
    pts = sorted(set(points))
    if len(pts) <= 2:
        return pts
    lower: list[Point] = []
    for p in pts:
        while len(lower) >= 2 and _cross(lower[-2], lower[-1], p) <= 0.0:
            lower.pop()
        lower.append(p)
    upper: list[Point] = []
    for p in reversed(pts):
        while len(upper) >= 2 and _cross(upper[-2], upper[-1], p) <= 0.0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def _segment_distance(p: Point, a: Point, b: Point) -> float:
    ax, ay = b[0] - a[0], b[1] - a[1]
    length2 = ax * ax + ay * ay
    t = (
        0.0
        if length2 == 0.0
        else max(0.0, min(1.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay) / length2))
    )
    return math.hypot(p[0] - (a[0] + t * ax), p[1] - (a[1] + t * ay))


@dataclass(frozen=True)
class SupportPolygon:
    """A convex polygon (counter-clockwise vertices) and the feet that make it."""

    vertices: tuple[Point, ...]
    feet: tuple[Side, ...]

    def contains(self, point: Sequence[float], tol: float = 1e-9) -> bool:
        if len(self.vertices) < 3:
            return False
        p = (float(point[0]), float(point[1]))
        n = len(self.vertices)
        return all(
            _cross(self.vertices[i], self.vertices[(i + 1) % n], p) >= -tol for i in range(n)
        )

    def distance_outside(self, point: Sequence[float]) -> float:
        """0 inside; else the distance to the polygon's boundary, m."""
        if self.contains(point):
            return 0.0
        p = (float(point[0]), float(point[1]))
        n = len(self.vertices)
        return min(
            _segment_distance(p, self.vertices[i], self.vertices[(i + 1) % n]) for i in range(n)
        )

    def describe(self) -> str:
        xs = [v[0] for v in self.vertices]
        ys = [v[1] for v in self.vertices]
        return (
            f"support polygon of the {' and '.join(self.feet)} shoe"
            f"{'s' if len(self.feet) > 1 else ''} spans x {min(xs):.4f}..{max(xs):.4f}, "
            f"y {min(ys):.4f}..{max(ys):.4f} m"
        )


def support_polygon(
    rig: RigLayout, placements: dict[Side, tuple[float, float, float]]
) -> SupportPolygon:
    """Hull of the shoe outlines placed at ``side -> (x, y, yaw)`` in the floating base."""
    points: list[Point] = []
    for side, (x, y, yaw) in placements.items():
        c, s = math.cos(yaw), math.sin(yaw)
        for ox, oy in rig.shoe(side).outline_m:
            points.append((x + c * ox - s * oy, y + s * ox + c * oy))
    return SupportPolygon(vertices=tuple(convex_hull(points)), feet=tuple(placements))
