"""MFSC as behaviour-tree leaves: record a reference, replay it, fit the shoes.

Three modules: :mod:`~proprio.behaviours.calibration.records` (the samples,
the record on the blackboard and its files), :mod:`~proprio.behaviours.calibration.leaves`
(the leaves that walk the postures and fit) and
:mod:`~proprio.behaviours.calibration.factory` (a plan's calibration steps as
subtrees, checked before anything moves).

Model-free self-calibration (the seed paper, Sec. IV) in the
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

from proprio.behaviours.calibration.factory import calibration_factory, check_calibration_steps
from proprio.behaviours.calibration.leaves import (
    Fit,
    RecordReference,
    Replay,
    measure_posture,
    parse_source,
)
from proprio.behaviours.calibration.records import (
    CALIBRATION_FILE,
    DATA_FILE,
    DATA_FORMAT,
    FIT_FRAME_SIDE,
    KEY_CALIBRATION,
    MAX_REPLAY_SHIFT_M,
    REJECTED_FILE,
    SPLIT_MODE,
    SPLIT_SEED,
    CalibrationRecord,
    CalibrationStepError,
    PostureSample,
    dataset_from_record,
    load_data_file,
    replay_shifts_m,
    usable_samples,
    write_report_file,
)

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
