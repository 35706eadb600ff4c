"""The fault matrix of ``docs/safety.md`` on the virtual bus, on the wall clock and in
lockstep (simulated time): every fault is latched (or the command refused) within its
documented bound, nothing but hold and reset is sent after it, and every driver gets
both; in lockstep at the same time in two runs."""

import time
from collections.abc import Callable
from dataclasses import dataclass

import can
import numpy as np
import pytest

from systems.rmds_protocol import Address, Function, encode_fields
from tests.can_rig import lockstep_rig_on, one_cycle, rig_params, run_cycles, simulated_only
from vdscsm_drake.errors import HardwareError

HOST_FUNCTIONS = {Function.CURRENT_VELOCITY_POSITION, Function.RESET}
WATCHDOG_S = 0.1
CONTROL_S = 0.01
FEEDBACK_S = 0.01
# The bounds of docs/safety.md with the rig's settings, and what the test allows on top
# for a busy machine's scheduling.
WATCHDOG_BOUND_S = WATCHDOG_S + FEEDBACK_S + CONTROL_S
FRAME_BOUND_S = CONTROL_S + FEEDBACK_S
STALE_BOUND_S = 10 * FEEDBACK_S + CONTROL_S
SLACK_S = 0.05


def _feedback(name, value):
    def inject(rig, interface):
        setattr(rig.simulator.faults[2], name, value)

    return inject


def _offset(driver, counts):
    def inject(rig, interface):
        rig.simulator.faults[driver].position_offset_qc = counts

    return inject


def _stall(rig, interface):
    rig.simulator.raise_error(3)


def _error_frame(rig, interface):
    rig.observer.send(can.Message(is_error_frame=True, is_extended_id=False))


def _failing(method, error, calls=1):
    """The bus's ``method`` raises ``error`` for the next ``calls`` calls, then works."""

    def inject(rig, interface):
        bus = interface.host.bus
        original = getattr(bus, method)
        left = [calls]

        def failing(*args, **kwargs):
            if left[0] > 0:
                left[0] -= 1
                raise error
            return original(*args, **kwargs)

        setattr(bus, method, failing)

    return inject


def _stop_frames_fail_once(rig, interface):
    """A fault, then a bus that refuses the first try of every frame of the stop with a
    ValueError (python-can's serial interface raises one for some timestamps)."""
    bus = interface.host.bus
    original = bus.send
    tries: dict[tuple[int, bytes], int] = {}

    def flaky(message, timeout=None):
        key = (message.arbitration_id, bytes(message.data))
        tries[key] = tries.get(key, 0) + 1
        function = message.arbitration_id & 0xF
        hold = function == 0x9 and message.data[2:4] == b"\x00\x00"
        if tries[key] == 1 and (function == 0x0 or hold):
            REFUSED.append(key)
            raise ValueError("invalid timestamp")
        return original(message, timeout)

    bus.send = flaky
    rig.simulator.raise_error(1)


REFUSED: list[tuple[int, bytes]] = []  # cleared by the test before every injection


def _another_host_broadcast(rig, interface):
    fields = {"current_limit_mA": 500, "velocity_limit_rpm": 100, "position_qc": 122}
    group = Address(group=rig.addresses[0].group, number=0)
    can_id, data = encode_fields(group, Function.CURRENT_VELOCITY_POSITION, **fields)
    rig.observer.send(can.Message(arbitration_id=can_id, is_extended_id=False, data=data))


def _another_host(rig, interface):
    address = rig.addresses[3]
    fields = {"current_limit_mA": 500, "velocity_limit_rpm": 100, "position_qc": 122}
    can_id, data = encode_fields(address, Function.CURRENT_VELOCITY_POSITION, **fields)
    rig.observer.send(can.Message(arbitration_id=can_id, is_extended_id=False, data=data))


class _Replayer:
    """Driver ``index`` falls silent; another node replays its last feedback frame at its
    rate, with the current toggling by ``jitter_mA`` (a replay beyond the noise floor)."""

    def __init__(self, index: int, jitter_mA: int = 0) -> None:
        self.index, self.jitter_mA = index, jitter_mA
        self.sent = 0

    def __call__(self, rig, interface):
        rig.simulator.faults[self.index].stopped = True
        self.rig, self.last = rig, interface.host.feedback[self.index]

    def tick(self, rig, interface):
        self.sent += 1
        can_id, data = encode_fields(
            self.rig.addresses[self.index],
            Function.FEEDBACK,
            current_mA=self.last.current_mA + self.jitter_mA * (self.sent % 2),
            velocity_rpm=self.last.velocity_rpm,
            position_qc=self.last.position_qc,
        )
        self.rig.observer.send(can.Message(arbitration_id=can_id, is_extended_id=False, data=data))


class _Drift:
    """Driver ``index``'s encoder drifts by ``step_qc`` a cycle (below the jump check)."""

    def __init__(self, index: int, step_qc: int) -> None:
        self.index, self.step_qc = index, step_qc

    def __call__(self, rig, interface):
        self.faults = rig.simulator.faults[self.index]

    def tick(self, rig, interface):
        self.faults.position_offset_qc += self.step_qc


def _away(rig, interface):
    return interface.initial_payouts_m + 0.003


def _far(offset_m):
    def targets(rig, interface):
        moved = interface.initial_payouts_m.copy()
        moved[1] += offset_m
        return moved

    return targets


def _nothing(rig, interface):
    return None


@dataclass
class Case:
    """One row of the fault table: the injection, the bound, words of the latched reason,
    and what the cycles after the injection command."""

    inject: Callable
    bound_s: float | None
    reason: str
    targets: Callable | None = None  # pay-out targets after the injection
    screw_speed_rad_per_s: float = 0.0
    settings: str = ""  # more hardware settings
    tick: Callable | None = None  # called every cycle after the injection
    # A slow fault's bound: the cycles until it crosses its limit, plus the feedback's
    # lag and the latching cycle (then ``bound_s`` is not used).
    bound_cycles: int | None = None

    @classmethod
    def ticking(cls, injector, bound_s: float | None, reason: str, **kwargs) -> "Case":
        return cls(injector, bound_s, reason, tick=injector.tick, **kwargs)


FAULTS = {
    "feedback stopped": Case(_feedback("stopped", True), WATCHDOG_BOUND_S, "no feedback"),
    "feedback dropped": Case(_feedback("drop_next", 30), WATCHDOG_BOUND_S, "no feedback"),
    "feedback delayed": Case(_feedback("delay_s", 0.3), WATCHDOG_BOUND_S, "no feedback"),
    "corrupt feedback": Case(_feedback("corrupt", True), FRAME_BOUND_S, "corrupt frame"),
    "stall error": Case(_stall, FRAME_BOUND_S, "0x01 (stall protection)"),
    "CAN error frame": Case(_error_frame, FRAME_BOUND_S, "CAN error frame"),
    "driver restarted, encoder at 0 (14.8 mm)": Case(
        _offset(0, -99_988), FRAME_BOUND_S, "position jumped 99988 qc"
    ),
    "encoder offset 50000 qc (7.4 mm)": Case(_offset(4, 50_000), FRAME_BOUND_S, "jumped"),
    "encoder glitch of 4.1 mm at rest": Case(
        _offset(3, 27_600), FRAME_BOUND_S, "farther than it was commanded"
    ),
    "screw encoder jump": Case(_offset(6, -(10**8)), FRAME_BOUND_S, "position jumped"),
    "following error (a slow slip)": Case.ticking(
        _Drift(5, 1000),  # 0.148 mm a cycle: beyond 1 mm at the 7th
        None,
        "beyond hardware.following_error_m = 1 mm",
        settings="following_error_m: 0.001",
        bound_cycles=7 + 2,
    ),
    "screw following error (a slow slip)": Case.ticking(
        _Drift(6, 2000),  # 4 rad = 161 680 qc: beyond at the 81st
        None,
        "beyond hardware.screw_following_error_rad = 4 rad",
        settings="screw_following_error_rad: 4.0",
        bound_cycles=81 + 2,
    ),
    "pay-out beyond the window (a slow slip)": Case.ticking(
        _Drift(2, -800),  # 0.119 mm a cycle: beyond the 2 + 2 mm at the 34th
        None,
        "beyond hardware.payout_limit_m = 2 mm",
        settings="payout_limit_m: 0.002, following_error_m: 0.02",
        bound_cycles=34 + 2,
    ),
    "current beyond hardware.current_fault_A": Case(
        _feedback("current_mA", 2500), FRAME_BOUND_S, "beyond hardware.current_fault_A = 2 A"
    ),
    "send raises OSError": Case(
        _failing("send", OSError(105, "No buffer space available")),
        FRAME_BOUND_S,
        "bus: sending failed: OSError",
    ),
    "send raises CanError": Case(
        _failing("send", can.CanOperationError("Transmit buffer full")),
        FRAME_BOUND_S,
        "bus: sending failed: CanOperationError",
    ),
    "recv raises OSError": Case(
        _failing("recv", OSError(100, "Network is down")),
        FRAME_BOUND_S,
        "bus: receiving failed: OSError",
    ),
    "every stop frame refused once (ValueError)": Case(
        _stop_frames_fail_once, FRAME_BOUND_S, "0x01 (stall protection)"
    ),
    "another host commands a driver": Case(_another_host, FRAME_BOUND_S, "another host on the bus"),
    "another host commands a whole group (broadcast)": Case(
        _another_host_broadcast, FRAME_BOUND_S, "another host on the bus"
    ),
    "stale feedback replayed by another node": Case.ticking(
        _Replayer(2), STALE_BOUND_S, "position frozen within 2 qc", targets=_away
    ),
    "replayed feedback with a jittering current": Case.ticking(
        _Replayer(2, jitter_mA=1), STALE_BOUND_S, "stale or replayed", targets=_away
    ),
    "replayed screw feedback": Case.ticking(
        _Replayer(6, jitter_mA=1),
        STALE_BOUND_S + 0.05,  # the screw's target moves away within 5 cycles
        "stale or replayed",
        screw_speed_rad_per_s=500.0,
    ),
    "pay-out target +500 mm": Case(
        _nothing, FRAME_BOUND_S, "commanded pay-out +500 mm", targets=_far(0.5)
    ),
    "pay-out target 1e308 m": Case(
        _nothing,
        FRAME_BOUND_S,
        "beyond hardware.payout_limit_m = 100 mm: refused",
        targets=_far(1e308),
    ),
    "pay-out target NaN": Case(
        _nothing, FRAME_BOUND_S, "not a finite number", targets=_far(np.nan)
    ),
}


def _is_hold(frame) -> bool:
    return (
        frame.function is Function.CURRENT_VELOCITY_POSITION
        and frame.value("velocity_limit_rpm") == 0
    )


def _check_stop(rig, latched_wall: float) -> None:
    """From the first hold on: one hold for every driver, then at least one reset for
    every driver, and no motion command; after the latch only resets (a driver whose
    frames still arrive is reset again)."""
    host_frames = [(t, f) for t, f in rig.observed() if f.function in HOST_FUNCTIONS]
    first_hold = next(i for i, (_, f) in enumerate(host_frames) if _is_hold(f))
    stop = [f for _, f in host_frames[first_hold:]]
    holds = [f for f in stop if f.function is Function.CURRENT_VELOCITY_POSITION]
    resets = [f for f in stop if f.function is Function.RESET]
    assert all(_is_hold(f) for f in holds)  # no motion after it
    assert sorted(map(str, (f.address for f in holds))) == sorted(map(str, rig.addresses))
    assert {f.address for f in resets} == set(rig.addresses)
    last_hold = max(i for i, f in enumerate(stop) if f.function is not Function.RESET)
    first_reset = min(i for i, f in enumerate(stop) if f.function is Function.RESET)
    assert last_hold < first_reset  # hold, then reset
    late = [f for t, f in host_frames if t > latched_wall]
    assert all(f.function is Function.RESET for f in late)


@simulated_only
@pytest.mark.parametrize("kind", list(FAULTS))
def test_every_fault_latches_in_its_bound_and_stops_every_driver(kind, rig) -> None:
    """On the wall clock: the drivers in their thread, the bound plus ``SLACK_S`` for a
    busy machine."""
    _latch_and_stop(rig, FAULTS[kind], slack_s=SLACK_S)


@pytest.mark.parametrize("kind", list(FAULTS))
def test_every_fault_latches_in_its_bound_in_lockstep_at_one_time(kind) -> None:
    """In lockstep (simulated time): within the bound itself, at the same time in two
    runs (``docs/hardware-and-lab.md`` has the latch times)."""
    latencies = []
    for _ in range(2):
        with lockstep_rig_on() as rig:
            latencies.append(_latch_and_stop(rig, FAULTS[kind], slack_s=1e-9))
    assert latencies[0] == latencies[1]


def _latch_and_stop(rig, case: "Case", *, slack_s: float) -> float:
    """Injects ``case`` after 0.1 s of cycles, checks its latch (reason, bound) and the
    stop after it; returns the latch's delay after the injection on the host's clock [s]."""
    settings = f"feedback_timeout_s: {WATCHDOG_S}" + (f", {case.settings}" if case.settings else "")
    interface = rig.interface(rig_params(f"hardware: {{{settings}}}"))
    try:
        interface.enable_motion()
        run_cycles(interface, duration_s=0.1)
        assert interface.fault is None
        rig.observed()
        REFUSED.clear()
        injected = interface.clock.now()
        case.inject(rig, interface)
        commanded = None if case.targets is None else case.targets(rig, interface)
        cycles = 0
        while interface.fault is None and interface.clock.now() < injected + 2.0:
            cycles += 1
            if case.tick is not None:
                case.tick(rig, interface)
            one_cycle(
                interface,
                payout_targets_m=commanded,
                screw_motor_speed_rad_per_s=case.screw_speed_rad_per_s,
            )
        latched_wall = interface.clock.timestamp()
        assert interface.fault is not None, "no fault latched"
        assert case.reason in interface.fault.reason
        if case.bound_cycles is None:
            assert interface.fault.time_s - injected <= case.bound_s + slack_s
        else:
            assert cycles <= case.bound_cycles
        assert not interface.motion_enabled
        interface.clock.sleep(0.02)  # the drivers handle the stop's frames
        commands_at_stop = list(rig.simulator.motion_commands)
        run_cycles(interface, duration_s=0.2, payout_targets_m=commanded)
        _check_stop(rig, latched_wall)
        assert rig.simulator.motion_commands == commands_at_stop
        if case.inject is _stop_frames_fail_once:
            assert len(REFUSED) >= 2 * len(rig.addresses)  # every hold and reset, once
        with pytest.raises(HardwareError, match="fault is latched"):
            interface.enable_motion()
    finally:
        interface.close()
    return interface.fault.time_s - injected


def _commanded_positions(rig, index: int) -> list[int]:
    address = rig.addresses[index]
    return [
        f.value("position_qc")
        for _, f in rig.observed()
        if f.function is Function.CURRENT_VELOCITY_POSITION and f.address == address
    ]


def test_a_90_mm_step_is_ramped_at_the_cable_speed_limit(rig) -> None:
    with rig.interface() as interface:
        interface.enable_motion()
        rig.observed()
        step = interface.initial_payouts_m.copy()
        step[0] += 0.09
        for _ in range(10):
            one_cycle(interface, period_s=CONTROL_S, payout_targets_m=step)
        assert interface.fault is None
        positions = np.array(_commanded_positions(rig, 0), dtype=float)
        qc_per_m = interface._qc_per_rad[0] / rig.params.cables.spool_radius_m
        per_cycle_m = np.abs(np.diff(positions)) / qc_per_m
        limit_m = rig.params.hardware.cable_speed_limit_m_per_s * CONTROL_S
        assert per_cycle_m.max() <= limit_m + 1.0 / qc_per_m
        assert per_cycle_m.max() >= 0.99 * limit_m  # it moves at the limit, not slower


def test_a_huge_screw_speed_is_capped_at_the_rated_speed(rig) -> None:
    with rig.interface() as interface:
        interface.enable_motion()
        rig.observed()
        for _ in range(5):
            one_cycle(interface, period_s=CONTROL_S, screw_motor_speed_rad_per_s=1e9)
        screw = len(rig.addresses) - 1
        positions = np.array(_commanded_positions(rig, screw), dtype=float)
        motor = rig.params.screw.motor
        cap_qc = motor.rated_speed_rad_per_s / motor.gear_ratio * CONTROL_S
        cap_qc *= interface._qc_per_rad[screw]
        assert np.abs(np.diff(positions)).max() <= cap_qc + 1.0


def test_a_driver_that_keeps_reporting_after_the_reset_is_reset_again(rig) -> None:
    """A driver that comes back in a mode right after the stop's reset (a second host
    configured it, a reboot into a saved mode) gets another reset."""
    with rig.interface() as interface:
        interface.enable_motion()
        run_cycles(interface, duration_s=0.05)
        simulator = rig.simulator
        original = simulator._reset

        def reboot_into_mode(driver, index, sent_s):
            original(driver, index, sent_s)
            if index == 2 and not getattr(simulator, "_rebooted", False):
                simulator._rebooted = True  # once: it comes back in a mode, feeding
                fresh = simulator._drivers[index]
                fresh.resetting_until_s = sent_s
                fresh.mode = driver.mode
                fresh.feedback_period_s = FEEDBACK_S
                fresh.next_feedback_s = time.monotonic()

        simulator._reset = reboot_into_mode
        rig.observed()
    time.sleep(0.02)
    resets = [f.address for _, f in rig.observed() if f.function is Function.RESET]
    assert resets.count(rig.addresses[2]) == 2
    assert all(resets.count(a) == 1 for a in rig.addresses if a != rig.addresses[2])


def test_address_takes_integers_only() -> None:
    for bad in (0.5, True, "0"):
        with pytest.raises(TypeError, match="group"):
            Address(group=bad, number=1)
        with pytest.raises(TypeError, match="number"):
            Address(group=0, number=bad)


def test_starting_to_move_after_a_long_rest_is_not_stale_feedback(rig) -> None:
    """At rest the feedback repeats byte for byte; the first cycles of a motion still see
    those frames, which is no fault (a regression: it once latched about 1 run in 6)."""
    with rig.interface() as interface:
        interface.enable_motion()
        for offset_m in (0.003, 0.0, 0.003, 0.0, 0.003):
            run_cycles(interface, duration_s=0.25)  # rest: the frames repeat
            assert max(interface.host.repeats) >= 10
            run_cycles(
                interface, duration_s=0.15, payout_targets_m=interface.initial_payouts_m + offset_m
            )
            assert interface.fault is None, interface.fault
