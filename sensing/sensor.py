"""The sensor the behaviours call: read a driver, return a :class:`Measurement`.

:class:`RigSensor` owns the current load-cell calibration (nominal from the
rig until self-calibration replaces it) and the noise filter: it averages a
few load-cell readings of the settled robot, spaced in driver time, then
takes one camera frame.  It talks to the robot only through the
:class:`drivers.base.Driver` protocol, so the simulator, a real NAO and a test
fake are interchangeable.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from sensing.loadcells import validate_calibration
from sensing.measurement import Measurement
from sensing.pipeline import measure
from sensing.rig import N_CELLS, RigLayout, Side

if TYPE_CHECKING:  # drivers.base imports sensing.rig; only the types are needed here
    from drivers.base import Driver

__all__ = ["DEFAULT_SAMPLE_GAP_S", "DEFAULT_SAMPLES", "RigSensor"]

#: Load-cell readings averaged per measurement.
DEFAULT_SAMPLES = 10
#: Driver time between two load-cell readings (s); spacing them decorrelates
#: the noise a little and lets the last transients of a settle die out.
DEFAULT_SAMPLE_GAP_S = 0.01


class RigSensor:
    """Measures the robot on its rig through any :class:`~drivers.base.Driver`."""

    def __init__(
        self,
        driver: Driver,
        rig: RigLayout | None = None,
        calibration: np.ndarray | None = None,
        samples: int = DEFAULT_SAMPLES,
        sample_gap_s: float = DEFAULT_SAMPLE_GAP_S,
    ) -> None:
        if int(samples) != samples or samples < 1:
            raise ValueError(f"samples must be an integer >= 1, got {samples!r}")
        if not np.isfinite(sample_gap_s) or sample_gap_s < 0.0:
            raise ValueError(f"sample_gap_s must be >= 0 seconds, got {sample_gap_s!r}")
        self._driver = driver
        self._rig = driver.rig() if rig is None else rig
        self._samples = int(samples)
        self._gap_s = float(sample_gap_s)
        self._calibration = validate_calibration(
            self._rig.nominal_calibration() if calibration is None else calibration
        )

    @property
    def rig(self) -> RigLayout:
        return self._rig

    @property
    def samples(self) -> int:
        return self._samples

    @property
    def calibration(self) -> np.ndarray:
        """The (8, 2) ``[a, b]`` calibration in use (a copy)."""
        return self._calibration.copy()

    def set_calibration(self, params: np.ndarray) -> None:
        """Use a new calibration: ``(8, 2)`` rows ``[a, b]`` or the flat MFSC vector ``(16,)``."""
        self._calibration = validate_calibration(params)

    def read_raw(self) -> np.ndarray:
        """``(samples, 8)`` raw load-cell voltages, ``sample_gap_s`` of driver time apart."""
        rows = []
        for i in range(self._samples):
            if i > 0 and self._gap_s > 0.0:
                self._driver.wait(self._gap_s)
            raw = np.asarray(self._driver.read_load_cells().raw_v, dtype=float)
            if raw.shape != (N_CELLS,):
                raise ValueError(
                    f"driver returned load-cell readings of shape {raw.shape}, "
                    f"expected ({N_CELLS},)"
                )
            rows.append(raw)
        return np.vstack(rows)

    def measure(self, base_side: Side) -> Measurement:
        """Average the load cells, take one frame, and build the measurement.

        The measurement is stamped with the camera frame's driver time.
        Raises TagNotSeenError when a tag is out of view.
        """
        raw = self.read_raw()
        frame = self._driver.capture()
        return measure(raw, frame.image, self._rig, self._calibration, base_side, t=frame.t)
