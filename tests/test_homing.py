"""Homing (lab step ``home``, ``systems.homing``) on the digital twin: the cables start
with hidden slack and the screw at a hidden radius; the zeros that the host finds are
checked against the twin's truth."""

import csv

import numpy as np
import pytest

from analysis.lab_runs import lab_summary, run_lab, write_lab_results
from systems.hardware import open_hardware
from systems.homing import Homing
from systems.lab_logs import LogFolder
from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import unstretched_lengths_from_payout_m
from vdscsm_drake.errors import InputError
from vdscsm_drake.forward_statics import forward_statics, pose_at_held_tensions
from vdscsm_drake.params import dump_params, load_params
from vdscsm_drake.screw_mechanism import ScrewMechanism
from vdscsm_drake.statics import Loads


def _twin(*, slack_m: list[float], true_radius_m: float, steps: str, homing: str = "{}"):
    drivers = (
        f"{{reset_time_s: 0.05, initial_slack_m: {slack_m},"
        f" true_arm: ['unit: {{radius_m: {true_radius_m}}}']}}"
    )
    return load_params(
        overrides=[
            f"hardware: {{bus: !SimulatedDrivers {drivers}, startup_wait_s: 0.06}}",
            f"lab: {{steps: {steps}, homing: {homing}}}",
        ]
    )


def test_homing_finds_hidden_slack_and_radius(tmp_path) -> None:
    """Random slack of up to 20 mm per cable and a radius the host does not know: after
    homing, every pay-out reading is within 0.2 mm of the twin's true pay-out and the
    radius within 0.5 mm of its true radius (when the homing reports its end, the arm
    held; in motion the readings would be a feedback period old); the log's times run
    on through the homing and the step after it."""
    rng = np.random.default_rng(2026)
    slack = [round(float(x), 5) for x in rng.uniform(0.0, 0.02, 6)]
    true_radius = round(float(rng.uniform(0.037, 0.045)), 5)
    params = _twin(
        slack_m=slack,
        true_radius_m=true_radius,
        steps="[{home: true, duration_s: 0.3}, {duration_s: 0.2}]",
    )
    log = LogFolder(tmp_path, run_id="0123456789ab")
    with open_hardware(params, log=log) as interface:
        twin = interface.simulator.arm
        before = interface.measure().payouts_m - twin.cable_payouts_m()
        assert np.abs(before).max() > 0.005  # the slack, unseen at start-up
        homed = {}

        def report(text: str) -> None:
            """The readings' errors when the homing reports its end (the arm held)."""
            if text.startswith("homing: every cable"):
                measured = interface.measure()
                homed["payouts"] = measured.payouts_m - twin.cable_payouts_m()
                homed["radius"] = measured.radius_m - twin.radius_m()

        run = run_lab(params, interface=interface, report=report)
        write_lab_results(run, folder=tmp_path, run_id=log.run_id)
    log.close()
    summary = lab_summary(run)
    assert run.fault is None and summary["homed"], summary
    np.testing.assert_array_less(np.abs(homed["payouts"]), 2e-4)
    assert abs(homed["radius"]) < 5e-4
    homing = summary["homing"]
    assert abs(homing["start_radius_m"] - true_radius) < 5e-5  # (half a rod turn: 0.27 mm)
    np.testing.assert_allclose(homing["tensions_N"], params.station.pretension_N, atol=0.3)
    with (tmp_path / "state.csv").open() as file:
        times = [float(row["time_s"]) for row in csv.DictReader(file)]
    np.testing.assert_allclose(np.diff(times), params.station.control_period_s, atol=1e-6)
    assert times[-1] == pytest.approx(homing["duration_s"] + 0.5, abs=0.02)
    ends = [step["time_s"] for step in summary["steps"]]
    np.testing.assert_allclose(ends, [homing["duration_s"] + 0.3, homing["duration_s"] + 0.5])


def test_homing_closes_a_fully_open_screw_onto_its_stop() -> None:
    """The screw at the open end of its range at start-up (the host assumes 40 mm): it
    still closes onto the stop and the radius is right (a screw motor three times as fast
    as the prototype's, in host and twin alike, keeps the test short)."""
    params = _twin(
        slack_m=[],
        true_radius_m=0.06,
        steps="[{home: true, duration_s: 0.1}]",
    )
    params = load_params(
        overrides=[dump_params(params), "screw: {motor: {rated_speed_rad_per_s: 3400}}"]
    )
    with open_hardware(params) as interface:
        run = run_lab(params, interface=interface, report=lambda text: None)
        radius_error = interface.measure().radius_m - interface.simulator.arm.radius_m()
    assert run.fault is None and run.homing.homed, run.fault
    assert run.homing.start_radius_m == pytest.approx(0.06, abs=5e-4)
    assert abs(radius_error) < 5e-4


def test_an_offset_rod_target_outside_the_range_moves_only_towards_it() -> None:
    """After ``offset_readings`` reads the rod half a turn beyond the open end (the
    homing's first step), a command to open further leaves the target where it is, one to
    close moves it; a pay-out offset that is not finite is refused."""
    params = _twin(slack_m=[], true_radius_m=0.04, steps="[{duration_s: 1}]")
    with open_hardware(params) as interface:
        interface.enable_motion()
        rod_max = ScrewMechanism.from_params(params).rod_angle_max_rad
        reading = interface.measure().rod_angle_rad
        interface.offset_readings(rod_angle_offset_rad=rod_max + np.pi - reading)
        beyond = interface.rod_target_rad
        assert beyond == pytest.approx(rod_max + np.pi)
        hold = interface.measure().payouts_m
        for speed, moved in ((1000.0, 0.0), (-1000.0, -1.0)):
            interface.clock.sleep(params.station.control_period_s)
            interface.cycle(
                time_s=0.0,
                payout_targets_m=hold,
                screw_motor_speed_rad_per_s=speed,
                period_s=params.station.control_period_s,
                lateness_s=0.0,
            )
            assert np.sign(interface.rod_target_rad - beyond) == moved
        with pytest.raises(ValueError, match="finite pay-out offsets"):
            interface.offset_readings(payout_offsets_m=np.full(6, np.nan))
        assert interface.fault is None


def test_a_homing_that_runs_out_of_time_latches_a_fault() -> None:
    """The screw needs longer than lab.homing.timeout_s to find its stop: a fault that
    names what the homing waited for, no motion command from its cycle on, the drivers
    held and reset, and a summary that says the run has not homed."""
    params = _twin(
        slack_m=[],
        true_radius_m=0.05,
        steps="[{home: true}, {duration_s: 1.0}]",
        homing="{timeout_s: 1.0}",
    )
    with open_hardware(params) as interface:
        run = run_lab(params, interface=interface, report=lambda text: None)
        assert interface.fault is not None and not interface.motion_enabled
        # One motion command per driver in every cycle before the latching one, none
        # in it or after it.
        drivers = interface.simulator
        sent = list(drivers.motion_commands)
        interface.clock.sleep(0.2)
        assert list(drivers.motion_commands) == sent
        period = params.station.control_period_s
        assert set(sent) == {round(run.homing.duration_s / period) - 1}
    summary = lab_summary(run)
    assert "lab.homing.timeout_s = 1 s (waiting for the screw's closed stop)" in run.fault
    assert not summary["homed"] and not summary["steps"][0]["completed"]
    assert len(summary["steps"]) == 1


@pytest.mark.parametrize("error", [KeyboardInterrupt, RuntimeError])
def test_a_homing_cut_short_leaves_the_drivers_held_and_reset(monkeypatch, error) -> None:
    """A stop signal or an error in the middle of the homing (here while the cables are
    tensioned): an error leaves ``run_lab`` disarmed, and either way the drivers are held
    and reset once the interface closes (the ``with`` block, the CLI's ``finally``)."""

    def cut_short(*args, **kwargs):
        raise error

    monkeypatch.setattr(Homing, "_tension_cables", cut_short)
    params = _twin(slack_m=[], true_radius_m=0.041, steps="[{home: true}]")
    with pytest.raises(error), open_hardware(params) as interface:
        try:
            run_lab(params, interface=interface, report=lambda text: None)
        finally:
            armed_after = interface.motion_enabled
    assert armed_after == (error is KeyboardInterrupt)
    drivers = interface.simulator
    assert all(drivers.mode(k) is None for k in range(len(interface.host.addresses)))


def test_the_pose_at_held_tensions_is_the_forward_statics_of_its_payouts() -> None:
    """``pose_at_held_tensions`` inverts forward statics: at its pay-outs the arm takes its
    pose with its tensions (uneven ones, under a payload)."""
    params = load_params()
    arm = Arm.from_params(params)
    loads = Loads.with_hanging_mass(mass_kg=0.3)
    tensions = np.array([4.0, 7.0, 5.0, 3.0, 6.0, 8.0])
    held = pose_at_held_tensions(arm=arm, radius_m=0.045, cable_tensions_N=tensions, loads=loads)
    assert held.converged
    equilibrium = forward_statics(
        arm=arm,
        radius_m=0.045,
        unstretched_lengths_m=unstretched_lengths_from_payout_m(payout_m=held.payouts_m, arm=arm),
        loads=loads,
    )
    np.testing.assert_allclose(equilibrium.cable_tensions_N[0], tensions, rtol=1e-8)
    np.testing.assert_allclose(equilibrium.q_rad[0], held.q_rad, atol=1e-10)


@pytest.mark.parametrize(
    ("overrides", "says"),
    [
        (
            ["lab: {steps: [{duration_s: 1}, {home: true}]}"],
            "lab.steps[1].home: only the first step can home",
        ),
        (
            ["lab: {steps: [{home: true, radius_m: [0.05]}]}"],
            "lab.steps[0] homes and sets radius_m: a homing step commands nothing else",
        ),
        (
            [
                "hardware: {bus: !SimulatedDrivers {physics: quasi-static}}",
                "lab: {steps: [{home: true}]}",
            ],
            "lab.steps[0].home needs the prototype or the twin",
        ),
        (
            ["station: {pretension_N: 0}", "lab: {steps: [{home: true}]}"],
            "lab.steps[0].home tensions every cable to station.pretension_N = 0 N: it needs"
            " one > 0",
        ),
        (
            ["hardware: {bus: !SimulatedDrivers {initial_slack_m: [0.01, 0.01]}}"],
            "hardware.bus.initial_slack_m has 2 values: expected one per cable, 3m = 6",
        ),
        (
            ["lab: {steps: [{home: true}], homing: {tension_tolerance_N: 2.5}}"],
            "lab.homing.tension_tolerance_N = 2.5 N: homing needs it below half",
        ),
        (
            ["lab: {homing: {screw_stop_current_A: 2.0}}"],
            "lab.homing.screw_stop_current_A = 2",
        ),
    ],
)
def test_bad_homing_input_is_refused(overrides, says) -> None:
    with pytest.raises(InputError) as refused:
        load_params(overrides=overrides)
    assert says in str(refused.value)
