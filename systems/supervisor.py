"""The supervisor: a small process that stops the drivers when the host dies or freezes.

The drivers hold their last command forever (they have no watchdog), and SIGKILL, an
out-of-memory kill or a crash of the interpreter end the host before any ``finally``
runs; SIGSTOP, Ctrl-Z or a deadlock freeze it with the drivers still commanded. A
hardware run over a shared bus (``hardware.supervisor``, on by default for every
``!CanDriver`` bus but python-can's in-process ``virtual``) therefore starts this process
before the start-up. It opens its own handle on the same bus, follows the drivers'
feedback, and watches the host through a pipe, its standard input, on which the host
writes one byte at a time:

- ``A`` when it arms, then ``.`` every control cycle (the heartbeat), ``D`` when a fault
  has disarmed it (it stopped the drivers itself), ``R`` after its clean stop;
- while armed, no heartbeat for ``HEARTBEAT_TIMEOUT_S``: the host is frozen, and the
  supervisor runs the host's own stop (``RmdsHost.stop``: every driver that has
  reported held where it last was, speed cap 0, then every driver reset, and reset
  again while it still reports) and waits for the host to end;
- the pipe closes without ``R`` (the host died), or the host's process is gone: the same
  stop, and the supervisor exits. After ``R`` it exits without a frame (the host closes
  the pipe right after it).

An armed host must therefore cycle: ``HardwareInterface.enable_motion`` is followed by control
cycles, and a run ends with ``disable_motion`` or ``close`` before any long computation.

It runs in a session of its own and ignores SIGINT, SIGTERM, SIGHUP and SIGQUIT, so that
Ctrl-C in the terminal, or a service manager stopping every process of the host's group,
reaches only the host; SIGKILL ends it, and then the host latches a fault at its next
cycle.

``Supervisor`` is the host's handle (``start``, ``alive``, ``armed``, ``heartbeat``,
``disarmed``, ``release``); ``main`` is the process (``python -m systems.supervisor``),
which reads its configuration as one JSON line.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import can

from systems.rmds_host import RmdsHost
from systems.rmds_protocol import Address

# How long the host waits for the supervisor's bus to open [s].
READY_TIMEOUT_S = 10.0
# The supervisor's loop period: how soon it acts after the host died [s].
_POLL_S = 0.005
# An armed host that sends no heartbeat for this long is frozen [s]: ten times the
# hardware's 50 ms deadline, longer than any garbage collection.
HEARTBEAT_TIMEOUT_S = 0.5


@dataclass(frozen=True)
class SupervisorConfig:
    """What the supervisor needs: the bus (python-can's arguments) and the drivers."""

    interface: str
    channel: str
    bitrate: int
    addresses: list[tuple[int, int]]  # (group, number) of every driver
    current_limits_mA: list[int]  # the holds' current caps, one per driver
    feedback_period_s: float
    host_pid: int


class Supervisor:
    """The host's handle on its supervisor process."""

    def __init__(self, process: subprocess.Popen) -> None:
        self._process = process
        self._stdin = process.stdin.fileno()
        self._released = False

    @classmethod
    def start(
        cls,
        *,
        interface: str,
        channel: str,
        bitrate: int,
        addresses: Sequence[Address],
        current_limits_mA: Sequence[int],
        feedback_period_s: float,
    ) -> Supervisor:
        """Starts the process and waits until its bus is open; RuntimeError when it is not
        within ``READY_TIMEOUT_S``."""
        config = SupervisorConfig(
            interface=interface,
            channel=channel,
            bitrate=bitrate,
            addresses=[(a.group, a.number) for a in addresses],
            current_limits_mA=[int(c) for c in current_limits_mA],
            feedback_period_s=feedback_period_s,
            host_pid=os.getpid(),
        )
        process = subprocess.Popen(
            [sys.executable, "-m", "systems.supervisor"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            start_new_session=True,
        )
        supervisor = cls(process)
        try:
            process.stdin.write((json.dumps(asdict(config)) + "\n").encode())
            process.stdin.flush()
            os.set_blocking(supervisor._stdin, False)
            ready, _, _ = select.select([process.stdout], [], [], READY_TIMEOUT_S)
            line = process.stdout.readline() if ready else b""
            if line.strip() != b"ready":
                reason = line.decode(errors="replace").strip() or "no answer"
                raise RuntimeError(f"the supervisor process did not start: {reason}")
        except BaseException:
            supervisor.kill()
            raise
        return supervisor

    def alive(self) -> bool:
        return self._process.poll() is None

    def armed(self) -> None:
        """The host armed: heartbeats follow."""
        self._write(b"A")

    def heartbeat(self) -> None:
        """One control cycle ran."""
        self._write(b".")

    def disarmed(self) -> None:
        """A fault disarmed the host, which stopped the drivers: no heartbeats follow."""
        self._write(b"D")

    def release(self) -> None:
        """The host has stopped the drivers itself: the supervisor exits without a frame."""
        if self._released:
            return
        self._write(b"R")
        self._released = True
        try:
            self._process.stdin.close()
            self._process.wait(timeout=5.0)
        except (OSError, subprocess.TimeoutExpired):
            self.kill()
        self._process.stdout.close()

    def _write(self, message: bytes) -> None:
        """Never blocks the control cycle: a full pipe or a dead supervisor drops the byte
        (``alive`` tells the host the supervisor is gone)."""
        if self._released:
            return
        with contextlib.suppress(OSError):
            os.write(self._stdin, message)

    def kill(self) -> None:
        """Ends the process at once (a supervisor that never became ready)."""
        self._released = True
        self._process.kill()
        self._process.wait()
        for pipe in (self._process.stdin, self._process.stdout):
            with contextlib.suppress(OSError):
                pipe.close()


def main() -> int:
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT):
        signal.signal(signum, signal.SIG_IGN)
    config = SupervisorConfig(**json.loads(sys.stdin.buffer.readline()))
    try:
        bus = can.Bus(interface=config.interface, channel=config.channel, bitrate=config.bitrate)
    except Exception as error:
        print(f"cannot open the bus: {error}", flush=True)
        return 1
    host = RmdsHost(bus=bus, addresses=[Address(group=g, number=n) for g, n in config.addresses])
    host.feedback_period_s = config.feedback_period_s
    print("ready", flush=True)
    stdin = sys.stdin.buffer.fileno()
    armed = released = False
    beat = time.monotonic()

    def stop(why: str) -> None:
        host.stop(current_limits_mA=config.current_limits_mA)
        refused = [f.reason for f in host.faults if "not sent" in f.reason]
        print(
            f"vdscsm supervisor: the host (pid {config.host_pid}) {why}: held and reset"
            f" {len(config.addresses)} drivers" + (f" ({'; '.join(refused)})" if refused else ""),
            file=sys.stderr,
            flush=True,
        )

    try:
        while True:
            try:
                host.poll(timeout_s=_POLL_S)
            except Exception:  # a bus that fails now may still take the stop's frames
                time.sleep(_POLL_S)
            host.faults.clear()  # the host's commands and the drivers' faults: not ours
            readable, _, _ = select.select([stdin], [], [], 0.0)
            if readable:
                chunk = os.read(stdin, 4096)
                if not chunk:
                    break
                for byte in chunk:
                    if byte in b"A.":
                        armed, beat = True, time.monotonic()
                    elif byte == ord("D"):
                        armed = False
                    elif byte == ord("R"):
                        armed, released = False, True
            if os.getppid() != config.host_pid:
                break
            silent_s = time.monotonic() - beat
            if armed and silent_s > HEARTBEAT_TIMEOUT_S:
                armed = False
                stop(f"sent no heartbeat for {silent_s:.2f} s (frozen or stalled)")
        if not released:
            stop("ended without stopping the drivers")
    finally:
        bus.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
