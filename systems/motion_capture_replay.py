"""``MotionCaptureReplay``: an external end-position measurement (the paper's NOKOV
motion-capture system) replayed from a time-stamped CSV into the station's estimates.

The CSV is what ``systems.digital_twin.MotionCapture`` writes and what a motion-capture
export gives after renaming its columns: a header with ``time_s`` and ``end_x_m``,
``end_y_m``, ``end_z_m`` (the end point in the arm frame [m]; any other column, such as
``run_id``, is ignored), one row per sample, times increasing, counted from the start of
the run [s]. ``read_motion_capture`` checks it before any work starts.

Output ``end_position_measured`` (4): [x, y, z, 1] of the latest sample at or before the
context's time while it is at most ``max_age_s`` old, else [0, 0, 0, 0] (no fresh
sample: the estimates fall back on the model).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from vdscsm_drake.errors import InputError

_COLUMNS = ("time_s", "end_x_m", "end_y_m", "end_z_m")


@dataclass(frozen=True)
class MotionCaptureSamples:
    """Samples of the end point: times (K,) [s] and positions (K, 3) [m]."""

    time_s: np.ndarray
    p_AE_m: np.ndarray


def read_motion_capture(*, path: Path, name: str = "motion capture") -> MotionCaptureSamples:
    """The samples of a motion-capture CSV (module docstring); InputError naming ``name``,
    the file and the line for a file that is missing, empty or malformed."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{name} = {str(path)!r}: cannot read it ({error})") from None
    rows = list(csv.reader(text.splitlines()))
    if not rows or any(column not in rows[0] for column in _COLUMNS):
        raise InputError(
            f"{name} = {str(path)!r}: the header must name the columns {', '.join(_COLUMNS)}"
        )
    index = [rows[0].index(column) for column in _COLUMNS]
    values = []
    for line, row in enumerate(rows[1:], start=2):
        try:
            values.append([float(row[i]) for i in index])
        except (IndexError, ValueError):
            raise InputError(
                f"{name} = {str(path)!r}: line {line} is not a row of numbers for"
                f" {', '.join(_COLUMNS)}"
            ) from None
    data = np.array(values, dtype=float).reshape(-1, 4)
    if not len(data):
        raise InputError(f"{name} = {str(path)!r}: no samples")
    if not np.all(np.isfinite(data)):
        raise InputError(f"{name} = {str(path)!r}: a value is not finite")
    if np.any(np.diff(data[:, 0]) <= 0.0):
        line = int(np.flatnonzero(np.diff(data[:, 0]) <= 0.0)[0]) + 3
        raise InputError(f"{name} = {str(path)!r}: line {line}: the times must increase")
    return MotionCaptureSamples(time_s=data[:, 0], p_AE_m=data[:, 1:])


class MotionCaptureReplay(LeafSystem):
    """The latest motion-capture sample at the context's time (module docstring)."""

    def __init__(self, *, samples: MotionCaptureSamples, max_age_s: float) -> None:
        super().__init__()
        self._samples = samples
        self._max_age_s = float(max_age_s)
        self.end_position_measured = self.DeclareVectorOutputPort(
            "end_position_measured", 4, self._Calc, prerequisites_of_calc={self.time_ticket()}
        )

    def _Calc(self, context: Context, output: BasicVector) -> None:
        time_s = context.get_time()
        latest = int(np.searchsorted(self._samples.time_s, time_s + 1e-12, side="right")) - 1
        if latest < 0 or time_s - self._samples.time_s[latest] > self._max_age_s:
            output.SetFromVector(np.zeros(4))
            return
        output.SetFromVector(np.concatenate([self._samples.p_AE_m[latest], [1.0]]))
