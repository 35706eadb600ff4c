"""The supervisor: a small process that stops the drivers when the host dies uncleanly.

The drivers hold their last command forever (they have no watchdog), and SIGKILL, an
out-of-memory kill or a crash of the interpreter end the host before any ``finally``
runs. A hardware run over a shared bus (``hardware.supervisor``, on by default for every
``!CanDriver`` bus but python-can's in-process ``virtual``) therefore starts this process
before the start-up. It opens its own handle on the same bus, follows the drivers'
feedback, and watches the host through a pipe, its standard input:

- the host writes ``released`` after its own stop (every driver held and reset): the
  supervisor then exits without a frame;
- the pipe closes without ``released`` (the host died), or the host's process is gone:
  the supervisor runs the host's own stop (``RmdsHost.stop``: every driver that has
  reported held where it last was, speed cap 0, then every driver reset, and reset again
  while it still reports), says so on stderr, and exits.

It runs in a session of its own, so that Ctrl-C in the terminal reaches only the host.

``Supervisor`` is the host's handle (``start``, ``alive``, ``release``); ``main`` is the
process (``python -m systems.supervisor``), which reads its configuration as one JSON line.
"""

from __future__ import annotations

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

    def release(self) -> None:
        """The host has stopped the drivers itself: the supervisor exits without a frame."""
        if self._released:
            return
        self._released = True
        try:
            self._process.stdin.write(b"released\n")
            self._process.stdin.close()
            self._process.wait(timeout=5.0)
        except (OSError, subprocess.TimeoutExpired):
            self.kill()

    def kill(self) -> None:
        """Ends the process at once (a supervisor that never became ready)."""
        self._released = True
        self._process.kill()
        self._process.wait()


def main() -> int:
    for signum in (signal.SIGINT, signal.SIGHUP):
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
    released = False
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
                released = released or b"released" in chunk
                if not chunk:
                    break
            if os.getppid() != config.host_pid:
                break
        if not released:
            host.stop(current_limits_mA=config.current_limits_mA)
            refused = [f.reason for f in host.faults]
            print(
                f"vdscsm supervisor: the host (pid {config.host_pid}) ended without stopping"
                f" the drivers: held and reset {len(config.addresses)} drivers"
                + (f" ({'; '.join(refused)})" if refused else ""),
                file=sys.stderr,
                flush=True,
            )
    finally:
        bus.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
