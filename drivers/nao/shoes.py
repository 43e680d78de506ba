"""The external shoe source: how NaoDriver reads the force-sensing shoes.

NAO's own FSRs are not the rig's load cells.  The seed's shoes are separate
plates with one load cell under each corner, read by an ADC that is not part of
NAOqi.  Rather than baking one ADC's protocol into the driver, the driver reads
the shoes from a *qi service* that a small bridge program registers on the
robot's session (or on any session the robot's ServiceDirectory knows).  Any
ADC, USB board or microcontroller then only needs a twenty-line bridge.

The interface (``loadcells=service:NAME``, default name ``ProprioShoes``)
--------------------------------------------------------------------------

``read() -> [volts, t_s]``
    ``volts``: 8 floats, the raw cell voltages (V) in the rig's fixed cell
    order: cells 0-3 the left shoe, 4-7 the right shoe, each shoe front-left,
    front-right, rear-left, rear-right (see :mod:`proprio.sensing.rig`).  Raw means
    *uncalibrated*: the controller fits ``f = a*S + b`` itself (MFSC), so the
    bridge must not apply its own calibration, tare or clipping.

    ``t_s``: when the bridge sampled those voltages, in seconds on the bridge's
    own clock (any epoch, but monotonic).  The driver timestamps samples with
    its own clock; it uses ``t_s`` only to notice a frozen source (the same
    ``t_s`` for longer than :data:`SHOE_STALE_S` raises :class:`ShoeSourceError`).

The bridge should average the ADC over a short window (a few ms) itself; the
driver calls ``read()`` once per sample, up to about 20 times per second while
a move settles (it waits until the cells are steady), so ``read()`` must answer
within a few milliseconds and never block on the ADC for long.

A bridge, in full::

    import qi, time
    from proprio.drivers.nao.shoes import ShoeService

    def sample():                      # your ADC here
        return adc.read_8_channels_volts()

    session = qi.Session()
    session.connect("tcp://nao.local:9559")
    session.registerService("ProprioShoes", ShoeService(sample))
    while True:
        time.sleep(1)

Only plain Python floats and lists cross libqi (numpy scalars do not), which
:class:`ShoeService` takes care of.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from proprio.contracts import N_CELLS, DriverError

__all__ = [
    "DEFAULT_SHOE_SERVICE",
    "SHOE_STALE_S",
    "ShoeService",
    "ShoeSource",
    "ShoeSourceError",
    "parse_shoe_reading",
]

#: Service name the driver looks for when ``loadcells`` is not given.
DEFAULT_SHOE_SERVICE = "ProprioShoes"

#: A source whose sample time has not advanced for this long (s, wall clock of
#: the driver) is considered frozen: its ADC or bridge has stopped.
SHOE_STALE_S = 2.0


class ShoeSourceError(DriverError):
    """The shoe source returned something that is not 8 finite voltages and a time."""


class ShoeSource(Protocol):
    """What a shoe service offers over libqi (see the module docstring)."""

    def read(self) -> list[Any]:
        """``[[v0, ..., v7], t_s]``: 8 raw cell voltages (V) and the sample time (s)."""
        ...


def parse_shoe_reading(reply: Any, source: str = DEFAULT_SHOE_SERVICE) -> tuple[np.ndarray, float]:
    """Validate one ``read()`` reply; return ``(volts (8,), t_s)``.

    Checked strictly because a wrong shape would silently put a cell's load on
    another cell's position, which corrupts every CoP the controller computes.
    """
    try:
        volts_raw, t_raw = reply
        volts = np.asarray(volts_raw, dtype=float).reshape(-1)
        t_s = float(t_raw)
    except (TypeError, ValueError) as exc:
        raise ShoeSourceError(
            f"shoe source {source!r}: read() must return [8 volts, timestamp], got {reply!r}"
        ) from exc
    if volts.shape != (N_CELLS,):
        raise ShoeSourceError(
            f"shoe source {source!r}: read() returned {volts.size} voltages, expected {N_CELLS}"
        )
    if not (np.all(np.isfinite(volts)) and math.isfinite(t_s)):
        raise ShoeSourceError(f"shoe source {source!r}: non-finite reading {volts.tolist()}, {t_s}")
    return volts, t_s


class ShoeService:
    """A qi service object serving ``read()`` from a Python callable.

    ``sample`` returns the 8 raw voltages; ``clock`` gives the sample time
    (default :func:`time.monotonic`).  Register it with
    ``session.registerService(DEFAULT_SHOE_SERVICE, ShoeService(sample))``.
    """

    def __init__(
        self,
        sample: Callable[[], Sequence[float] | np.ndarray],
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        # Kept in a tuple: libqi would try to expose callable attributes as methods.
        self._callables = (sample, clock)

    def read(self) -> list[Any]:
        sample, clock = self._callables
        volts = [float(v) for v in np.asarray(sample(), dtype=float).reshape(-1)]
        if len(volts) != N_CELLS:
            raise ShoeSourceError(
                f"shoe sampler returned {len(volts)} voltages, expected {N_CELLS}"
            )
        return [volts, float(clock())]
