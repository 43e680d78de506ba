"""What a cost term is: one part of Eq. 1, from the task file to the residual.

Eq. 1 of the paper weighs the CoP error and the foot-pose errors; a task may
add further terms (the load share of a shoe, the torso tilt, a posture, the
shoe clearance).  Each term is one object of a subclass of :class:`Term`, in
one module of :mod:`proprio.tasks.terms`, and says everything about itself:

- its *spec*: a frozen dataclass with the resolved targets and the weight,
  the value the :class:`~proprio.tasks.plan.Objective` holds under
  :attr:`Term.name`;
- its keys in a task file (:meth:`Term.item_fields` on a transition,
  :meth:`Term.setting_fields` among the settings that defaults and profiles
  carry too, :meth:`Term.weight_field` under ``weights``) and how the loader
  resolves them (:meth:`Term.resolve`: expressions evaluated, values checked,
  errors naming the file, line, path and value through a
  :class:`ResolveContext`);
- how it mirrors left <-> right (:meth:`Term.mirror` for the spec,
  :meth:`Term.source_row` for one residual row of a mirrored model);
- its residual rows from a :class:`~proprio.sensing.measurement.Measurement`
  and its raw error (:meth:`Term.residual`), and the layout of those rows
  (:meth:`Term.rows`);
- what ``proprio plot`` draws for it (:attr:`Term.plot`, if anything).

A term's residual is r = sqrt(w) * e, so that its part of the cost is
1/2 r.r = 1/2 sum_i w_i e_i^2.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

from proprio.errors import ProprioError

if TYPE_CHECKING:
    from proprio.sensing.measurement import Measurement
    from proprio.tasks.errors import TaskError
    from proprio.tasks.plan import MirrorRule

__all__ = [
    "CostUndefinedError",
    "FieldDef",
    "ResolveContext",
    "Row",
    "Term",
    "TermPlot",
    "sqrt_weights",
    "wrap_angle",
]

#: ``(key, component, sqrt weight)`` of one residual row; ``key`` names the
#: term's part the row belongs to ("cop", a foot side, "load:left", ...).
Row = tuple[str, int, float]
#: ``(annotation, pydantic FieldInfo)``: one key of the task-file schema.
FieldDef = tuple[Any, Any]


class CostUndefinedError(ProprioError, ValueError):
    """Eq. 1 cannot be evaluated: a term's measurement is missing, or the
    measurement is in another floating base than the objective."""


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Wrap angles (rad) to [-pi, pi)."""
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def sqrt_weights(w: tuple[float, ...], what: str) -> np.ndarray:
    """sqrt(w) of a weight vector; raises :class:`CostUndefinedError` unless every
    weight is finite and >= 0 (``what`` names the weights in the message)."""
    arr = np.asarray(w, dtype=float)
    if np.any(~np.isfinite(arr)) or np.any(arr < 0.0):
        raise CostUndefinedError(f"{what} weights must be finite and >= 0, got {list(w)}")
    return np.sqrt(arr)


def sqrt_weight(w: float) -> float:
    """sqrt(max(w, 0)) of a scalar weight."""
    return float(np.sqrt(max(float(w), 0.0)))


class ResolveContext(Protocol):
    """What the loader offers a term while it resolves one transition.

    ``path`` parts are relative to the item being resolved (e.g. ``"load",
    "left"``); every error carries the file, the line and the full path.
    """

    def number(self, raw: float | str, *path: str | int) -> float:
        """The value of a number or expression over the task's parameters."""
        ...

    def joint(self, name: str, *path: str | int) -> str:
        """``name`` when the robot has that joint, else an error with suggestions."""
        ...

    def error(self, problem: str, value: object, *path: str | int) -> TaskError:
        """A task error at ``path`` (raise it)."""
        ...

    def start_angle(self, joint: str) -> float | None:
        """``joint``'s angle in the task's start posture (rad), or None when it has none."""
        ...


@dataclass(frozen=True)
class TermPlot:
    """A figure of one logged quantity over every search of a run (``proprio plot``).

    ``figure`` names it: the run's ``<task>_<figure>.png``.  ``value`` reads
    the quantity from one row of ``searches.jsonl`` (None where the row lacks
    it), already in the unit of ``ylabel``; ``reference`` draws a horizontal
    line in the same unit (labelled ``reference_label``).
    """

    figure: str
    title: str
    ylabel: str
    label: str
    value: Callable[[Mapping[str, Any]], float | None]
    reference: float | None = None
    reference_label: str = ""


class Term(ABC):
    """One term of the cost (see the module docstring).

    Subclasses set the class attributes and implement the abstract methods;
    the rest has defaults that fit most terms.
    """

    #: The term's name: its key in ``Objective.terms``.
    name: ClassVar[str]
    #: Its key under ``weights`` in a task file.
    weight_key: ClassVar[str]
    #: Its weight where no task file sets one (None: the key is left out).
    builtin_weight: ClassVar[Any] = None
    #: Measurement fields it reads that the sensor alone does not fill
    #: (``"joints_rad"``: the measuring leaf adds the joint readings).
    reads: ClassVar[frozenset[str]] = frozenset()
    #: What ``proprio plot`` draws for it, or None.
    plot: ClassVar[TermPlot | None] = None

    # -------------------------------------------------------------- task file

    @abstractmethod
    def weight_field(self) -> FieldDef:
        """Its ``weights`` key (optional, ``None`` when left out)."""

    def item_fields(self) -> dict[str, FieldDef]:
        """Its keys on a transition item (the goals: not inherited from defaults)."""
        return {}

    def setting_fields(self) -> dict[str, FieldDef]:
        """Its keys among the settings (defaults, profiles, transitions, mirrors)."""
        return {}

    def keys(self) -> tuple[str, ...]:
        """Every task-file key of the term apart from its weight."""
        return (*self.item_fields(), *self.setting_fields())

    @abstractmethod
    def weight(self, weights: Mapping[str, Any]) -> Any:
        """The spec's weight from the merged ``weights`` settings."""

    @abstractmethod
    def resolve(
        self, values: Mapping[str, Any], weights: Mapping[str, Any], ctx: ResolveContext
    ) -> Any | None:
        """The spec of one transition, or None when it has no such term.

        ``values``: the term's keys (:meth:`keys`) as the transition has them
        (its own goals, the settings merged over the defaults and profiles).
        """

    def resolve_mirror(
        self,
        original: Any | None,
        stated: Mapping[str, Any],
        inherited: Mapping[str, Any],
        weights: Mapping[str, Any],
        ctx: ResolveContext,
        rule: MirrorRule,
    ) -> Any | None:
        """The spec of a ``mirror`` item.

        ``original``: the mirrored transition's spec; ``stated``: the keys
        the mirror item states itself (or through its profile), taken as
        written; ``inherited``: its keys after merging over the original's.
        By default a key the mirror states wins; else the original's spec is
        mirrored, weighted by the mirror's ``weights``.
        """
        if any(stated.get(k) is not None for k in self.keys()):
            return self.resolve(stated, weights, ctx)
        if original is None:
            return None
        return replace(self.mirror(original, rule), weight=self.weight(weights))

    # -------------------------------------------------------------- mirroring

    @abstractmethod
    def mirror(self, spec: Any, rule: MirrorRule) -> Any:
        """The spec for the other side (floating base of the other foot)."""

    def owns(self, key: str) -> bool:
        """True when residual-row ``key`` (:meth:`rows`) is this term's."""
        return key == self.name

    def source_row(self, key: str, component: int, rule: MirrorRule) -> tuple[str, float]:
        """(key, sign) of the row a mirrored model reads for row ``(key, component)``.

        A reflection in the sagittal plane maps the row onto the other
        side's and may negate it (y, roll and yaw components).
        """
        return key, 1.0

    # -------------------------------------------------------------- the cost

    @abstractmethod
    def residual(self, spec: Any, measurement: Measurement) -> tuple[np.ndarray, Any]:
        """(weighted residual rows, raw error) of ``measurement``.

        Raises :class:`CostUndefinedError` when the measurement lacks what
        the term reads.
        """

    @abstractmethod
    def rows(self, spec: Any) -> list[Row]:
        """The layout of :meth:`residual`'s rows, in the same order."""
