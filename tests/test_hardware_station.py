"""The prototype build of the station: the same ports and controller as the simulated one,
arming, latched faults within a bounded time, and a stop on every way out."""

import logging
import time

import can
import numpy as np
import pytest

from systems.rmds_protocol import Address, Function
from systems.simulation import StationSimulation
from systems.station import INPUT_PORTS, OUTPUT_PORTS, build_station
from tests.can_rig import rig_params, run_cycles, simulated_only
from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import equal_bend_matrix
from vdscsm_drake.errors import HardwareError
from vdscsm_drake.kinematics import forward_kinematics

TARGETS_RAD = np.array([0.05, 0.0, 0.0, -0.03])
RADIUS_M = 0.041
HOST_FUNCTIONS = {Function.CURRENT_VELOCITY_POSITION, Function.RESET}


def _controller_reaches_its_targets(simulation: StationSimulation) -> None:
    """The controller test both builds must pass, through the station's exported ports."""
    arm = Arm.from_params(simulation.params)
    simulation.command(segment_targets_rad=TARGETS_RAD, radius_m=RADIUS_M)
    simulation.advance(duration_s=2.5)
    now = simulation.snapshot()
    bends = 0.5 * equal_bend_matrix(arm=arm).T @ now.q_rad
    np.testing.assert_allclose(bends, TARGETS_RAD, atol=2e-3)
    assert now.radius_m == pytest.approx(RADIUS_M, abs=2e-4)
    pose = forward_kinematics(q_rad=now.q_rad, arm=arm)
    np.testing.assert_allclose(now.end_position_m, pose.p_AE.reshape(3), atol=1e-9)
    assert now.motor_currents_A.shape == (arm.num_cables + 1,)
    assert (now.cable_tensions_N >= 0.0).all() and now.cable_tensions_N.max() > 1.0
    log = simulation.log()
    assert log.time_s[-1] == pytest.approx(2.5, abs=0.011)


@pytest.mark.parametrize("build", ["simulated", "hardware"])
def test_the_same_controller_test_passes_on_both_builds(build, rig) -> None:
    if build == "simulated":
        simulation = StationSimulation(rig_params())
        _controller_reaches_its_targets(simulation)
        return
    interface = rig.interface()
    try:
        simulation = StationSimulation(rig.params, interface=interface)
        interface.enable_motion()
        _controller_reaches_its_targets(simulation)
        assert interface.fault is None
    finally:
        interface.close()


def test_hardware_station_exports_the_simulated_ports(rig) -> None:
    interface = rig.interface()
    try:
        hardware = build_station(rig.params, prototype=True, interface=interface)
        simulated = build_station(rig_params())
        for name in INPUT_PORTS:
            assert (
                hardware.diagram.GetInputPort(name).size()
                == simulated.diagram.GetInputPort(name).size()
            )
        for name in OUTPUT_PORTS:
            assert (
                hardware.diagram.GetOutputPort(name).size()
                == simulated.diagram.GetOutputPort(name).size()
            )
        assert hardware.arm_plant is None and hardware.interface is interface
        assert hardware.arm_hardware is hardware.diagram.GetSubsystemByName("arm_hardware")
    finally:
        interface.close()


@simulated_only
def test_build_station_opens_the_configured_hardware_itself() -> None:
    """Without an interface it opens hardware.bus (here simulated drivers on the host's
    lockstep clock), started and disarmed; the caller closes it."""
    station = build_station(rig_params(), prototype=True)
    try:
        assert station.interface.home_qc is not None and not station.interface.motion_enabled
        assert station.interface.clock is station.interface.simulator.clock
        assert not station.interface.clock.real_time
    finally:
        station.interface.close()
    with pytest.raises(can.CanOperationError):
        station.interface.simulator.bus.send(can.Message(arbitration_id=1))


def test_build_station_refuses_mixed_arguments(rig) -> None:
    with rig.interface() as interface:
        with pytest.raises(ValueError, match="only used with prototype=True"):
            build_station(rig.params, interface=interface)
        with pytest.raises(ValueError, match="meshcat draws the simulated arm"):
            build_station(rig.params, prototype=True, interface=interface, meshcat=object())


def test_nothing_moves_until_armed(rig) -> None:
    interface = rig.interface()
    try:
        rig.observed()
        away = interface.initial_payouts_m + 0.003
        run_cycles(interface, duration_s=0.2, payout_targets_m=away)
        assert not [f for _, f in rig.observed() if f.function in HOST_FUNCTIONS]
        np.testing.assert_allclose(
            interface.measure().payouts_m, interface.initial_payouts_m, atol=1e-5
        )
        interface.enable_motion()
        run_cycles(interface, duration_s=0.4, payout_targets_m=away)
        moves = [f for _, f in rig.observed() if f.function is Function.CURRENT_VELOCITY_POSITION]
        assert len(moves) >= 30 * len(rig.addresses)  # one per driver every 10 ms
        np.testing.assert_allclose(interface.measure().payouts_m, away, atol=2e-4)
    finally:
        interface.close()


def test_a_late_control_cycle_is_a_fault_and_the_log_says_so(rig, caplog) -> None:
    """Faults and state changes go through Python's logging."""
    caplog.set_level(logging.INFO, logger="systems.hardware")
    interface = rig.interface()
    try:
        interface.enable_motion()
        interface.cycle(
            time_s=0.0,
            payout_targets_m=interface.initial_payouts_m,
            screw_motor_speed_rad_per_s=0.0,
            period_s=0.01,
            lateness_s=0.6,
        )
        assert "ran 600.0 ms late" in interface.fault.reason
        assert not interface.motion_enabled
    finally:
        interface.close()
    said = [(r.levelname, r.getMessage()) for r in caplog.records if r.name == "systems.hardware"]
    assert said[0] == ("INFO", f"connected: {len(rig.addresses)} drivers online, motion disabled")
    assert said[1] == ("INFO", "motion enabled")
    assert said[2][0] == "WARNING" and said[2][1].startswith("fault latched: ")
    assert "ran 600.0 ms late" in said[2][1]
    assert ("INFO", "drivers stopped") in said[3:]


def test_a_bus_that_fails_to_send_is_a_fault_not_a_crash(rig, monkeypatch) -> None:
    interface = rig.interface()
    try:
        interface.enable_motion()

        def fail(message, timeout=None):
            raise can.CanOperationError("Transmit buffer full")

        monkeypatch.setattr(interface.host.bus, "send", fail)
        run_cycles(interface, duration_s=0.02)
        assert (
            "bus: sending failed: CanOperationError: Transmit buffer full" in interface.fault.reason
        )
        assert not interface.motion_enabled
        assert any("Transmit buffer full" in f.reason for f in interface.host.faults)
    finally:
        interface.close()


def _stop_frames(rig) -> tuple[int, int]:
    """(holds, drivers reset) from the stop's first hold on (a driver whose frames came
    late may be reset more than once)."""
    frames = [f for _, f in rig.observed() if f.function in HOST_FUNCTIONS]
    first = next(
        i
        for i, f in enumerate(frames)
        if f.function is Function.CURRENT_VELOCITY_POSITION and f.value("velocity_limit_rpm") == 0
    )
    stop = frames[first:]
    holds = sum(f.function is Function.CURRENT_VELOCITY_POSITION for f in stop)
    reset = {f.address for f in stop if f.function is Function.RESET}
    return holds, len(reset)


def test_close_holds_and_resets_after_a_normal_run_and_closes_the_bus(rig) -> None:
    interface = rig.interface()
    interface.enable_motion()
    run_cycles(interface, duration_s=0.1)
    interface.close()
    time.sleep(0.01)
    assert _stop_frames(rig) == (len(rig.addresses), len(rig.addresses))
    with pytest.raises(can.CanOperationError):
        interface.host.bus.send(can.Message(arbitration_id=1, is_extended_id=False))
    interface.close()  # a second close does nothing


def test_an_exception_inside_the_run_still_holds_and_resets(rig) -> None:
    with pytest.raises(RuntimeError, match="boom"), rig.interface() as interface:
        interface.enable_motion()
        run_cycles(interface, duration_s=0.05)
        raise RuntimeError("boom")
    time.sleep(0.01)
    assert _stop_frames(rig) == (len(rig.addresses), len(rig.addresses))


def test_ctrl_c_during_a_station_run_holds_and_resets(rig) -> None:
    def interrupt(time_s: float, end_s: float) -> None:
        if time_s >= 0.2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt), rig.interface() as interface:
        simulation = StationSimulation(rig.params, interface=interface)
        interface.enable_motion()
        simulation.command(segment_targets_rad=TARGETS_RAD)
        simulation.advance(duration_s=5.0, progress=interrupt)
    time.sleep(0.01)
    assert _stop_frames(rig) == (len(rig.addresses), len(rig.addresses))


def test_a_pause_between_advances_is_not_caught_up_back_to_back(rig) -> None:
    """After a pause the Simulator resumes real-time pacing instead of running the missed
    cycles at once (which would jump the controller's integral and the screw target)."""
    with rig.interface() as interface:
        simulation = StationSimulation(rig.params, interface=interface)
        interface.enable_motion()
        simulation.advance(duration_s=0.1)
        time.sleep(0.3)
        started = time.perf_counter()
        simulation.advance(duration_s=0.2)
        assert time.perf_counter() - started >= 0.18
        assert interface.fault is None


def test_payload_is_hung_by_hand_on_the_hardware_build(rig) -> None:
    with rig.interface() as interface:
        simulation = StationSimulation(rig.params, interface=interface)
        with pytest.raises(ValueError, match="hung by hand"):
            simulation.set_payload_mass(mass_kg=0.5)


def test_offline_driver_is_a_hardware_error_naming_it(rig) -> None:
    rig.addresses[-1] = Address(group=0, number=12)  # no driver there
    with pytest.raises(HardwareError, match=r"screw driver \(group 0, number 12\)"):
        rig.interface()
