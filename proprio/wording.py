"""Counted nouns in the messages a user reads: "1 transition", "2 transitions"."""

from __future__ import annotations

__all__ = ["counted"]


def counted(n: int, noun: str, plural: str | None = None) -> str:
    """``n`` and ``noun``, the noun in the plural unless ``n`` is 1.

    ``plural`` defaults to ``noun + "s"`` (give it for "search" -> "searches").
    """
    return f"{n} {noun if n == 1 else (plural or noun + 's')}"
