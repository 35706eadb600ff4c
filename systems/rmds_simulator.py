"""``SimulatedRmds``: RMDS drivers with motors behind them, on a python-can bus.

The tests' peer and the ``--dry-run`` back end: it listens on its own bus (a python-can
``virtual`` bus on the host's channel) and answers as the drivers of
``shared/design/robomodule-can.md`` do:

- a driver is resetting for ``reset_time_s`` after power-up or a reset frame, and then
  takes one mode select (only right after a reset: a second one, or one while resetting,
  is ignored); config sets its feedback period; feedback (0xB) flows at that period only
  once it is in a mode; the online check is echoed; broadcasts (number 0) reach every
  driver of the group;
- in current-velocity-position mode (the one the host uses) every 0x9 frame sets the
  current cap, the speed cap and the target, and the motor runs the driver's position
  loop (``vdscsm_drake.cable_drive_model.CableDriveModel``, stepped every ``tick_s``) against the
  cable tension set by ``set_load_tensions``. Commands of other modes are counted in
  ``ignored_frames``. A motor that has no command, or has been reset or has faulted, is
  unpowered and is held still (its gearhead's friction, in this model);
- stall protection: a motor at its current cap and not turning for ``stall_time_s``
  faults; a faulted driver stops its motor and sends the 0xD error frame every 100 ms
  until it is reset (``raise_error`` faults one at once);
- frames to one driver less than 1 ms apart are counted in ``interval_violations``.

The motors are either the drives' own models (``CableDriveModel``, quasi-static: each
holds against the tension ``set_load_tensions`` gives it), or, with ``arm``, the shafts of
the digital twin (``systems.digital_twin.TwinArm``: the station's plant with its cables,
springs, drives and screw, stepped with the drivers). Feedback carries the encoders'
quantisation and, with ``current_noise_A``, Gaussian noise on the currents (``seed``).

Fault injection per driver (``faults[k]``, a ``FeedbackFaults``): stop, drop (the next n
frames), delay or corrupt its feedback, offset its position, or report a current. It
runs in a thread of its own (``start`` ... ``close``, or ``with``); ``process`` steps it
by hand instead, which is what a simulated clock (``systems.clock``) does whenever the
host waits. Its times (resets, the frames' stamps, the 1 ms spacing) are its ``clock``'s.
"""

from __future__ import annotations

import contextlib
import dataclasses
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import can
import numpy as np

from systems.can_message import data_frame
from systems.clock import Clock
from systems.rmds_protocol import (
    ERROR_STALL,
    INT16,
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
from vdscsm_drake.cable_drive_model import CableDriveModel, quadrature_counts_per_rad
from vdscsm_drake.compiled import kernel
from vdscsm_drake.errors import HardwareError, InputError
from vdscsm_drake.unit_conversions import A_TO_MA, RAD_PER_S_TO_RPM

if TYPE_CHECKING:
    from systems.digital_twin import TwinArm

ERROR_PERIOD_S = 0.1
# A motor counts as not turning below this fraction of its speed cap, and as at its
# current cap above this fraction of it (stall protection).
_STALL_SPEED_FRACTION = 0.01
_STALL_CURRENT_FRACTION = 0.99
# The thread catches up at most this many ticks after it was kept from running.
_MAX_CATCH_UP_TICKS = 50


@dataclass
class FeedbackFaults:
    """Faults injected into one driver's feedback."""

    stopped: bool = False  # send no feedback
    drop_next: int = 0  # drop this many feedback frames from now on
    delay_s: float = 0.0  # send each feedback frame this late
    corrupt: bool = False  # send feedback frames with 6 data bytes instead of 8
    position_offset_qc: int = 0  # add this to the reported position (an encoder glitch)
    current_mA: int | None = None  # report this current instead of the motor's


@dataclass
class _Driver:
    address: Address
    resetting_until_s: float  # bus time (the frames' timestamps, ``clock.timestamp()``)
    mode: Mode | None = None
    mode_open: bool = True  # a mode select is taken (right after a reset)
    feedback_period_s: float = 0.0
    next_feedback_s: float = 0.0
    error: int | None = None
    next_error_s: float = 0.0
    last_frame_s: float = -1.0  # the bus timestamp of the last frame to this driver


class SimulatedRmds:
    """Simulated drivers at ``addresses`` on ``bus``, each with its drive model.

    ``drives[k]`` is driver k's motor and gearhead under its position loop (reflected to
    the gearhead's output); ``gear_ratios[k]`` and ``counts_per_turn`` turn its output
    angle into the driver's quadrature counts and motor rpm. ``initial_positions_qc`` are
    the encoders' counts at power-up (incremental encoders start anywhere). With ``arm``,
    the shafts are the twin's (``drives`` then only matter for the caps of the frames) and
    the motors step at its ``tick_s``.
    """

    def __init__(
        self,
        *,
        bus: can.BusABC,
        addresses: Sequence[Address],
        drives: Sequence[CableDriveModel],
        gear_ratios: Sequence[float],
        counts_per_turn: int,
        initial_positions_qc: Sequence[int] | None = None,
        reset_time_s: float = 0.5,
        stall_time_s: float = 0.5,
        tick_s: float = 0.001,
        clock: Clock | None = None,
        arm: TwinArm | None = None,
        current_noise_A: float = 0.0,
        seed: int | None = None,
    ) -> None:
        count = len(addresses)
        if not len(drives) == len(gear_ratios) == count:
            raise InputError(
                f"SimulatedRmds: {count} addresses, {len(drives)} drives and"
                f" {len(gear_ratios)} gear ratios: give one of each per driver"
            )
        self.bus = bus
        self.clock = clock = clock or Clock()
        self._arm = arm
        if arm is not None:
            tick_s = arm.tick_s
        self._tick, self._reset_time, self._stall_time = tick_s, reset_time_s, stall_time_s
        self._current_noise_mA = current_noise_A * A_TO_MA
        self._rng = np.random.default_rng(seed)
        now = clock.now()
        self._started_s = now
        self._drivers = [
            _Driver(address=a, resetting_until_s=clock.timestamp() + reset_time_s)
            for a in addresses
        ]
        self._by_address = {(a.group, a.number): k for k, a in enumerate(addresses)}
        self._feedback_ids = [arbitration_id(a, Function.FEEDBACK) for a in addresses]
        stacked = {
            f.name: np.array([getattr(d, f.name) for d in drives], dtype=float)
            for f in dataclasses.fields(CableDriveModel)
        }
        self._gear = np.asarray(gear_ratios, dtype=float)
        self._qc_per_rad = np.array(
            [
                quadrature_counts_per_rad(counts_per_turn=counts_per_turn, gear_ratio=n)
                for n in self._gear
            ]
        )
        offsets = np.zeros(count) if initial_positions_qc is None else initial_positions_qc
        self._angle = np.asarray(offsets, dtype=float) / self._qc_per_rad
        self._start_angle = self._angle.copy()
        self._speed = np.zeros(count)
        self._current = np.zeros(count)
        self._target = self._angle.copy()
        self._current_limit = np.zeros(count)
        self._speed_limit = np.zeros(count)
        # The frames' caps act on the model through these two arrays, updated in place.
        stacked["current_limit_A"], stacked["speed_limit_rad_per_s"] = (
            self._current_limit,
            self._speed_limit,
        )
        self._model = CableDriveModel(**stacked)
        self._powered = np.zeros(count, dtype=bool)
        self._stalled_for_s = np.zeros(count)
        # One step of the drive law and of the stall timers (every driver unpowered: they
        # stay zero) compiles them now (``compiled``), not in the drivers' thread.
        self._model.step(
            angle_rad=self._angle,
            speed_rad_per_s=self._speed,
            target_angle_rad=self._target,
            tension_N=np.zeros(count),
            period_s=self._tick,
        )
        self._count_stalls()
        self._load = np.zeros(count)
        self.faults = [FeedbackFaults() for _ in addresses]
        self.interval_violations = 0
        self.ignored_frames = 0
        self.motion_commands = [0] * count  # 0x9 frames with a speed cap above 0, per driver
        self._delayed: list[tuple[float, can.Message]] = []
        self._scheduled: list[tuple[float, Callable[[SimulatedRmds], None]]] = []
        # The thread and the controls below (called from the test or the dry run) take
        # turns on the drivers' state.
        self._lock = threading.RLock()  # a scheduled action (in a tick) takes it again
        self._next_tick = now
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None

    # -- running -------------------------------------------------------------------------

    def start(self) -> SimulatedRmds:
        """Runs the drivers in a thread of their own until ``close``."""
        self._next_tick = self.clock.now()
        self._thread = threading.Thread(target=self._run, name="simulated-rmds", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stops the thread (the bus stays open: ``process`` steps the drivers by hand)."""
        self._stopping.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        self._thread = None
        self._stopping.clear()

    def close(self) -> None:
        self.stop()
        self.bus.shutdown()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def __enter__(self) -> SimulatedRmds:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _run(self) -> None:
        while not self._stopping.is_set():
            message = self.bus.recv(timeout=max(self._next_tick - self.clock.now(), 0.0))
            if message is not None:
                self.handle(message)
            self.advance_to(self.clock.now())

    def process(self, now_s: float | None = None) -> None:
        """Handles every frame received so far, then ``advance_to`` ``now_s`` (by hand;
        None: the clock's now). A simulated clock's world."""
        # A stop signal (in the main thread: a lockstep world) comes after the drivers'
        # step, never inside python-can (which could keep a lock of its own).
        with interrupts.deferred(install_handler=False):
            message = self.bus.recv(timeout=0.0)
            while message is not None:
                self.handle(message)
                message = self.bus.recv(timeout=0.0)
            self.advance_to(self.clock.now() if now_s is None else now_s)

    def advance_to(self, now_s: float) -> None:
        """Steps the motors tick by tick up to ``now_s`` and sends what is due."""
        with interrupts.deferred(install_handler=False), self._lock:  # (as in ``process``)
            self._advance_to(now_s)

    def _advance_to(self, now_s: float) -> None:
        # (the twin's plant runs every tick, however late)
        if self._arm is None and now_s - self._next_tick > _MAX_CATCH_UP_TICKS * self._tick:
            self._next_tick = now_s
        while self._next_tick <= now_s:
            while self._scheduled and self._scheduled[0][0] <= self._next_tick:
                self._scheduled.pop(0)[1](self)
            self._step_motors()
            self._send_due(self._next_tick)
            self._next_tick += self._tick

    # -- test and dry-run controls --------------------------------------------------------

    def set_load_tensions(self, tensions_N: Sequence[float]) -> None:
        """The cable tension each motor holds against from now on [N] (0 for the screw)."""
        with self._lock:
            self._load = np.asarray(tensions_N, dtype=float).copy()

    def schedule(self, *, time_s: float, action: Callable[[SimulatedRmds], None]) -> None:
        """Runs ``action(self)`` at the first tick at or after ``time_s`` (the clock's
        time): fault injection in simulated time, the same in lockstep and paced runs."""
        with self._lock:
            self._scheduled.append((time_s, action))
            self._scheduled.sort(key=lambda entry: entry[0])

    def power_cycle(self, index: int) -> None:
        """Driver ``index`` loses power and comes back (its supply glitched): it resets, and
        its incremental encoder counts from 0 again."""
        with self._lock:
            driver = self._drivers[index]
            self._reset(driver, index, self.clock.timestamp())
            self._start_angle[index] -= self._angle[index]
            self._angle[index] = self._target[index] = 0.0

    def raise_error(self, index: int, *, code: int = ERROR_STALL) -> None:
        """Driver ``index`` faults with ``code`` now (0xD frames every 100 ms)."""
        with self._lock:
            self._fault(self._drivers[index], index, code=code, now_s=self.clock.now())

    @property
    def arm(self) -> TwinArm | None:
        """The twin's arm behind the drivers, or None (quasi-static drives)."""
        return self._arm

    def position_qc(self, index: int) -> int:
        return self._positions_qc([index])[0]

    def _positions_qc(self, indices: list[int]) -> list[int]:
        """The encoders' counts of the drivers ``indices`` (rounded half to even)."""
        return np.rint(self._angle[indices] * self._qc_per_rad[indices]).astype(int).tolist()

    def mode(self, index: int) -> Mode | None:
        return self._drivers[index].mode

    # -- the protocol ---------------------------------------------------------------------

    def handle(self, message: can.Message) -> None:
        """One frame from the bus."""
        if message.is_error_frame or message.is_extended_id or message.is_remote_frame:
            return
        can_id = message.arbitration_id
        group, number, _ = id_fields(can_id=can_id)
        targets = (
            [k for k, d in enumerate(self._drivers) if d.address.group == group]
            if number == 0
            else [self._by_address[(group, number)]]
            if (group, number) in self._by_address
            else []
        )
        if not targets:
            return
        try:
            _, function, values = decode_fields(can_id=can_id, data=bytes(message.data))
        except FrameError:
            self.ignored_frames += 1
            return
        with self._lock:
            now = self.clock.now()
            for index in targets:
                self._handle(index, function, values, now, message.timestamp)

    def _handle(
        self, index: int, function: Function, values: tuple[int, ...], now: float, sent_s: float
    ) -> None:
        """A frame of ``function`` with these field values (in the layout's order)."""
        driver = self._drivers[index]
        if function in (Function.FEEDBACK, Function.MISC_FEEDBACK, Function.ERROR):
            return  # another driver's (or our own) upstream frame
        # Spacing by the bus's timestamps (when the frame was sent, not when read here).
        if sent_s - driver.last_frame_s < MIN_COMMAND_INTERVAL_S:
            self.interval_violations += 1
        driver.last_frame_s = sent_s
        resetting = sent_s < driver.resetting_until_s
        if function is Function.RESET:
            self._reset(driver, index, sent_s)
        elif function is Function.ONLINE_CHECK:
            if not resetting:
                self._send(driver.address, Function.ONLINE_CHECK, now)
        elif resetting:
            self.ignored_frames += 1
        elif function is Function.MODE_SELECT:
            if driver.mode_open:
                driver.mode, driver.mode_open = Mode(values[0]), False
            else:
                self.ignored_frames += 1
        elif function is Function.CONFIG and driver.mode is not None:
            driver.feedback_period_s = values[0] / 1000.0  # feedback_period_ms
            driver.next_feedback_s = now + driver.feedback_period_s
        elif (
            function is Function.CURRENT_VELOCITY_POSITION
            and driver.mode is Mode.CURRENT_VELOCITY_POSITION
        ):
            current_limit_mA, velocity_limit_rpm, position_qc = values
            # A frame with a zero speed cap holds the motor where it is: not a motion.
            self.motion_commands[index] += velocity_limit_rpm > 0
            if driver.error is None:
                self._powered[index] = True
                self._current_limit[index] = current_limit_mA / A_TO_MA
                self._speed_limit[index] = velocity_limit_rpm / RAD_PER_S_TO_RPM / self._gear[index]
                self._target[index] = position_qc / self._qc_per_rad[index]
        else:
            self.ignored_frames += 1

    def _reset(self, driver: _Driver, index: int, sent_s: float) -> None:
        fresh = _Driver(address=driver.address, resetting_until_s=sent_s + self._reset_time)
        fresh.last_frame_s = driver.last_frame_s
        self._drivers[index] = fresh
        self._target[index] = self._angle[index]
        self._powered[index] = False
        self._stalled_for_s[index] = 0.0

    def _fault(self, driver: _Driver, index: int, *, code: int, now_s: float) -> None:
        driver.error, driver.next_error_s = code, now_s
        self._powered[index] = False
        self._target[index] = self._angle[index]  # it stops where it is
        self._speed[index] = self._current[index] = 0.0

    def _step_motors(self) -> None:
        powered = self._powered
        if self._arm is not None:
            angle, self._speed, self._current = self._arm.step_to(
                time_s=self._next_tick - self._started_s,
                target_rad=self._target - self._start_angle,
                speed_limit_rad_per_s=self._speed_limit,
                powered=powered,
            )
            self._angle = self._start_angle + angle
        else:
            step = self._model.step(
                angle_rad=self._angle,
                speed_rad_per_s=self._speed,
                target_angle_rad=self._target,
                tension_N=self._load,
                period_s=self._tick,
            )
            self._angle = np.where(powered, step.angle_rad, self._angle)
            self._speed = np.where(powered, step.speed_rad_per_s, 0.0)
            self._current = np.where(powered, step.current_A, 0.0)
        if self._count_stalls():
            for index in np.flatnonzero(self._stalled_for_s >= self._stall_time):
                self._stalled_for_s[index] = 0.0
                self._fault(
                    self._drivers[index], int(index), code=ERROR_STALL, now_s=self._next_tick
                )

    def _count_stalls(self) -> bool:
        """One tick more on the stall timers (``_count_stalls``); whether one ran out."""
        return _count_stalls(
            self._powered,
            self._current,
            self._speed,
            self._current_limit,
            self._speed_limit,
            self._tick,
            self._stall_time,
            self._stalled_for_s,
        )

    def _send_due(self, now: float) -> None:
        """The error and feedback frames due at ``now``, driver by driver in address order
        (each driver's error frame before its feedback frame), the feedback frames of the
        tick encoded together."""
        erring, feeding = [], []  # (feedback frames encoded as one batch)
        for index, driver in enumerate(self._drivers):
            if driver.error is not None and now >= driver.next_error_s:
                driver.next_error_s = now + ERROR_PERIOD_S
                erring.append(index)
            due = driver.mode is not None and driver.feedback_period_s > 0.0
            if due and now >= driver.next_feedback_s:
                driver.next_feedback_s += driver.feedback_period_s
                faults = self.faults[index]
                if faults.drop_next > 0:
                    faults.drop_next -= 1
                elif not faults.stopped:
                    feeding.append(index)
        feedback = dict(zip(feeding, self._feedback_messages(feeding), strict=True))
        for index in sorted({*erring, *feeding}):
            if index in erring:
                driver = self._drivers[index]
                self._send(driver.address, Function.ERROR, now, error=driver.error)
            if index in feedback:
                delay = self.faults[index].delay_s
                if delay > 0.0:
                    self._delayed.append((now + delay, feedback[index]))
                else:
                    self._transmit(feedback[index], now)
        while self._delayed and self._delayed[0][0] <= now:
            self._transmit(self._delayed.pop(0)[1], now)

    def _feedback_messages(self, indices: list[int]) -> list[can.Message]:
        """The feedback frames of the drivers ``indices`` (in order), encoded together, each
        with its driver's faults (noise drawn driver by driver, in that order)."""
        if not indices:
            return []
        # Python floats, not numpy calls: a handful of drivers (the same IEEE operations).
        current, speed, gear = (self._current.tolist(), self._speed.tolist(), self._gear.tolist())
        noise = [0.0] * len(indices)
        if self._current_noise_mA > 0.0:
            noise = self._rng.normal(0.0, self._current_noise_mA, len(indices)).tolist()
        currents_mA, speeds_rpm = [], []
        for k, index in enumerate(indices):
            fixed = self.faults[index].current_mA
            currents_mA.append(
                _int16(current[index] * A_TO_MA + noise[k], "current_mA")
                if fixed is None
                else fixed
            )
            speeds_rpm.append(_int16(speed[index] * gear[index] * RAD_PER_S_TO_RPM, "velocity_rpm"))
        positions_qc = [
            qc + self.faults[index].position_offset_qc
            for index, qc in zip(indices, self._positions_qc(indices), strict=True)
        ]
        frames = encode_columns(
            function=Function.FEEDBACK,
            current_mA=currents_mA,
            velocity_rpm=speeds_rpm,
            position_qc=positions_qc,
        )
        return [
            data_frame(
                can_id=self._feedback_ids[index],
                data=data[:6] if self.faults[index].corrupt else data,
            )
            for index, data in zip(indices, frames, strict=True)
        ]

    def _send(self, address: Address, function: Function, now: float, **fields: int) -> None:
        can_id, data = encode_fields(address, function, **fields)
        self._transmit(data_frame(can_id=can_id, data=data), now)

    def _transmit(self, message: can.Message, now: float) -> None:
        """Sends ``message`` stamped at ``now`` (the clock's time) on the bus's time scale."""
        message.timestamp = self.clock.timestamp() - self.clock.now() + now
        # A host that closed its end: a real driver's frame would go unanswered too.
        with contextlib.suppress(can.CanError):
            self.bus.send(message)


def _int16(value: float, name: str) -> int:
    """A driver's 16-bit reading ``name`` of ``value``: saturated, then rounded half to
    even; HardwareError if it is NaN (the motor's model, or the twin's plant, diverged)."""
    if value != value:
        raise HardwareError(
            f"a simulated driver's {name} reading is NaN: the motor's model, or the twin's"
            " plant, diverged"
        )
    low, high = INT16
    return round(min(max(value, float(low)), float(high)))


@kernel
def _count_stalls(
    powered, current, speed, current_limit, speed_limit, tick, stall_time, stalled_for
):
    """Adds one tick to the time each powered motor has been at its current cap and not
    turning (``_STALL_CURRENT_FRACTION``, ``_STALL_SPEED_FRACTION``), zero for the others,
    in place; returns whether one has been so for ``stall_time`` [s]."""
    stalled = False
    for k in range(stalled_for.shape[0]):
        stalling = (
            powered[k]
            and abs(current[k]) >= _STALL_CURRENT_FRACTION * current_limit[k]
            and abs(speed[k]) <= _STALL_SPEED_FRACTION * speed_limit[k] + 1e-12
        )
        stalled_for[k] = stalled_for[k] + tick if stalling else 0.0
        stalled = stalled or stalled_for[k] >= stall_time
    return stalled
