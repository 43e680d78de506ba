"""Which exceptions are the user's to fix (printed as one line, exit 2)."""

from __future__ import annotations

__all__ = ["user_errors"]


def user_errors() -> tuple[type[BaseException], ...]:
    """Exception types whose message is a complete, actionable sentence.

    Collected lazily so the CLI does not import every package up front.
    """
    from drivers.base import DriverError
    from sensing.measurement import SensingError
    from sensing.rig import RigError

    found: list[type[BaseException]] = [DriverError, SensingError, RigError]
    for module, name in (
        ("tasks.loader", "TaskError"),
        ("sensing.calibration", "CalibrationFileError"),
        ("sensing.calibration", "CalibrationDataError"),
        ("behaviours.safety", "SafetyAbort"),
        ("proprio.runner", "RunError"),
        ("proprio.plotting", "PlotError"),
        ("behaviours.builder", "PlanBuildError"),
        ("behaviours.store", "StoreFormatError"),
    ):
        try:
            mod = __import__(module, fromlist=[name])
            found.append(getattr(mod, name))
        except (ImportError, AttributeError):
            continue
    return tuple(found)
