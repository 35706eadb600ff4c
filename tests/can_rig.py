"""The CAN test rig: simulated RMDS drivers on a fresh python-can ``virtual`` channel, or
the prototype's drivers on a real bus, by configuration alone (the style of python-can's
``back2back_test.py``).

To rerun the CAN tests on the prototype, set

    VDSCSM_CAN_INTERFACE=socketcan VDSCSM_CAN_CHANNEL=can0 [VDSCSM_CAN_BITRATE=1000000]

with the drivers at the default addresses (group 0, numbers 1 to 7) and the arm free to
move a few millimetres. The tests that inject faults into the simulated drivers are then
skipped (``simulated_only``); every other test runs unchanged, against the real drivers.
The observer is a second bus on the same channel that sees every frame of the host and of
the drivers (socketcan delivers frames to every socket on the interface).
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterator
from dataclasses import dataclass

import can
import numpy as np
import pytest

from systems.clock import Clock
from systems.hardware import HardwareInterface, rmds_addresses, simulated_drivers
from systems.lab_logs import FrameLog
from systems.rmds_host import RmdsHost
from systems.rmds_protocol import Address, Frame, FrameError, decode
from systems.rmds_simulator import SimulatedRmds
from vdscsm_drake.params import Params, SimulatedDrivers, load_params

INTERFACE = os.environ.get("VDSCSM_CAN_INTERFACE", "virtual")
REAL_BUS = INTERFACE != "virtual"
simulated_only = pytest.mark.skipif(
    REAL_BUS, reason="injects faults into the simulated drivers (VDSCSM_CAN_INTERFACE is set)"
)
# The simulated drivers reset in 50 ms, so the host may wait 60 ms; real ones need 0.5 s.
STARTUP_WAIT_S = 0.5 if REAL_BUS else 0.06
SIMULATED_RESET_S = 0.05


def rig_params(*overrides: str) -> Params:
    """The prototype's parameters with the rig's start-up waits and, for the tests that are
    not about them, watchdog and deadline limits that a busy CI machine does not trip."""
    bus = "" if REAL_BUS else f"bus: !SimulatedDrivers {{reset_time_s: {SIMULATED_RESET_S}}}, "
    return load_params(
        overrides=[
            f"hardware: {{{bus}startup_wait_s: {STARTUP_WAIT_S}, feedback_timeout_s: 0.3,"
            " deadline_s: 0.5}",
            *overrides,
        ]
    )


@dataclass
class Rig:
    params: Params
    addresses: list[Address]
    channel: str
    simulator: SimulatedRmds | None
    observer: can.BusABC
    # The host's clock: None, the machine's (the drivers in their thread); or the
    # simulated drivers' lockstep clock (``lockstep_rig_on``: always a virtual bus).
    clock: Clock | None = None

    def bus(self) -> can.BusABC:
        if REAL_BUS and self.clock is None:
            bitrate = int(os.environ.get("VDSCSM_CAN_BITRATE", "1000000"))
            return can.Bus(interface=INTERFACE, channel=self.channel, bitrate=bitrate)
        lockstep = self.clock is not None
        return can.Bus(interface="virtual", channel=self.channel, preserve_timestamps=lockstep)

    def host(self, *, addresses: list[Address] | None = None) -> RmdsHost:
        return RmdsHost(bus=self.bus(), addresses=addresses or self.addresses, clock=self.clock)

    def interface(self, params: Params | None = None, *, frame_log: FrameLog | None = None):
        """A connected HardwareInterface on the rig (the caller closes it)."""
        host = RmdsHost(
            bus=self.bus(), addresses=self.addresses, on_frame=frame_log, clock=self.clock
        )
        interface = HardwareInterface(params=params or self.params, host=host, frame_log=frame_log)
        interface.connect()
        return interface

    def observed(self) -> list[tuple[float, Frame]]:
        """Every RMDS frame the observer has seen since the last call, (bus time, frame)."""
        frames = []
        message = self.observer.recv(timeout=0.0)
        while message is not None:
            if not message.is_error_frame:
                with contextlib.suppress(FrameError):
                    frames.append((message.timestamp, decode(message.arbitration_id, message.data)))
            message = self.observer.recv(timeout=0.0)
        return frames


@pytest.fixture
def rig() -> Iterator[Rig]:
    params = rig_params()
    addresses = rmds_addresses(params)
    channel = os.environ.get("VDSCSM_CAN_CHANNEL", "can0") if REAL_BUS else uuid.uuid4().hex
    simulator = None
    if not REAL_BUS:
        simulator = simulated_drivers(
            params,
            addresses=addresses,
            channel=channel,
            config=SimulatedDrivers(reset_time_s=SIMULATED_RESET_S, physics="quasi-static"),
            threaded=True,
        )
    rig = Rig(
        params=params, addresses=addresses, channel=channel, simulator=simulator, observer=None
    )
    rig.observer = rig.bus()
    yield rig
    rig.observer.shutdown()
    if simulator is not None:
        simulator.close()


@contextlib.contextmanager
def lockstep_rig_on() -> Iterator[Rig]:
    """The rig on simulated time: the drivers (quasi-static) run whenever the host's
    lockstep clock moves, so that every latch time is exact and reproducible."""
    params = rig_params()
    addresses = rmds_addresses(params)
    channel = uuid.uuid4().hex
    simulator = simulated_drivers(
        params,
        addresses=addresses,
        channel=channel,
        config=SimulatedDrivers(reset_time_s=SIMULATED_RESET_S, physics="quasi-static"),
    )
    rig = Rig(
        params=params,
        addresses=addresses,
        channel=channel,
        simulator=simulator,
        observer=None,
        clock=simulator.clock,
    )
    rig.observer = rig.bus()
    try:
        yield rig
    finally:
        rig.observer.shutdown()
        simulator.close()


def run_cycles(
    interface: HardwareInterface,
    *,
    duration_s: float,
    period_s: float = 0.01,
    payout_targets_m: np.ndarray | None = None,
) -> None:
    """Control cycles at ``period_s`` for ``duration_s`` of the interface's clock, to
    ``payout_targets_m`` (default: the start-up pose)."""
    end = interface.clock.now() + duration_s
    while interface.clock.now() < end - 1e-9:
        one_cycle(interface, period_s=period_s, payout_targets_m=payout_targets_m)


def one_cycle(
    interface: HardwareInterface,
    *,
    period_s: float = 0.01,
    payout_targets_m: np.ndarray | None = None,
    screw_motor_speed_rad_per_s: float = 0.0,
) -> None:
    """One control cycle on time, then a wait of ``period_s`` (on the interface's clock)."""
    targets = interface.initial_payouts_m if payout_targets_m is None else payout_targets_m
    interface.cycle(
        time_s=0.0,
        payout_targets_m=targets,
        screw_motor_speed_rad_per_s=screw_motor_speed_rad_per_s,
        period_s=period_s,
        lateness_s=0.0,
    )
    interface.clock.sleep(period_s)
