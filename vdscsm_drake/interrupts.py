"""Stop signals as one exception, and a shield that no signal can cut short.

``handled_signals`` turns SIGINT (Ctrl-C), SIGTERM, SIGHUP (the terminal closed) and
SIGQUIT (Ctrl-\\) into ``Interrupted``, a ``KeyboardInterrupt`` that carries the shell's
exit code (128 + the signal number), so that every one of them runs the same ``finally``
blocks. Inside ``shielded()`` (the hardware's stop) a signal is only recorded: Python runs
signal handlers in the main thread, whichever thread the kernel delivered the signal to,
so the handler itself is the one place that sees every signal. A signal recorded inside
the shield is raised when the shield ends, unless an exception is already on its way out.
Only the first stop signal is raised at all: later ones are recorded, so that a second
Ctrl-C cannot cut the way out (the ``finally`` blocks before the shield) short.

SIGKILL and a power loss cannot be caught: ``systems.supervisor`` covers those.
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


_shield_depth = 0
_pending: list[int] = []
_raised = False  # a stop signal has been raised already: later ones change nothing


def _raise_or_record(signum: int, frame: object) -> None:
    global _raised
    if _shield_depth or _raised:
        _pending.append(signum)
        return
    _raised = True
    raise Interrupted(signum)


@contextmanager
def handled_signals() -> Iterator[None]:
    """Inside the block every stop signal raises ``Interrupted`` (main thread only;
    elsewhere the block changes nothing)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    global _raised
    _raised = False
    _pending.clear()
    previous = {signum: signal.signal(signum, _raise_or_record) for signum in STOP_SIGNALS}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


@contextmanager
def shielded() -> Iterator[None]:
    """Inside the block stop signals are recorded, not raised; the first one recorded is
    raised as ``Interrupted`` when the outermost shield ends without an exception, unless
    a stop signal was raised before (the program is already on its way out)."""
    global _shield_depth, _raised
    _shield_depth += 1
    failed = False
    try:
        yield
    except BaseException:
        failed = True
        raise
    finally:
        _shield_depth -= 1
        if _shield_depth == 0 and _pending:
            signum = _pending[0]
            _pending.clear()
            if not (failed or _raised):
                _raised = True
                raise Interrupted(signum)
