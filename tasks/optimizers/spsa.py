"""Settings of ``kind: spsa``: simultaneous-perturbation gradients."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, Strict

from proprio.tasks.optimizers.common import OptimizerSettingsBase
from proprio.tasks.optimizers.gradient_descent import DEFAULT_STEP
from proprio.tasks.values import NonNegative, Positive

__all__ = ["SpsaSettings"]


class SpsaSettings(OptimizerSettingsBase):
    """Every joint perturbed at once by random signs: two probe searches per
    update whatever the number of joints.  The maths:
    :mod:`proprio.behaviours.optimizers.spsa`."""

    kind: Literal["spsa"] = "spsa"
    step: Positive = Field(
        default=DEFAULT_STEP, description="the gain a of a_k = a / (k + 1 + A)^alpha"
    )
    stability: NonNegative = Field(default=2.0, description="A of the gain a_k")
    alpha: Positive = Field(
        default=0.602, description="decay exponent of the step gain (Spall: 0.602)"
    )
    gamma: NonNegative = Field(
        default=0.101,
        description="decay exponent of the perturbation c_k = perturbation_rad / "
        "(k + 1)^gamma (Spall: 0.101)",
    )
    seed: Annotated[int, Strict(), Field(ge=0)] = Field(
        default=0, description="seed of the random perturbation signs"
    )
