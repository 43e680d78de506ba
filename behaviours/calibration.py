"""MFSC as behaviour-tree leaves: record a reference, replay it, fit the shoes.

Model-free self-calibration (seed paper Sec. V, method.md section 5) in the
style of the rest of the tree.  A calibration task is a plan such as::

    <transitions that sweep the CoP across the double-support polygon>
    RecordReference     walk the solved postures again, measure with the
                        calibration in use (accurate shoes): GRF, CoP,
                        per-cell forces, raw voltages, cell positions
    HardwareChange      the shoes drift (a repair, temperature, ...)
    Replay              walk the same postures again, record raw voltages
                        and cell positions
    Fit                 Eq. 12 fit of all 8 cells (sensing.calibration),
                        DIR/calibration.json, and the sensor uses the result

Postures.  ``RecordReference`` walks the *base points* of the solved
transitions named by its ``source`` (comma- or space-separated; empty: every
transition stored so far, in the order they were solved): base point k of
transition T is ``T``'s stored full posture with its searched joints set to
``T.trajectory[k]`` and its coupled joints where the coupling put them
(the other joints do not move during a transition; a warm-started T's
trajectory begins with the path its replay drove).
Every base point is one sample, so a few transitions of ~10 updates give
the ~60 samples a fit wants.  ``Replay`` walks exactly the postures the
reference recorded, in the same order and starting from where the reference
ended, so both walks follow the same path and meet the same (possibly
slipping) contacts.

Samples.  At each settled posture the leaf averages ``samples_per_posture``
load-cell readings (a :class:`proprio.sensing.sensor.RigSensor` is asked for exactly
that many; another sensor gives what its ``measure`` gives) and takes one
camera frame.  The cells are placed by the measured shoe poses in the
floating base of the right shoe (:data:`FIT_FRAME_SIDE`: its frame with roll
and pitch removed, as the cost uses it), measured again at every sample; the
reference GRF and CoP are Eq. 2 over the averaged forces and those
positions.  Not the world-tag frame: in double support the feet can slip a
few millimetres between the two phases, and the whole robot with them.
Where the robot stands on the bench changes neither its loads nor its CoP
relative to its feet, but a world-frame reference CoP would be off by the
slip (on the simulated rig this alone tripled the calibrated GRF error).

Shared state.  ``/proprio/calibration`` holds a :class:`CalibrationRecord`
(reference, replay, report); with a run directory every phase also rewrites
``DIR/calibration_data.json`` (:data:`DATA_FILE`) atomically, so a failed
fit leaves its data behind for diagnosis and ``proprio plot`` can draw it.

Files.  ``Fit`` writes ``DIR/calibration.json`` (:data:`CALIBRATION_FILE`)
through :func:`proprio.sensing.calibration.commit_calibration` -- atomic, and refused
(the file left untouched) when the optimiser failed or the fit does worse
than the shared initial guess on the held-out samples -- and then adds the
report (``train``/``test`` with ``initial``/``calibrated`` MAEs, ``n_train``,
``n_test``, ``initial_guess``, ``weights``, ``fit``) at the top level of the
same file, again atomically.  :func:`proprio.sensing.calibration.load_calibration`
(``proprio probe --calibration``, ``proprio run --calibration``) reads it.
A rejected report goes to ``DIR/calibration_rejected.json`` instead.

Resume.  ``--resume`` skips solved transitions but never calibration steps:
a resumed calibration task records its reference again.  Do not resume a
calibration task after its hardware change (the reference would be recorded
with the drifted shoes).
"""

from __future__ import annotations

import contextlib
import difflib
import json
import math
import os
import re
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import py_trees
from py_trees.common import Status

from proprio.behaviours.blackboard import (
    KEY_ABORT,
    KEY_COMMANDED,
    attach_client,
    read_optional,
    write_abort,
)
from proprio.behaviours.builder import PlanBuildError
from proprio.behaviours.collaborators import Sensor, require
from proprio.behaviours.coupling import follower_path
from proprio.behaviours.motion import (
    FALLEN_REASON,
    MoveWatchdogError,
    PostureCommand,
    start_posture_command,
)
from proprio.behaviours.safety import FALL_TILT_RAD, SafetyAbort, UnknownJointError, check_tilt
from proprio.behaviours.safety import clamp_to_limits as _clamp
from proprio.behaviours.store import (
    StoredSolutionMissingError,
    TrajectoryStore,
    to_jsonable,
    write_json_atomic,
)
from proprio.contracts import (
    DEFAULT_MAX_SPEED_RAD_S,
    DEFAULT_SETTLE_TIMEOUT_S,
    N_CELLS,
    Driver,
    JointLimitError,
    RigLayout,
    Side,
)
from proprio.errors import ProprioError
from proprio.sensing.calibration import (
    MIN_REFERENCE_GRF_N,
    CalibrationDataError,
    CalibrationDataset,
    CalibrationError,
    CalibrationFileError,
    CalibrationRejectedError,
    CalibrationReport,
    calibrate,
    commit_calibration,
    split_indices,
)
from proprio.sensing.measurement import SensingError
from proprio.sensing.pipeline import cells_in_frame
from proprio.sensing.sensor import RigSensor
from proprio.sensing.vision import floating_base
from proprio.tasks.plan import CalibrationSpec, Plan

__all__ = [
    "CALIBRATION_FILE",
    "DATA_FILE",
    "DATA_FORMAT",
    "KEY_CALIBRATION",
    "MAX_REPLAY_SHIFT_M",
    "REJECTED_FILE",
    "SPLIT_MODE",
    "SPLIT_SEED",
    "FIT_FRAME_SIDE",
    "CalibrationRecord",
    "CalibrationStepError",
    "Fit",
    "PostureSample",
    "RecordReference",
    "Replay",
    "calibration_factory",
    "check_calibration_steps",
    "dataset_from_record",
    "load_data_file",
    "measure_posture",
    "parse_source",
    "replay_shifts_m",
    "usable_samples",
    "write_report_file",
]

#: Blackboard key (under ``/proprio``) of the run's :class:`CalibrationRecord`.
KEY_CALIBRATION = "calibration"
#: The fitted calibration and its report, in the run directory.
CALIBRATION_FILE = "calibration.json"
#: Reference and replay samples (and the fit's split), in the run directory.
DATA_FILE = "calibration_data.json"
#: Report of a fit that was refused (calibration.json left untouched).
REJECTED_FILE = "calibration_rejected.json"
#: ``format`` tag of :data:`DATA_FILE`.
DATA_FORMAT = "proprio-calibration-data/1"
#: Held-out test samples: one contiguous block of the trajectory (see
#: :func:`proprio.sensing.calibration.split_indices`), its start drawn from this seed.
SPLIT_MODE = "block"
SPLIT_SEED = 0
#: The fit's frame: the floating base of this shoe (its frame with roll and
#: pitch removed), re-measured at every sample (see the module docstring).
FIT_FRAME_SIDE: Side = "right"
#: A replayed posture whose load cells the camera sees farther than this (m)
#: from where the reference saw them is another stance: a shoe slipped in
#: between, and the same joint angles no longer give the reference's GRF and
#: CoP.  The fit leaves such samples out.  Why 2 mm: the camera's cell
#: positions repeat within ~0.6 mm (median), the simulated replays within
#: 0.1-0.9 mm; one noise-free simulated recording slipped 12.8 mm in the
#: second left excursion and stood 4.3-4.6 mm off for the rest of the path,
#: which put a 2.4 mm floor under the CoP error of any fit.
MAX_REPLAY_SHIFT_M = 0.002


class CalibrationStepError(ProprioError, RuntimeError):
    """A calibration leaf cannot go on; ``kind`` tags why (see AbortInfo)."""

    def __init__(self, kind: str, reason: str):
        self.kind, self.reason = kind, reason
        super().__init__(f"{kind}: {reason}")


# --------------------------------------------------------------------------- records


@dataclass(frozen=True)
class PostureSample:
    """One settled posture, measured.

    ``posture``: the commanded joints (rad).  ``source``/``index``: the
    transition and base point it comes from.  ``raw_v`` (8,) mean raw
    voltages; ``forces_n`` (8,) the same through the calibration in use;
    ``positions_m`` (8, 2) cell positions in the right shoe's floating base
    (see :data:`FIT_FRAME_SIDE`); ``grf_n``
    and ``cop_m`` (2,) Eq. 2 over those (``cop_m`` None below
    MIN_REFERENCE_GRF_N); ``readings`` load-cell readings averaged; ``t``
    driver time of the camera frame; ``settled`` False when the move timed
    out before settling.
    """

    posture: dict[str, float]
    source: str
    index: int
    t: float
    raw_v: np.ndarray
    forces_n: np.ndarray
    positions_m: np.ndarray
    grf_n: float
    cop_m: np.ndarray | None
    readings: int
    settled: bool = True

    def to_dict(self) -> dict[str, Any]:
        return {
            "source": self.source,
            "index": self.index,
            "t": self.t,
            "posture": dict(self.posture),
            "raw_v": to_jsonable(self.raw_v),
            "forces_n": to_jsonable(self.forces_n),
            "positions_m": to_jsonable(self.positions_m),
            "grf_n": self.grf_n,
            "cop_m": to_jsonable(self.cop_m),
            "readings": self.readings,
            "settled": self.settled,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> PostureSample:
        cop = d.get("cop_m")
        return cls(
            posture={str(k): float(v) for k, v in d["posture"].items()},
            source=str(d.get("source", "")),
            index=int(d.get("index", 0)),
            t=float(d.get("t", 0.0)),
            raw_v=np.asarray(d["raw_v"], dtype=float),
            forces_n=np.asarray(d["forces_n"], dtype=float),
            positions_m=np.asarray(d["positions_m"], dtype=float),
            grf_n=float(d["grf_n"]),
            cop_m=None if cop is None else np.asarray(cop, dtype=float),
            readings=int(d.get("readings", 1)),
            settled=bool(d.get("settled", True)),
        )


@dataclass
class CalibrationRecord:
    """What the calibration leaves of one run share (``/proprio/calibration``).

    ``sources``: the transitions whose base points were walked.
    ``reference``: phase-1 samples (accurate shoes).  ``replay``: phase-2
    samples of the same postures, same order.  ``report``: the
    :meth:`CalibrationReport.to_dict` of the last fit, and ``split`` its
    ``{"train": [...], "test": [...], "excluded": [...]}`` sample indices
    (excluded: left out of the fit, :data:`MAX_REPLAY_SHIFT_M`).
    """

    sources: tuple[str, ...] = ()
    reference: list[PostureSample] = field(default_factory=list)
    replay: list[PostureSample] = field(default_factory=list)
    report: dict[str, Any] | None = None
    split: dict[str, list[int]] | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": DATA_FORMAT,
            "sources": list(self.sources),
            "reference": [s.to_dict() for s in self.reference],
            "replay": [s.to_dict() for s in self.replay],
            "split": self.split,
            "report": self.report,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CalibrationRecord:
        return cls(
            sources=tuple(str(s) for s in d.get("sources", [])),
            reference=[PostureSample.from_dict(s) for s in d.get("reference", [])],
            replay=[PostureSample.from_dict(s) for s in d.get("replay", [])],
            report=d.get("report"),
            split=d.get("split"),
        )


def load_data_file(path: str | Path) -> CalibrationRecord:
    """Read a :data:`DATA_FILE` back (for plots and benchmarks)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise CalibrationFileError(f"{path}: cannot read calibration data ({exc})") from exc
    if not isinstance(doc, dict) or doc.get("format") != DATA_FORMAT:
        raise CalibrationFileError(f"{path}: not a {DATA_FORMAT!r} file")
    try:
        return CalibrationRecord.from_dict(doc)
    except (KeyError, TypeError, ValueError) as exc:
        raise CalibrationFileError(f"{path}: malformed calibration data ({exc})") from exc


def replay_shifts_m(record: CalibrationRecord) -> np.ndarray:
    """Per sample, how far (m) the camera saw any load cell move between the
    reference and the replay (the largest coordinate difference in the fit's frame)."""
    return np.array(
        [
            float(np.max(np.abs(np.asarray(a.positions_m) - np.asarray(b.positions_m))))
            for a, b in zip(record.reference, record.replay, strict=True)
        ]
    )


def usable_samples(
    record: CalibrationRecord, max_shift_m: float = MAX_REPLAY_SHIFT_M
) -> tuple[np.ndarray, np.ndarray]:
    """``(kept, excluded)`` sample indices: excluded are the replayed postures
    that stood more than ``max_shift_m`` elsewhere (:data:`MAX_REPLAY_SHIFT_M`)."""
    shifts = replay_shifts_m(record)
    return np.flatnonzero(shifts <= max_shift_m), np.flatnonzero(shifts > max_shift_m)


def dataset_from_record(
    record: CalibrationRecord,
    *,
    check_fittable: bool = True,
    samples: Sequence[int] | np.ndarray | None = None,
) -> CalibrationDataset:
    """The Eq. 12 data set: phase-2 raw voltages and cell positions paired with
    the phase-1 reference GRF, CoP and cell forces of the same postures.

    ``samples``: only these sample indices (e.g. :func:`usable_samples`'s
    kept ones); None takes all.  Raises :class:`CalibrationDataError`
    (message says what is wrong) when a phase is missing, the phases do not
    pair up, or the data cannot identify the 16 parameters.
    """
    ref, rep = record.reference, record.replay
    if not ref:
        raise CalibrationDataError(
            "no reference was recorded: put a record_reference step (with the shoes accurate) "
            "before the fit"
        )
    if not rep:
        raise CalibrationDataError(
            "no replay was recorded: put a replay step (after the hardware change) before the fit"
        )
    if len(ref) != len(rep):
        raise CalibrationDataError(
            f"the replay has {len(rep)} samples but the reference {len(ref)}: the replay must "
            "walk exactly the recorded postures"
        )
    for k, (a, b) in enumerate(zip(ref, rep, strict=True)):
        if a.posture != b.posture:
            raise CalibrationDataError(
                f"sample {k}: the replayed posture differs from the reference posture "
                f"({a.source}[{a.index}]); the two phases do not belong together"
            )
    undefined = [k for k, s in enumerate(ref) if s.cop_m is None]
    if undefined:
        raise CalibrationDataError(
            f"the reference CoP is undefined in {len(undefined)} sample(s) (first: sample "
            f"{undefined[0]}, GRF {ref[undefined[0]].grf_n:.3g} N): the robot was not standing "
            "on the shoes"
        )
    if samples is not None:
        chosen = [int(k) for k in samples]
        if not chosen:
            raise CalibrationDataError(
                f"no usable sample: in every one of the {len(ref)} replayed postures a shoe "
                f"stood more than {MAX_REPLAY_SHIFT_M * 1000:.0f} mm from where the reference "
                "saw it (it slipped); record the reference again"
            )
        ref, rep = [ref[k] for k in chosen], [rep[k] for k in chosen]
    return CalibrationDataset(
        raw_v=np.array([s.raw_v for s in rep]),
        positions_m=np.array([s.positions_m for s in rep]),
        grf_ref_n=np.array([s.grf_n for s in ref]),
        cop_ref_m=np.array([s.cop_m for s in ref]),
        forces_ref_n=np.array([s.forces_n for s in ref]),
        check_fittable=check_fittable,
    )


# --------------------------------------------------------------------------- measuring


def _posture_sensor(sensor: Sensor, driver: Driver, readings: int) -> Sensor:
    """A RigSensor averaging exactly ``readings`` readings with ``sensor``'s calibration."""
    if isinstance(sensor, RigSensor) and sensor.samples != readings:
        return RigSensor(driver, sensor.rig, calibration=sensor.calibration, samples=readings)
    return sensor


def measure_posture(
    sensor: Sensor,
    driver: Driver,
    rig: RigLayout,
    *,
    posture: Mapping[str, float],
    source: str,
    index: int,
    readings: int,
    settled: bool = True,
    max_tilt_rad: float = FALL_TILT_RAD,
) -> PostureSample:
    """Measure the settled robot once (see the module docstring, "Samples").

    Raises :class:`CalibrationStepError` kind "fallen" (torso tilt), "sensing"
    (a tag not seen, bad readings).
    """
    try:
        check_tilt(driver.read_imu(), max_tilt_rad)
    except SafetyAbort as exc:
        raise CalibrationStepError(exc.kind, exc.reason) from exc
    posture_sensor = _posture_sensor(sensor, driver, readings)
    try:
        m = posture_sensor.measure(FIT_FRAME_SIDE)
        frame = floating_base(m.feet_world[FIT_FRAME_SIDE])
        positions = cells_in_frame(rig, m.feet_world, frame)
    except SensingError as exc:
        raise CalibrationStepError("sensing", str(exc)) from exc
    except (KeyError, ValueError) as exc:
        raise CalibrationStepError("sensing", f"bad measurement: {exc}") from exc
    raw = np.asarray(m.raw_v, dtype=float)
    forces = np.asarray(m.forces_n, dtype=float)
    if raw.shape != (N_CELLS,) or forces.shape != (N_CELLS,):
        raise CalibrationStepError(
            "sensing", f"expected {N_CELLS} cells, got raw {raw.shape}, forces {forces.shape}"
        )
    if not (np.all(np.isfinite(raw)) and np.all(np.isfinite(forces))):
        raise CalibrationStepError("sensing", "load cells returned NaN or infinite values")
    grf = float(forces.sum())
    cop = (forces @ positions) / grf if grf >= MIN_REFERENCE_GRF_N else None
    n = getattr(posture_sensor, "samples", 1)
    return PostureSample(
        posture=dict(posture),
        source=source,
        index=index,
        t=float(m.t),
        raw_v=raw,
        forces_n=forces,
        positions_m=positions,
        grf_n=grf,
        cop_m=cop,
        readings=int(n),
        settled=settled,
    )


def parse_source(source: str) -> tuple[str, ...]:
    """Transition names of a ``source`` string (comma- or space-separated)."""
    return tuple(n for n in re.split(r"[,\s]+", source.strip()) if n)


# --------------------------------------------------------------------------- leaves


class _PostureWalk(py_trees.behaviour.Behaviour):
    """Base leaf: move through postures and measure each one once it settled.

    Subclasses give the postures (:meth:`postures`), take each sample
    (:meth:`take`) and finish (:meth:`finish`).  Moves use
    :class:`~proprio.behaviours.motion.PostureCommand` (non-blocking, driver-time
    watchdog), each posture clipped to the joint limits; a settle timeout is
    tolerated and recorded in the sample (``settled=False``).

    Lead-in: the robot stands at (or near) the *last* posture when the walk
    starts -- where the CoP path ended, or where the reference walk ended.
    Jumping from there to the first posture in one move makes the feet slip,
    and slip differently the second time; so the leaf first walks the
    postures backwards without measuring, one small step at a time
    (``lead_in``), and then forwards measuring.  Both phases take the same
    path from the same place, which is what makes the replay meet the
    reference's loads.  (Extra unmeasured round trips before measuring were
    tried on the simulated rig: they let the feet ratchet a few millimetres
    per trip and did not make the per-cell loads more repeatable.)
    """

    def __init__(
        self,
        name: str,
        *,
        readings: int,
        out_dir: Path | None = None,
        max_speed_rad_s: float = DEFAULT_MAX_SPEED_RAD_S,
        timeout_s: float = DEFAULT_SETTLE_TIMEOUT_S,
        max_tilt_rad: float = FALL_TILT_RAD,
        lead_in: bool = True,
    ):
        super().__init__(name=name)
        if int(readings) != readings or readings < 1:
            raise ValueError(f"readings must be an integer >= 1, got {readings!r}")
        self.readings = int(readings)
        self.out_dir = None if out_dir is None else Path(out_dir)
        self.max_speed_rad_s, self.timeout_s = max_speed_rad_s, timeout_s
        self.max_tilt_rad = max_tilt_rad
        self.lead_in = lead_in
        self.blackboard = attach_client(self, write=(KEY_CALIBRATION, KEY_COMMANDED, KEY_ABORT))
        self.driver: Driver | None = None
        self.sensor: Sensor | None = None
        self.store: TrajectoryStore | None = None
        self.rig: RigLayout | None = None
        #: (source, index, posture, measure?) in walking order (lead-in first)
        self._plan: list[tuple[str, int, dict[str, float], bool]] = []
        self._next = 0
        self._to_measure = 0
        self._command: PostureCommand | None = None
        self._error: CalibrationStepError | None = None
        self.samples: list[PostureSample] = []

    # --- for subclasses --------------------------------------------------
    def postures(self) -> list[tuple[str, int, dict[str, float]]]:
        """``(source, index, posture)`` to walk; raise CalibrationStepError to fail."""
        raise NotImplementedError

    def take(self, sample: PostureSample) -> None:
        """Check and keep one sample; raise CalibrationStepError to fail."""
        self.samples.append(sample)

    def finish(self) -> None:
        """After the last sample; raise CalibrationStepError to fail."""

    # --- lifecycle -------------------------------------------------------
    def setup(self, **kwargs: Any) -> None:
        self.driver = require(kwargs, "driver", self.name)
        self.sensor = require(kwargs, "sensor", self.name)
        self.store = kwargs.get("store")
        rig = getattr(self.sensor, "rig", None)
        self.rig = rig if isinstance(rig, RigLayout) else self.driver.rig()

    def initialise(self) -> None:
        self._command, self._error, self._next = None, None, 0
        self.samples = []
        try:
            raw = self.postures()
            if not raw:
                raise CalibrationStepError("missing_posture", f"{self.name}: no posture to walk")
            limits = self._driver().joint_limits()
            walk = [(src, k, _clamp(q, limits)[0]) for src, k, q in raw]
            lead = list(reversed(walk[:-1])) if self.lead_in else []
            self._plan = [(*w, False) for w in lead] + [(*w, True) for w in walk]
            self._to_measure = len(walk)
        except CalibrationStepError as exc:
            self._error = exc
            return
        except UnknownJointError as exc:
            self._error = CalibrationStepError("unknown_joint", str(exc.args[0]))
            return
        self._start_next()

    def update(self) -> Status:
        if self._error is not None:
            return self._fail(self._error)
        assert self._command is not None
        try:
            report = self._command.poll()
        except MoveWatchdogError as exc:
            return self._fail(CalibrationStepError("watchdog", str(exc)))
        src, k, q, measure = self._plan[self._next - 1]
        if report is None:
            what = "posture" if measure else "lead-in posture"
            self.feedback_message = (
                f"moving to {what} {src}[{k}] ({len(self.samples)}/{self._to_measure} measured)"
            )
            return Status.RUNNING
        if report.reason == FALLEN_REASON:
            return self._fail(CalibrationStepError("fallen", f"robot fell while moving: {report}"))
        try:
            if measure:
                assert self.sensor is not None and self.rig is not None
                sample = measure_posture(
                    self.sensor,
                    self._driver(),
                    self.rig,
                    posture=q,
                    source=src,
                    index=k,
                    readings=self.readings,
                    settled=report.settled,
                    max_tilt_rad=self.max_tilt_rad,
                )
                self.take(sample)
            if self._next < len(self._plan):
                self._start_next()
                if self._error is not None:
                    return self._fail(self._error)
                return Status.RUNNING
            self.finish()
        except CalibrationStepError as exc:
            return self._fail(exc)
        unsettled = sum(not s.settled for s in self.samples)
        self.feedback_message = f"{len(self.samples)} postures measured" + (
            f" ({unsettled} did not settle in time)" if unsettled else ""
        )
        return Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        if self._command is not None and new_status == Status.INVALID:
            self._command.cancel()
        self._command = None

    # --- helpers ---------------------------------------------------------
    def _driver(self) -> Driver:
        if self.driver is None:
            raise RuntimeError(f"{self.name}: setup(driver=...) was not called")
        return self.driver

    def _start_next(self) -> None:
        targets = self._plan[self._next][2]
        self._next += 1
        try:
            self._command = start_posture_command(
                self.blackboard,
                self._driver(),
                targets,
                max_speed_rad_s=self.max_speed_rad_s,
                timeout_s=self.timeout_s,
            )
        except JointLimitError as exc:
            self._error = CalibrationStepError("joint_limit", str(exc))
            return

    def _record(self) -> CalibrationRecord | None:
        return read_optional(self.blackboard, KEY_CALIBRATION, None)

    def _publish(self, record: CalibrationRecord) -> None:
        self.blackboard.set(KEY_CALIBRATION, record, overwrite=True)
        _save_data(self.out_dir, record)

    def _fail(self, exc: CalibrationStepError) -> Status:
        write_abort(
            self.blackboard,
            kind=exc.kind,
            reason=exc.reason,
            leaf=self.name,
            t=self.driver.now() if self.driver is not None else None,
        )
        self.feedback_message = f"{exc.kind}: {exc.reason}"
        return Status.FAILURE


def _save_data(out_dir: Path | None, record: CalibrationRecord) -> None:
    if out_dir is None:
        return
    try:
        write_json_atomic(out_dir / DATA_FILE, record.to_dict())
    except OSError as exc:
        raise CalibrationStepError(
            "store", f"cannot write {out_dir / DATA_FILE}: {exc.strerror or exc}"
        ) from exc


class RecordReference(_PostureWalk):
    """MFSC phase 1: walk the solved postures and record the reference.

    Lifecycle:

    - ``setup(driver=..., sensor=..., store=...)``: keeps the collaborators
      (the sensor with the calibration in use: the shoes must be accurate).
    - ``initialise()``: collects the base points of the transitions named by
      ``sources`` (all stored ones when empty) from the store, clips them to
      the joint limits and starts the first move.  A name not in the store,
      or an empty store, fails with abort kind "missing_posture".
    - ``update()``: RUNNING while moving; once a posture settled, measures it
      (GRF, CoP, per-cell forces, raw voltages, cell positions) and starts the
      next; SUCCESS after the last, with the reference written to
      ``/proprio/calibration`` (and ``DIR/calibration_data.json``).  FAILURE
      with ``/proprio/abort`` on a fall ("fallen"), a refused target
      ("joint_limit"), a stuck move ("watchdog"), a lost tag ("sensing"), or
      a posture where the shoes carry less than MIN_REFERENCE_GRF_N
      ("cop_undefined": no reference CoP).
    - ``terminate(INVALID)``: cancels a move in progress.
    """

    def __init__(self, sources: Sequence[str] = (), *, name: str | None = None, **kwargs: Any):
        self.sources = tuple(sources)
        label = ", ".join(self.sources) if self.sources else "all stored transitions"
        super().__init__(name or f"RecordReference ({label})", **kwargs)
        self._walked: tuple[str, ...] = ()

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self.store = require(kwargs, "store", self.name)

    def postures(self) -> list[tuple[str, int, dict[str, float]]]:
        assert self.store is not None, "setup(store=...) was not called"
        names = self.sources or self.store.names()
        if not names:
            raise CalibrationStepError(
                "missing_posture",
                "no transition has been solved yet: the reference walks the postures of solved "
                "transitions, so put transitions before the record_reference step",
            )
        out: list[tuple[str, int, dict[str, float]]] = []
        for name in names:
            try:
                sol = self.store.get(name)
            except StoredSolutionMissingError:
                close = difflib.get_close_matches(name, self.store.names(), n=3)
                hint = f"; did you mean {', '.join(close)}?" if close else ""
                raise CalibrationStepError(
                    "missing_posture",
                    f"record_reference source {name!r} is not a solved transition{hint} "
                    f"(solved: {', '.join(self.store.names()) or 'none'})",
                ) from None
            points = list(sol.trajectory) or [dict(sol.final)]
            # the coupled followers move with their leaders, as in the search:
            # left at their end angles they strain the chain (the shoes slid
            # 105-119 mm apart along the simulated lateral arm, and the robot
            # crept 52 mm over the bench through the two walks)
            points = follower_path(points, sol.coupled, sol.posture)
            out += [(name, k, {**sol.posture, **p}) for k, p in enumerate(points)]
        self._walked = tuple(names)
        return out

    def take(self, sample: PostureSample) -> None:
        if sample.cop_m is None:
            raise CalibrationStepError(
                "cop_undefined",
                f"posture {sample.source}[{sample.index}]: the shoes carry {sample.grf_n:.2f} N "
                f"(< {MIN_REFERENCE_GRF_N} N), so there is no reference CoP; the reference "
                "needs the robot standing on its shoes",
            )
        super().take(sample)

    def finish(self) -> None:
        self._publish(CalibrationRecord(sources=self._walked, reference=list(self.samples)))


class Replay(_PostureWalk):
    """MFSC phase 2: after the hardware change, walk the reference postures again.

    Lifecycle:

    - ``setup(driver=..., sensor=...)``: keeps the collaborators.
    - ``initialise()``: takes the postures of the reference on
      ``/proprio/calibration`` (FAILURE, abort kind "missing_reference", when
      none was recorded) and starts the first move.
    - ``update()``: RUNNING while moving; at each settled posture records the
      raw voltages and the cell positions; SUCCESS after the last, with the
      replay added to ``/proprio/calibration`` (and the data file).  FAILURE
      with ``/proprio/abort`` on a fall, a refused target, a stuck move or a
      lost tag, as :class:`RecordReference`.
    - ``terminate(INVALID)``: cancels a move in progress.
    """

    def __init__(self, *, name: str | None = None, **kwargs: Any):
        super().__init__(name or "Replay reference postures", **kwargs)

    def postures(self) -> list[tuple[str, int, dict[str, float]]]:
        record = self._record()
        if record is None or not record.reference:
            raise CalibrationStepError(
                "missing_reference",
                "no reference was recorded in this run: a replay step needs a record_reference "
                "step before it",
            )
        return [(s.source, s.index, dict(s.posture)) for s in record.reference]

    def finish(self) -> None:
        record = self._record()
        assert record is not None
        record.replay = list(self.samples)
        record.report, record.split = None, None
        self._publish(record)


def write_report_file(
    path: str | Path, report: CalibrationReport, *, meta: Mapping[str, Any] | None = None
) -> Path:
    """``commit_calibration`` then the report at the top level of the same file.

    The first write is :func:`proprio.sensing.calibration.commit_calibration` (the
    gate: a failed or worse-than-initial fit raises CalibrationRejectedError
    and nothing is written; atomic replace otherwise), which nests the report
    under ``meta``.  The second atomic replace lifts it to the top level
    (``train``, ``test``, ``n_train``, ``n_test``, ...), the layout of
    ``calibration.json``; a crash between the two leaves a valid calibration
    file.  :func:`proprio.sensing.calibration.load_calibration` reads either.
    """
    path = Path(path)
    commit_calibration(path, report, meta=meta)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        doc["meta"].pop("report", None)
        full = {**report.to_dict(), **doc}  # format, params, meta from the committed file
        text = json.dumps(full, indent=2, allow_nan=False) + "\n"
        mode = path.stat().st_mode & 0o777
        fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        tmp = Path(tmp_name)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(tmp, mode)
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CalibrationFileError(f"{path}: cannot add the report ({exc})") from exc
    return path


class Fit(py_trees.behaviour.Behaviour):
    """MFSC fit: Eq. 12 on reference + replay, the calibration file, the new calibration.

    Lifecycle:

    - ``setup(sensor=..., driver=None)``: keeps the sensor (whose
      calibration is replaced on success).
    - ``initialise()``: nothing.
    - ``update()``: one tick.  Builds the
      :class:`~proprio.sensing.calibration.CalibrationDataset` from
      ``/proprio/calibration`` (phase-2 raw voltages and cell positions,
      phase-1 GRF, CoP and cell forces), leaves out the replayed postures
      whose shoes stood elsewhere (:data:`MAX_REPLAY_SHIFT_M`, listed under
      ``meta.excluded``), holds out ``test_fraction`` of the rest as one
      block, fits (:func:`proprio.sensing.calibration.calibrate`),
      writes ``DIR/calibration.json`` (:func:`write_report_file`) and sets
      the sensor's calibration to the result: SUCCESS.  FAILURE with
      ``/proprio/abort``, leaving any existing calibration.json and the
      sensor's calibration untouched: "calibration_data" (no reference or
      replay, too few samples, degenerate data: all the load on one foot, no
      CoP variation, a stuck cell; the message names the problem),
      "calibration_rejected" (the fit failed or is worse than the initial
      guess on the test samples; the report goes to calibration_rejected.json)
      and "store" (a file cannot be written).
    - ``terminate()``: nothing.
    """

    def __init__(
        self,
        out_dir: Path | str,
        *,
        test_fraction: float = 0.3,
        weights: Sequence[float] = (1.0, 1.0, 1.0),
        name: str = "Fit shoe calibration",
    ):
        super().__init__(name=name)
        self.out_dir = Path(out_dir)
        self.test_fraction = float(test_fraction)
        self.weights = tuple(float(w) for w in weights)
        self.blackboard = attach_client(self, write=(KEY_CALIBRATION, KEY_ABORT))
        self.sensor: Any = None
        self.driver: Driver | None = None
        self.report: CalibrationReport | None = None

    @property
    def path(self) -> Path:
        return self.out_dir / CALIBRATION_FILE

    def setup(self, **kwargs: Any) -> None:
        self.sensor = require(kwargs, "sensor", self.name)
        self.driver = kwargs.get("driver")

    def update(self) -> Status:
        record: CalibrationRecord | None = read_optional(self.blackboard, KEY_CALIBRATION, None)
        try:
            if record is None:
                raise CalibrationDataError(
                    "no reference was recorded: a fit needs record_reference and replay steps "
                    "before it"
                )
            dataset_from_record(record, check_fittable=False)  # the phases pair up
            kept, excluded = usable_samples(record)
            dataset = dataset_from_record(record, samples=kept)
            n = dataset.n_samples
            train, test = split_indices(n, self.test_fraction, SPLIT_SEED, SPLIT_MODE)
            # indices into the recorded samples (the plots draw them all)
            record.split = {
                "train": kept[train].tolist(),
                "test": kept[test].tolist(),
                "excluded": excluded.tolist(),
            }
            _save_data(self.out_dir, record)
            report = calibrate(
                dataset, self.weights, self.test_fraction, SPLIT_SEED, mode=SPLIT_MODE
            )
        except CalibrationStepError as exc:
            return self._fail(exc.kind, exc.reason)
        except (CalibrationDataError, ValueError) as exc:
            return self._fail("calibration_data", str(exc))
        except CalibrationError as exc:
            return self._fail("calibration_rejected", f"the fit failed: {exc}")
        self.report = report
        record.report = report.to_dict()
        self.blackboard.set(KEY_CALIBRATION, record, overwrite=True)
        meta = {
            "data_file": DATA_FILE,
            "sources": list(record.sources),
            "readings_per_posture": record.reference[0].readings,
            "split": {"mode": SPLIT_MODE, "seed": SPLIT_SEED, "test_fraction": self.test_fraction},
            "excluded": {
                "max_replay_shift_mm": MAX_REPLAY_SHIFT_M * 1000.0,
                "samples": excluded.tolist(),
                "sources": [record.reference[int(k)].source for k in excluded],
            },
        }
        try:
            write_report_file(self.path, report, meta=meta)
        except CalibrationRejectedError as exc:
            with contextlib.suppress(OSError):
                write_json_atomic(self.out_dir / REJECTED_FILE, report.to_dict())
            return self._fail("calibration_rejected", str(exc))
        except CalibrationFileError as exc:
            return self._fail("store", str(exc))
        with contextlib.suppress(CalibrationStepError):
            _save_data(self.out_dir, record)
        if hasattr(self.sensor, "set_calibration"):
            self.sensor.set_calibration(np.asarray(report.params))
        t_ini, t_cal = report.test["initial"], report.test["calibrated"]
        self.feedback_message = (
            f"test GRF MAE {t_ini['grf_mae_n']:.3g} -> {t_cal['grf_mae_n']:.3g} N, "
            f"CoP MAE {t_ini['cop_mae_mm']:.3g} -> {t_cal['cop_mae_mm']:.3g} mm "
            f"({report.n_train} train / {report.n_test} test samples"
            + (f", {excluded.size} left out: a shoe moved" if excluded.size else "")
            + f") -> {self.path}"
        )
        return Status.SUCCESS

    def _fail(self, kind: str, reason: str) -> Status:
        write_abort(
            self.blackboard,
            kind=kind,
            reason=reason,
            leaf=self.name,
            t=self.driver.now() if self.driver is not None else None,
        )
        self.feedback_message = f"{kind}: {reason}"
        return Status.FAILURE


# --------------------------------------------------------------------------- factory


def check_calibration_steps(plan: Plan) -> None:
    """Raise PlanBuildError unless the plan's calibration steps can work.

    Checked before anything moves: every ``record_reference`` source names a
    transition that comes earlier in the plan, and there is at least one
    transition before it; a ``replay`` has a ``record_reference`` before it;
    a ``fit`` has a ``replay`` after the last ``record_reference`` before it.
    """
    seen: list[str] = []
    recorded = replayed = False
    for i, step in enumerate(plan.steps):
        if step.transition is not None:
            seen.append(step.transition.name)
            continue
        spec = step.calibration
        if spec is None:
            continue
        where = f"plan {plan.name!r}, step {i + 1} ({spec.kind})"
        if spec.kind == "record_reference":
            names = parse_source(spec.source)
            for name in names:
                if name not in seen:
                    close = difflib.get_close_matches(name, seen, n=3)
                    hint = f"; did you mean {', '.join(close)}?" if close else ""
                    raise PlanBuildError(
                        f"{where}: source {name!r} is not a transition before this step{hint} "
                        f"(earlier transitions: {', '.join(seen) or 'none'})"
                    )
            if not seen:
                raise PlanBuildError(
                    f"{where}: no transition comes before it, so there are no postures to record"
                )
            recorded, replayed = True, False
        elif spec.kind == "replay":
            if not recorded:
                raise PlanBuildError(f"{where}: needs a record_reference step before it")
            replayed = True
        elif spec.kind == "fit" and not replayed:
            raise PlanBuildError(
                f"{where}: needs a replay step (after a record_reference) before it"
            )


def calibration_factory(
    spec: CalibrationSpec,
    out_dir: Path | str | None,
    *,
    plan: Plan | None = None,
    max_speed_rad_s: float = DEFAULT_MAX_SPEED_RAD_S,
    timeout_s: float = DEFAULT_SETTLE_TIMEOUT_S,
) -> py_trees.behaviour.Behaviour:
    """The leaf of one calibration step (``build_tree(calibration_factory=...)``).

    - ``record_reference``: :class:`RecordReference` over the transitions in
      ``source`` (all solved so far when empty), ``samples_per_posture``
      readings averaged per posture, after an unmeasured lead-in back to the
      first posture (see the posture walk);
    - ``replay``: :class:`Replay` (``source`` must be empty: it replays the
      reference recorded before it);
    - ``fit``: :class:`Fit` with ``test_fraction`` and ``weights`` (``source``
      must be empty), writing into ``out_dir`` (required).

    Raises PlanBuildError for a step that cannot work, before anything moves;
    with ``plan`` the step order and source names are checked too
    (:func:`check_calibration_steps`).  Use it as
    ``calibration_factory=lambda spec: calibration_factory(spec, out_dir, plan=plan)``.
    """
    where = f"calibration step {spec.kind!r}"
    if plan is not None:
        check_calibration_steps(plan)
    moves = {
        "max_speed_rad_s": max_speed_rad_s,
        "timeout_s": timeout_s,
    }
    out = None if out_dir is None else Path(out_dir)
    if spec.kind in ("replay", "fit") and spec.source.strip():
        raise PlanBuildError(
            f"{where}: source must be empty ({spec.source!r} given): it works on the reference "
            "recorded by the record_reference step before it"
        )
    if spec.kind == "record_reference":
        return RecordReference(
            parse_source(spec.source), readings=spec.samples_per_posture, out_dir=out, **moves
        )
    if spec.kind == "replay":
        return Replay(readings=spec.samples_per_posture, out_dir=out, **moves)
    if spec.kind == "fit":
        if out is None:
            raise PlanBuildError(f"{where}: needs a run directory to write {CALIBRATION_FILE}")
        if not 0.0 < spec.test_fraction < 1.0:
            raise PlanBuildError(
                f"{where}: test_fraction must be in (0, 1), got {spec.test_fraction}: the fit "
                "is judged (and committed) on held-out samples"
            )
        try:
            fit_weights = tuple(float(w) for w in spec.weights)
            if len(fit_weights) != 3 or not all(math.isfinite(w) for w in fit_weights):
                raise ValueError(f"weights must be three numbers, got {spec.weights!r}")
            _check_fit_weights(fit_weights)
        except ValueError as exc:
            raise PlanBuildError(f"{where}: {exc}") from exc
        return Fit(out, test_fraction=spec.test_fraction, weights=fit_weights)
    raise PlanBuildError(f"unknown calibration step kind {spec.kind!r}")


def _check_fit_weights(weights: tuple[float, ...]) -> None:
    """The weight checks of :func:`proprio.sensing.calibration.fit`, before anything moves."""
    if any(w < 0.0 for w in weights):
        raise ValueError(f"weights must be >= 0, got {list(weights)}")
    if weights[0] == 0.0 and weights[2] == 0.0:
        # Same rule as sensing.calibration.fit: a CoP-only fit has no scale.
        raise ValueError(
            "w_n and w_f are both zero: the CoP alone does not change when every (a, b) is "
            "scaled together, so the fit would have no scale"
        )
