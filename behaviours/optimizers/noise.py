"""Noise handling: how noisy the residual is, and what a search does about it.

- :func:`residual_noise`: sigma, the norm of the per-component standard
  deviations of repeated measurements of one posture (the expected length
  of the noise vector of one measured residual).
- :func:`repeats_for`: measurements to average per search so that the noise
  adds at most a fraction of the cost threshold to the measured cost
  (E[1/2 |noise|^2] = 1/2 sigma^2 / repeats).
- :func:`perturbation_for`: the finite-difference step of a joint so that the
  measured difference |r(q + h e_j) - r(q - h e_j)| is at least k times its
  noise (sqrt(2) sigma / sqrt(repeats) for the difference of two searches).
- :func:`average_measurements` and :class:`AveragingSensor`: a search that is
  the mean of several measurements of the same settled posture (no move in
  between: one search, several readings).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace

import numpy as np

from proprio.behaviours.blackboard import Probe
from proprio.behaviours.optimizers.state import OptimizerState
from proprio.contracts import Side
from proprio.sensing.measurement import Measurement
from proprio.tasks.plan import TransitionSpec

__all__ = [
    "MAX_GROWTH",
    "MIN_SPAN_RAD",
    "AveragingSensor",
    "adapt_perturbation",
    "average_measurements",
    "joint_perturbation",
    "perturbation_for",
    "repeats_for",
    "residual_noise",
]

#: Probe spans (d+ + d-) below this (rad) give no derivative.
MIN_SPAN_RAD = 1e-9
#: A perturbation grows by at most this factor per refresh.
MAX_GROWTH = 4.0


def residual_noise(residuals: Sequence[np.ndarray]) -> float:
    """sigma = sqrt(sum_c var_c) over repeated residuals of one posture (ddof 1)."""
    R = np.asarray([np.asarray(r, dtype=float) for r in residuals])
    if R.ndim != 2 or R.shape[0] < 2:
        raise ValueError(f"need at least 2 residuals of equal length, got shape {R.shape}")
    return float(np.sqrt(np.sum(np.var(R, axis=0, ddof=1))))


def repeats_for(
    sigma: float, *, cost_threshold: float, cost_fraction: float, max_repeats: int
) -> int:
    """Smallest m <= max_repeats with 1/2 sigma^2 / m <= cost_fraction * cost_threshold."""
    if sigma <= 0.0 or max_repeats <= 1:
        return 1
    budget = cost_fraction * cost_threshold
    if budget <= 0.0:
        return int(max_repeats)
    return int(min(max_repeats, max(1, math.ceil(0.5 * sigma**2 / budget))))


def perturbation_for(
    h: float, signal: float, *, sigma: float, repeats: int, k: float, h_max: float
) -> float:
    """h for the next finite difference of one joint.

    ``signal``: the measured |r(q + h+ e_j) - r(q + h- e_j)| at the current
    ``h``.  When it is below k sqrt(2) sigma / sqrt(repeats) the step is
    scaled up to reach it (at most MAX_GROWTH x and ``h_max``); it never
    shrinks here (the task's perturbation_rad is the floor).
    """
    need = k * math.sqrt(2.0) * sigma / math.sqrt(max(repeats, 1))
    if need <= 0.0 or signal >= need:
        return float(min(h, h_max))
    factor = MAX_GROWTH if signal <= need / MAX_GROWTH else need / signal
    return float(min(h * factor, h_max))


def _mean_pose(poses: Sequence[np.ndarray]) -> np.ndarray:
    """Mean of [x y z a b g] poses; angles averaged as offsets from the first."""
    P = np.asarray(poses, dtype=float)
    out = P.mean(axis=0)
    ref = P[0, 3:]
    offsets = (P[:, 3:] - ref + np.pi) % (2.0 * np.pi) - np.pi
    out[3:] = ref + offsets.mean(axis=0)
    return out


def average_measurements(ms: Sequence[Measurement]) -> Measurement:
    """One measurement, the mean of several of the same posture (same base side).

    Forces, GRFs, the CoP and the foot poses are averaged (the CoP only when
    every measurement defines it); the camera-frame poses, cell positions and
    detected tags are the last measurement's.
    """
    if not ms:
        raise ValueError("no measurements to average")
    last = ms[-1]
    if len(ms) == 1:
        return last
    if any(m.base_side != last.base_side for m in ms):
        raise ValueError("measurements in different floating bases cannot be averaged")
    sides: list[Side] = [s for s in last.feet_base if all(s in m.feet_base for m in ms)]
    cops = [m.cop_base for m in ms]
    cop_base = None if any(c is None for c in cops) else np.mean(np.asarray(cops), axis=0)
    worlds = [m.cop_world for m in ms]
    cop_world = None if any(c is None for c in worlds) else np.mean(np.asarray(worlds), axis=0)
    return replace(
        last,
        raw_v=np.mean([m.raw_v for m in ms], axis=0),
        forces_n=np.mean([m.forces_n for m in ms], axis=0),
        grf_n=float(np.mean([m.grf_n for m in ms])),
        grf_side_n={s: float(np.mean([m.grf_side_n[s] for m in ms])) for s in last.grf_side_n},
        feet_base={s: _mean_pose([m.feet_base[s] for m in ms]) for s in sides},
        cop_base=cop_base,
        cop_world=cop_world,
        cop_undefined_reason=None if cop_base is not None else last.cop_undefined_reason,
    )


class AveragingSensor:
    """A sensor whose ``measure`` is the mean of ``repeats()`` measurements.

    ``on_extra(n)`` is told how many measurements beyond the first were taken.
    """

    def __init__(
        self,
        sensor: object,
        repeats: Callable[[], int],
        on_extra: Callable[[int], None] | None = None,
    ):
        self.inner = sensor
        self.repeats = repeats
        self.on_extra = on_extra

    def measure(self, base_side: Side) -> Measurement:
        n = max(1, int(self.repeats()))
        ms = [self.inner.measure(base_side) for _ in range(n)]  # type: ignore[attr-defined]
        if n > 1 and self.on_extra is not None:
            self.on_extra(n - 1)
        return average_measurements(ms)

    def __getattr__(self, name: str) -> object:
        return getattr(self.inner, name)


def joint_perturbation(
    spec: TransitionSpec, chosen: Mapping[str, float], joint: str | None
) -> float:
    """The probe offset of ``joint`` (rad): ``perturbation_rad``, or the larger one
    the noise handling chose for it (``chosen``; ``joint=None``: the largest),
    at most the step bound."""
    h = spec.perturbation_rad
    if spec.optimizer.noise_handling is not None:
        h = max([h, *chosen.values()]) if joint is None else max(h, chosen.get(joint, h))
    return min(h, spec.max_step_rad)


def adapt_perturbation(
    spec: TransitionSpec,
    memory: OptimizerState,
    probes: Sequence[Probe],
    *,
    central: bool,
    base_residual: np.ndarray | None = None,
) -> None:
    """Raise the perturbation of joints whose finite difference drowns in the noise.

    With noise handling and a noise estimate, each searched joint's measured
    signal |r+ - r-| (central: its + and - probes; else its probe against
    ``base_residual``), scaled to the full perturbation, sets its next
    perturbation (:func:`perturbation_for`) in ``memory.perturbation``.
    """
    noise = spec.optimizer.noise_handling
    if noise is None or memory.sigma is None:
        return
    for j in spec.joints:
        h = joint_perturbation(spec, memory.perturbation, j)
        if central:
            plus = [p for p in probes if p.kind == "probe" and p.joint == j and p.sign > 0]
            minus = [p for p in probes if p.kind == "probe" and p.joint == j and p.sign < 0]
            if not plus or not minus:
                continue
            p, m = plus[-1], minus[-1]
            span = p.delta_rad - m.delta_rad
            diff = np.asarray(p.residual, float) - np.asarray(m.residual, float)
            full = 2.0 * h
        else:
            ps = [x for x in probes if x.kind == "probe" and x.joint == j]
            if not ps or base_residual is None:
                continue
            span = abs(ps[-1].delta_rad)
            diff = np.asarray(ps[-1].residual, float) - base_residual
            full = h
        if span < MIN_SPAN_RAD:
            continue
        signal = float(np.linalg.norm(diff)) * full / abs(span)
        memory.perturbation[j] = perturbation_for(
            h, signal, sigma=memory.sigma, repeats=memory.repeats, k=noise.k,
            h_max=spec.max_step_rad,
        )  # fmt: skip
