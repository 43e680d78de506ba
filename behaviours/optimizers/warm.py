"""Warm-started models: a repeated or mirrored step inherits the measured Jacobian.

A warm-started transition (``start_from``) begins at the stored -- possibly
mirrored -- solution of an earlier one and only refines it.  Its residual
Jacobian was measured there too, so the Broyden and trust-region updates
start from it instead of probing again: the same symmetry that mirrors the
joint trajectory (method.md, section 3) maps the measured J.

With the source's residual m_src (CoP, then the feet in ``SIDES`` order,
then the load shares, then the torso tilt, as in :mod:`behaviours.cost`) and
the mirror map q_src = M q_dst (joint names swapped, roll/yaw joints
negated), the mirrored measurements are m_dst(q_dst) = S m_src(M q_dst) with
S swapping the feet (and the shoes' load shares) and negating the y, roll
and yaw components (and the CoP's and the torso's y / roll),
so

    J_dst[a, i] = s_a * m_i * sqrt(w_dst[a]) / sqrt(w_src[b(a)]) * J_src[b(a), k(i)]

(weighted residuals: r = sqrt(w) (m - target); targets do not enter J).
Without mirroring the map is the identity on names.  Anything that does not
map (a term or a joint the source lacks, a source weight of zero) gives no
transfer, and the step probes as usual.
"""

from __future__ import annotations

import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from behaviours.mirror import mirror_joint_name, mirror_side, mirror_sign
from sensing.rig import SIDES
from tasks.plan import MirrorRule, Objective, TransitionSpec

__all__ = ["StoredModel", "inherited_jacobian", "residual_layout", "transfer_jacobian"]

#: Foot-pose components (x y z roll pitch yaw) a sagittal reflection negates.
_MIRROR_NEGATED_POSE = (1, 3, 5)
#: CoP components (x y) a sagittal reflection negates.
_MIRROR_NEGATED_COP = (1,)
#: Torso-tilt components (roll pitch) a sagittal reflection negates.
_MIRROR_NEGATED_TORSO = (0,)


@dataclass(frozen=True)
class StoredModel:
    """The last Jacobian of a solved (or solving) transition, for warm starts.

    ``store``: a weak reference to the trajectory store of the run that
    measured it (a model is only inherited within its own run: the stored
    solution it belongs to is in that store), or None.
    """

    joints: tuple[str, ...]
    objective: Objective
    jacobian: np.ndarray
    store: weakref.ref[Any] | None = None

    @classmethod
    def of(cls, spec: TransitionSpec, jacobian: np.ndarray, store: object | None) -> StoredModel:
        """``spec``'s model ``jacobian`` (copied), measured in the run using ``store``."""
        return cls(
            joints=tuple(spec.joints),
            objective=spec.objective,
            jacobian=np.array(jacobian, dtype=float, copy=True),
            store=None if store is None else weakref.ref(store),
        )

    def belongs_to(self, store: object | None) -> bool:
        """True when this model was measured in the run using ``store``."""
        if self.store is None or store is None:
            return self.store is None and store is None
        return self.store() is store


def residual_layout(objective: Objective) -> list[tuple[str, int, float]]:
    """(term, component, sqrt weight) of each residual entry, in :mod:`behaviours.cost` order.

    ``term`` is "cop", a foot side (components index [x, y] or
    [x, y, z, roll, pitch, yaw]), "load:<side>" (the share of the GRF that
    shoe carries, component 0) or "torso" ([roll, pitch]).
    """
    out: list[tuple[str, int, float]] = []
    if objective.cop_target_m is not None:
        out += [("cop", c, float(np.sqrt(objective.w_c[c]))) for c in range(2)]
    for side in SIDES:
        if side in objective.feet_targets:
            out += [(side, c, float(np.sqrt(objective.w_p[c]))) for c in range(6)]
    load_targets = getattr(objective, "load_targets", {}) or {}
    w_load = float(np.sqrt(max(float(getattr(objective, "w_load", 0.0)), 0.0)))
    for side in SIDES:
        if side in load_targets:
            out.append((f"load:{side}", 0, w_load))
    if getattr(objective, "torso_target_rad", None) is not None:
        out += [("torso", c, float(np.sqrt(objective.w_torso[c]))) for c in range(2)]
    w_posture = float(np.sqrt(max(float(getattr(objective, "w_posture", 0.0)), 0.0)))
    for joint in getattr(objective, "posture_targets", {}) or {}:
        out.append((f"posture:{joint}", 0, w_posture))
    if getattr(objective, "min_shoe_gap_m", None) is not None:
        w_gap = float(np.sqrt(max(float(getattr(objective, "w_clearance", 0.0)), 0.0)))
        out.append(("clearance", 0, w_gap))
    return out


def _mirror_term(term: str, rule: MirrorRule) -> str:
    if term in ("cop", "torso", "clearance"):
        return term
    if term.startswith("posture:"):
        return "posture:" + mirror_joint_name(term[len("posture:"):], rule)
    if term.startswith("load:"):
        return "load:" + mirror_side(term[len("load:"):])  # type: ignore[arg-type]
    return mirror_side(term)  # type: ignore[arg-type]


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
    src_rows = {(t, c): (i, w) for i, (t, c, w) in enumerate(residual_layout(src_objective))}
    src_cols = {j: k for k, j in enumerate(src_joints)}
    if J.shape != (len(src_rows), len(src_cols)):
        return None
    dst_layout = residual_layout(dst_objective)
    out = np.zeros((len(dst_layout), len(dst_joints)))
    col_map: list[tuple[int, float]] = []
    for j in dst_joints:
        name = mirror_joint_name(j, rule) if mirror else j
        if name not in src_cols:
            return None
        col_map.append((src_cols[name], mirror_sign(j, rule) if mirror else 1.0))
    for a, (term, c, w_dst) in enumerate(dst_layout):
        src_term = _mirror_term(term, rule) if mirror else term
        if (src_term, c) not in src_rows:
            return None
        b, w_src = src_rows[(src_term, c)]
        if w_dst == 0.0:
            continue
        if w_src == 0.0:
            return None
        if term == "cop":
            negated: tuple[int, ...] = _MIRROR_NEGATED_COP
        elif term.startswith("load:") or term == "clearance":
            negated = ()  # a share is a share on either side; a gap is a gap
        elif term == "torso":
            negated = _MIRROR_NEGATED_TORSO
        elif term.startswith("posture:"):
            # a mirrored roll/yaw joint reads the negated angle
            negated = (0,) if mirror_sign(term[len("posture:"):], rule) < 0 else ()
        else:
            negated = _MIRROR_NEGATED_POSE
        s_a = -1.0 if mirror and c in negated else 1.0
        for i, (k, m_i) in enumerate(col_map):
            out[a, i] = s_a * m_i * (w_dst / w_src) * J[b, k]
    return out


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
