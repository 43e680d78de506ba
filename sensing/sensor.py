"""The sensor the behaviours call: read a driver, return a :class:`Measurement`.

:class:`RigSensor` owns the current load-cell calibration (nominal from the
rig until self-calibration replaces it) and the noise filter: it averages a
few load-cell readings of the settled robot, spaced in driver time, then
takes one camera frame: only its regions around the tags where the driver
can read those out (a camera's ROI readout), else the full image.  With a
:class:`~proprio.sensing.noise.LoadCellAveraging` it reads more samples while
the cells read noisier than the task was tuned at (:mod:`proprio.sensing.noise`).
It talks to the robot only through the :class:`proprio.contracts.Driver`
protocol, so the simulator, a real NAO and a test fake are interchangeable.
"""

from __future__ import annotations

import numpy as np

from proprio.contracts import N_CELLS, Driver, RigLayout, Side
from proprio.sensing.loadcells import validate_calibration
from proprio.sensing.measurement import Measurement
from proprio.sensing.noise import LoadCellAveraging, NoiseTracker, cell_noise_n, readings_for
from proprio.sensing.pipeline import measure
from proprio.sensing.vision import CameraImage

__all__ = ["DEFAULT_SAMPLE_GAP_S", "DEFAULT_SAMPLES", "RigSensor"]

#: Load-cell readings averaged per measurement.
DEFAULT_SAMPLES = 10
#: Driver time between two load-cell readings (s); spacing them decorrelates
#: the noise a little and lets the last transients of a settle die out.
DEFAULT_SAMPLE_GAP_S = 0.01


class RigSensor:
    """Measures the robot on its rig through any :class:`~proprio.contracts.Driver`."""

    def __init__(
        self,
        driver: Driver,
        rig: RigLayout | None = None,
        calibration: np.ndarray | None = None,
        samples: int = DEFAULT_SAMPLES,
        sample_gap_s: float = DEFAULT_SAMPLE_GAP_S,
        averaging: LoadCellAveraging | None = None,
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
        self._averaging = averaging
        self._noise = NoiseTracker()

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

    @property
    def averaging(self) -> LoadCellAveraging | None:
        """The rule for reading more where the cells are noisy; None: always ``samples``."""
        return self._averaging

    @property
    def noise_n(self) -> float:
        """The running median of the cells' per-reading noise (N); NaN before a measurement."""
        return self._noise.level_n

    def read_raw(self, count: int | None = None) -> np.ndarray:
        """``(count, 8)`` raw load-cell voltages (default ``samples``), ``sample_gap_s`` apart."""
        n = self._samples if count is None else int(count)
        rows = []
        for i in range(n):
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

    def _frame(self) -> tuple[float, CameraImage]:
        """One camera frame: its regions of interest where the driver reads them out
        (:class:`~proprio.contracts.RegionCamera`), else the full image."""
        capture_regions = getattr(self._driver, "capture_regions", None)
        if capture_regions is not None:
            frame = capture_regions()
            return frame.t, frame.regions
        full = self._driver.capture()
        return full.t, full.image

    def measure(self, base_side: Side) -> Measurement:
        """Average the load cells, take one frame, and build the measurement.

        The measurement is stamped with the camera frame's driver time.  With
        ``averaging``, the spread of the ``samples`` readings updates the noise
        estimate; while that is above ``max_noise_n``, more readings follow
        (:func:`~proprio.sensing.noise.readings_for`), and ``extra`` records this
        measurement's spread as ``loadcell_noise_n``.
        Raises TagNotSeenError when a tag is out of view.
        """
        raw = self.read_raw()
        spread: float | None = None
        if self._averaging is not None and raw.shape[0] > 1:
            spread = cell_noise_n(raw, self._calibration)
            need = readings_for(
                self._noise.add(spread),
                max_noise_n=self._averaging.max_noise_n,
                readings=self._samples,
                max_readings=self._averaging.max_readings,
            )
            if need > raw.shape[0]:
                if self._gap_s > 0.0:
                    self._driver.wait(self._gap_s)
                raw = np.vstack([raw, self.read_raw(need - raw.shape[0])])
        t, image = self._frame()
        m = measure(raw, image, self._rig, self._calibration, base_side, t=t)
        if spread is not None:
            m.extra["loadcell_noise_n"] = spread
        return m
