"""The digital twin: simulated RMDS drivers in front of the station's plant, on a lockstep
(simulated) clock: deterministic logs, immune to the host's load, the simulated
station's physics, and faults latched at reproducible times."""

import json
import multiprocessing
import os
import time

import numpy as np
import pytest

from analysis.lab_runs import run_lab
from systems import cable_actuation
from systems.clock import LockstepClock
from systems.hardware import open_hardware
from systems.simulation import StationSimulation
from tests.test_cli import run
from vdscsm_drake.params import load_params

TWIN = "hardware: {bus: !SimulatedDrivers {reset_time_s: 0.05}, startup_wait_s: 0.06}"
SHORT_STEPS = (
    "lab={steps: [{duration_s: 0.5, payload_kg: [0.2]}, {duration_s: 0.3, payload_kg: [0.5]}]}"
)


def test_the_lockstep_clock_moves_only_when_the_host_waits() -> None:
    times = []
    clock = LockstepClock(world=times.append, step_s=0.005)
    assert clock.now() == 0.0 and not clock.real_time
    clock.sleep(0.012)
    clock.advance_to(0.010)  # never backwards
    assert clock.now() == pytest.approx(0.012)
    assert times == [pytest.approx(0.012), pytest.approx(0.012)]


def _dry_run(capsys, folder, *extra: str) -> None:
    code, _, err = run(
        capsys, "lab", "--dry-run", "--log", str(folder), "--set", TWIN.replace(": ", "=", 1),
        "--set", SHORT_STEPS, *extra,
    )  # fmt: skip
    assert code == 0, err


def test_two_lockstep_runs_with_one_seed_write_the_same_files(capsys, tmp_path) -> None:
    for name, seed in (("a", "7"), ("b", "7"), ("c", "8")):
        _dry_run(capsys, tmp_path / name, "--seed", seed)
    for file in ("frames.asc", "state.csv", "mocap.csv", "station.csv", "summary.json"):
        assert (tmp_path / "a" / file).read_bytes() == (tmp_path / "b" / file).read_bytes(), file
    # Another seed: other sensor noise in the currents and the motion capture (compared
    # without the run ids, which name the parameters and so the seed too).
    for file in ("frames.asc", "mocap.csv"):
        a, c = (_without_run_id(tmp_path / name / file) for name in ("a", "c"))
        assert a != c, file
    mocap = np.genfromtxt(tmp_path / "a" / "mocap.csv", delimiter=",", skip_header=1)
    assert mocap.shape[0] >= 80  # 0.8 s at 100 Hz
    assert np.allclose(np.diff(mocap[:, 1]), 0.01)


def _without_run_id(path) -> list[str]:
    """The lines of a log with the run's id taken out."""
    text = path.read_text()
    run_id = json.loads((path.parent / "run.json").read_text())["run_id"]
    return [line for line in text.replace(run_id, "").splitlines() if "vdscsm run_id" not in line]


def _spin() -> None:
    while True:
        pass


def test_a_lockstep_dry_run_is_immune_to_a_busy_machine(capsys, tmp_path) -> None:
    """Two busy processes per core, and the default real-time bounds (deadline 50 ms,
    feedback watchdog 50 ms): the run still completes without a fault."""
    busy = [multiprocessing.Process(target=_spin, daemon=True) for _ in range(2 * os.cpu_count())]
    for process in busy:
        process.start()
    try:
        code, _, err = run(
            capsys, "lab", "--dry-run", "--log", str(tmp_path),
            "--set", "hardware.bus=!SimulatedDrivers {reset_time_s: 0.05}",
            "--set", "hardware.startup_wait_s=0.06", "--set", SHORT_STEPS,
        )  # fmt: skip
    finally:
        for process in busy:
            process.kill()
    assert code == 0, err
    assert "fault" not in err


def _twin_station(*overrides: str):
    params = load_params(overrides=[TWIN, *overrides])
    interface = open_hardware(params)
    return params, interface


def test_the_twin_holds_the_load_test_like_the_simulated_station() -> None:
    """Settled under each load, the host's estimated tensions and measured currents over
    the twin match the simulated station's within 2 %, its controller fed as the
    prototype's is (``station.controller_feedback: encoders``: blind to the sag)."""
    for payload in (0.2, 1.0):
        params, interface = _twin_station(
            f"lab: {{steps: [{{duration_s: 4.0, payload_kg: [{payload}]}}]}}",
            f"station: {{payload_kg: {payload}, controller_feedback: encoders}}",
        )
        with interface:
            twin = run_lab(params, interface=interface, report=lambda text: None)
        assert twin.fault is None
        simulated = StationSimulation(params)
        simulated.advance(duration_s=4.0)  # the step's time, as on the twin
        expected = simulated.snapshot()
        got = twin.steps[-1].final
        for name in ("cable_tensions_N", "motor_currents_A"):
            want, have = getattr(expected, name)[:9], getattr(got, name)[:9]
            scale = np.abs(want).max()
            assert np.abs(have - want).max() <= 0.02 * scale, (name, payload, have, want)


def _stop_feedback(drivers) -> None:
    drivers.faults[2].stopped = True


def _drop(drivers) -> None:
    drivers.faults[2].drop_next = 10


def _delay(drivers) -> None:
    drivers.faults[2].delay_s = 0.2


def _overcurrent(drivers) -> None:
    drivers.faults[2].current_mA = 3000


def _corrupt(drivers) -> None:
    drivers.faults[2].corrupt = True


def _jump(drivers) -> None:
    drivers.faults[2].position_offset_qc = 5000


def _driver_error(drivers) -> None:
    drivers.raise_error(3)


def _power_cycle(drivers) -> None:
    drivers.power_cycle(4)


W, F, T = 0.05, 0.01, 0.01  # the defaults: watchdog, feedback and control periods [s]


@pytest.mark.parametrize(
    ("inject", "reason", "bound_s"),
    [
        (_stop_feedback, "no feedback for", W + F + T),
        (_drop, "no feedback for", W + F + T),
        (_delay, "no feedback for", W + F + T),
        (_overcurrent, "beyond hardware.current_fault_A", T + F),
        (_power_cycle, "no feedback for", W + F + T),  # a reset driver falls silent
        (_corrupt, "corrupt frame", T + F),
        (_jump, "position jumped", T + F),
        (_driver_error, "driver error 0x", T + F),
    ],
)
def test_faults_latch_at_their_bound_in_lockstep(inject, reason, bound_s) -> None:
    """Injected in simulated time right after a control cycle, each fault of the table
    latches within its documented bound, no earlier than a feedback and a control period
    before it (where the fault falls between the frames and the cycles), at the same time
    in two runs; after it, no motion command."""
    latencies = []
    for _ in range(2):
        params, interface = _twin_station()
        with interface:
            simulation = StationSimulation(params, interface=interface)
            interface.enable_motion()
            simulation.advance(duration_s=0.3)
            injected_s = interface.clock.now()
            interface.simulator.schedule(time_s=injected_s, action=inject)
            commands = list(interface.simulator.motion_commands)
            simulation.advance(duration_s=0.3)
            assert interface.fault is not None and reason in interface.fault.reason
            latencies.append(interface.fault.time_s - injected_s)
            # No motion command after the latch: one per cycle before it, none after.
            after = interface.simulator.motion_commands
            cycles_before_latch = round(latencies[-1] / T)
            assert max(a - c for a, c in zip(after, commands, strict=True)) <= cycles_before_latch
    assert latencies[0] == latencies[1]
    assert bound_s - F - T - 1e-9 <= latencies[0] <= bound_s + 1e-9, latencies


def _step_response(params, *, interface=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times [s], q (K, 4m) and p_WE (K, 3) of the true arm every 10 ms for 2 s after a
    bend step at 1 s, from a settled start: the simulated station's, or with
    ``interface``, the twin's. A station over the twin has run its cycles up to the last
    one before its time: the twin (and the host's clock) is there, a period back."""
    simulation = StationSimulation(params, interface=interface)
    if interface is not None:
        interface.enable_motion()
    simulation.advance(duration_s=1.0)
    simulation.command(segment_targets_rad=[0.05, 0.0, 0.0, -0.03], radius_m=0.04)
    t, q, p = [], [], []
    for _ in range(200):
        simulation.advance(duration_s=0.01)
        if interface is None:
            now = simulation.snapshot()
            t.append(now.time_s), q.append(now.q_rad), p.append(now.end_position_m)
        else:
            twin = interface.simulator.arm
            t.append(simulation.time_s - params.station.control_period_s)
            q.append(twin.joint_state()[:8]), p.append(twin.end_position_m())
    return np.array(t), np.array(q), np.array(p)


def _step_responses() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """q and p of the simulated station (fed as the prototype is) and of the twin after
    the same bend step, at the same times: (q_sim, p_sim, q_twin, p_twin)."""
    params, interface = _twin_station(
        "station: {controller_feedback: encoders}",
        "hardware: {bus: !SimulatedDrivers {reset_time_s: 0.05, current_noise_A: 0.0}}",
    )
    with interface:
        t_twin, q_twin, p_twin = _step_response(params, interface=interface)
        assert interface.fault is None
    t_sim, q_sim, p_sim = _step_response(params)
    np.testing.assert_allclose(t_twin[1:], t_sim[:-1], atol=1e-9)
    return q_sim[:-1], p_sim[:-1], q_twin[1:], p_twin[1:]


def test_the_twin_follows_the_simulated_station_through_the_transient() -> None:
    """The same bend step on the simulated station fed as the prototype is (the host's
    ramp and feedback sample, the encoders' estimates: ``controller_feedback: encoders``)
    and on the hardware station over the twin, in lockstep: the true joint angles within
    1 mrad and the end points within 1 mm at every 10 ms of the transient (the step
    moves a joint by 0.1 rad)."""
    q_sim, p_sim, q_twin, p_twin = _step_responses()
    assert np.abs(q_sim - q_sim[0]).max() > 0.05
    assert np.abs(q_twin - q_sim).max() < 1e-3
    assert np.linalg.norm(p_twin - p_sim, axis=1).max() < 1e-3


def test_a_paced_twin_runs_on_the_wall_clock_and_a_stalled_host_is_late(capsys, tmp_path) -> None:
    """``--paced``: the twin on the machine's clock at real time; a host that stops
    cycling for longer than ``hardware.deadline_s`` latches the late-cycle fault."""
    relaxed = "hardware={bus: !SimulatedDrivers {reset_time_s: 0.05}, startup_wait_s: 0.06,"
    relaxed += " deadline_s: 1.0, feedback_timeout_s: 1.0}"  # no real-time host here
    code, _, err = run(
        capsys, "lab", "--dry-run", "--paced", "--log", str(tmp_path / "paced"),
        "--set", relaxed, "--set", SHORT_STEPS,
    )  # fmt: skip
    assert code == 0, err
    params, interface = _twin_station(
        "hardware: {bus: !SimulatedDrivers {reset_time_s: 0.05, timing: paced},"
        " deadline_s: 0.5, feedback_timeout_s: 1.0}"  # wide: a shared machine's hiccups
    )
    with interface:
        assert interface.clock.real_time
        simulation = StationSimulation(params, interface=interface)
        interface.enable_motion()
        started = time.monotonic()
        simulation.advance(duration_s=0.3)
        assert time.monotonic() - started >= 0.29  # real time, not faster
        assert interface.fault is None, interface.fault
        original = interface.cycle

        def stalled(**kwargs):
            time.sleep(1.0)  # the host hangs once, twice the deadline
            interface.cycle = original
            return original(**kwargs)

        interface.cycle = stalled
        simulation.advance(duration_s=0.3)
        assert interface.fault is not None and "late" in interface.fault.reason


def test_the_twins_true_arm_may_differ_from_the_hosts_model() -> None:
    """``true_arm``: the drivers' arm has softer springs than the host believes; the host
    cannot see it (its estimate stays), the end point sags farther (what a motion-capture
    system sees, and calibration must find)."""
    ends, estimates = [], []
    for truth in ("[]", '["springs: {axial_stiffness_N_per_m: 2500}"]'):
        params, interface = _twin_station(
            f"hardware: {{bus: !SimulatedDrivers {{reset_time_s: 0.05, true_arm: {truth}}}}}",
            "lab: {steps: [{duration_s: 1.5, payload_kg: [0.5]}]}",
        )
        with interface:
            run = run_lab(params, interface=interface, report=lambda text: None)
            ends.append(interface.simulator.arm.end_position_m())
        estimates.append(run.steps[-1].final.end_position_m)
    np.testing.assert_allclose(estimates[0], estimates[1], atol=1e-3)
    assert ends[1][2] < ends[0][2] - 0.005  # softer springs: at least 5 mm lower


@pytest.mark.parametrize(
    ("arguments", "says"),
    [
        (["--paced"], "--paced and --seed are for simulated drivers: add --dry-run"),
        (["--dry-run", "--seed", "-1"], "a seed is a whole number in [0, 4294967295]"),
        (
            ["--dry-run", "--set", "hardware.bus=!SimulatedDrivers {timing: fast}"],
            "hardware.bus.timing = 'fast' is not one of 'lockstep', 'paced'",
        ),
    ],
)
def test_bad_twin_options_are_one_line_and_exit_2(capsys, arguments, says) -> None:
    code, _, err = run(capsys, "lab", *arguments)
    assert code == 2 and says in err and len(err.strip().splitlines()) == 1, err


def test_a_force_on_the_twins_end_moves_the_plant_not_the_encoders() -> None:
    """``TwinArm.set_end_force``: 2 N upwards lifts the end of the held arm (the payload's
    weight is about 2 N), while the spools, held by their drives, hardly turn."""
    params, interface = _twin_station()
    with interface:
        simulation = StationSimulation(params, interface=interface)
        interface.enable_motion()
        simulation.advance(duration_s=1.0)
        twin = interface.simulator.arm
        before, payouts = twin.end_position_m(), simulation.snapshot().spool_payouts_m
        twin.set_end_force(force_W_N=[0.0, 0.0, 2.0])
        simulation.advance(duration_s=1.0)
        after = twin.end_position_m()
        assert interface.fault is None
    assert after[2] > before[2] + 0.005
    np.testing.assert_allclose(simulation.snapshot().spool_payouts_m, payouts, atol=5e-4)


def test_a_stop_signal_inside_the_twins_step_still_stops_the_drivers(monkeypatch) -> None:
    """Ctrl-C that lands inside the twin's plant step (in one of its Python systems) cuts
    that step short; the host's stop, which runs the twin on, still holds and resets every
    driver."""
    params, interface = _twin_station()
    simulation = StationSimulation(params, interface=interface)
    interface.enable_motion()
    simulation.advance(duration_s=0.2)
    original, raised = cable_actuation._forces_into, []

    def interrupted(*arguments):
        if not raised:
            raised.append(True)
            raise KeyboardInterrupt
        return original(*arguments)

    monkeypatch.setattr(cable_actuation, "_forces_into", interrupted)
    with pytest.raises(KeyboardInterrupt):
        simulation.advance(duration_s=0.2)
    interface.close()
    assert raised and interface.fault is None
    drivers = interface.simulator
    assert all(drivers.mode(k) is None for k in range(len(interface.host.addresses)))
    assert not interface.host.faults  # every hold and reset went out


def test_a_script_that_waits_between_advances_is_never_late_in_lockstep() -> None:
    """The host's lockstep clock moves on while a script waits between two advances: the
    cycles go on from the clock's next period (the twin does not rewind), never late."""
    params, interface = _twin_station()
    with interface:
        simulation = StationSimulation(params, interface=interface)
        interface.enable_motion()
        simulation.advance(duration_s=0.1)
        interface.clock.sleep(0.08)  # longer than hardware.deadline_s
        simulation.advance(duration_s=0.1)
        assert interface.fault is None, interface.fault
        # The clock ran 0.2 s of cycles and the 0.08 s wait (to within a period).
        assert abs(interface.simulator.arm.time_s - interface.clock.now()) < 0.011


def test_a_failing_twin_does_not_keep_the_stop_from_the_drivers() -> None:
    """An exception of the simulated world while the host stops (it runs the twin on in
    its waits) is not the end of the stop: every driver is still held and reset."""
    params, interface = _twin_station()
    simulation = StationSimulation(params, interface=interface)
    interface.enable_motion()
    simulation.advance(duration_s=0.1)

    world, failures = interface.clock.world, []

    def broken_at_first(now_s: float) -> None:
        if len(failures) < 3:  # the first waits of the stop: the holds' 1 ms spacing
            failures.append(now_s)
            raise RuntimeError("the twin broke")
        world(now_s)

    interface.clock.world = broken_at_first
    interface.close()
    assert len(failures) == 3
    drivers = interface.simulator
    assert all(drivers.mode(k) is None for k in range(len(interface.host.addresses)))
