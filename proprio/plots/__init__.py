"""Figure families of ``proprio plot`` (one module each, ``plot(run_dir) -> list[Path]``)."""
