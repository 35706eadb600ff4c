"""``vdscsm_drake.interrupts``: every stop signal is one exception with its exit code, and
a deferral records signals (whoever handles them otherwise) and delivers the first one
again when it ends."""

import os
import signal
import subprocess
import sys
import time
import uuid

import can
import pytest

from systems.rmds_host import RmdsHost
from systems.rmds_protocol import Address
from vdscsm_drake import interrupts
from vdscsm_drake.interrupts import Interrupted, deferred, handled_signals


def _let_handlers_run() -> None:
    """Gives a pending signal's handler its turn: the main thread returns to the
    interpreter loop from sleeps (a busy loop of bytecodes was not always enough on a
    loaded CI machine, where another thread held the GIL)."""
    for _ in range(20):
        time.sleep(0.001)


@pytest.mark.parametrize(
    ("signum", "code"),
    [(signal.SIGINT, 130), (signal.SIGTERM, 143), (signal.SIGHUP, 129), (signal.SIGQUIT, 131)],
)
def test_each_stop_signal_raises_interrupted_with_its_exit_code(signum, code) -> None:
    before = signal.getsignal(signum)
    with pytest.raises(Interrupted) as raised, handled_signals():
        os.kill(os.getpid(), signum)
        _let_handlers_run()
    assert raised.value.exit_code == code
    assert signal.getsignal(signum) is before  # the previous handler is back


def test_a_deferred_signal_is_recorded_then_delivered_again() -> None:
    reached_the_end = False
    with pytest.raises(Interrupted) as raised, handled_signals(), deferred():
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGINT)
        _let_handlers_run()
        assert interrupts.received[0] == signal.SIGTERM  # recorded, not raised
        reached_the_end = True
    assert reached_the_end and raised.value.signum == signal.SIGTERM
    assert interrupts.received == [signal.SIGTERM, signal.SIGINT]


def test_deferral_works_without_the_cli_handlers_too() -> None:
    """In a script or a notebook (Python's own SIGINT handler) the block is not cut short
    either, and the signal comes as a KeyboardInterrupt after it."""
    reached_the_end = False
    with pytest.raises(KeyboardInterrupt), deferred():
        os.kill(os.getpid(), signal.SIGINT)
        _let_handlers_run()
        with deferred():  # nested: the outermost one raises
            _let_handlers_run()
        reached_the_end = True
    assert reached_the_end
    assert interrupts.received == [signal.SIGINT]


def test_a_stop_signal_during_a_bus_call_comes_after_it() -> None:
    """The host's frames leave whole: a signal that arrives while python-can sends one is
    raised after the send (a signal raised inside the ``virtual`` bus's queue could keep
    its lock, and every later frame, the stop's too, would wait for it forever)."""
    channel = uuid.uuid4().hex
    bus, driver = (can.Bus(interface="virtual", channel=channel) for _ in range(2))
    host = RmdsHost(bus=bus, addresses=[Address(group=0, number=1)])
    send = bus.send

    def signalled_send(message: can.Message, timeout: float | None = None) -> None:
        os.kill(os.getpid(), signal.SIGINT)
        _let_handlers_run()  # the handler runs here, inside python-can's send
        send(message, timeout)

    bus.send = signalled_send
    try:
        with pytest.raises(Interrupted), handled_signals():
            host.command(positions_qc=[0], current_limits_mA=[100], velocity_limits_rpm=[0])
        frame = driver.recv(timeout=1.0)
        assert frame is not None and frame.arbitration_id == 0x019  # the frame went out
        assert interrupts.received == [signal.SIGINT]
    finally:
        bus.shutdown()
        driver.shutdown()


def test_a_signal_the_caller_ignores_stays_ignored() -> None:
    """Under nohup SIGHUP is ignored: the hardware does not take it over."""
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        with deferred():
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGHUP)
            _let_handlers_run()
        assert interrupts.received == []
    finally:
        signal.signal(signal.SIGHUP, previous)


@pytest.mark.parametrize(
    ("argv", "started"),
    [
        (["simulate", "--duration", "600"], "simulating:"),
        (["reproduce", "--out", "{tmp}/figures"], "[1/"),
    ],
)
def test_ctrl_c_in_a_long_command_is_one_line_and_130(argv, started, tmp_path) -> None:
    """The newcomer's Ctrl-C: once the command shows progress, SIGINT ends it with one
    line (no traceback) and exit 130."""
    command = [sys.executable, "-m", "vdscsm_drake", *(a.format(tmp=tmp_path) for a in argv)]
    process = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=tmp_path
    )
    seen = ""
    try:
        while started not in seen:  # progress is written as it goes; wait for the first
            character = process.stderr.read(1)
            assert character, f"the command ended before it showed progress: {seen!r}"
            seen += character
        process.send_signal(signal.SIGINT)
        rest = process.stderr.read()
        code = process.wait(timeout=60)
    finally:
        process.kill()
        process.wait()
    assert code == 130
    assert rest.rstrip().splitlines()[-1] == "vdscsm: interrupted (SIGINT)"  # a line of its own
    assert "Traceback" not in seen + rest


def test_an_interrupt_that_a_native_layer_wrapped_is_still_the_interrupt(monkeypatch) -> None:
    """pybind11 reports an Interrupted raised inside its argument conversion as a TypeError,
    numba's runtime as a SystemError: once the handler has raised, the error is the signal."""
    monkeypatch.setattr(interrupts, "raised", [])
    assert interrupts.interrupt_behind(TypeError("incompatible function arguments")) is None
    assert interrupts.interrupt_behind(KeyboardInterrupt()).exit_code == 130
    sigterm = Interrupted(signal.SIGTERM)
    assert interrupts.interrupt_behind(sigterm) is sigterm
    monkeypatch.setattr(interrupts, "raised", [signal.SIGHUP])
    wrapped = interrupts.interrupt_behind(SystemError("returned a result with an exception set"))
    assert wrapped is not None and wrapped.exit_code == 128 + signal.SIGHUP
