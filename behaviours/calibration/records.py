"""MFSC records: the samples of the reference and the replay, and their files."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from proprio.behaviours.store import to_jsonable, write_json_atomic
from proprio.contracts import Side
from proprio.errors import ProprioError
from proprio.sensing.calibration import (
    CalibrationDataError,
    CalibrationDataset,
    CalibrationFileError,
    CalibrationReport,
    commit_calibration,
)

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


def _save_data(out_dir: Path | None, record: CalibrationRecord) -> None:
    if out_dir is None:
        return
    try:
        write_json_atomic(out_dir / DATA_FILE, record.to_dict())
    except OSError as exc:
        raise CalibrationStepError(
            "store", f"cannot write {out_dir / DATA_FILE}: {exc.strerror or exc}"
        ) from exc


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
