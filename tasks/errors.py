"""The one exception a task file raises, and how its location is written.

A roboticist fixes a task file from the error message alone, so every
:class:`TaskError` says *where* (file, line and the path inside the YAML
document, e.g. ``sequence[2].transition.joints[1]``), *what* is wrong, and
*which value* it is about.  The class lives in its own module so that the
loader and the registry can both raise it without importing each other.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

from proprio.errors import UserError

__all__ = ["MISSING", "TaskError", "format_path"]

#: Marks "no value to show" (a missing key, a missing file).
MISSING: object = type("_Missing", (), {"__repr__": lambda self: "<missing>"})()

_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_MAX_VALUE_CHARS = 120


def format_path(parts: Sequence[str | int]) -> str:
    """``('sequence', 2, 'transition', 'joints', 1)`` -> ``sequence[2].transition.joints[1]``.

    Keys that are not identifiers are quoted (``parameters['my key']``) so
    the path stays unambiguous.
    """
    out = ""
    for part in parts:
        if isinstance(part, int):
            out += f"[{part}]"
        elif _IDENTIFIER.match(part):
            out += f".{part}" if out else part
        else:
            out += f"[{part!r}]"
    return out or "<top level>"


def _short_repr(value: object) -> str:
    text = repr(value)
    if len(text) > _MAX_VALUE_CHARS:
        text = text[: _MAX_VALUE_CHARS - 3] + "..."
    return text


class TaskError(UserError, ValueError):
    """A task file is missing, malformed, or asks for something impossible.

    Raised by :func:`proprio.tasks.loader.load_task` (structure) and
    :func:`proprio.tasks.loader.resolve` (values), always before the robot moves.
    The message reads ``FILE:LINE: PATH: PROBLEM (value: VALUE)``; the parts
    are also attributes for programs (``file``, ``line``, ``column``,
    ``path``, ``value``, ``problem``).  Where one check found several
    problems, the others are ``further`` TaskErrors, each on a line of its
    own after the first.
    """

    def __init__(
        self,
        problem: str,
        *,
        file: str | Path,
        path: Sequence[str | int] | str = (),
        value: object = MISSING,
        line: int | None = None,
        column: int | None = None,
        further: Sequence[TaskError] = (),
    ) -> None:
        self.problem = problem
        self.file = str(file)
        self.path = path if isinstance(path, str) else format_path(path)
        self.value = value
        self.line = line
        self.column = column
        where = self.file
        if line is not None:
            where += f":{line}"
            if column is not None:
                where += f":{column}"
        message = f"{where}: {self.path}: {problem}"
        if value is not MISSING:
            message += f" (value: {_short_repr(value)})"
        self.further = tuple(further)
        for other in self.further:
            message += "\n" + str(other)
        super().__init__(message)
