"""Which exceptions are the user's to fix (printed as one line, exit 2)."""

from __future__ import annotations

__all__ = ["user_errors"]


def user_errors() -> tuple[type[BaseException], ...]:
    """Exception types whose message is a complete, actionable sentence.

    Collected lazily so the CLI does not import every package up front.
    """
    from proprio.drivers.base import DriverError
    from proprio.sensing.measurement import SensingError
    from proprio.sensing.rig import RigError

    found: list[type[BaseException]] = [DriverError, SensingError, RigError]
    for module, name in (
        ("proprio.tasks.loader", "TaskError"),
        ("proprio.sensing.calibration", "CalibrationFileError"),
        ("proprio.sensing.calibration", "CalibrationDataError"),
        ("proprio.behaviours.safety", "SafetyAbort"),
        ("proprio.runner", "RunError"),
        ("proprio.plotting", "PlotError"),
        ("proprio.behaviours.builder", "PlanBuildError"),
        ("proprio.behaviours.store", "StoreFormatError"),
        ("proprio.live.errors", "LiveError"),
    ):
        try:
            mod = __import__(module, fromlist=[name])
            found.append(getattr(mod, name))
        except (ImportError, AttributeError):
            continue
    return tuple(found)
