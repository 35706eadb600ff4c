"""The driver layer (RmdsHost) against the simulated RMDS drivers, or real ones (can_rig)."""

import math
import time

import can
import numpy as np
import pytest

from systems.rmds_host import RmdsHost
from systems.rmds_protocol import (
    MIN_COMMAND_INTERVAL_S,
    Address,
    Function,
    Mode,
    encode,
    make_frame,
)
from systems.rmds_simulator import _int16
from tests.can_rig import REAL_BUS, STARTUP_WAIT_S, simulated_only
from vdscsm_drake.cable_drive_model import CableDriveModel
from vdscsm_drake.errors import HardwareError, InputError

HOST_SENT = {Function.CURRENT_VELOCITY_POSITION, Function.RESET}


def _frames_to(observed, address, function):
    return [(t, f) for t, f in observed if f.address == address and f.function is function]


def _started(rig, *, then_s: float):
    """A host that has run the start-up, and ``then_s`` later read the feedback."""
    host = rig.host()
    host.start(feedback_period_ms=10, wait_s=STARTUP_WAIT_S)
    time.sleep(then_s)
    host.poll()
    return host


def test_start_up_sequence_order_waits_and_feedback_period(rig) -> None:
    """Reset, >= the wait, mode 8, >= the wait, config (10 ms), then 0xB every 10 ms."""
    host = _started(rig, then_s=0.3)
    try:
        observed = rig.observed()
        for address in rig.addresses:
            (reset,) = _frames_to(observed, address, Function.RESET)
            (mode,) = _frames_to(observed, address, Function.MODE_SELECT)
            (config,) = _frames_to(observed, address, Function.CONFIG)
            assert mode[1].value("mode") == Mode.CURRENT_VELOCITY_POSITION
            assert config[1].value("feedback_period_ms") == 10
            assert config[1].value("misc_period_ms") == 0
            assert mode[0] - reset[0] >= STARTUP_WAIT_S - 1e-3
            assert config[0] - mode[0] >= STARTUP_WAIT_S - 1e-3
            feedback = [t for t, _ in _frames_to(observed, address, Function.FEEDBACK)]
            assert feedback and feedback[0] > config[0]
            period = np.median(np.diff(feedback))
            assert period == pytest.approx(0.010, abs=0.002)
        assert all(f is not None for f in host.feedback)
        assert host.faults == []
    finally:
        host.bus.shutdown()


def test_online_check_finds_every_driver_and_names_a_missing_one(rig) -> None:
    missing = Address(group=5, number=9)
    host = rig.host(addresses=[*rig.addresses, missing])
    try:
        host.start(feedback_period_ms=10, wait_s=STARTUP_WAIT_S)
        assert host.check_online(timeout_s=0.2) == [len(rig.addresses)]
    finally:
        host.bus.shutdown()


def test_feedback_follows_commands_and_frames_keep_1_ms_apart(rig) -> None:
    """A 2000 qc step on every driver is reached, and the spacing rule is kept."""
    host = _started(rig, then_s=0.1)
    try:
        start = np.array([f.position_qc for f in host.feedback])
        count = len(rig.addresses)
        for _ in range(40):
            host.command(
                positions_qc=start + 2000,
                current_limits_mA=[1500] * count,
                velocity_limits_rpm=[3000] * count,
            )
            time.sleep(0.01)
            host.poll()
        reached = np.array([f.position_qc for f in host.feedback]) - start
        np.testing.assert_allclose(reached, 2000, atol=40)
        # Back to back: the second command to each driver waits out the 1 ms.
        rig.observed()
        for _ in range(2):
            host.command(
                positions_qc=start,
                current_limits_mA=[1500] * count,
                velocity_limits_rpm=[3000] * count,
            )
        host.stop(current_limits_mA=[1500] * count)
        time.sleep(0.05)
        observed = rig.observed()
        for address in rig.addresses:
            sent = [t for t, f in observed if f.address == address and f.function in HOST_SENT]
            assert len(sent) == 4  # two commands, the hold, the reset
            assert np.diff(sent).min() >= MIN_COMMAND_INTERVAL_S - 1e-4
        if not REAL_BUS:
            assert rig.simulator.interval_violations == 0
            assert rig.simulator.ignored_frames == 0
    finally:
        host.bus.shutdown()


@simulated_only
def test_simulated_driver_mode_rules(rig) -> None:
    """A mode select is taken only right after a reset, never while resetting; commands of
    another mode and any command before a mode are ignored; no feedback before a mode."""
    sim, address = rig.simulator, rig.addresses[0]
    bus = rig.bus()

    def send(function, **fields):
        can_id, data = encode(make_frame(address, function, **fields))
        bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        time.sleep(0.003)

    try:
        send(Function.RESET)
        send(Function.MODE_SELECT, mode=int(Mode.POSITION))  # still resetting: ignored
        assert sim.mode(0) is None
        time.sleep(0.06)
        send(Function.CONFIG, feedback_period_ms=5, misc_period_ms=0)  # no mode yet: ignored
        send(Function.MODE_SELECT, mode=int(Mode.CURRENT_VELOCITY_POSITION))
        assert sim.mode(0) is Mode.CURRENT_VELOCITY_POSITION
        send(Function.MODE_SELECT, mode=int(Mode.POSITION))  # not right after a reset
        assert sim.mode(0) is Mode.CURRENT_VELOCITY_POSITION
        rig.observed()
        time.sleep(0.05)
        assert not _frames_to(rig.observed(), address, Function.FEEDBACK)  # config was lost
        before = sim.position_qc(0)
        send(Function.POSITION, pwm_limit=1000, position_qc=before + 5000)  # another mode
        assert sim.ignored_frames == 4
        send(Function.CONFIG, feedback_period_ms=5, misc_period_ms=0)
        time.sleep(0.1)
        assert len(_frames_to(rig.observed(), address, Function.FEEDBACK)) >= 10
        assert sim.position_qc(0) == before
        broadcast = Address(group=0, number=0)
        can_id, data = encode(make_frame(broadcast, Function.RESET))
        bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        time.sleep(0.01)
        assert all(sim.mode(k) is None for k in range(len(rig.addresses)))
    finally:
        bus.shutdown()


@simulated_only
def test_stall_protection_sends_error_frames_that_become_faults(rig) -> None:
    """A motor held at its current cap without turning stalls after 0.5 s; the driver
    then sends 0xD (0x01) every 100 ms and the host reports each as a fault."""
    host = _started(rig, then_s=0.05)
    sim = rig.simulator
    try:
        count = len(rig.addresses)
        # Motor 0 reels in against the tension its 1 A cap balances: at the cap, not turning.
        balanced = CableDriveModel.from_params(rig.params).tension_from_current_N(1.0)
        sim.set_load_tensions([balanced] + [5.0] * (count - 2) + [0.0])
        target = [f.position_qc for f in host.feedback]
        target[0] += 20000
        # 1.5 s of wall clock: the stall comes after 0.5 s, then a frame every 100 ms, so
        # three frames need 0.7 s (a loaded machine once delivered two within 1 s).
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            host.command(
                positions_qc=target,
                current_limits_mA=[1000] * count,
                velocity_limits_rpm=[100] * count,
            )
            time.sleep(0.01)
            host.poll()
        stalls = [f for f in host.faults if f.driver == 0]
        assert all("0x01 (stall protection)" in f.reason for f in stalls)
        assert all(f.driver == 0 for f in host.faults)
        times = [f.time_s for f in stalls]
        assert len(times) >= 3  # stalled after 0.5 s of the 1.5 s, then every 100 ms
        assert np.median(np.diff(times)) == pytest.approx(0.1, abs=0.03)
    finally:
        host.bus.shutdown()


def test_garbage_frames_from_other_nodes_are_counted_and_crash_nothing(rig) -> None:
    """Random IDs of other groups, lengths, extended and remote frames."""
    host = rig.host()
    garbage = rig.bus()
    try:
        host.start(feedback_period_ms=10, wait_s=STARTUP_WAIT_S)
        _send_garbage(garbage, np.random.default_rng(7), low_id=0x100, count=300)
        garbage.send(can.Message(arbitration_id=0x7AB, is_extended_id=False, is_remote_frame=True))
        time.sleep(0.05)
        host.poll()
        assert host.foreign_frames >= 300 and host.faults == []
        corrupt = can.Message(arbitration_id=0x01B, is_extended_id=False, data=b"\x00\x01")
        garbage.send(corrupt)
        time.sleep(0.02)
        host.poll()
        assert "corrupt frame" in host.faults[-1].reason and host.faults[-1].driver == 0
        assert all(f is not None for f in host.feedback)
    finally:
        garbage.shutdown()
        host.bus.shutdown()


@simulated_only
def test_garbage_on_the_drivers_own_ids_crashes_neither_side(rig) -> None:
    """Random frames on group 0 (the drivers' IDs: every function, any length, fields out
    of range) reach both the host and the simulated drivers."""
    host = rig.host()
    garbage = rig.bus()
    try:
        host.start(feedback_period_ms=10, wait_s=STARTUP_WAIT_S)
        _send_garbage(garbage, np.random.default_rng(8), low_id=0x000, count=2000, high_id=0x100)
        time.sleep(0.1)
        host.poll()
        assert rig.simulator.running
        assert rig.simulator.ignored_frames > 0
        expected = ("corrupt frame", "driver error", "another host on the bus")
        assert all(any(e in f.reason for e in expected) for f in host.faults)
        assert any("corrupt frame" in f.reason for f in host.faults)
        assert any("another host on the bus" in f.reason for f in host.faults)
    finally:
        garbage.shutdown()
        host.bus.shutdown()


def _send_garbage(bus, rng, *, low_id: int, count: int, high_id: int = 0x800) -> None:
    for _ in range(count):
        extended = bool(rng.integers(0, 8) == 0)
        bus.send(
            can.Message(
                arbitration_id=int(rng.integers(low_id, high_id)) | (0x10000 if extended else 0),
                is_extended_id=extended,
                data=bytes(rng.integers(0, 256, int(rng.integers(0, 9)))),
            )
        )


@simulated_only
def test_a_can_error_frame_is_a_bus_fault(rig) -> None:
    host = rig.host()
    other = rig.bus()
    try:
        other.send(can.Message(is_error_frame=True, is_extended_id=False))
        time.sleep(0.01)
        host.poll()
        assert [f.reason for f in host.faults] == ["CAN error frame"]
        assert host.faults[0].driver is None
    finally:
        other.shutdown()
        host.bus.shutdown()


def test_a_command_with_a_value_out_of_range_sends_no_frame() -> None:
    """Every value of a command is checked before its first frame goes out: no driver gets
    a frame of a command that is refused (the InputError names the field)."""
    channel = f"command-{time.monotonic_ns()}"
    host_bus = can.Bus(interface="virtual", channel=channel)
    observer = can.Bus(interface="virtual", channel=channel)
    host = RmdsHost(bus=host_bus, addresses=[Address(group=0, number=k) for k in (1, 2, 3)])
    try:
        refused = r"CURRENT_VELOCITY_POSITION.position_qc = 2147483648 is out of range"
        with pytest.raises(InputError, match=refused):
            host.command(
                positions_qc=[0, 0, 2**31],
                current_limits_mA=[1500] * 3,
                velocity_limits_rpm=[3000] * 3,
            )
        assert observer.recv(timeout=0.01) is None
        host.command(
            positions_qc=np.array([1, 2, 3]),
            current_limits_mA=[1500] * 3,
            velocity_limits_rpm=[3000] * 3,
        )
        received = [observer.recv(timeout=5.0) for _ in range(3)]
        expected = [
            make_frame(
                Address(group=0, number=k),
                Function.CURRENT_VELOCITY_POSITION,
                current_limit_mA=1500,
                velocity_limit_rpm=3000,
                position_qc=k,
            )
            for k in (1, 2, 3)
        ]
        assert [(m.arbitration_id, bytes(m.data)) for m in received] == [
            encode(frame) for frame in expected
        ]
    finally:
        observer.shutdown()
        host_bus.shutdown()


@pytest.mark.parametrize(
    "value",
    [
        -4e4,
        -32768.5,
        -32767.5,
        -2.5,
        -0.5,
        0.0,
        0.5,
        1.5,
        2.5,
        41.49999,
        32766.5,
        32767.5,
        1e9,
        np.inf,
        -np.inf,
    ],
)
def test_a_simulated_feedback_field_rounds_and_saturates_as_numpy_does(value: float) -> None:
    """The simulated drivers' 16-bit readings in Python floats are numpy's rint and clip."""
    assert _int16(value, "current_mA") == int(np.clip(np.rint(value), -32768, 32767))


def test_a_simulated_reading_that_is_nan_is_a_hardware_error() -> None:
    """A diverged model is named as such, not sent as a wrapped-around integer."""
    with pytest.raises(HardwareError, match="current_mA reading is NaN"):
        _int16(math.nan, "current_mA")
