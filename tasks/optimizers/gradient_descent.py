"""Settings of ``kind: gradient_descent``: the paper's fixed-step descent."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from proprio.tasks.optimizers.common import OptimizerSettingsBase
from proprio.tasks.values import Positive

__all__ = ["GradientDescentSettings"]

#: eta of the built-in gradient step (rad^2 per cost unit).
DEFAULT_STEP = 3.0e-4


class GradientDescentSettings(OptimizerSettingsBase):
    """Central differences of the measured cost, then a fixed step against the
    gradient (the paper's method; 2n + 1 searches per update).  The maths:
    :mod:`proprio.behaviours.optimizers.gradient_descent`."""

    kind: Literal["gradient_descent"] = "gradient_descent"
    step: Positive = Field(
        default=DEFAULT_STEP, description="eta of q <- q - eta grad f, rad^2 per cost unit"
    )
