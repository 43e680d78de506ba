"""What the new optimizers remember between the updates of one transition.

Levenberg-Marquardt with Broyden updates, the trust region, SPSA and the
noise handling keep a Jacobian, a trust radius, the points measured so far,
the last random directions and the noise estimate across updates.  That
memory lives on the blackboard under ``/proprio/optimizer`` (an
:class:`OptimizerState`), next to ``/proprio/search``; it belongs to one
transition: :func:`current` hands out a fresh one whenever the stored one
was made for another search (another transition, or another run in the same
process): it holds a weak reference to the :class:`SearchState` it serves.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field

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

    - ``jacobian``: the current J of the residual (len(r) x n), or None;
      ``jacobian_age``: updates since it was last measured by probes.
    - ``last_q``/``last_r``: base point and residual the last step started
      from (Broyden pairs the next base measurement with them).
    - ``radius``: the trust radius (rad); ``points``: measured points the
      trust-region model is fitted to; ``refresh``: the model asked for new
      probes; ``transferred``: the model was inherited by a warm start
      (:mod:`proprio.behaviours.optimizers.warm`) rather than probed; ``refine_only``:
      it was, and the step started (or, before any fresh probe, arrived)
      within ``tr_warm_refine_mm`` of its goals, so it never probes afresh;
      ``probed``: fresh probes were taken in this transition;
      ``forced``: trust-region steps taken in a row without sufficient decrease;
      ``probed_shares``: each foot's load share where the model was last
      probed (a step that takes a share across the contact threshold asks
      for new probes).
    - ``spsa_delta``: the random signs of the current SPSA update.
    - ``sigma``: estimated residual noise (norm of the per-component std);
      ``repeats``: measurements averaged per search; ``perturbation``: joint
      -> finite-difference step chosen against the noise (rad);
      ``extra_measurements``: measurements taken beyond one per search.
    """

    owner: weakref.ref[SearchState]
    jacobian: np.ndarray | None = None
    jacobian_age: int = 0
    last_q: np.ndarray | None = None
    last_r: np.ndarray | None = None
    radius: float | None = None
    points: list[ModelPoint] = field(default_factory=list)
    refresh: bool = False
    transferred: bool = False
    refine_only: bool = False
    probed: bool = False
    warm_checked: bool = False
    forced: int = 0
    probed_shares: dict[str, float] | None = None
    spsa_delta: np.ndarray | None = None
    sigma: float | None = None
    repeats: int = 1
    perturbation: dict[str, float] = field(default_factory=dict)
    extra_measurements: int = 0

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
