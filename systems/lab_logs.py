"""The logs of a lab run: every CAN frame (``FrameLog``) and the hardware state every
control cycle (``StateLog``), both flushed as they go so that they stay readable after a
crash or Ctrl-C; ``replay`` decodes a frame log back into what the drivers did.

The frame log is Vector's ASC text format (python-can's ``ASCWriter``), which CANalyzer,
SavvyCAN and python-can read; ``replay`` reads any format python-can reads (ASC, BLF, TRC,
...), so a log recorded with another tool decodes as well.
"""

from __future__ import annotations

import csv
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import can

from systems.rmds_protocol import ERROR_NAMES, Address, FrameError, Function, decode
from vdscsm_drake.errors import InputError


class FrameLog:
    """Every frame given to it, into an ASC file (a frame-log callback for ``RmdsHost``)."""

    def __init__(self, path: Path) -> None:
        if path.suffix.lower() != ".asc":
            raise InputError(f"frame log {path}: only .asc is written (it can be flushed)")
        self.path = path
        self._writer = can.ASCWriter(str(path))

    def __call__(self, message: can.Message) -> None:
        self._writer.on_message_received(message)

    def flush(self) -> None:
        self._writer.file.flush()

    def close(self) -> None:
        self._writer.stop()


class StateLog:
    """One CSV row per control cycle, flushed after every row."""

    def __init__(self, path: Path, *, columns: Sequence[str]) -> None:
        self.path = path
        self._file = path.open("w", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file)
        self._writer.writerow(columns)
        self._file.flush()

    def write(self, row: Sequence[object]) -> None:
        self._writer.writerow(row)
        self._file.flush()

    def close(self) -> None:
        self._file.close()


@dataclass
class DriverReplay:
    """What one driver's frames in a log say (driver units)."""

    address: Address
    feedback_frames: int = 0
    first_position_qc: int | None = None
    last_position_qc: int | None = None
    peak_current_mA: int = 0  # largest |current|
    motion_commands: int = 0
    holds: int = 0  # current-velocity-position frames with a zero speed cap
    resets: int = 0
    errors: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class FeedbackRow:
    time_s: float  # from the log's first frame
    address: Address
    current_mA: int
    velocity_rpm: int
    position_qc: int


@dataclass(frozen=True)
class Replay:
    drivers: dict[tuple[int, int], DriverReplay]
    feedback: list[FeedbackRow]
    error_frames: int
    undecodable_frames: int
    duration_s: float


def replay(path: Path) -> Replay:
    """Decodes every frame of a CAN log (any format python-can reads)."""
    if not path.is_file():
        raise FileNotFoundError(2, "No such file", str(path))
    drivers: dict[tuple[int, int], DriverReplay] = {}
    rows: list[FeedbackRow] = []
    error_frames = undecodable = 0
    start = last = None
    try:
        messages = list(can.LogReader(str(path)))
    except (ValueError, TypeError, struct.error) as error:  # not a log python-can reads
        raise InputError(
            f"CAN log {path}: python-can cannot read it as a {path.suffix or 'suffix-less'}"
            f" log ({error})"
        ) from error
    if not messages:
        raise InputError(f"CAN log {path}: no CAN frames in it")
    for message in messages:
        start = message.timestamp if start is None else start
        last = message.timestamp
        if message.is_error_frame:
            error_frames += 1
            continue
        try:
            frame = decode(message.arbitration_id, bytes(message.data))
        except FrameError:
            undecodable += 1
            continue
        key = (frame.address.group, frame.address.number)
        driver = drivers.setdefault(key, DriverReplay(address=frame.address))
        function = frame.function
        if function is Function.FEEDBACK:
            position = frame.value("position_qc")
            driver.feedback_frames += 1
            if driver.first_position_qc is None:
                driver.first_position_qc = position
            driver.last_position_qc = position
            driver.peak_current_mA = max(driver.peak_current_mA, abs(frame.value("current_mA")))
            rows.append(
                FeedbackRow(
                    time_s=message.timestamp - start,
                    address=frame.address,
                    current_mA=frame.value("current_mA"),
                    velocity_rpm=frame.value("velocity_rpm"),
                    position_qc=position,
                )
            )
        elif function is Function.CURRENT_VELOCITY_POSITION:
            if frame.value("velocity_limit_rpm") == 0:
                driver.holds += 1
            else:
                driver.motion_commands += 1
        elif function is Function.RESET:
            driver.resets += 1
        elif function is Function.ERROR:
            code = frame.value("error")
            name = ERROR_NAMES.get(code, "unknown error")
            driver.errors.append(f"{message.timestamp - start:.3f} s: 0x{code:02X} ({name})")
    return Replay(
        drivers=dict(sorted(drivers.items())),
        feedback=rows,
        error_frames=error_frames,
        undecodable_frames=undecodable,
        duration_s=0.0 if start is None else last - start,
    )
