"""benchmarks/constraints.txt: the versions the published figures were measured with.

It must stay installable with the project (every pin satisfies pyproject's
own bounds) and cover the numeric stack the walk's outcomes depend on.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The packages whose versions change the simulated walk's per-seed runs.
NUMERIC_STACK = {"numpy", "scipy", "mujoco", "opencv-python-headless"}


def _normal(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _pins() -> dict[str, str]:
    pins: dict[str, str] = {}
    for line in (ROOT / "benchmarks" / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, version = line.partition("==")
        assert sep and version, f"constraints.txt: {line!r} is not NAME==VERSION"
        pins[_normal(name)] = version
    return pins


def _bounds() -> dict[str, str]:
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    out = {}
    for dep in deps:
        m = re.match(r"([A-Za-z0-9_.-]+)(.*)", dep)
        assert m is not None
        out[_normal(m.group(1))] = m.group(2)
    return out


def _version(v: str) -> tuple[int, ...]:
    return tuple(int(x) for x in re.findall(r"\d+", v)[:3])


def test_the_numeric_stack_is_pinned():
    assert {_normal(n) for n in NUMERIC_STACK} <= set(_pins())


def test_every_pin_satisfies_the_projects_own_bounds():
    bounds = _bounds()
    for name, version in _pins().items():
        for clause in filter(None, (c.strip() for c in bounds.get(name, "").split(","))):
            op, bound = re.match(r"(>=|<=|<|>|==)\s*(.+)", clause).groups()  # type: ignore[union-attr]
            v, b = _version(version), _version(bound)
            ok = {">=": v >= b, "<=": v <= b, "<": v < b, ">": v > b, "==": v == b}[op]
            assert ok, f"constraints.txt pins {name}=={version}, pyproject asks {clause}"
