"""What every optimizer's settings share: the kind, and the noise handling."""

from __future__ import annotations

from typing import Annotated, ClassVar

from pydantic import ConfigDict, Field, Strict, ValidationInfo, model_validator

from proprio.tasks.values import NoNullModel, Positive, StrictModel, UnitOpen

__all__ = ["TASK_FILE_CONTEXT", "NoiseSettings", "OptimizerSettingsBase"]

#: Validation-context key the loader sets while it validates a task file.
TASK_FILE_CONTEXT = "task_file"


class NoiseSettings(NoNullModel):
    """Noise handling: repeated measurements and perturbation size from the measured noise.

    Left out (the default): no noise handling, one measurement per search and
    the fixed ``perturbation_rad``.  ``noise: {}`` switches it on with the
    defaults below.  At the start of a transition its base point is measured
    ``samples`` times (no move between them) and the residual noise sigma
    (the norm of the per-component standard deviations) estimated; then each
    search is the mean of the fewest measurements (at most ``max_repeats``)
    for which the noise adds at most ``cost_fraction`` of the cost threshold
    to f (1/2 sigma^2 / repeats), and a joint whose finite difference is below
    ``k`` times its noise gets a larger perturbation (at most max_step_rad).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    enabled: bool = Field(
        default=True, description="false switches off noise handling the defaults switched on"
    )
    samples: Annotated[int, Strict(), Field(ge=2, le=20)] = Field(
        default=4,
        description="measurements of the start posture (no move between them) from which "
        "the residual noise is estimated",
    )
    k: Positive = Field(
        default=3.0,
        description="a finite difference must exceed k times its noise, else that joint's "
        "perturbation grows (at most max_step_rad)",
    )
    max_repeats: Annotated[int, Strict(), Field(ge=1, le=20)] = Field(
        default=4, description="at most this many measurements averaged per search"
    )
    cost_fraction: UnitOpen = Field(
        default=0.1,
        description="repeat measurements until the noise adds at most this fraction of "
        "cost_threshold to the measured cost",
    )


class OptimizerSettingsBase(StrictModel):
    """Settings every optimizer kind takes.  Subclasses set ``kind`` and add their own.

    A model is both what a task file writes (every field optional: a field
    left out takes the default below) and, once resolved, the plan's spec.
    """

    #: the methods that move the robot to a trial and judge it there (a search each)
    judged: ClassVar[bool] = False

    @model_validator(mode="before")
    @classmethod
    def _no_null(cls, data: object, info: ValidationInfo) -> object:
        """In a task file (validation context ``task_file``), ``null`` is an error,
        as in every nested setting, naming the key.  In Python, None is "off"
        where a field allows it."""
        if isinstance(data, dict) and (info.context or {}).get(TASK_FILE_CONTEXT):
            for key, value in data.items():
                if value is None:
                    raise ValueError(
                        f"{key}: null is not a value here: leave the key out to inherit its default"
                    )
        return data

    noise: NoiseSettings | None = Field(
        default=None,
        description="repeated measurements and perturbation size chosen against the "
        "measured noise (off when left out)",
    )

    @property
    def noise_handling(self) -> NoiseSettings | None:
        """``noise`` when it is set and enabled, else None."""
        return self.noise if self.noise is not None and self.noise.enabled else None
