"""Coupled joints: joints that follow a searched joint by a fixed ratio.

With both feet on the floor the legs form a closed chain.  A probe or a
trial step that moves one roll joint alone cannot be followed by the chain:
friction holds both shoes, the chain is strained, and the lighter shoe slips
once the strain beats friction (in the simulated walk a single asymmetric
0.03 rad roll step slid a half-loaded shoe by 10 mm, and the weight shifts
ended 6-16 mm off).  The probes cannot see the strain coming: while friction
holds, the measured foot pose does not change.

A transition may therefore search fewer joints and let others follow: with
``coupled: {LAnkleRoll: {joint: LHipRoll, ratio: -1}, ...}`` every command
that moves ``LHipRoll`` by ``dq`` moves ``LAnkleRoll`` by ``-dq``.  The
NAO's lateral sway -- hip and ankle rolls of both legs in the pattern
``(+1, -1, +1, -1)`` -- keeps the legs parallel and the shoes flat, so the
chain moves without strain.  This is a choice of search direction written
in the task file, not a model: no lengths, masses or kinematics are used.

The coupling is *incremental*: a follower moves by ``ratio`` times its
leader's change from the last commanded posture, so ``q_f - ratio * q_l``
stays what it was when the transition began, through probes, trial steps
and replays alike.  A follower target outside its joint limits is clipped
(the leader never is by this module: its step bound and limits are the
optimizer's).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from proprio.contracts import JointLimit

__all__ = ["Coupling", "expand_coupled", "follower_path"]

#: One coupled joint: ``(follower, leader, ratio)``.
Coupling = tuple[str, str, float]


def expand_coupled(
    targets: Mapping[str, float],
    coupled: Sequence[Coupling],
    current: Mapping[str, float],
    limits: Mapping[str, JointLimit],
) -> dict[str, float]:
    """``targets`` plus a target for every follower whose leader is in it.

    ``current`` is where each joint is now (last commanded, else measured);
    it must hold every leader and follower concerned.  A follower already in
    ``targets`` is an error: the task loader forbids searching a follower.
    """
    out = {k: float(v) for k, v in targets.items()}
    for follower, leader, ratio in coupled:
        if leader not in targets:
            continue
        if follower in targets:
            raise ValueError(f"{follower} is both commanded and coupled to {leader}")
        q = float(current[follower]) + ratio * (float(targets[leader]) - float(current[leader]))
        limit = limits.get(follower)
        out[follower] = limit.clip(q) if limit is not None else q
    return out


def follower_path(
    points: Sequence[Mapping[str, float]],
    coupled: Sequence[Coupling],
    posture: Mapping[str, float],
    limits: Mapping[str, JointLimit] | None = None,
) -> list[dict[str, float]]:
    """Each point (leader angles) with its followers where the coupling put them.

    ``posture`` is a posture of the same transition holding the leaders and
    followers (its stored end posture): ``q_f - ratio * q_l`` is the same at
    every point of the transition, so each point is :func:`expand_coupled`
    from ``posture``.  A coupling whose joints ``posture`` lacks is skipped.
    """
    known = [c for c in coupled if c[0] in posture and c[1] in posture]
    return [expand_coupled(p, known, posture, limits or {}) for p in points]
