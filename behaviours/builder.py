"""Plan -> behaviour tree.

One transition::

    Sequence "<name>" (memory=True)
      SetObjective <name>
      [ReplayStored|MirrorStoredTrajectory <start_from>]   when start_from is set
                                                           (not with warm_start: model)
      Measure f(q0)
      [EstimateNoise]                                            only with optimizer.noise
      Selector "until converged" (memory=False)
        Converged?
        SuccessIsRunning "iterate"
          Sequence "update" (memory=True)
            Perturb j +, Measure j +, Perturb j -, Measure j -    for each searched joint j
            Update
            Measure f(q_k)                                       not for Armijo
      StoreSolution <name>

The update sequence depends on the optimizer kind:

- ``gradient_descent``, ``armijo``, ``levenberg_marquardt``: as above (2n
  probes per update).
- ``levenberg_marquardt`` with ``jacobian_refresh`` > 1: the probes are
  guarded, so an update that Broyden-updates J costs only its base
  measurement::

      Selector "Jacobian" (memory=True)
        Inverter "Broyden update"
          NeedJacobian?
        Sequence "measure J" (memory=True)
          Perturb j +, Measure j +, Perturb j -, Measure j -
      Update
      Measure f(q_k)

- ``trust_region``: the same guard around n forward probes (a probe at a
  limit goes to the other side; ``tr_probes: central``: 2n probes, + and -),
  then Update, whose accepted trial is the new base point (no separate base
  measurement)::

      Selector "model" (memory=True)
        Inverter "model from the measured points"
          NeedJacobian?
        Sequence "probe model" (memory=True)
          Perturb j +, Measure j +                              for each searched joint j
      Update

- ``spsa``: two probes of all joints at once::

      Perturb all +, Measure all +, Perturb all -, Measure all -
      Update
      Measure f(q_k)

In a warm-started transition (``start_from``) NeedJacobian first inherits
the source's measured Jacobian (mirrored for a mirror step,
:mod:`proprio.behaviours.optimizers.warm`), so a warm step that only refines never
probes.

With ``optimizer.noise`` every Measure is an AveragingMeasure (the mean of
as many measurements of the settled posture as the noise estimate asks for).

The "until converged" selector is the loop: while ``Converged?`` fails it
runs the update sequence, whose SUCCESS ``SuccessIsRunning`` turns into
RUNNING so the selector ticks again and re-checks; it ends SUCCESS when a
stopping rule holds and FAILURE when a leaf fails (a fall).  A
``Condition(status=SUCCESS)`` around it is deliberately *not* used: Condition
never fails, so it would turn a fall into an endless retry.

The whole plan::

    Sequence "<plan name>" (memory=True)
      InitRun
      [MoveToPosture "Start posture" | "Resume at <last solved>"]
      [MeasureParameters] <transition> | HardwareChange | <calibration subtree> ...
                                                           one per plan step

A transition that parameters are measured at (``measure: ..., at: NAME``)
is preceded by MeasureParameters, which measures them there and hands the
re-resolved transitions to the SetObjective leaves that follow.

Collaborators are handed over with
``tree.setup(driver=..., sensor=..., store=..., logger=...)``, plus ``replan=``
(:data:`proprio.behaviours.parameters.Replanner`) when the plan measures parameters
during the run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import get_args

import py_trees

from proprio.behaviours.convergence import CheckConvergence
from proprio.behaviours.hardware import HardwareChange
from proprio.behaviours.measure import Measure
from proprio.behaviours.motion import MoveToPosture
from proprio.behaviours.objective import SetObjective
from proprio.behaviours.optimizers.leaves import AveragingMeasure, EstimateNoise, NeedJacobian
from proprio.behaviours.parameters import MeasureParameters
from proprio.behaviours.perturb import Perturb, PerturbAll
from proprio.behaviours.replay import ReplayPath, ReplayStored
from proprio.behaviours.run import InitRun
from proprio.behaviours.safety import FALL_TILT_RAD, MIN_SUPPORT_LOAD_N
from proprio.behaviours.solution import StoreSolution, TransitionCallback
from proprio.behaviours.store import TrajectoryStore
from proprio.behaviours.update import Update
from proprio.contracts import DEFAULT_MAX_SPEED_RAD_S, DEFAULT_SETTLE_TIMEOUT_S
from proprio.errors import UserError
from proprio.tasks.plan import (
    CalibrationSpec,
    MirrorRule,
    OptimizerKind,
    Plan,
    PlanStep,
    TransitionSpec,
)

__all__ = [
    "CalibrationFactory",
    "MotionOptions",
    "PlanBuildError",
    "UnsupportedStepError",
    "build_root",
    "build_transition",
    "build_tree",
    "resume_skip",
]

#: Makes the subtree of a calibration step.
CalibrationFactory = Callable[[CalibrationSpec], py_trees.behaviour.Behaviour]


class PlanBuildError(UserError, ValueError):
    """The plan cannot become a tree (names the transition and the problem)."""


class UnsupportedStepError(PlanBuildError):
    """A plan step the builder has no subtree for (a calibration step without
    a ``calibration_factory``)."""


@dataclass(frozen=True)
class MotionOptions:
    """Move and safety settings handed to the leaves (units in the names)."""

    max_speed_rad_s: float = DEFAULT_MAX_SPEED_RAD_S
    timeout_s: float = DEFAULT_SETTLE_TIMEOUT_S
    max_tilt_rad: float = FALL_TILT_RAD
    min_support_load_n: float = MIN_SUPPORT_LOAD_N
    #: Warm starts replay the stored change from where the robot is (True) or
    #: the stored absolute angles (False); see :mod:`proprio.behaviours.replay`.
    replay_relative: bool = True

    def moves(self) -> dict[str, float]:
        return {"max_speed_rad_s": self.max_speed_rad_s, "timeout_s": self.timeout_s}

    def checks(self) -> dict[str, float]:
        return {"max_tilt_rad": self.max_tilt_rad, "min_support_load_n": self.min_support_load_n}


def _perturb_name(spec: TransitionSpec, joint: str, mark: str) -> str:
    """``Perturb LHipRoll +``, naming the joints that follow it (``proprio show``)."""
    followers = [f for f, leader, _ in spec.coupled if leader == joint]
    extra = f" (with {', '.join(followers)})" if followers else ""
    return f"Perturb {joint} {mark}{extra}"


def _validate(spec: TransitionSpec) -> None:
    problems = []
    if not spec.joints:
        problems.append("searches no joints")
    if len(set(spec.joints)) != len(spec.joints):
        problems.append(f"lists a joint twice: {list(spec.joints)}")
    if not spec.perturbation_rad > 0.0:
        problems.append(f"perturbation_rad must be > 0, got {spec.perturbation_rad}")
    if not spec.max_step_rad > 0.0:
        problems.append(f"max_step_rad must be > 0, got {spec.max_step_rad}")
    if spec.optimizer.kind not in get_args(OptimizerKind):
        problems.append(f"unknown optimizer {spec.optimizer.kind!r}")
    if not spec.optimizer.step > 0.0:
        problems.append(f"optimizer step must be > 0, got {spec.optimizer.step}")
    if spec.optimizer.kind == "armijo" and not (
        0.0 < spec.optimizer.armijo_shrink < 1.0 and spec.optimizer.armijo_max_trials >= 1
    ):
        problems.append("armijo needs 0 < armijo_shrink < 1 and armijo_max_trials >= 1")
    problems += _optimizer_problems(spec)
    if spec.convergence.max_updates < 0:
        problems.append(f"max_updates must be >= 0, got {spec.convergence.max_updates}")
    if problems:
        raise PlanBuildError(f"transition {spec.name!r}: " + "; ".join(problems))


def _optimizer_problems(spec: TransitionSpec) -> list[str]:
    """Settings of the optimizers in :mod:`proprio.behaviours.optimizers` that cannot work."""
    opt, problems = spec.optimizer, []
    if opt.jacobian_refresh < 1:
        problems.append(f"jacobian_refresh must be >= 1, got {opt.jacobian_refresh}")
    if opt.kind == "trust_region" and not (
        opt.tr_radius > 0.0
        and 0.0 < opt.tr_accept < 1.0
        and opt.tr_max_trials >= 1
        and opt.tr_min_radius > 0.0
        and opt.tr_forced_steps >= 0
    ):
        problems.append(
            "trust_region needs tr_radius > 0, 0 < tr_accept < 1, tr_max_trials >= 1, "
            "tr_min_radius > 0 and tr_forced_steps >= 0"
        )
    if opt.warm_replay_correct_mm is not None and opt.kind not in (
        "trust_region",
        "levenberg_marquardt",
    ):
        problems.append(
            f"warm_replay_correct_mm needs a measured model to correct with (kind "
            f"trust_region or levenberg_marquardt), got kind {opt.kind!r}"
        )
    if opt.kind == "spsa" and not (opt.spsa_alpha > 0.0 and opt.spsa_stability >= 0.0):
        problems.append("spsa needs spsa_alpha > 0 and spsa_stability >= 0")
    noise = opt.noise_handling
    if noise is not None and not (
        noise.samples >= 2
        and noise.max_repeats >= 1
        and noise.k > 0.0
        and 0.0 < noise.cost_fraction < 1.0
    ):
        problems.append(
            "noise needs samples >= 2, max_repeats >= 1, k > 0 and 0 < cost_fraction < 1"
        )
    return problems


def _guarded_probes(
    name: str,
    label: str,
    skip_label: str,
    probes: list[py_trees.behaviour.Behaviour],
    rule: MirrorRule | None,
) -> py_trees.composites.Selector:
    """Probes that run only when NeedJacobian? says so.

    Selector(memory=True): the condition is decided once per update.  Its
    Inverter makes "no refresh needed" a SUCCESS that skips the probes;
    a probe that fails (a fall) still fails the selector, hence the update.
    """
    probe_seq = py_trees.composites.Sequence(name=label, memory=True)
    probe_seq.add_children(probes)
    guard = py_trees.composites.Selector(name=name, memory=True)
    guard.add_children(
        [py_trees.decorators.Inverter(name=skip_label, child=NeedJacobian(rule=rule)), probe_seq]
    )
    return guard


def _update_sequence(
    spec: TransitionSpec, opts: MotionOptions, rule: MirrorRule | None
) -> py_trees.composites.Sequence:
    """One update's leaves for the optimizer kind of ``spec`` (see the module docstring)."""
    opt = spec.optimizer
    measure = AveragingMeasure if opt.noise_handling is not None else Measure
    # memory=True: each probe/measure runs once per update, in order; a RUNNING
    # move resumes where it is instead of restarting the update from the top.
    update_seq = py_trees.composites.Sequence(name="update", memory=True)
    update = Update(**opts.moves(), **opts.checks())
    base = measure("base", name="Measure f(q_k)", **opts.checks())
    if opt.kind == "spsa":
        for sign, mark in ((1, "+"), (-1, "-")):
            update_seq.add_child(PerturbAll(sign, **opts.moves()))
            update_seq.add_child(measure("probe", name=f"Measure all {mark}", **opts.checks()))
        update_seq.add_children([update, base])
        return update_seq
    if opt.kind == "trust_region":
        model_probes: list[py_trees.behaviour.Behaviour] = []
        for j in spec.joints:
            if opt.tr_probes == "central":
                for sign, mark in ((1, "+"), (-1, "-")):
                    model_probes.append(
                        Perturb(j, sign, name=_perturb_name(spec, j, mark), **opts.moves())
                    )
                    model_probes.append(
                        measure("probe", name=f"Measure {j} {mark}", **opts.checks())
                    )
            else:
                model_probes.append(
                    Perturb(
                        j, 1, flip_at_limit=True, name=_perturb_name(spec, j, "+"), **opts.moves()
                    )
                )
                model_probes.append(measure("probe", name=f"Measure {j}", **opts.checks()))
        update_seq.add_child(
            _guarded_probes(
                "model", "probe model", "model from the measured points", model_probes, rule
            )
        )
        update_seq.add_child(update)  # its accepted trial is the new base point
        return update_seq
    central: list[py_trees.behaviour.Behaviour] = []
    for j in spec.joints:
        for sign, mark in ((1, "+"), (-1, "-")):
            central.append(Perturb(j, sign, name=_perturb_name(spec, j, mark), **opts.moves()))
            central.append(measure("probe", name=f"Measure {j} {mark}", **opts.checks()))
    if opt.kind == "levenberg_marquardt" and opt.jacobian_refresh > 1:
        update_seq.add_child(
            _guarded_probes("Jacobian", "measure J", "Broyden update", central, rule)
        )
    else:
        update_seq.add_children(central)
    update_seq.add_child(update)
    if opt.kind != "armijo":  # Armijo's accepted trial is the new base point
        update_seq.add_child(base)
    return update_seq


def build_transition(
    spec: TransitionSpec,
    *,
    rule: MirrorRule | None = None,
    on_transition_done: TransitionCallback | None = None,
    replay_path: ReplayPath = "trajectory",
    options: MotionOptions | None = None,
) -> py_trees.composites.Sequence:
    """The subtree of one transition (see the module docstring)."""
    _validate(spec)
    opts = options or MotionOptions()
    update_seq = _update_sequence(spec, opts, rule)

    # memory=False: the stopping rules are re-checked on every tick, so the
    # loop ends as soon as an update's base measurement satisfies one.  The
    # selector itself is the loop (SUCCESS converged, RUNNING iterating,
    # FAILURE on a failed leaf); no Condition decorator, which never fails.
    loop = py_trees.composites.Selector(name="until converged", memory=False)
    loop.add_children(
        [CheckConvergence(), py_trees.decorators.SuccessIsRunning(name="iterate", child=update_seq)]
    )

    # memory=True: set-up, replay and the first measurement run once per
    # transition; ticks resume at the running child.
    seq = py_trees.composites.Sequence(name=spec.name, memory=True)
    seq.add_child(SetObjective(spec))
    if spec.start_from is not None and spec.warm_start != "model":
        seq.add_child(
            ReplayStored(
                spec.start_from,
                mirror=spec.mirror,
                rule=rule,
                path="final" if spec.warm_start == "final" else replay_path,
                relative=opts.replay_relative,
                **opts.moves(),
            )
        )
    seq.add_child(Measure("base", name="Measure f(q0)", **opts.checks()))
    if spec.optimizer.noise_handling is not None:
        seq.add_child(EstimateNoise(**opts.checks()))
    seq.add_child(loop)
    seq.add_child(StoreSolution(spec.name, on_done=on_transition_done, rule=rule))
    return seq


def _step_subtree(
    step: PlanStep,
    plan: Plan,
    on_transition_done: TransitionCallback | None,
    calibration_factory: CalibrationFactory | None,
    replay_path: ReplayPath,
    opts: MotionOptions,
) -> py_trees.behaviour.Behaviour:
    if step.transition is not None:
        return build_transition(
            step.transition,
            rule=plan.mirror_rule,
            on_transition_done=on_transition_done,
            replay_path=replay_path,
            options=opts,
        )
    if step.calibration is not None:
        if calibration_factory is None:
            raise UnsupportedStepError(
                f"plan {plan.name!r} has a {step.calibration.kind!r} calibration step; "
                "pass calibration_factory= to build it"
            )
        return calibration_factory(step.calibration)
    if step.hardware_change is not None:
        return HardwareChange(step.hardware_change.description)
    raise UnsupportedStepError(f"plan {plan.name!r} has an empty step: {step!r}")


def resume_skip(plan: Plan, store: TrajectoryStore) -> int:
    """How many leading plan steps ``--resume`` skips: the leading transitions
    already in ``store``; the first calibration step or unsolved transition
    stops the skip (calibration results are not in the trajectory store)."""
    n = 0
    for step in plan.steps:
        if step.transition is None or step.transition.name not in store:
            break
        n += 1
    return n


def build_root(
    plan: Plan,
    *,
    on_transition_done: TransitionCallback | None = None,
    resume: TrajectoryStore | None = None,
    calibration_factory: CalibrationFactory | None = None,
    move_to_start: bool = True,
    replay_path: ReplayPath = "trajectory",
    options: MotionOptions | None = None,
) -> py_trees.composites.Sequence:
    """The root behaviour of ``plan`` (see :func:`build_tree`).

    Transitions become :func:`build_transition` subtrees (after a
    MeasureParameters leaf where ``plan.measure_at`` says so), hardware-change
    steps :class:`~proprio.behaviours.hardware.HardwareChange` leaves, calibration
    steps whatever ``calibration_factory(spec)`` returns (UnsupportedStepError
    without one).
    """
    names = [t.name for t in plan.transitions]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise PlanBuildError(
            f"plan {plan.name!r}: transition names must be unique, repeated: {dupes}"
        )
    skip = resume_skip(plan, resume) if resume is not None else 0
    # memory=True: transitions run once each, in order; a tick resumes the
    # running transition instead of re-running finished ones.
    root = py_trees.composites.Sequence(name=plan.name or "plan", memory=True)
    root.add_child(InitRun())
    opts = options or MotionOptions()
    if skip > 0:
        assert resume is not None
        last = plan.steps[skip - 1].transition
        assert last is not None
        root.add_child(
            MoveToPosture(f"Resume at {last.name}", resume.get(last.name).posture, **opts.moves())
        )
    elif move_to_start and plan.start_posture:
        root.add_child(MoveToPosture("Start posture", plan.start_posture, **opts.moves()))
    for step in plan.steps[skip:]:
        if step.transition is not None and step.transition.name in plan.measure_at:
            measure = MeasureParameters(step.transition.name, plan.measure_at[step.transition.name])
            measure.expect(plan.transitions)
            root.add_child(measure)
        root.add_child(
            _step_subtree(step, plan, on_transition_done, calibration_factory, replay_path, opts)
        )
    return root


def build_tree(
    plan: Plan,
    *,
    on_transition_done: TransitionCallback | None = None,
    resume: TrajectoryStore | None = None,
    calibration_factory: CalibrationFactory | None = None,
    move_to_start: bool = True,
    replay_path: ReplayPath = "trajectory",
    options: MotionOptions | None = None,
) -> py_trees.trees.BehaviourTree:
    """The behaviour tree of ``plan``.

    - ``on_transition_done(result)``: called after each transition is stored.
    - ``resume``: a loaded :class:`TrajectoryStore`; the leading transitions
      already solved in it are skipped and the robot first moves to the
      posture stored with the last of them.  Pass the same store to
      ``tree.setup(store=...)`` so later replays find the earlier solutions.
    - ``move_to_start``: move to ``plan.start_posture`` first (when not
      resuming and the plan has one).
    - ``replay_path``: "trajectory" (replay every stored base point) or
      "final" (move straight to the solved posture), for transitions whose
      ``warm_start`` is "trajectory" ("final" and "model" are kept).

    Then ``tree.setup(driver=..., sensor=..., store=..., logger=None)`` (and
    ``replan=`` when ``plan.measure_at`` is not empty) and
    tick (:func:`proprio.behaviours.run.run_until_done`).
    """
    root = build_root(
        plan,
        on_transition_done=on_transition_done,
        resume=resume,
        calibration_factory=calibration_factory,
        move_to_start=move_to_start,
        replay_path=replay_path,
        options=options,
    )
    return py_trees.trees.BehaviourTree(root=root)
