"""The root of proprio's exceptions, and which of them are the user's to fix.

Every exception proprio raises on purpose derives from :class:`ProprioError`.
Those whose message is a complete, actionable sentence about something the
user can change -- a task file, an option, a rig file, an unreachable robot,
a robot that fell -- also derive from :class:`UserError`: the command line
prints them as one line and exits with status 2, never with a traceback.
The others mark a bug or a broken invariant and keep their traceback.

Each keeps the built-in base it always had (``ValueError``, ``RuntimeError``,
``KeyError``), so ``except ValueError`` still catches a bad task file.
"""

from __future__ import annotations

__all__ = ["ProprioError", "UserError"]


class ProprioError(Exception):
    """Base of every exception proprio raises."""


class UserError(ProprioError):
    """A problem the user can fix; the message says what and where (one line, exit 2)."""
