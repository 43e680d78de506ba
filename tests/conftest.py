"""Fixtures every test module shares.

py_trees keeps one blackboard per process, and pytest runs many trees in
one process: each test starts and ends with an empty one, so keys and
clients one test registered cannot leak into the next.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from fakes import reset_blackboard


@pytest.fixture(autouse=True)
def _clean_blackboard() -> Iterator[None]:
    reset_blackboard()
    yield
    reset_blackboard()
