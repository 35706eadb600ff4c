"""``RmdsHost``: the laptop's side of the RMDS drivers, over a python-can bus it is given.

It speaks ``systems.rmds_protocol`` to a list of drivers (their addresses, in the order
the rest of the software numbers them) and knows nothing about the arm:

- ``start``: the manual's start-up sequence, driver by driver: reset, wait, mode select,
  wait, config (feedback period);
- ``check_online``: the online-check frame to every driver, and which did not echo it;
- ``command``: one current-velocity-position frame per driver (a current cap, a speed
  cap and an absolute target in every frame, so a lost frame never leaves a driver with
  an open-ended command);
- ``poll``: drains the received frames (at most ``MAX_FRAMES_PER_POLL`` a call) into a
  feedback cache: the latest 0xB frame of every driver with the time (its ``clock``) it
  arrived, and how long its position has stayed within ``POSITION_NOISE_QC``
  (``repeats``, ``unchanged_since_s``). CAN error frames, 0xD error frames, corrupt
  frames from one of its drivers, and command frames to one of its drivers or their group
  that this host did not send (another host on the bus) become ``faults``. Where an
  interface echoes this host's own frames, they are told apart by function and bytes: one
  of the last ``_ECHO_MEMORY_PER_DRIVER`` frames it sent that driver (a copy of a recent
  command, should another node replay one, commands nothing new). Frames that are not
  RMDS frames of its drivers (other devices, garbage) are counted in ``foreign_frames``
  and otherwise ignored;
- ``stop``: every driver held where it last reported (velocity cap 0), then reset; then,
  for ``_CONFIRM_PERIODS`` feedback periods, a driver that still sends feedback after its
  reset (one that reappeared in a mode) is reset again, up to ``_RESET_ROUNDS`` times.

Frames to one driver are kept at least ``MIN_COMMAND_INTERVAL_S`` apart (the manual's
1 ms), by waiting when needed. ``on_frame`` sees every frame sent and received, for the
CAN log. Deciding what a fault means (latching, stopping) is the caller's job
(``systems.hardware``).
"""

from __future__ import annotations

import collections
import contextlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import can

from systems.can_message import data_frame
from systems.clock import Clock
from systems.rmds_protocol import (
    ERROR_NAMES,
    MIN_COMMAND_INTERVAL_S,
    Address,
    FrameError,
    Function,
    Mode,
    arbitration_id,
    decode_fields,
    encode_columns,
    encode_fields,
    id_fields,
)
from vdscsm_drake import interrupts
from vdscsm_drake.errors import InputError

# A frame the bus refused is sent once more after this wait [s] (a full transmit queue).
_RETRY_WAIT_S = 0.001
# The host remembers this many of the frames it sent to each driver, to recognise their
# echoes (no timestamps: interfaces stamp frames on clocks of their own).
_ECHO_MEMORY_PER_DRIVER = 16
# The stop watches this many feedback periods for drivers that still report, and resets
# those again, at most this many more times.
_CONFIRM_PERIODS = 3
_RESET_ROUNDS = 2
# ``poll`` handles at most this many frames (a 1 Mbit/s bus carries about 80 in 10 ms).
MAX_FRAMES_PER_POLL = 500
# Positions within this many counts of each other are the same (encoder noise) [qc].
POSITION_NOISE_QC = 2
# What the drivers send; any other function on a driver's ID is a command to it.
_DRIVER_FUNCTIONS = frozenset(
    {Function.FEEDBACK, Function.MISC_FEEDBACK, Function.ERROR, Function.ONLINE_CHECK}
)
_HOST_FUNCTIONS = {int(f): f for f in Function if f not in _DRIVER_FUNCTIONS}


@dataclass(frozen=True)
class Feedback:
    """A driver's latest 0xB frame (driver units) and when it arrived."""

    current_mA: int
    velocity_rpm: int
    position_qc: int
    received_s: float  # the host's clock (``systems.clock``)


@dataclass(frozen=True)
class Fault:
    """Something the bus or a driver reported that stops a run."""

    time_s: float  # the host's clock (``systems.clock``)
    driver: int | None  # index in the host's address list; None for the bus itself
    reason: str


class RmdsHost:
    """The host's end of the RMDS drivers at ``addresses`` on ``bus``."""

    def __init__(
        self,
        *,
        bus: can.BusABC,
        addresses: Sequence[Address],
        on_frame: Callable[[can.Message], None] | None = None,
        clock: Clock | None = None,
    ) -> None:
        if not addresses:
            raise ValueError("addresses: at least one driver is needed")
        if len(set(addresses)) != len(addresses):
            raise ValueError(f"addresses: a driver is given twice: {list(addresses)}")
        if any(a.number == 0 for a in addresses):
            raise ValueError("addresses: number 0 is a broadcast address, not a driver")
        self.bus = bus
        self.addresses = list(addresses)
        self._index = {(a.group, a.number): k for k, a in enumerate(self.addresses)}
        self._command_ids = [
            arbitration_id(a, Function.CURRENT_VELOCITY_POSITION) for a in self.addresses
        ]
        self._groups = {a.group for a in self.addresses}
        self._on_frame = on_frame
        self.clock = clock or Clock()
        self._last_sent = [-1.0] * len(self.addresses)
        self.feedback: list[Feedback | None] = [None] * len(self.addresses)
        # Feedback frames of each driver in a row whose position stayed within
        # ``POSITION_NOISE_QC`` of the first of them, and when (the host's clock) that first
        # one arrived: a frozen position.
        self.repeats = [0] * len(self.addresses)
        self.unchanged_since_s = [0.0] * len(self.addresses)
        self._anchor_qc: list[int | None] = [None] * len(self.addresses)
        # Whether the interface hands this host its own frames back (learnt from them).
        self.interface_echoes = False
        self._send_failures = 0
        # After a stop: every driver is expected silent, and one that reports is reset.
        self._stopped = False
        self.faults: list[Fault] = []
        self.foreign_frames = 0
        self._echoed: set[int] = set()
        self._sent = [collections.deque(maxlen=_ECHO_MEMORY_PER_DRIVER) for _ in addresses]
        # The drivers' feedback period [s], set by ``start``; 0: unknown (the stop then
        # does not watch for drivers that still report).
        self.feedback_period_s = 0.0
        # When (the host's clock) the last reset frame went to each driver, and how many
        # feedback frames of it arrived half a feedback period or more after that.
        self._reset_at: list[float | None] = [None] * len(self.addresses)
        self._after_reset = [0] * len(self.addresses)

    def start(self, *, feedback_period_ms: int, wait_s: float) -> None:
        """Reset, wait, select current-velocity-position mode, wait, configure the feedback
        period (the 0xC frame off), driver by driver as the manual orders it."""
        self.feedback_period_s = feedback_period_ms / 1000.0
        self._stopped = False
        self._send_all(Function.RESET)
        self.clock.sleep(wait_s)
        self._send_all(Function.MODE_SELECT, mode=int(Mode.CURRENT_VELOCITY_POSITION))
        self.clock.sleep(wait_s)
        self._send_all(Function.CONFIG, feedback_period_ms=feedback_period_ms, misc_period_ms=0)

    def check_online(self, *, timeout_s: float) -> list[int]:
        """Sends the online check to every driver; the indices that did not echo it within
        ``timeout_s``."""
        self._echoed.clear()
        self._send_all(Function.ONLINE_CHECK)
        end = self.clock.now() + timeout_s
        while len(self._echoed) < len(self.addresses) and self.clock.now() < end:
            self.poll(timeout_s=min(0.005, max(end - self.clock.now(), 0.0)))
        return [k for k in range(len(self.addresses)) if k not in self._echoed]

    def command(
        self,
        *,
        positions_qc: Sequence[int],
        current_limits_mA: Sequence[int],
        velocity_limits_rpm: Sequence[int],
    ) -> None:
        """One current-velocity-position frame to every driver, in address order; every
        value is checked (``encode_columns``) before the first frame is sent."""
        count = len(self.addresses)
        if not len(positions_qc) == len(current_limits_mA) == len(velocity_limits_rpm) == count:
            raise InputError(
                f"command: positions_qc, current_limits_mA and velocity_limits_rpm need one"
                f" value for each of the {count} drivers"
            )
        frames = encode_columns(
            function=Function.CURRENT_VELOCITY_POSITION,
            current_limit_mA=[int(value) for value in current_limits_mA],
            velocity_limit_rpm=[int(value) for value in velocity_limits_rpm],
            position_qc=[int(value) for value in positions_qc],
        )
        for index, (can_id, data) in enumerate(zip(self._command_ids, frames, strict=True)):
            self._transmit(index, Function.CURRENT_VELOCITY_POSITION, can_id, data)

    def stop(self, *, current_limits_mA: Sequence[int]) -> bool:
        """Holds every driver that has reported where it last was (velocity cap 0), then
        resets every driver, and resets again a driver that still reports after that (see
        the module docstring). Every frame is tried (once more after a refusal), whatever
        the bus raises, so one failing send never skips the others; a frame the bus
        refuses twice is a fault. Returns whether every frame went out and every driver
        fell silent (frames received meanwhile, an error frame say, do not count)."""
        failures = self._send_failures
        for index, feedback in enumerate(self.feedback):
            if feedback is not None:
                self._send_or_record(
                    index,
                    Function.CURRENT_VELOCITY_POSITION,
                    current_limit_mA=int(current_limits_mA[index]),
                    velocity_limit_rpm=0,
                    position_qc=feedback.position_qc,
                )
        self._stopped = False  # the rounds below reset again, not poll
        resetting = list(range(len(self.addresses)))
        for _ in range(1 + _RESET_ROUNDS):
            self._reset(resetting)
            if self.feedback_period_s <= 0.0:
                break
            end = self.clock.now() + _CONFIRM_PERIODS * self.feedback_period_s
            while self.clock.now() < end:
                self._poll_quietly(timeout_s=min(0.005, max(end - self.clock.now(), 0.0)))
            resetting = self._still_reporting()
            if not resetting:
                break
        self._stopped = True
        if not resetting or self.feedback_period_s <= 0.0:
            return self._send_failures == failures
        names = ", ".join(str(self.addresses[k]) for k in resetting)
        self.faults.append(
            Fault(
                time_s=self.clock.now(),
                driver=resetting[0],
                reason=f"still reporting after {1 + _RESET_ROUNDS} resets: {names}",
            )
        )
        return False

    def _reset(self, indices: Sequence[int]) -> None:
        for index in indices:
            self._after_reset[index] = 0
            self._send_or_record(index, Function.RESET)

    def _still_reporting(self) -> list[int]:
        """The drivers that sent two feedback frames or more after their reset (one may
        have been on its way when the reset went out)."""
        return [k for k, count in enumerate(self._after_reset) if count >= 2]

    def _poll_quietly(self, *, timeout_s: float) -> None:
        """``poll``, with a failing bus recorded as a fault instead of raised."""
        try:
            self.poll(timeout_s=timeout_s)
        except Exception as error:
            self.faults.append(Fault(time_s=self.clock.now(), driver=None, reason=f"bus: {error}"))
            with contextlib.suppress(Exception):  # the stop goes on
                self.clock.sleep(timeout_s)

    def _send_or_record(self, index: int, function: Function, **fields: int) -> None:
        for attempt in range(2):
            try:
                self._send(index, function, **fields)
                return
            except Exception as error:  # any exception: the other frames are still sent
                if attempt == 1:
                    self._send_failures += 1
                    reason = f"bus: {function.name} not sent: {type(error).__name__}: {error}"
                    self.faults.append(Fault(time_s=self.clock.now(), driver=index, reason=reason))
                else:
                    with contextlib.suppress(Exception):  # the retry goes out all the same
                        self.clock.sleep(_RETRY_WAIT_S)

    def poll(self, *, timeout_s: float = 0.0) -> int:
        """Handles the frames received so far, at most ``MAX_FRAMES_PER_POLL`` (waiting up
        to ``timeout_s`` for the first); returns how many."""
        count = 0
        # A stop signal comes after the poll, never inside python-can (which could keep a
        # lock of its own: the stop's frames would wait for it forever).
        with interrupts.deferred(install_handler=False):
            message = self.clock.receive(self.bus, timeout_s=timeout_s)
            while message is not None:
                count += 1
                self._receive(message)
                # A flooded bus must not hold the control cycle: the rest waits for the next.
                message = self.bus.recv(timeout=0.0) if count < MAX_FRAMES_PER_POLL else None
        if self._stopped:  # a driver that reappears after the stop is reset again
            self._reset(self._still_reporting())
        return count

    def _receive(self, message: can.Message) -> None:
        if self._on_frame is not None:
            self._on_frame(message)
        now = self.clock.now()
        if message.is_error_frame:
            self.faults.append(Fault(time_s=now, driver=None, reason="CAN error frame"))
            return
        can_id = message.arbitration_id
        group, number, code = id_fields(can_id=can_id)
        index = self._index.get((group, number))
        if message.is_extended_id or message.is_remote_frame or index is None:
            broadcast = number == 0 and group in self._groups and not message.is_extended_id
            function = _HOST_FUNCTIONS.get(code) if broadcast else None
            if function is not None:
                # A command to every driver of one of our groups: this host never sends one.
                first = next(k for k, a in enumerate(self.addresses) if a.group == group)
                self._another_host(now, first, function)
            else:
                self.foreign_frames += 1
            return
        data = bytes(message.data)
        try:
            _, function, values = decode_fields(can_id=can_id, data=data)
        except FrameError as error:
            self.faults.append(Fault(time_s=now, driver=index, reason=f"corrupt frame: {error}"))
            return
        if function is Function.FEEDBACK:
            current_mA, velocity_rpm, position_qc = values
            feedback = Feedback(
                current_mA=current_mA,
                velocity_rpm=velocity_rpm,
                position_qc=position_qc,
                received_s=now,
            )
            self.feedback[index] = feedback
            anchor = self._anchor_qc[index]
            if anchor is not None and abs(feedback.position_qc - anchor) <= POSITION_NOISE_QC:
                self.repeats[index] += 1
            else:
                self._anchor_qc[index] = feedback.position_qc
                self.repeats[index], self.unchanged_since_s[index] = 0, now
            reset_at = self._reset_at[index]
            if reset_at is not None and now > reset_at + self.feedback_period_s / 2:
                self._after_reset[index] += 1
        elif function is Function.ERROR:
            code = values[0]
            name = ERROR_NAMES.get(code, "unknown error")
            self.faults.append(
                Fault(time_s=now, driver=index, reason=f"driver error 0x{code:02X} ({name})")
            )
        elif function is Function.ONLINE_CHECK:
            # The driver's echo has the bytes of this host's own frame: on an interface
            # that hands this host its frames back, the first copy is its own.
            if not (self.interface_echoes and self._own_echo(index, function, data)):
                self._echoed.add(index)
        elif function in _DRIVER_FUNCTIONS:  # misc feedback: not used
            self.foreign_frames += 1
        elif self._own_echo(index, function, data):
            self.interface_echoes = True
        else:
            self._another_host(now, index, function)

    def _another_host(self, now: float, index: int, function: Function) -> None:
        self.faults.append(
            Fault(
                time_s=now,
                driver=index,
                reason=f"another host on the bus: a {function.name} frame to this driver"
                " that this host did not send",
            )
        )

    def _own_echo(self, index: int, function: Function, data: bytes) -> bool:
        """Whether (function, data) is one of the frames this host sent to driver
        ``index`` lately (and forgets it: an echo comes once)."""
        sent = self._sent[index]
        if (function, data) in sent:
            sent.remove((function, data))
            return True
        return False

    def _send_all(self, function: Function, **fields: int) -> None:
        for index in range(len(self.addresses)):
            self._send(index, function, **fields)

    def _send(self, index: int, function: Function, **fields: int) -> None:
        self._transmit(index, function, *encode_fields(self.addresses[index], function, **fields))

    def _transmit(self, index: int, function: Function, can_id: int, data: bytes) -> None:
        """Sends one encoded frame to driver ``index``, at least ``MIN_COMMAND_INTERVAL_S``
        after the previous one, and remembers it (echoes, resets, the CAN log)."""
        wait = self._last_sent[index] + MIN_COMMAND_INTERVAL_S - self.clock.now()
        if wait > 0.0:
            # A clock whose wait fails (a simulated world that raised) must not keep the
            # frame, a stop's above all, from the bus.
            with contextlib.suppress(Exception):
                self.clock.sleep(wait)
        message = data_frame(
            can_id=can_id, data=data, timestamp_s=self.clock.timestamp(), is_rx=False
        )
        # Remembered before it is sent: a signal raised right after the send must not
        # leave its echo unknown (an unsent frame remembered does no harm).
        self._sent[index].append((function, data))
        with interrupts.deferred(install_handler=False):  # (as in ``poll``)
            self.bus.send(message)
        self._last_sent[index] = self.clock.now()
        if function is Function.RESET:
            self._reset_at[index] = self._last_sent[index]
        if self._on_frame is not None:
            self._on_frame(message)
