"""The supervisor process and the udp_loopback bus: a host that freezes, a stop the bus
refused, a supervisor that dies, and online checks on an interface that echoes."""

import os
import random
import signal
import time
import uuid

import can
import pytest

from systems.hardware import open_hardware, rmds_addresses, simulated_drivers
from systems.rmds_host import RmdsHost
from systems.rmds_protocol import Function
from tests.can_rig import run_cycles
from tests.test_signals import Observer, _stopped_every_driver
from vdscsm_drake.params import SimulatedDrivers, load_params


@pytest.fixture
def bus_rig():
    """Simulated drivers on a fresh udp_loopback channel, the parameters of a host that
    reaches them through !CanDriver (so with a supervisor), and an observer."""
    channel = f"239.75.{random.randint(0, 255)}.{random.randint(1, 254)}"
    params = load_params(
        overrides=[
            f"hardware: {{bus: !CanDriver {{interface: udp_loopback, channel: '{channel}'}},"
            " startup_wait_s: 0.06, feedback_timeout_s: 0.3, deadline_s: 0.5}"
        ]
    )
    drivers = simulated_drivers(
        params,
        addresses=rmds_addresses(params),
        channel=channel,
        interface="udp_loopback",
        config=SimulatedDrivers(reset_time_s=0.05, physics="quasi-static"),
        threaded=True,
    )
    observer = Observer(channel)
    yield params, drivers, observer, channel
    observer.close()
    drivers.close()


def test_a_frozen_host_is_stopped_by_the_supervisor(bus_rig) -> None:
    """SIGSTOP (or Ctrl-Z, a deadlock): no heartbeat, and the supervisor stops the drivers
    within HEARTBEAT_TIMEOUT_S and the stop."""
    params, _, observer, _ = bus_rig
    interface = open_hardware(params)
    try:
        interface.enable_motion()
        run_cycles(interface, duration_s=0.2)
        frozen = time.monotonic()
        time.sleep(1.0)  # the host's thread stops cycling: as frozen as SIGSTOP makes it
        _stopped_every_driver(observer.since(frozen))
        holds = [
            t
            for t, f in observer.frames
            if t >= frozen
            and f.function is Function.CURRENT_VELOCITY_POSITION
            and f.value("velocity_limit_rpm") == 0
        ]
        assert min(holds) - frozen <= 0.5 + 0.3  # the heartbeat timeout, then its stop
    finally:
        interface.close()


def test_a_stop_the_bus_refused_is_done_again_by_the_supervisor(bus_rig) -> None:
    """Every frame of the host's stop refused: the supervisor is not released, and as the
    heartbeat stopped it stops the drivers itself."""
    params, _, observer, _ = bus_rig
    interface = open_hardware(params)
    interface.enable_motion()
    run_cycles(interface, duration_s=0.1)

    def refuse(message, timeout=None):
        raise OSError(105, "No buffer space available")

    interface.host.bus.send = refuse
    closed = time.monotonic()
    interface.close()
    assert not interface._stopped
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        frames = observer.since(closed)
        if sum(f.function is Function.RESET for f in frames) >= len(rmds_addresses(params)):
            break
        time.sleep(0.05)
    time.sleep(0.1)
    _stopped_every_driver(observer.since(closed))
    assert interface._supervisor.alive()  # it goes on watching until the host ends


def test_a_dead_supervisor_is_a_fault(bus_rig) -> None:
    params, _, _, _ = bus_rig
    interface = open_hardware(params)
    try:
        interface.enable_motion()
        run_cycles(interface, duration_s=0.1)
        os.kill(interface._supervisor._process.pid, signal.SIGKILL)
        interface._supervisor._process.wait(timeout=5)
        run_cycles(interface, duration_s=0.05)
        assert "the supervisor process has exited" in interface.fault.reason
    finally:
        interface.close()


def test_online_check_on_an_echoing_interface_needs_the_drivers_own_echo() -> None:
    """An interface that hands the host its own frames back (here python-can's virtual
    bus with receive_own_messages): with no driver on the channel, every driver is still
    offline, and the host's own commands are not another host's."""
    params = load_params()
    bus = can.Bus(interface="virtual", channel=uuid.uuid4().hex, receive_own_messages=True)
    host = RmdsHost(bus=bus, addresses=rmds_addresses(params))
    try:
        host.start(feedback_period_ms=10, wait_s=0.01)
        assert host.check_online(timeout_s=0.1) == list(range(7))
        assert host.interface_echoes
        assert not host.faults
    finally:
        bus.shutdown()


def test_udp_loopback_carries_frames_between_buses_but_not_back_to_the_sender() -> None:
    channel = f"239.77.{random.randint(0, 255)}.{random.randint(1, 254)}"
    first = can.Bus(interface="udp_loopback", channel=channel)
    second = can.Bus(interface="udp_loopback", channel=channel)
    try:
        first.send(can.Message(arbitration_id=0x12, is_extended_id=False, data=b"\x01" * 8))
        received = second.recv(timeout=2.0)
        assert received.arbitration_id == 0x12 and bytes(received.data) == b"\x01" * 8
        assert first.recv(timeout=0.2) is None
    finally:
        first.shutdown()
        second.shutdown()


def test_udp_loopback_refuses_a_channel_that_is_not_a_multicast_group() -> None:
    with pytest.raises(can.CanInitializationError, match="not an IPv4 multicast group"):
        can.Bus(interface="udp_loopback", channel="can0")
