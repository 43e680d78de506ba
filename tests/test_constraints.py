"""benchmarks/constraints.txt: the versions the published figures were measured with.

It must stay installable with the project (every pin satisfies pyproject's
own bounds) and cover the numeric stack the walk's outcomes depend on.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from packaging.requirements import Requirement  # packaging: a pytest dependency
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
#: The packages whose versions change the simulated walk's per-seed runs.
NUMERIC_STACK = {"numpy", "scipy", "mujoco", "opencv-python-headless"}


def _pins() -> dict[str, str]:
    pins: dict[str, str] = {}
    for line in (ROOT / "benchmarks" / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, version = line.partition("==")
        assert sep and version, f"constraints.txt: {line!r} is not NAME==VERSION"
        pins[canonicalize_name(name)] = version
    return pins


def _requirements() -> dict[str, Requirement]:
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    return {canonicalize_name(r.name): r for r in map(Requirement, deps)}


def test_the_numeric_stack_is_pinned():
    assert {canonicalize_name(n) for n in NUMERIC_STACK} <= set(_pins())


def test_every_pin_satisfies_the_projects_own_bounds():
    requirements = _requirements()
    for name, version in _pins().items():
        if name in requirements:
            spec = requirements[name].specifier
            assert spec.contains(version), (
                f"constraints.txt pins {name}=={version}, pyproject asks {spec}"
            )
