"""The grid of a sweep: conditions (driver options) by seeds.

``--set KEY=V1,V2,...`` (repeatable) spans a grid over driver options: the
conditions are the cartesian product of the values, in the order the keys
were given; ``--seeds A:B`` runs every condition on the seeds ``A`` to
``B - 1``.  A run is one condition on one seed.

The grid is checked here, before any worker starts: every key must be an
option of the driver and every value must have that option's type (an
integer, a number, one of a fixed set of words).  Whether a well-typed value
makes a world (``mass_scale=-1``) is the driver's to say when the run opens
it: that run fails alone, with the driver's reason, and the others go on.
"""

from __future__ import annotations

import itertools
import math
import re
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from proprio.errors import UserError

__all__ = [
    "DEFAULT_CONDITION",
    "SEED_OPTION",
    "Condition",
    "GridError",
    "check_grid",
    "conditions",
    "dirname",
    "option_types",
    "parse_seeds",
    "parse_set",
]

#: The driver option the seeds go into.
SEED_OPTION = "seed"
#: Name of the one condition of a grid without ``--set``.
DEFAULT_CONDITION = "default"
#: Characters kept in a run directory's name (anything else becomes ``_``).
_UNSAFE = re.compile(r"[^A-Za-z0-9._=,+-]")


class GridError(UserError, ValueError):
    """A grid that cannot run (the message names the option and the value)."""


@dataclass(frozen=True)
class Condition:
    """One world of a sweep: a name and the driver options that make it (strings)."""

    name: str
    options: Mapping[str, str] = field(default_factory=dict)


def parse_seeds(text: str) -> list[int]:
    """``"0:20"`` -> seeds 0 to 19; ``"7"`` -> seed 7 alone.

    Raises GridError for anything else, an empty range (``5:2``, ``3:3``) or a
    negative seed.
    """
    raw = str(text).strip()
    first, sep, last = raw.partition(":")
    try:
        a = int(first, 10)
        b = int(last, 10) if sep else a + 1
    except ValueError:
        raise GridError(
            f"--seeds {raw}: expected A:B (seeds A to B-1) or one seed, as integers"
        ) from None
    if a < 0:
        raise GridError(f"--seeds {raw}: seeds are integers >= 0")
    if b <= a:
        raise GridError(f"--seeds {raw}: empty range; expected A:B with A < B (seeds A to B-1)")
    return list(range(a, b))


def parse_set(items: Sequence[str] | None) -> dict[str, list[str]]:
    """``["mass_scale=0.9,1.15", "camera_noise=2"]`` -> ``{key: [values]}`` (in order).

    Raises GridError for an item without ``=``, an empty key or value, a key
    given twice, a value repeated within a key, or the seed (use ``--seeds``).
    """
    grid: dict[str, list[str]] = {}
    for item in items or ():
        key, sep, values = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise GridError(f"--set {item!r}: expected KEY=V1,V2,...")
        if key == SEED_OPTION:
            raise GridError(f"--set {item}: the seeds are given with --seeds A:B")
        if key in grid:
            raise GridError(f"--set {key}: given twice; list every value in one --set {key}=...")
        vals = [v.strip() for v in values.split(",")]
        if any(not v for v in vals):
            raise GridError(f"--set {item}: empty value; expected {key}=V1,V2,...")
        repeated = sorted({v for v in vals if vals.count(v) > 1})
        if repeated:
            raise GridError(f"--set {key}={repeated[0]}: value given twice")
        grid[key] = vals
    return grid


def option_types(driver: str = "sim") -> dict[str, Any]:
    """The options a driver takes and their types, for :func:`check_grid`.

    For the simulator these are the fields of its validated options
    (:class:`proprio.drivers.sim.options.SimOptions`), so a new world option
    is part of the grid as soon as the driver has it.
    """
    if driver != "sim":
        raise GridError(f"sweeps run the simulator (driver sim), not {driver!r}")
    from proprio.drivers.sim.options import SimOptions

    return dict(typing.get_type_hints(SimOptions))


def _type_problem(value: str, annotation: Any) -> str | None:
    """Why ``value`` is not of type ``annotation`` (None when it is, or cannot be told)."""
    if annotation is bool:
        return None if value.lower() in ("true", "false", "1", "0") else "expected true or false"
    if annotation is int:
        try:
            int(value, 10)
        except ValueError:
            return "expected an integer"
        return None
    if annotation is float:
        try:
            x = float(value)
        except ValueError:
            return "expected a number"
        return None if math.isfinite(x) else "expected a finite number"
    if typing.get_origin(annotation) is typing.Literal:
        allowed = [str(a) for a in typing.get_args(annotation)]
        return None if value in allowed else f"expected one of {', '.join(allowed)}"
    return None


def check_grid(grid: Mapping[str, Sequence[str]], types: Mapping[str, Any]) -> None:
    """Refuse a key the driver does not take or a value not of its option's type.

    ``types`` is :func:`option_types`; the message names the key and the value.
    """
    for key, values in grid.items():
        if key not in types:
            known = ", ".join(k for k in types if k != SEED_OPTION)
            raise GridError(
                f"--set {key}={','.join(values)}: unknown option {key!r}; known options: {known}"
            )
        for value in values:
            problem = _type_problem(value, types[key])
            if problem:
                raise GridError(f"--set {key}={value}: {problem}")


def conditions(grid: Mapping[str, Sequence[str]]) -> list[Condition]:
    """Every combination of the grid's values, named ``key=value,key=value``.

    An empty grid is one condition, :data:`DEFAULT_CONDITION`, without options.
    """
    if not grid:
        return [Condition(DEFAULT_CONDITION, {})]
    keys = list(grid)
    out = []
    for values in itertools.product(*(grid[k] for k in keys)):
        options = dict(zip(keys, values, strict=True))
        out.append(Condition(",".join(f"{k}={v}" for k, v in options.items()), options))
    return out


def dirname(name: str) -> str:
    """A directory name for a condition (characters outside ``A-Za-z0-9._=,+-`` -> ``_``)."""
    safe = _UNSAFE.sub("_", name).strip(".")
    return safe or "_"
