"""The live view's user-fixable errors (one line, exit status 2)."""

from __future__ import annotations

from proprio.errors import UserError

__all__ = ["LiveError", "NotARunError"]


class LiveError(UserError, RuntimeError):
    """The live view cannot serve as asked (a bad port or host, a port in use)."""


class NotARunError(LiveError):
    """``proprio view DIR``: DIR holds no run."""
