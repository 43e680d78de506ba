"""The command line as a shell user meets it (pipes, exit codes)."""

from __future__ import annotations

import subprocess
import sys


def test_show_piped_into_a_reader_that_stops_early_is_quiet() -> None:
    """`proprio show tasks/walk.yaml | head` must not end in a BrokenPipeError traceback."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "proprio", "show", "walk"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None and proc.stderr is not None
    first = proc.stdout.readline()
    proc.stdout.close()  # the reader leaves, as `head -1` does
    err = proc.stderr.read().decode()
    rc = proc.wait(timeout=60)
    assert first.startswith(b"{-} walk"), first
    assert "Traceback" not in err, err
    assert rc == 0
