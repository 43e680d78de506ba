"""One root for proprio's exceptions; the user's are printed as one line."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

from proprio.errors import ProprioError, UserError

PACKAGES = ("proprio", "proprio.behaviours", "proprio.drivers", "proprio.sensing", "proprio.tasks")


def _project_exceptions() -> list[type[BaseException]]:
    found: dict[str, type[BaseException]] = {}
    for pkg in PACKAGES:
        module = importlib.import_module(pkg)
        names = [pkg] + [info.name for info in pkgutil.walk_packages(module.__path__, pkg + ".")]
        for name in names:
            if name == "proprio.__main__":  # runs the CLI when imported
                continue
            try:
                mod = importlib.import_module(name)
            except ImportError as exc:  # an optional extra (qi) that is not installed
                if "qi" not in str(exc):
                    raise
                continue
            for _, obj in inspect.getmembers(mod, inspect.isclass):
                # Exception, not BaseException: a Ctrl-C-like signal (StopRequested) is not an error
                if issubclass(obj, Exception) and obj.__module__.startswith("proprio"):
                    found[f"{obj.__module__}.{obj.__qualname__}"] = obj
    return [found[k] for k in sorted(found)]


def test_every_exception_of_the_project_derives_from_proprio_error() -> None:
    classes = _project_exceptions()
    assert len(classes) > 30, "the scan found too few exception classes"
    strays = [
        f"{c.__module__}.{c.__qualname__}" for c in classes if not issubclass(c, ProprioError)
    ]
    assert not strays, strays


@pytest.mark.parametrize(
    ("module", "name", "builtin"),
    [
        ("proprio.tasks.errors", "TaskError", ValueError),
        ("proprio.contracts", "DriverError", RuntimeError),
        ("proprio.sensing.rig", "RigError", ValueError),
        ("proprio.runner", "RunError", RuntimeError),
    ],
)
def test_user_errors_keep_their_builtin_base(module: str, name: str, builtin: type) -> None:
    cls = getattr(importlib.import_module(module), name)
    assert issubclass(cls, UserError) and issubclass(cls, builtin)


def test_an_internal_error_is_not_a_user_error() -> None:
    from proprio.behaviours.optimizers.base import GradientError

    assert issubclass(GradientError, ProprioError) and not issubclass(GradientError, UserError)


def test_the_cli_prints_a_user_error_as_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    from proprio.cli import main
    from proprio.errors import EXIT_USAGE

    assert main(["show", "no/such/task.yaml"]) == EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not found" in err[0] and "Traceback" not in err[0]
