"""A task file and its includes as data, so a worker reads no file of the user's.

A sweep's workers may run on other machines that have the installed package
and nothing else.  The task travels with every run as text: the files keep
their places relative to one another (their common folder), so the
``include`` items resolve inside the bundle exactly as they did beside the
original.  A worker writes the bundle into its run's scratch folder and runs
it from there; the sweep keeps a copy under ``DIR/task/``.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

__all__ = ["TaskBundle"]


@dataclass(frozen=True)
class TaskBundle:
    """The files of one task: ``root`` (a relative POSIX path) is the file to run."""

    root: str
    files: Mapping[str, str]
    #: the task as the user named it (a path or a shipped name), for reports
    source: str

    @classmethod
    def from_task(cls, task: str | Path) -> TaskBundle:
        """Read ``task`` (a path or a shipped name) and every file it includes.

        Raises :class:`proprio.tasks.errors.TaskError` for a task that does not
        load, or one whose includes would not resolve inside the bundle (an
        absolute ``include`` path).
        """
        from proprio.tasks.loader import load_task

        loaded = load_task(task)
        paths = [p.resolve() for p in loaded.files()]
        base = Path(os.path.commonpath([p.parent for p in paths]))
        files = {p.relative_to(base).as_posix(): p.read_text(encoding="utf-8") for p in paths}
        bundle = cls(root=paths[0].relative_to(base).as_posix(), files=files, source=str(task))
        bundle.check_self_contained()
        return bundle

    @classmethod
    def from_text(cls, name: str, text: str, source: str | None = None) -> TaskBundle:
        """A task without includes (or whose includes name shipped tasks) from its text."""
        return cls(root=name, files={name: text}, source=source or name)

    @property
    def digest(self) -> str:
        """SHA-1 over every file's path and text: two bundles run the same task iff equal."""
        h = hashlib.sha1()
        for rel in sorted(self.files):
            h.update(rel.encode())
            h.update(b"\0")
            h.update(self.files[rel].encode())
            h.update(b"\0")
        return h.hexdigest()

    def write(self, directory: Path) -> Path:
        """Write the files under ``directory``; returns the path of the task to run."""
        directory = Path(directory)
        for rel, text in self.files.items():
            parts = PurePosixPath(rel).parts
            if PurePosixPath(rel).is_absolute() or ".." in parts:
                raise ValueError(f"bundle path {rel!r} leaves its folder")
            target = directory.joinpath(*parts)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(text, encoding="utf-8")
        return directory.joinpath(*PurePosixPath(self.root).parts)

    def check_self_contained(self) -> None:
        """Load the bundle from a scratch copy: every file must come from the copy
        or from the installed shipped tasks (an ``include`` by shipped name)."""
        from proprio.tasks.errors import TaskError
        from proprio.tasks.loader import load_task
        from proprio.tasks.registry import TASK_DIR

        with tempfile.TemporaryDirectory(prefix="proprio-bundle-") as tmp:
            here = Path(tmp).resolve()
            loaded = load_task(self.write(here))
            for f in loaded.files():
                r = f.resolve()
                if not (r.is_relative_to(here) or r.is_relative_to(TASK_DIR)):
                    raise TaskError(
                        "an include outside the task's folders (an absolute path) cannot "
                        "travel to a sweep's workers; name it relative to the including file",
                        file=Path(self.source),
                        value=str(f),
                    )
