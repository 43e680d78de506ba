"""Declarative task files: YAML validated by pydantic, resolved into a numeric Plan.

Typical use::

    from proprio.tasks import load_task, resolve
    task = load_task("walk")                      # a shipped name or a path
    plan = resolve(task, measured={"foot_spacing": 0.113},
                   joint_names=driver_joint_names, joint_limits=limits, rig=rig)

Everything that can go wrong in a task file raises :class:`TaskError` (a
ValueError) whose message names the file, line, path and value.
"""

from proprio.tasks.errors import TaskError
from proprio.tasks.expressions import (
    Expression,
    ExpressionError,
    ExpressionSyntaxError,
    ExpressionValueError,
    UndefinedNameError,
    evaluate,
    parse_expression,
)
from proprio.tasks.loader import (
    CONTACT_Z_TOLERANCE_M,
    LoadedTask,
    json_schema,
    load_task,
    required_measurements,
    resolve,
    validate_file,
)
from proprio.tasks.mirroring import mirror_joint_name, mirror_posture
from proprio.tasks.optimizers import OptimizerSettings, optimizer_settings
from proprio.tasks.plan import (
    CalibrationSpec,
    ConvergenceSpec,
    HardwareChangeSpec,
    MirrorRule,
    Objective,
    Plan,
    PlanStep,
    TransitionSpec,
)
from proprio.tasks.registry import find_task, shipped_tasks
from proprio.tasks.schema import MEASURABLE_QUANTITIES, TaskFile
from proprio.tasks.terms import TERMS, mirror_objective

__all__ = [
    "CONTACT_Z_TOLERANCE_M",
    "MEASURABLE_QUANTITIES",
    "TERMS",
    "CalibrationSpec",
    "ConvergenceSpec",
    "Expression",
    "ExpressionError",
    "ExpressionSyntaxError",
    "ExpressionValueError",
    "HardwareChangeSpec",
    "LoadedTask",
    "MirrorRule",
    "Objective",
    "OptimizerSettings",
    "optimizer_settings",
    "Plan",
    "PlanStep",
    "TaskError",
    "TaskFile",
    "TransitionSpec",
    "UndefinedNameError",
    "evaluate",
    "find_task",
    "json_schema",
    "load_task",
    "mirror_joint_name",
    "mirror_objective",
    "mirror_posture",
    "parse_expression",
    "required_measurements",
    "resolve",
    "shipped_tasks",
    "validate_file",
]
