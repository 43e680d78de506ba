"""Fixtures every test module shares.

py_trees keeps one blackboard per process, and pytest runs many trees in
one process: each test starts and ends with an empty one, so keys and
clients one test registered cannot leak into the next.

MuJoCo picks its OpenGL backend at its first import, and some test modules
import it directly: headless EGL is chosen here, before any of them, as
``proprio.drivers.sim`` does for the program.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest
from fakes import reset_blackboard


@pytest.fixture(autouse=True)
def _clean_blackboard() -> Iterator[None]:
    reset_blackboard()
    yield
    reset_blackboard()
