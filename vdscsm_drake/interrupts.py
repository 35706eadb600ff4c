"""Stop signals: one exception for all of them, and a deferral while motors may move.

- ``handled_signals`` (the CLI) turns SIGINT (Ctrl-C), SIGTERM, SIGHUP (the terminal
  closed) and SIGQUIT (Ctrl-\\) into ``Interrupted``, a ``KeyboardInterrupt`` that carries
  the shell's exit code (128 + the signal number), so that every one of them runs the same
  ``finally`` blocks.
- ``deferred`` (the hardware, from arming to the end of its stop, and around every stop)
  records those signals instead, whatever handler was installed before (the CLI's, or
  Python's default in a script or a notebook). Python runs signal handlers in the main
  thread, whichever thread the kernel delivered the signal to, so the handler is the one
  place that sees every signal: no signal can land between a motion command and the
  stop. The hardware turns a recorded signal into a latched fault at its next control
  cycle. When the outermost deferral ends, the handlers from before it are back and the
  first recorded signal is delivered again (``signal.raise_signal``): ``Interrupted``
  under the CLI, ``KeyboardInterrupt`` or the signal's default action elsewhere.

Deferral works in the main thread only; elsewhere it changes nothing. SIGKILL and a power
loss cannot be caught: ``systems.supervisor`` covers those.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

_NAMES = ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
STOP_SIGNALS = tuple(getattr(signal, name) for name in _NAMES if hasattr(signal, name))


class Interrupted(KeyboardInterrupt):
    """A stop signal; ``exit_code`` is what a shell reports for it (130 for Ctrl-C)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.exit_code = 128 + signum


def _raise(signum: int, frame: object) -> None:
    raise Interrupted(signum)


@contextmanager
def handled_signals() -> Iterator[None]:
    """Inside the block every stop signal raises ``Interrupted`` (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signum: signal.signal(signum, _raise) for signum in STOP_SIGNALS}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


_depth = 0
_before: dict[int, object] = {}
# The stop signals recorded in the current (or the last) deferral, in order.
received: list[int] = []


def _record(signum: int, frame: object) -> None:
    received.append(signum)


def pending() -> int | None:
    """The first stop signal recorded in the current deferral, or None."""
    return received[0] if _depth and received else None


@contextmanager
def deferred() -> Iterator[None]:
    """Stop signals are recorded inside the block (see the module docstring); nested
    blocks share the outermost one's record."""
    global _depth
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if _depth == 0:
        received.clear()
        _before.update({signum: signal.signal(signum, _record) for signum in STOP_SIGNALS})
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        if _depth == 0:
            for signum, handler in _before.items():
                signal.signal(signum, handler)
            _before.clear()
            if received:
                signal.raise_signal(received[0])
