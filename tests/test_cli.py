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


def test_driver_options_are_parsed_before_anything_opens(tmp_path, capsys) -> None:
    import pytest

    from proprio.cli import main
    from proprio.connection import OptionError, parse_driver_options
    from proprio.errors import EXIT_USAGE

    assert parse_driver_options(["seed=3", " payload_kg = 0.3 "]) == {
        "seed": "3",
        "payload_kg": "0.3",
    }
    for bad in ("seed", "=3"):
        with pytest.raises(OptionError, match="expected KEY=VALUE"):
            parse_driver_options([bad])
    out = tmp_path / "run"
    assert main(["run", "shift_cop", "--out", str(out), "--driver-opt", "seed"]) == EXIT_USAGE
    assert "--driver-opt 'seed': expected KEY=VALUE" in capsys.readouterr().err
    assert not out.exists()
    assert main(["probe", "--url", "tcp://127.0.0.1:9559"]) == EXIT_USAGE
    assert "--url is for --driver nao" in capsys.readouterr().err
