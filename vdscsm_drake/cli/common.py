"""What every ``vdscsm`` command shares: the parser, input in user units, JSON output."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from vdscsm_drake.arm import Arm
from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.unit_conversions import M_TO_MM

# A value that is a number or a comma-separated list of numbers, possibly negative.
_NUMBER = r"(?:[0-9.]+(?:[eE][-+]?[0-9]+)?|inf|infinity|nan)"
_NUMBER_LIST = re.compile(rf"^-{_NUMBER}(?:,-?{_NUMBER})*$", re.IGNORECASE)


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors become one-line InputErrors (exit 2).

    ``add_arguments_later`` defers adding options until this parser parses, i.e. until its
    command is the one given: a command whose options need a heavy import (a default that
    lives in ``analysis``, the list of studies) then costs ``vdscsm --help`` and every
    other command nothing.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._later: list[Callable[[argparse.ArgumentParser], None]] = []

    def add_arguments_later(self, add: Callable[[argparse.ArgumentParser], None]) -> None:
        """Calls ``add(self)`` just before this parser first parses."""
        self._later.append(add)

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        while self._later:
            self._later.pop(0)(self)
        return super().parse_known_args(args, namespace)

    def error(self, message: str) -> None:  # type: ignore[override]
        raise InputError(f"{message} (see {self.prog} --help)")


def output_file(text: str) -> Path:
    """The argparse type of an option that names a file to write (--csv, --html).

    Checked when the command line is read, before any work: the path is not a folder, and
    the folder it goes in exists, or can be created, and can be written. A device or FIFO
    (``/dev/null``) is accepted: it is written in place.
    """
    path = Path(text)
    target = Path(os.path.realpath(path))
    if target.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: is a folder; give the name of a file")
    if target.exists() and not target.is_file():
        return path
    _check_writable_folder(text, target.parent)
    return path


def output_folder(text: str) -> Path:
    """The argparse type of an option that names a folder to write into (--out, --log):
    checked like ``output_file``, the folder created later if missing."""
    path = Path(text)
    target = Path(os.path.realpath(path))
    if target.exists() and not target.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: is a file; give a folder (made if missing)")
    _check_writable_folder(text, target)
    return path


def seed(text: str) -> int:
    """The argparse type of a random seed: a whole number in [0, 2^32 - 1]."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 2**32 - 1:
        raise argparse.ArgumentTypeError(f"{text!r}: a seed is a whole number in [0, 4294967295]")
    return value


def _check_writable_folder(text: str, folder: Path) -> None:
    """Raises ArgumentTypeError naming ``text`` (the path as typed) unless files can be
    created in ``folder``, or in the nearest folder above it that exists."""
    existing = folder
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: {existing} is not a folder")
    try:  # an unnamed file (O_TMPFILE) where the kernel allows it: nothing to clean up
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as error:
        raise argparse.ArgumentTypeError(
            f"{text}: cannot write in {existing} ({error.strerror or error})"
        ) from None


class ProgressLine:
    """The CLI's progress report on standard error, for any ``Progress`` callback
    (``progress(done, total)``): on a terminal one line redrawn in place, elsewhere (a
    log, a pipe) a line at every tenth of the way and one at the end.

    Use it as a context manager, so that a line left unfinished (the work stopped early,
    Ctrl-C) is ended before anything else is printed.
    """

    def __init__(self, label: str, *, unit: str = "", decimals: int = 0) -> None:
        self._label, self._unit, self._decimals = label, f" {unit}" if unit else "", decimals
        self._tenths = 0  # tenths of the way already reported (not on a terminal)
        self._open = False  # a terminal line is drawn and not yet ended

    def __call__(self, done: float, total: float) -> None:
        fraction = done / total if total > 0 else 1.0
        finished = fraction >= 1.0 - 1e-9
        d = self._decimals
        text = (
            f"{self._label}: {done:{4 + d}.{d}f} / {total:.{d}f}{self._unit}"
            f" ({100 * fraction:3.0f} %)"
        )
        # One write per line: a signal then cannot fall between a line and its end.
        if sys.stderr.isatty():
            self._open = not finished
            sys.stderr.write(f"\r{text}" + ("" if self._open else "\n"))
            sys.stderr.flush()
        elif (tenths := 10 if finished else math.floor(10 * fraction)) > self._tenths:
            self._tenths = tenths
            sys.stderr.write(f"{text}\n")
            sys.stderr.flush()

    def __enter__(self) -> ProgressLine:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        if self._open:
            print(file=sys.stderr, flush=True)
            self._open = False


def common_options() -> argparse.ArgumentParser:
    """--scenario, --set and --json, shared by every command."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--scenario", type=Path, help="YAML file of parameters (see `vdscsm params`)"
    )
    common.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one parameter, e.g. --set chain.num_segments=3 (repeatable, SI units)",
    )
    common.add_argument(
        "--json", action="store_true", help="print machine-readable JSON in SI units"
    )
    return common


def emit(args: argparse.Namespace, data: dict, lines: list[str]) -> None:
    """Prints ``data`` as strict JSON with --json, else the human-readable lines.

    Unbounded values (an infinite force at a toggle) become null: JSON has no infinity.
    """
    if args.json:
        print(json.dumps(_strict_json(data), indent=2, allow_nan=False))
    else:
        print("\n".join(lines))


def _strict_json(value: object) -> object:
    if isinstance(value, dict):
        return {key: _strict_json(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_strict_json(item) for item in value]
    if isinstance(value, float):
        return None if not math.isfinite(value) else value + 0.0  # + 0.0 turns -0.0 into 0.0
    return value


def floats(text: str, *, name: str, count: int | None = None) -> np.ndarray:
    """Comma-separated finite numbers."""
    try:
        values = np.array([float(item) for item in text.split(",")], dtype=float)
    except ValueError:
        raise InputError(f"{name} = {text!r}: expected comma-separated numbers") from None
    if count is not None and values.size != count:
        raise InputError(f"{name} has {values.size} values: expected {count}")
    if not np.all(np.isfinite(values)):
        raise InputError(f"{name} = {text!r}: every value must be finite")
    return values


def angles_rad(text: str, *, arm: Arm, name: str) -> np.ndarray:
    """4m comma-separated angles in degrees, checked against the joint limit, in radians."""
    degrees = floats(text, name=name, count=arm.num_angles)
    limit_deg = math.degrees(arm.joint_limit_rad)
    check_in_range(
        name, degrees, low=-limit_deg, high=limit_deg, unit="deg", hint="chain.joint_limit_rad"
    )
    return np.radians(degrees)


def radius_m(
    value_mm: float | None, *, arm: Arm, default_m: float, name: str = "--radius-mm"
) -> float:
    """A radius given in mm (or the default), checked against the operating range, in m."""
    if value_mm is None:
        return default_m
    unit = arm.unit
    check_in_range(
        name,
        value_mm,
        low=unit.radius_min_m * M_TO_MM,
        high=unit.radius_max_m * M_TO_MM,
        unit="mm",
        hint="unit.radius_min_m to unit.radius_max_m",
        tolerance=1e-9,
    )
    return value_mm / M_TO_MM


def join_negative_lists(argv: list[str]) -> list[str]:
    """Lets `--q-deg -5,0,...` through: argparse would take '-5,0,...' for an option."""
    joined: list[str] = []
    index = 0
    while index < len(argv):
        token = argv[index]
        following = argv[index + 1] if index + 1 < len(argv) else ""
        if token.startswith("--") and "=" not in token and _NUMBER_LIST.match(following):
            joined.append(f"{token}={following}")
            index += 2
        else:
            joined.append(token)
            index += 1
    return joined


def mm(values: np.ndarray) -> str:
    """Metres shown in millimetres with three decimals, as a bracketed list."""
    return fixed(np.asarray(values) * M_TO_MM, 3)


def fixed(values: np.ndarray, decimals: int) -> str:
    return "[" + ", ".join(f"{v:.{decimals}f}" for v in np.asarray(values).ravel()) + "]"
