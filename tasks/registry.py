"""The task files shipped with proprio, by name.

Every ``*.yaml`` next to this module is a shipped task; its name is the file
stem (``walk`` for ``tasks/walk.yaml``).  The CLI accepts either a name or a
path (``proprio run walk``, ``proprio run ./my_walk.yaml``), and an
``include`` item may name a shipped task instead of a relative path.
"""

from __future__ import annotations

import difflib
from pathlib import Path

from proprio.tasks.errors import TaskError

__all__ = ["TASK_DIR", "find_task", "shipped_tasks"]

#: Where the shipped task files live.
TASK_DIR = Path(__file__).resolve().parent
_SUFFIXES = (".yaml", ".yml")


def shipped_tasks() -> dict[str, Path]:
    """Shipped task name -> file, sorted by name."""
    files = [p for p in TASK_DIR.iterdir() if p.suffix in _SUFFIXES and p.is_file()]
    return {p.stem: p for p in sorted(files, key=lambda p: p.stem)}


def _looks_like_path(text: str) -> bool:
    return text.endswith(_SUFFIXES) or "/" in text or "\\" in text


def find_task(name_or_path: str | Path, *, relative_to: Path | None = None) -> Path:
    """The file of a task given as a path or as a shipped name.

    A path is tried first (relative to ``relative_to`` when given, else to the
    working directory); a bare name (no directory, no ``.yaml``) then falls
    back to the shipped tasks.  The error lists the shipped names, closest
    first.
    """
    text = str(name_or_path)
    candidate = Path(text).expanduser()
    if relative_to is not None and not candidate.is_absolute():
        candidate = relative_to / candidate
    if candidate.is_file():
        return candidate
    shipped = shipped_tasks()
    if not _looks_like_path(text) and text in shipped:
        return shipped[text]
    close = difflib.get_close_matches(Path(text).stem, list(shipped), n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    known = ", ".join(shipped) or "none"
    raise TaskError(
        f"task file not found (not a file, nor a shipped task: {known}){hint}",
        file=candidate,
        value=text,
    )
