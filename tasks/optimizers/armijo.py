"""Settings of ``kind: armijo``: gradient descent with a backtracking line search."""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import Field

from proprio.tasks.optimizers.common import OptimizerSettingsBase
from proprio.tasks.optimizers.gradient_descent import DEFAULT_STEP
from proprio.tasks.values import Count, Positive, UnitOpen

__all__ = ["ArmijoSettings"]


class ArmijoSettings(OptimizerSettingsBase):
    """The gradient step, shortened until it decreases the measured cost
    enough; each trial is a search.  The maths:
    :mod:`proprio.behaviours.optimizers.armijo`."""

    judged: ClassVar[bool] = True

    kind: Literal["armijo"] = "armijo"
    step: Positive = Field(
        default=DEFAULT_STEP, description="the first trial's eta, rad^2 per cost unit"
    )
    c: UnitOpen = Field(default=1.0e-4, description="sufficient-decrease constant c")
    shrink: UnitOpen = Field(
        default=0.5, description="factor each rejected trial's step shrinks by"
    )
    max_trials: Count = Field(default=4, description="at most this many trials per update")
