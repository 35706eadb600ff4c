"""The logs of a lab run: its folder (``LogFolder``: locked for the run, every file named
by the run's id), every CAN frame (``FrameLog``) and the hardware state every control
cycle (``StateLog``), both flushed as they go (the frame log from the very first frame of
the start-up) so that they stay readable after a crash, kill -9 or Ctrl-C; ``replay``
decodes a frame log back into what the drivers did.

The frame log is Vector's ASC text format (python-can's ``ASCWriter``), which CANalyzer,
SavvyCAN and python-can read, with the run id in a comment line of its header; ``replay``
reads any format python-can reads (ASC, BLF, TRC, ...), so a log recorded with another
tool decodes as well.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import datetime
import fcntl
import json
import logging
import os
import re
import uuid
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import can

from systems.clock import Clock
from systems.rmds_protocol import ERROR_NAMES, Address, FrameError, Function, decode
from vdscsm_drake.atomic import atomic_path, write_text_atomic
from vdscsm_drake.errors import InputError
from vdscsm_drake.progress import Progress

# The files of one run, in the order it writes them; ``run.json`` names the run.
RUN_FILES = (
    "run.json",
    "params.yaml",
    "frames.asc",
    "state.csv",
    "mocap.csv",
    "station.csv",
    "summary.json",
)
_RUN_ID = re.compile(r"[0-9a-f]{12}")


class LogFolder:
    """A run's log folder: created, locked against a second run (``flock`` on ``.lock``,
    released when the process ends, however it ends), the files of an earlier run moved
    aside into ``superseded-<its run id>/``, and ``run.json`` written with this run's id.

    ``run_id``: the run's id (12 hex digits); None: a fresh random one.

    Raises InputError (before any hardware is touched) for a path that is not a folder,
    cannot be created or written, or is locked by another run.
    """

    def __init__(self, path: Path, *, run_id: str | None = None) -> None:
        if run_id is not None and not _RUN_ID.fullmatch(run_id):
            raise ValueError(f"run_id {run_id!r}: expected 12 hex digits")
        self.path = path
        self.run_id = uuid.uuid4().hex[:12] if run_id is None else run_id
        self.superseded: Path | None = None  # where an earlier run's files were moved
        try:
            path.mkdir(parents=True, exist_ok=True)
            self._lock = os.open(path / ".lock", os.O_RDWR | os.O_CREAT, 0o666)
        except FileExistsError:
            raise InputError(f"log folder {path}: exists and is not a folder") from None
        except OSError as error:
            raise InputError(f"log folder {path}: {error.strerror}") from None
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            owner = os.pread(self._lock, 64, 0).decode(errors="replace").strip() or "?"
            os.close(self._lock)
            raise InputError(
                f"log folder {path}: another run (pid {owner}) is writing into it;"
                " choose another folder"
            ) from None
        os.ftruncate(self._lock, 0)
        os.pwrite(self._lock, f"{os.getpid()}\n".encode(), 0)
        self._move_aside_earlier_run()
        started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
        run = {"run_id": self.run_id, "started_utc": started, "pid": os.getpid()}
        write_text_atomic(path / "run.json", json.dumps(run, indent=2) + "\n")

    def _move_aside_earlier_run(self) -> None:
        """Moves an earlier run's files (``run.json`` last, so that what stays behind after
        a crash here still has it) and deletes the temporary files of a write that a
        crash cut short."""
        for stale in self.path.glob(".*.tmp"):
            stale.unlink(missing_ok=True)
        earlier = [name for name in RUN_FILES[1:] + RUN_FILES[:1] if (self.path / name).exists()]
        if not earlier:
            return
        try:
            old_id = str(json.loads((self.path / "run.json").read_text())["run_id"])
        except (OSError, ValueError, KeyError, TypeError):
            old_id = "unnamed"
        if not _RUN_ID.fullmatch(old_id):  # a run.json written by hand names no folder
            old_id = "unnamed"
        folder = self.path / f"superseded-{old_id}"
        suffix = 1
        while folder.exists():
            suffix += 1
            folder = self.path / f"superseded-{old_id}-{suffix}"
        folder.mkdir()
        for name in earlier:
            (self.path / name).rename(folder / name)
        self.superseded = folder

    def close(self) -> None:
        """Releases the lock (the ``.lock`` file stays: removing it would race)."""
        with contextlib.suppress(OSError):
            os.close(self._lock)

    def __enter__(self) -> LogFolder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _ClockedASCWriter(can.ASCWriter):
    """python-can's ``ASCWriter``, its header dated by the host's clock (a simulated
    clock's start, so that two lockstep runs write the same file), not the machine's."""

    def __init__(self, file: TextIO, *, started: datetime.datetime) -> None:
        self._header_date: datetime.datetime | None = started
        super().__init__(file)

    def _format_header_datetime(self, dt: datetime.datetime) -> str:
        if self._header_date is not None:  # the first call: the "date" line of the header
            dt, self._header_date = self._header_date, None
        return super()._format_header_datetime(dt)


class FrameLog:
    """Every frame given to it, into an ASC file (a frame-log callback for ``RmdsHost``),
    flushed after every frame. With ``clock`` (``systems.clock``, the simulated drivers'),
    dated by it and every frame on channel 1 (a virtual channel's name is random); without,
    dated by the machine and each frame on its interface's channel."""

    def __init__(self, path: Path, *, run_id: str = "", clock: Clock | None = None) -> None:
        if path.suffix.lower() != ".asc":
            raise InputError(f"frame log {path}: only .asc is written (it can be flushed)")
        self.path = path
        started = datetime.datetime.fromtimestamp((clock or Clock()).timestamp())
        self._one_channel = clock is not None
        # The file appears complete with its header and run id, or not at all.
        with atomic_path(path) as temporary:
            file = temporary.open("w", encoding="utf-8")
            self._writer = _ClockedASCWriter(file, started=started)
            if run_id:
                file.write(f"// vdscsm run_id {run_id}\n")
            file.flush()

    def __call__(self, message: can.Message) -> None:
        if self._one_channel and message.channel is not None:
            message = copy.copy(message)
            message.channel = None
        self._writer.on_message_received(message)
        self._writer.file.flush()

    def flush(self) -> None:
        self._writer.file.flush()

    def close(self) -> None:
        self._writer.stop()


class StateLog:
    """One CSV row per control cycle, flushed after every row; with ``run_id``, its first
    column names the run."""

    def __init__(self, path: Path, *, columns: Sequence[str], run_id: str = "") -> None:
        self.path = path
        self._prefix = [run_id] if run_id else []
        self._file = path.open("w", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file)
        self._writer.writerow((["run_id"] if run_id else []) + list(columns))
        self._file.flush()

    def write(self, row: Sequence[object]) -> None:
        self._writer.writerow(self._prefix + list(row))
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


def replay(path: Path, *, progress: Progress | None = None) -> Replay:
    """Decodes every frame of a CAN log (any format python-can reads), as it is read;
    ``progress`` gets the bytes of the file read so far out of its size."""
    if path.is_dir():
        raise InputError(f"CAN log {path}: is a folder; give a log file in it (frames.asc)")
    if path.exists() and not path.is_file():
        raise InputError(f"CAN log {path}: not a regular file")
    if not path.is_file():
        raise FileNotFoundError(2, "No such file", str(path))
    drivers: dict[tuple[int, int], DriverReplay] = {}
    rows: list[FeedbackRow] = []
    error_frames = undecodable = 0
    start = last = None
    for message in _frames(path, progress=progress):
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
    if start is None:
        raise InputError(f"CAN log {path}: no CAN frames in it")
    return Replay(
        drivers=dict(sorted(drivers.items())),
        feedback=rows,
        error_frames=error_frames,
        undecodable_frames=undecodable,
        duration_s=last - start,
    )


# Frames read between two progress reports.
_PROGRESS_FRAMES = 2000


def _frames(path: Path, *, progress: Progress | None) -> Iterator[can.Message]:
    """The frames of a CAN log one by one; whatever the reader raises is an InputError."""

    def unreadable(error: Exception) -> InputError:
        return InputError(
            f"CAN log {path}: python-can cannot read it as a {path.suffix or 'suffix-less'}"
            f" log ({error})"
        )

    size = path.stat().st_size
    readers = logging.getLogger("can")
    level = readers.level
    readers.setLevel(logging.CRITICAL)  # python-can's readers log every line they skip
    try:
        try:
            reader = can.LogReader(str(path))
        except Exception as error:  # a reader of any format may raise anything on garbage
            raise unreadable(error) from error
        with reader:
            frames = iter(reader)
            count = 0
            while True:
                try:
                    message = next(frames)
                except StopIteration:
                    break
                except Exception as error:
                    raise unreadable(error) from error
                yield message
                count += 1
                if progress is not None and count % _PROGRESS_FRAMES == 0:
                    position = _bytes_read(reader)
                    if position is not None:
                        progress(min(position, size), size)
        if progress is not None:
            progress(size, size)
    finally:
        readers.setLevel(level)


def _bytes_read(reader: object) -> int | None:
    """How far a python-can reader has read into its file (its buffered reads run a few
    kB ahead), or None for a reader that cannot tell."""
    try:
        return os.lseek(reader.file.fileno(), 0, os.SEEK_CUR)  # type: ignore[attr-defined]
    except (AttributeError, OSError, ValueError):
        return None
