"""The one exception type for bad input, and the range check that raises it.

Every message names the parameter, the value and the valid range, so that the CLI can print
it as one line and exit 2.
"""

from __future__ import annotations

import math

import numpy as np


class InputError(ValueError):
    """A parameter, argument or file that is outside what the model accepts."""


def _format_interval(low: float, high: float, low_open: bool, high_open: bool, unit: str) -> str:
    left = "(" if low_open or math.isinf(low) else "["
    right = ")" if high_open or math.isinf(high) else "]"
    unit_text = f" {unit}" if unit else ""
    return f"{left}{low:.6g}, {high:.6g}{right}{unit_text}"


def check_in_range(
    name: str,
    value: float | np.ndarray,
    *,
    low: float = -math.inf,
    high: float = math.inf,
    unit: str = "",
    low_open: bool = False,
    high_open: bool = False,
    hint: str = "",
    tolerance: float = 0.0,
) -> None:
    """Raises InputError unless every element of `value` lies in the interval.

    Args:
        name: the parameter's name as the user wrote it (e.g. ``unit.rod_length_m``).
        value: a scalar or array; NaN is always out of range.
        low, high: the interval's ends; ``low_open``/``high_open`` exclude them.
        unit: the unit printed after the interval (e.g. ``m``).
        hint: an optional reason appended to the message (e.g. ``b + l at h = 0``).
        tolerance: round-off accepted beyond either end; the message shows the nominal
            interval.
    """
    lo, hi = low - tolerance, high + tolerance
    # The common scalar case, without numpy overhead.
    if (
        isinstance(value, int | float)
        and (lo < value if low_open else lo <= value)
        and (value < hi if high_open else value <= hi)
    ):
        return
    values = np.asarray(value, dtype=float)
    if values.size == 0:
        return
    smallest, largest = values.min(), values.max()  # NaN propagates and fails both tests
    if (lo < smallest if low_open else lo <= smallest) and (
        largest < hi if high_open else largest <= hi
    ):
        return
    above = values >= hi if high_open else values > hi
    below = values <= lo if low_open else values < lo
    bad = above | below | np.isnan(values)
    first = float(values[bad].flat[0])
    shown = f"{first:.6g}{' ' + unit if unit else ''}"
    interval = _format_interval(low, high, low_open, high_open, unit)
    if values.ndim == 0:
        message = f"{name} = {shown} is out of range: must be in {interval}"
    else:
        count = int(np.count_nonzero(bad))
        message = (
            f"{name} has {count} of {values.size} values out of range (first: {shown}):"
            f" must be in {interval}"
        )
    if hint:
        message += f" ({hint})"
    raise InputError(message)


class HardwareError(RuntimeError):
    """The prototype (or its bus) cannot do what was asked: a driver offline, a bus that
    does not open, a fault latched during a run."""
