"""Settings of ``kind: levenberg_marquardt``: damped Gauss-Newton on the measured residual."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from proprio.tasks.optimizers.common import OptimizerSettingsBase
from proprio.tasks.values import Count, Positive

__all__ = ["LevenbergMarquardtSettings"]


class LevenbergMarquardtSettings(OptimizerSettingsBase):
    """The probes' finite differences of the residual vector give a Jacobian;
    the step is the damped Gauss-Newton one.  The maths:
    :mod:`proprio.behaviours.optimizers.levenberg_marquardt`."""

    kind: Literal["levenberg_marquardt"] = "levenberg_marquardt"
    damping: Positive = Field(default=0.01, description="initial damping lambda (relative)")
    jacobian_refresh: Count = Field(
        default=1,
        description="measure the Jacobian by probes every N updates (and after an update "
        "that raised the cost); in between, Broyden rank-1 updates from the measured change "
        "of the residual, one search per update.  1: probe every update",
    )
    replay_correct_mm: Positive | None = Field(
        default=None,
        description="a warm start whose replay is predicted to land more than this many mm "
        "off its CoP or foot goals is first corrected with the inherited model.  Left out: "
        "replays are driven as stored",
    )
