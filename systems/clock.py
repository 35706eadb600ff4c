"""The host's clock: the one time that watchdogs, deadlines, feedback ages, frame spacing
and frame timestamps read.

- ``Clock``: the machine's monotonic time, for a real bus.
- ``LockstepClock``: simulated time for the digital twin. It moves only when the host
  waits (``sleep``, ``receive``, ``advance_to``), and each move first runs the twin (its
  ``world``: simulated drivers, motors, plant) up to the new time. A run is then
  deterministic, immune to the host's load, and as fast as the machine allows.
- ``PacedClock``: the twin on the wall clock (a rehearsal of the real-time path): time is
  the machine's, and every wait also runs the twin up to now.

A lockstep clock's ``timestamp`` (the frames' stamps, the CAN log's times) counts from a
fixed epoch, so that two lockstep runs write the same log; a paced one's is the wall time.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import can

# Simulated clocks' frame stamps count from this wall time [s since 1970] (2026-01-01 UTC).
SIMULATED_EPOCH_S = 1_767_225_600.0


class Clock:
    """The machine's monotonic time [s]; frames stamped with the wall time."""

    real_time = True  # a Simulator runs a station on this clock at real-time rate 1

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, duration_s: float) -> None:
        if duration_s > 0.0:
            time.sleep(duration_s)

    def receive(self, bus: can.BusABC, *, timeout_s: float) -> can.Message | None:
        """The next frame of ``bus``, waiting up to ``timeout_s`` for it."""
        return bus.recv(timeout=timeout_s)

    def advance_to(self, time_s: float) -> None:
        """Lets the world reach ``time_s`` (here: it does by itself)."""

    def timestamp(self) -> float:
        """A frame's stamp [s since 1970]."""
        return time.time()


class LockstepClock(Clock):
    """Simulated time that the host's waits move, running ``world`` (a callable taking the
    new time [s]) first; ``receive`` waits in steps of ``step_s``."""

    real_time = False

    def __init__(self, *, world: Callable[[float], None] | None = None, step_s: float) -> None:
        self.world = world
        self._step = step_s
        self._now = 0.0

    def now(self) -> float:
        return self._now

    def sleep(self, duration_s: float) -> None:
        self.advance_to(self._now + max(duration_s, 0.0))

    def advance_to(self, time_s: float) -> None:
        if time_s > self._now:
            self._now = time_s
        if self.world is not None:
            self.world(self._now)

    def receive(self, bus: can.BusABC, *, timeout_s: float) -> can.Message | None:
        end = self._now + max(timeout_s, 0.0)
        while True:
            message = bus.recv(timeout=0.0)
            if message is not None or self._now >= end:
                return message
            self.advance_to(min(self._now + self._step, end))

    def timestamp(self) -> float:
        return SIMULATED_EPOCH_S + self._now


class PacedClock(Clock):
    """The machine's time, with ``world`` run up to now at every wait (every
    ``step_s`` while ``receive`` waits for a frame)."""

    def __init__(self, *, world: Callable[[float], None] | None = None, step_s: float) -> None:
        self.world = world
        self._step = step_s
        self._origin = time.monotonic()
        self._origin_wall = time.time()

    def now(self) -> float:
        return time.monotonic() - self._origin

    def sleep(self, duration_s: float) -> None:
        super().sleep(duration_s)
        self.advance_to(self.now())

    def advance_to(self, time_s: float) -> None:
        """Runs the world up to now, whatever ``time_s`` (the wall clock does not wait for
        a cycle, and a cycle that is late stays late)."""
        if self.world is not None:
            self.world(self.now())

    def receive(self, bus: can.BusABC, *, timeout_s: float) -> can.Message | None:
        end = self.now() + max(timeout_s, 0.0)
        while True:
            self.advance_to(self.now())
            message = bus.recv(timeout=0.0)
            if message is not None or self.now() >= end:
                return message
            super().sleep(min(self._step, max(end - self.now(), 0.0)))

    def timestamp(self) -> float:
        """The wall time [s since 1970], on the clock's scale: the start's wall time plus
        the time since."""
        return self._origin_wall + self.now()


def first_cycle_time_s(clock: Clock, *, period_s: float) -> float:
    """When a run of control cycles every ``period_s`` starts on ``clock`` [s]: now, or on
    a simulated clock at its next whole period (the twin's drives run on that grid)."""
    now = clock.now()
    return now if clock.real_time else math.ceil(now / period_s - 1e-9) * period_s
