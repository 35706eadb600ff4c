"""Every way a lab run can be ended from outside stops every driver: SIGINT, a second
SIGINT during the stop, SIGTERM, SIGHUP, SIGQUIT (the host's own stop), and SIGKILL (the
supervisor's). The host, the simulated drivers and a bus observer are three processes
on a ``udp_loopback`` channel, a real socket transport between processes."""

import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import can
import pytest

from systems.hardware import rmds_addresses
from systems.rmds_protocol import FrameError, Function, decode
from vdscsm_drake.params import load_params

ROOT = Path(__file__).resolve().parent.parent
ADDRESSES = rmds_addresses(load_params())


class Observer(can.Listener):
    """Every RMDS frame on the channel, with the time it was seen (a thread drains the
    socket so that no frame is lost)."""

    def __init__(self, channel: str) -> None:
        self.bus = can.Bus(interface="udp_loopback", channel=channel)
        self.frames: list[tuple[float, object]] = []
        self._lock = threading.Lock()
        self.notifier = can.Notifier(self.bus, [self])

    def on_message_received(self, msg: can.Message) -> None:
        try:
            frame = decode(msg.arbitration_id, bytes(msg.data))
        except FrameError:
            return
        with self._lock:
            self.frames.append((time.monotonic(), frame))

    def since(self, start_s: float) -> list:
        with self._lock:
            return [f for t, f in self.frames if t >= start_s]

    def close(self) -> None:
        self.notifier.stop()
        self.bus.shutdown()


def _moving(frames) -> bool:
    return any(
        f.function is Function.CURRENT_VELOCITY_POSITION and f.value("velocity_limit_rpm") > 0
        for f in frames
    )


@pytest.fixture
def lab():
    channel = f"239.74.{random.randint(0, 255)}.{random.randint(1, 254)}"
    drivers = subprocess.Popen(
        [sys.executable, str(ROOT / "tests" / "driver_process.py"), channel],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    assert drivers.stdout.readline().strip() == "ready"
    observer = Observer(channel)
    bus = f"!CanDriver {{interface: udp_loopback, channel: '{channel}'}}"
    host = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "vdscsm_drake",
            "lab",
            "--arm",
            "--set",
            # The watchdogs relaxed for a busy machine, where the drivers' process is slow
            # to answer (feedback 100-250 ms old): this test is about the stop, and the
            # controller moves the arm from its first cycle (it lifts the sag).
            f"hardware={{bus: {bus}, startup_wait_s: 0.06, feedback_timeout_s: 0.3,"
            " deadline_s: 0.5, stale_feedback_frames: 100}",
            "--set",
            "lab={steps: [{duration_s: 60}]}",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    deadline = time.monotonic() + 60.0
    while not _moving(observer.since(0.0)) and time.monotonic() < deadline:
        assert host.poll() is None, host.communicate()
        time.sleep(0.02)
    assert _moving(observer.since(0.0)), "the run never armed"
    time.sleep(0.2)
    yield host, observer
    observer.close()
    drivers.stdin.close()
    drivers.wait(timeout=10)
    if host.poll() is None:
        host.kill()


def _stopped_every_driver(frames) -> None:
    """Every driver held (speed cap 0, no motion after) and then reset."""
    for address in ADDRESSES:
        mine = [f for f in frames if f.address == address]
        holds = [
            i
            for i, f in enumerate(mine)
            if f.function is Function.CURRENT_VELOCITY_POSITION
            and f.value("velocity_limit_rpm") == 0
        ]
        resets = [i for i, f in enumerate(mine) if f.function is Function.RESET]
        assert holds and resets, f"{address}: holds {len(holds)}, resets {len(resets)}"
        assert holds[0] < resets[0]
        after = mine[holds[0] :]
        assert not _moving(after), f"{address}: a motion command after the hold"


@pytest.mark.slow  # 7 cases, each starting a lab run in its own process: about 40 s
@pytest.mark.parametrize(
    ("signals", "code"),
    [
        ((signal.SIGINT,), 130),
        ((signal.SIGINT, 0.002, signal.SIGINT), 130),
        ((signal.SIGINT, 0.006, signal.SIGINT), 130),
        ((signal.SIGINT, 0.015, signal.SIGINT), 130),
        ((signal.SIGTERM,), 143),
        ((signal.SIGHUP,), 129),
        ((signal.SIGQUIT,), 131),
    ],
    ids=[
        "SIGINT",
        "second SIGINT after 2 ms",
        "second SIGINT after 6 ms",
        "second SIGINT after 15 ms",
        "SIGTERM",
        "SIGHUP",
        "SIGQUIT",
    ],
)
def test_a_stop_signal_holds_and_resets_every_driver(lab, signals, code) -> None:
    """A second Ctrl-C a few ms after the first lands inside the stop (the issue saw one
    of 13 runs cut short at 6 ms)."""
    host, observer = lab
    sent = time.monotonic()
    for step in signals:
        if isinstance(step, float):
            time.sleep(step)
        else:
            host.send_signal(step)
    _, err = host.communicate(timeout=30)
    assert host.returncode == code, err
    assert "Traceback" not in err
    assert "interrupted" in err
    if signals[1:2] == (0.015,):
        # 15 ms: the second signal arrived, and was either recorded inside the stop
        # (about 35 ms) or raised on the way to it; the drivers are stopped either way.
        seen = ("1 more stop signals while stopping: ignored", "vdscsm: interrupted (SIGINT)")
        assert any(words in err for words in seen), err
    time.sleep(0.1)
    frames = observer.since(sent)
    _stopped_every_driver(frames)
    # The host stopped them itself: the supervisor was released and sent nothing.
    assert "vdscsm supervisor" not in err
    holds = [
        f
        for f in frames
        if f.function is Function.CURRENT_VELOCITY_POSITION and f.value("velocity_limit_rpm") == 0
    ]
    assert len(holds) == len(ADDRESSES)


def test_sigkill_is_covered_by_the_supervisor(lab) -> None:
    host, observer = lab
    sent = time.monotonic()
    os.kill(host.pid, signal.SIGKILL)
    _, err = host.communicate(timeout=30)  # the supervisor holds stderr until it is done
    assert host.returncode == -signal.SIGKILL
    assert "vdscsm supervisor: the host" in err and "held and reset 7 drivers" in err
    time.sleep(0.1)
    _stopped_every_driver(observer.since(sent))


def test_sigstop_is_covered_by_the_supervisor(lab) -> None:
    """A frozen host (SIGSTOP, like Ctrl-Z or a deadlock) sends no heartbeat: the
    supervisor stops the drivers while the host is still there."""
    host, observer = lab
    sent = time.monotonic()
    os.kill(host.pid, signal.SIGSTOP)
    try:
        time.sleep(1.5)
        _stopped_every_driver(observer.since(sent))
    finally:
        os.kill(host.pid, signal.SIGKILL)
        os.kill(host.pid, signal.SIGCONT)
        _, err = host.communicate(timeout=30)
    assert "sent no heartbeat" in err
