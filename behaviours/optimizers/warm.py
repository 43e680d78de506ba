"""Warm-started models: a repeated or mirrored step inherits the measured Jacobian.

A warm-started transition (``start_from``) begins at the stored -- possibly
mirrored -- solution of an earlier one and only refines it.  Its residual
Jacobian was measured there too, so the Broyden and trust-region updates
start from it instead of probing again: the same symmetry that mirrors the
joint trajectory (the seed paper, Sec. II-A) maps the measured J.

With the source's residual m_src (rows in the order of the cost terms,
:func:`residual_layout`) and the mirror map q_src = M q_dst (joint names
swapped, roll/yaw joints negated), the mirrored measurements are
m_dst(q_dst) = S m_src(M q_dst) with S each term's mirror rule (swapping the
feet and the shoes' load shares, negating the y, roll and yaw components,
the CoP's y and the torso's roll; :func:`proprio.tasks.terms.source_row`),
so

    J_dst[a, i] = s_a * m_i * sqrt(w_dst[a]) / sqrt(w_src[b(a)]) * J_src[b(a), k(i)]

(weighted residuals: r = sqrt(w) (m - target); targets do not enter J).
Without mirroring the map is the identity on names.  Anything that does not
map (a term or a joint the source lacks, a source weight of zero) gives no
transfer, and the step probes as usual.

The same row map carries the source's measured *motion* (its residual at the
end minus the one where it began, before its own replay if it had one):
what replaying its trajectory did to each term.  A replay correction
(:mod:`proprio.behaviours.replay`) uses both to predict where a plain replay would
land and, when that is far from the goals, to correct it.
"""

from __future__ import annotations

import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.optimize import lsq_linear

from proprio.behaviours.cost import M_TO_MM, CostUndefinedError, evaluate
from proprio.contracts import SIDES
from proprio.tasks.mirroring import mirror_joint_name, mirror_sign
from proprio.tasks.plan import MirrorRule, Objective, TransitionSpec
from proprio.tasks.terms import residual_layout as terms_residual_layout
from proprio.tasks.terms import source_row

if TYPE_CHECKING:
    from proprio.behaviours.blackboard import SearchState

__all__ = [
    "StoredModel",
    "inherited_jacobian",
    "inherited_motion",
    "measured_motion",
    "predicted_goal_errors_mm",
    "replay_correction",
    "residual_layout",
    "transfer_jacobian",
    "transfer_residual",
]


@dataclass(frozen=True)
class StoredModel:
    """The last Jacobian of a solved (or solving) transition, for warm starts.

    ``store``: a weak reference to the trajectory store of the run that
    measured it (a model is only inherited within its own run: the stored
    solution it belongs to is in that store), or None.  ``moved``: the
    measured change of the weighted residual over the whole stored motion
    (last base point minus where it began), or None when it is not known.
    """

    joints: tuple[str, ...]
    objective: Objective
    jacobian: np.ndarray
    store: weakref.ref[Any] | None = None
    moved: np.ndarray | None = None

    @classmethod
    def of(
        cls,
        spec: TransitionSpec,
        jacobian: np.ndarray,
        store: object | None,
        moved: np.ndarray | None = None,
    ) -> StoredModel:
        """``spec``'s model ``jacobian`` (copied), measured in the run using ``store``."""
        return cls(
            joints=tuple(spec.joints),
            objective=spec.objective,
            jacobian=np.array(jacobian, dtype=float, copy=True),
            store=None if store is None else weakref.ref(store),
            moved=None if moved is None else np.array(moved, dtype=float, copy=True),
        )

    def belongs_to(self, store: object | None) -> bool:
        """True when this model was measured in the run using ``store``."""
        if self.store is None or store is None:
            return self.store is None and store is None
        return self.store() is store


def residual_layout(objective: Objective) -> list[tuple[str, int, float]]:
    """(term, component, sqrt weight) of each residual entry.

    In :mod:`proprio.behaviours.cost` order: the registry's
    (:func:`proprio.tasks.terms.residual_layout`).

    ``term`` is "cop", a foot side (components index [x, y] or
    [x, y, z, roll, pitch, yaw]), "load:<side>" (the share of the GRF that
    shoe carries, component 0), "torso" ([roll, pitch]), "posture:<joint>"
    or "clearance".
    """
    return terms_residual_layout(objective)


def _row_map(
    src_objective: Objective, dst_objective: Objective, *, mirror: bool, rule: MirrorRule
) -> list[tuple[int, float]] | None:
    """(source row, factor) of each destination residual row, or None.

    factor = s_a * sqrt(w_dst) / sqrt(w_src): the sign of a mirrored
    component (each term's mirror rule, :func:`proprio.tasks.terms.source_row`)
    and the change of weight; 0 for a row the destination does not weigh.
    None when a destination term has no source row, or a weighed one a
    source weight of zero.
    """
    src_rows = {(t, c): (i, w) for i, (t, c, w) in enumerate(residual_layout(src_objective))}
    out: list[tuple[int, float]] = []
    for term, c, w_dst in residual_layout(dst_objective):
        src_term, s_a = source_row(term, c, mirror=mirror, rule=rule)
        if (src_term, c) not in src_rows:
            return None
        b, w_src = src_rows[(src_term, c)]
        if w_dst == 0.0:
            out.append((b, 0.0))
            continue
        if w_src == 0.0:
            return None
        out.append((b, s_a * w_dst / w_src))
    return out


def transfer_jacobian(
    J: np.ndarray,
    src_joints: Sequence[str],
    src_objective: Objective,
    dst_joints: Sequence[str],
    dst_objective: Objective,
    *,
    mirror: bool,
    rule: MirrorRule,
) -> np.ndarray | None:
    """J of the destination transition from the source's (see the module docstring).

    None when the source does not cover every residual term or joint of
    the destination.
    """
    J = np.asarray(J, dtype=float)
    n_src_rows = len(residual_layout(src_objective))
    src_cols = {j: k for k, j in enumerate(src_joints)}
    if J.shape != (n_src_rows, len(src_cols)):
        return None
    rows = _row_map(src_objective, dst_objective, mirror=mirror, rule=rule)
    if rows is None:
        return None
    col_map: list[tuple[int, float]] = []
    for j in dst_joints:
        name = mirror_joint_name(j, rule) if mirror else j
        if name not in src_cols:
            return None
        col_map.append((src_cols[name], mirror_sign(j, rule) if mirror else 1.0))
    out = np.zeros((len(rows), len(dst_joints)))
    for a, (b, factor) in enumerate(rows):
        for i, (k, m_i) in enumerate(col_map):
            out[a, i] = factor * m_i * J[b, k]
    return out


def transfer_residual(
    v: np.ndarray,
    src_objective: Objective,
    dst_objective: Objective,
    *,
    mirror: bool,
    rule: MirrorRule,
) -> np.ndarray | None:
    """A residual-space vector of the source (a measured change) in the destination's rows.

    Row by row as :func:`transfer_jacobian` (mirrored sign, weight ratio);
    None when the rows do not map or ``v`` has the wrong length.
    """
    v = np.asarray(v, dtype=float)
    if v.shape != (len(residual_layout(src_objective)),):
        return None
    rows = _row_map(src_objective, dst_objective, mirror=mirror, rule=rule)
    if rows is None:
        return None
    return np.array([factor * v[b] for b, factor in rows])


def inherited_jacobian(
    models: Mapping[str, StoredModel],
    spec: TransitionSpec,
    *,
    rule: MirrorRule,
    store: object | None,
) -> np.ndarray | None:
    """The J a warm-started ``spec`` inherits from its source's model, or None.

    None when ``spec`` is not warm-started, its source has no model measured
    in this run (``store``), or the model does not map
    (:func:`transfer_jacobian`).
    """
    if spec.start_from is None:
        return None
    source = models.get(spec.start_from)
    if source is None or not source.belongs_to(store):
        return None
    return transfer_jacobian(
        source.jacobian,
        source.joints,
        source.objective,
        spec.joints,
        spec.objective,
        mirror=spec.mirror,
        rule=rule,
    )


def inherited_motion(
    models: Mapping[str, StoredModel],
    spec: TransitionSpec,
    *,
    rule: MirrorRule,
    store: object | None,
) -> tuple[np.ndarray, np.ndarray] | None:
    """(J, moved) a warm-started ``spec`` inherits, both in its own rows, or None.

    None unless :func:`inherited_jacobian` maps and the source's measured
    motion is known and maps too.
    """
    J = inherited_jacobian(models, spec, rule=rule, store=store)
    if J is None or spec.start_from is None:
        return None
    source = models[spec.start_from]
    if source.moved is None:
        return None
    moved = transfer_residual(
        source.moved, source.objective, spec.objective, mirror=spec.mirror, rule=rule
    )
    return None if moved is None else (J, moved)


def measured_motion(state: SearchState) -> np.ndarray | None:
    """What the transition of ``state`` changed, in its residual rows.

    The residual at the last base point minus the one where the motion
    began: the first base point of a cold step; for a warm step the
    measurement before its replay (``entry_measurement``), so that the change
    covers the replayed path too -- its stored trajectory begins with it.
    None when a measurement is missing or the cost is undefined there.
    """
    start = (
        state.entry_measurement if state.spec.start_from is not None else (state.first_measurement)
    )
    end = state.base_measurement
    if start is None or end is None:
        return None
    try:
        r_end = evaluate(end, state.spec.objective).residual
        r_start = evaluate(start, state.spec.objective).residual
    except CostUndefinedError:
        return None
    return np.asarray(r_end, dtype=float) - np.asarray(r_start, dtype=float)


#: Relative weight of |c|^2 in the replay correction: of corrections that fit
#: the model equally well, the smallest.
CORRECTION_REGULARISATION = 1e-3


def _goal_rows(objective: Objective) -> tuple[list[int], dict[str, list[int]], np.ndarray]:
    """CoP rows, each foot's position rows, and every row's sqrt weight."""
    layout = residual_layout(objective)
    cop = [i for i, (t, _, _) in enumerate(layout) if t == "cop"]
    feet: dict[str, list[int]] = {}
    for i, (t, c, _) in enumerate(layout):
        if t in SIDES and c < 3:
            feet.setdefault(t, []).append(i)
    return cop, feet, np.array([w for _, _, w in layout])


def _goal_mask(objective: Objective) -> np.ndarray:
    """True for the residual rows of the goals: the CoP and every foot-pose component."""
    return np.array(
        [t == "cop" or t in SIDES for t, _, _ in residual_layout(objective)], dtype=bool
    )


def predicted_goal_errors_mm(r: np.ndarray, objective: Objective) -> tuple[float, float]:
    """(CoP error, largest foot position error) in mm of a weighted residual ``r``.

    The errors :class:`~proprio.behaviours.blackboard.TransitionResult` reports, read
    back from r = sqrt(w) e; a term the objective does not weigh reads 0.
    """
    r = np.asarray(r, dtype=float)
    cop, feet, sw = _goal_rows(objective)

    def norm(rows: list[int]) -> float:
        e = [r[i] / sw[i] for i in rows if sw[i] > 0.0]
        return float(np.linalg.norm(e)) * M_TO_MM if e else 0.0

    return norm(cop), max((norm(rows) for rows in feet.values()), default=0.0)


def replay_correction(
    J: np.ndarray,
    r_predicted: np.ndarray,
    objective: Objective,
    displacement: np.ndarray,
    *,
    limit_mm: float,
    slack_rad: float,
) -> np.ndarray | None:
    """The change c of a replay's end posture that brings its goals back, or None.

    ``r_predicted``: the residual the plain replay is predicted to end at (where
    the robot stands now plus what the replay did to its source); ``J``: the
    inherited model; ``displacement``: the replay's own change of each joint.
    None when the predicted CoP and foot errors are both within ``limit_mm``
    (the replay is trusted as it is) or when no correction helps.  Else c
    minimises |r_goal + J_goal c|^2 + |J_other c|^2 (+ a little |c|^2): the
    CoP and foot rows towards their goals, every other term (load shares,
    torso, posture) left as the replay changes it, and no joint moved by
    more than its replay displacement plus ``slack_rad`` (the step bound of
    one search): a correction reshapes what the source's replay does, it
    does not make a motion of another size.  (Tried: corrections that may
    only take back part of each joint's displacement.  On the simulated
    walk they did worse on two of three seeds, and the one case where an
    added motion dragged a foot -- a correction of a replay predicted only
    7 mm off -- is kept out by a larger limit instead.)
    """
    J = np.asarray(J, dtype=float)
    r = np.asarray(r_predicted, dtype=float)
    before = max(predicted_goal_errors_mm(r, objective))
    if before <= limit_mm:
        return None
    goal = _goal_mask(objective)
    b = np.where(goal, -r, 0.0)
    n = J.shape[1]
    scale = max(float(np.max(np.sum(J**2, axis=0))), 1e-12)
    A = np.vstack([J, np.sqrt(CORRECTION_REGULARISATION * scale) * np.eye(n)])
    bound = np.abs(np.asarray(displacement, dtype=float)) + max(float(slack_rad), 0.0)
    free = bound > 1e-12
    c = np.zeros(n)
    if not free.any():
        return None
    sol = lsq_linear(
        A[:, free],
        np.concatenate([b, np.zeros(n)]),
        bounds=(-bound[free], bound[free]),
        method="bvls",
    )
    c[free] = np.clip(sol.x, -bound[free], bound[free])
    r_after = r + np.where(goal, J @ c, 0.0)
    return c if max(predicted_goal_errors_mm(r_after, objective)) < before else None
