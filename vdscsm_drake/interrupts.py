"""Stop signals: one exception for all of them, and stops that no signal can cut short.

SIGINT (Ctrl-C), SIGTERM, SIGHUP (the terminal closed) and SIGQUIT (Ctrl-\\) raise
``Interrupted``, a ``KeyboardInterrupt`` that carries the shell's exit code (128 + the
signal number), so that every one of them runs the same ``finally`` blocks: the CLI
installs the handler for its whole run (``handled_signals``), the hardware when it starts
(``install``; a signal whose handler is not Python's default, one ignored under ``nohup``
or a handler of the caller's own, is left alone).

Inside ``deferred()`` (every stop of the drivers, and every bus call of the host and of
the simulated drivers) the same handler only records the signal: Python runs signal
handlers in the main thread, whichever thread the kernel delivered the signal to, so the
handler is the one place that sees every signal, and the handlers never change while a
stop runs. When the outermost deferral ends, the first recorded signal is raised as
``Interrupted``, unless an exception is already on its way out. Deferral works in the
main thread only; elsewhere it changes nothing. SIGKILL and a power loss cannot be
caught: ``systems.supervisor`` covers those."""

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


_depth = 0
# The stop signals recorded in the current (or the last) deferral, in order.
received: list[int] = []
# The stop signals the handler raised since it was installed, in order (``interrupt_behind``).
raised: list[int] = []


def _handle(signum: int, frame: object) -> None:
    if _depth:
        received.append(signum)
        return
    raised.append(signum)
    raise Interrupted(signum)


def interrupt_behind(error: BaseException) -> Interrupted | None:
    """The stop signal that ``error`` stands for, or None. A handler runs between any two
    bytecodes, also those of Python code that a native layer calls, and such a layer may
    turn the ``Interrupted`` raised there into an error of its own (pybind11's argument
    conversion reports a TypeError, numba's runtime a SystemError): so once the handler has
    raised, whatever error ends the command is that signal's. A ``KeyboardInterrupt`` of
    Python's own handler is SIGINT."""
    if isinstance(error, Interrupted):
        return error
    if raised:
        return Interrupted(raised[0])
    if isinstance(error, KeyboardInterrupt):
        return Interrupted(signal.SIGINT)
    return None


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextmanager
def handled_signals() -> Iterator[None]:
    """Inside the block every stop signal raises ``Interrupted`` (main thread only)."""
    if not _main_thread():
        yield
        return
    raised.clear()
    previous = {signum: signal.signal(signum, _handle) for signum in STOP_SIGNALS}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def install() -> None:
    """The handler for every stop signal that still has Python's default one (main thread
    only): the hardware calls it when it starts, so that SIGTERM, SIGHUP and SIGQUIT too
    run a script's ``finally`` blocks and ``with`` exits instead of killing it."""
    if not _main_thread():
        return
    for signum in STOP_SIGNALS:
        if signal.getsignal(signum) in (signal.SIG_DFL, signal.default_int_handler):
            signal.signal(signum, _handle)


class _Deferral:
    """The block of ``deferred``: a class, not a generator (it runs around every bus call of
    the control loop)."""

    __slots__ = ("_active", "_install")

    def __init__(self, *, install_handler: bool) -> None:
        self._install = install_handler
        self._active = False

    def __enter__(self) -> None:
        global _depth
        self._active = _main_thread()
        if not self._active:
            return
        if _depth == 0:
            if self._install:
                install()
            received.clear()
        _depth += 1

    def __exit__(self, error_type: type | None, error: object, traceback: object) -> bool:
        global _depth
        if not self._active:
            return False
        _depth -= 1
        if _depth == 0 and received and error_type is None:
            raise Interrupted(received[0])
        return False


def deferred(*, install_handler: bool = True) -> _Deferral:
    """Stop signals are recorded inside the block, then the first is raised (see the
    module docstring); nested blocks share the outermost one's record.

    ``install_handler`` False leaves the handlers as they are (``install`` reads every
    stop signal's handler, about 15 us): for the bus calls of the host and the simulated
    drivers, which run many times a control cycle under the CLI's or the hardware's
    handler, so that a signal never stops python-can halfway (its ``virtual`` bus would
    keep a queue's lock, and the stop's frames would wait for it forever)."""
    return _Deferral(install_handler=install_handler)
