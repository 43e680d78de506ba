"""What the new optimizers remember between the updates of one transition.

Levenberg-Marquardt with Broyden updates, the trust region, SPSA and the
noise handling keep a Jacobian, a trust radius, the points measured so far,
the last random directions and the noise estimate across updates: the
shared part here, each kind's own part (``OptimizerState.own``) in its module.  That
memory lives on the blackboard under ``/proprio/optimizer`` (an
:class:`OptimizerState`), next to ``/proprio/search``; it belongs to one
transition: :func:`current` hands out a fresh one whenever the stored one
was made for another search (another transition, or another run in the same
process): it holds a weak reference to the :class:`SearchState` it serves.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import py_trees

from proprio.behaviours.blackboard import SearchState, read_optional

__all__ = [
    "KEY_MODELS",
    "KEY_OPTIMIZER",
    "ModelPoint",
    "OptimizerState",
    "current",
    "store",
    "store_model",
]

#: Blackboard key (under ``/proprio``) of the :class:`OptimizerState`.
KEY_OPTIMIZER = "optimizer"
#: Blackboard key (under ``/proprio``) of the last model of every transition
#: of the run: ``dict[str, behaviours.optimizers.warm.StoredModel]`` (warm starts).
KEY_MODELS = "models"


@dataclass
class ModelPoint:
    """A measured point: searched joints ``q`` (spec order, rad) and residual ``r``."""

    q: np.ndarray
    r: np.ndarray


@dataclass
class OptimizerState:
    """Per-transition memory of the optimizers (see the module docstring).

    What every kind shares:

    - ``jacobian``: the current model J of the residual (len(r) x n), or
      None: what a warm start hands on (:mod:`proprio.behaviours.optimizers.warm`);
      ``transferred``: it was inherited by a warm start rather than probed;
      ``refine_only``: it was, and the step started (or, before any fresh
      probe, arrived) near its goals, so it never probes afresh;
      ``warm_checked``: the inheritance was looked for.
    - ``sigma``: estimated residual noise (norm of the per-component std);
      ``repeats``: measurements averaged per search; ``perturbation``: joint
      -> finite-difference step chosen against the noise (rad);
      ``extra_measurements``: measurements taken beyond one per search.
    - ``own``: the kind's own memory (a radius, the measured points, the
      damping, ...), made by its optimizer module; None until it needs one.
    """

    owner: weakref.ref[SearchState]
    jacobian: np.ndarray | None = None
    transferred: bool = False
    refine_only: bool = False
    warm_checked: bool = False
    sigma: float | None = None
    repeats: int = 1
    perturbation: dict[str, float] = field(default_factory=dict)
    extra_measurements: int = 0
    own: Any = None

    def owns(self, state: SearchState) -> bool:
        """True when this memory was made for the search ``state``."""
        return self.owner() is state


def current(client: py_trees.blackboard.Client, state: SearchState) -> OptimizerState:
    """The optimizer memory of the search ``state`` (a fresh one if none is stored)."""
    stored = read_optional(client, KEY_OPTIMIZER, None)
    if isinstance(stored, OptimizerState) and stored.owns(state):
        return stored
    return OptimizerState(owner=weakref.ref(state))


def store(client: py_trees.blackboard.Client, memory: OptimizerState) -> None:
    """Write ``memory`` back to ``/proprio/optimizer`` (the client needs WRITE)."""
    client.set(KEY_OPTIMIZER, memory, overwrite=True)


def store_model(client: py_trees.blackboard.Client, name: str, model: object) -> None:
    """Make ``model`` transition ``name``'s in ``/proprio/models`` (the client needs WRITE)."""
    models = dict(read_optional(client, KEY_MODELS, {}))
    models[name] = model
    client.set(KEY_MODELS, models, overwrite=True)
