"""Rig files: the sensor layout of a rig, read and validated.

The layout itself (:class:`~proprio.contracts.RigLayout`: the load cells,
the shoe outlines, the tags and the camera) is part of
:mod:`proprio.contracts`; this module reads it from YAML.  The simulated rig
ships as ``sensing/rigs/sim_nao_v6.yaml`` and the sim driver builds its
shoes from it.
"""

from __future__ import annotations

from pathlib import Path

import yaml
from pydantic import ValidationError

from proprio.contracts import RigLayout
from proprio.errors import UserError

__all__ = ["RigError", "default_rig", "load_rig"]

_RIG_DIR = Path(__file__).resolve().parent / "rigs"


class RigError(UserError, ValueError):
    """A rig file is missing, malformed or physically inconsistent."""


def load_rig(path: str | Path) -> RigLayout:
    """Read and validate a rig YAML file; errors name the file and the field."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise RigError(f"{path}: cannot read rig file ({exc.strerror})") from exc
    except yaml.YAMLError as exc:
        raise RigError(f"{path}: not valid YAML: {exc}") from exc
    try:
        return RigLayout.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in first["loc"]) or "<top level>"
        value = first.get("input")
        raise RigError(f"{path}: field '{loc}': {first['msg']} (value: {value!r})") from exc


def default_rig() -> RigLayout:
    """The simulated NAO V6 rig shipped with proprio."""
    return load_rig(_RIG_DIR / "sim_nao_v6.yaml")
