"""The LeafSystems and the simulated station: physics and contracts."""

import base64
import math
import re

import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from analysis.load_tests import STIFFNESS_MASS_KG, STIFFNESS_RADII_M, run_load_case
from systems.arm_physics import add_arm_physics
from systems.cable_actuation import CableActuation
from systems.cable_drives import CableDrives
from systems.controller import ArmController
from systems.simulation import StationSimulation, run_scenario
from systems.station import build_station
from systems.variable_diameter_screw import VariableDiameterScrew
from tests.numerics import random_angles
from vdscsm_drake.cable_drive_model import CableDriveModel
from vdscsm_drake.cables import cable_kinematics, spool_payouts_m, straight_cable_lengths_m
from vdscsm_drake.errors import InputError
from vdscsm_drake.params import load_params
from vdscsm_drake.screw_mechanism import ScrewMechanism


@pytest.fixture(scope="module")
def stiffness_cases():
    """The eq. (23) cases: 200 g at r = 30, 40, 50 mm, settled and measured."""
    params = load_params()
    return [
        run_load_case(params=params, radius_m=r, mass_kg=STIFFNESS_MASS_KG)
        for r in STIFFNESS_RADII_M
    ]


def test_settled_simulation_agrees_with_forward_statics(stiffness_cases) -> None:
    """The settled plant is the model's equilibrium for the spools' actual pay-outs."""
    for case in stiffness_cases:
        assert case.settled
        assert case.statics.converged[0] and case.statics.stable[0]
        np.testing.assert_allclose(case.state.q_rad, case.statics.q_rad[0], atol=1e-4)
        np.testing.assert_allclose(
            case.state.cable_tensions_N, case.statics.cable_tensions_N[0], rtol=0.01, atol=1e-3
        )
        # The controller held the end on the horizontal axis (z = 0).
        np.testing.assert_allclose(case.state.end_position_m, case.end_target_m, atol=1e-3)


def test_simulated_stiffness_matches_eq19_within_5_percent(stiffness_cases) -> None:
    for case in stiffness_cases:
        ratio = case.simulated_stiffness_z_N_per_m / case.eq19_stiffness_z_N_per_m
        assert abs(ratio - 1.0) < 0.05, (case.radius_m, ratio)
        # The held drives are compliant, so the simulation is a little softer, never stiffer.
        assert ratio < 1.0
    # Stiffness grows with the radius (Section IV).
    stiffness = [case.simulated_stiffness_z_N_per_m for case in stiffness_cases]
    assert stiffness == sorted(stiffness)


def test_a_slack_cable_carries_no_tension_and_a_taut_one_is_elastic(arm) -> None:
    system = CableActuation(arm=arm, friction_speed_m_per_s=1e-3)
    context = system.CreateDefaultContext()
    system.reel_in_speeds.FixValue(context, np.zeros(arm.num_cables))
    radius = 0.04
    q = np.zeros(arm.num_angles)
    q[0] = 0.1  # bend joint 1: some cables lengthen, the opposite ones shorten
    system.plant_state.FixValue(context, np.concatenate([q, np.zeros(arm.num_angles)]))
    system.radius.FixValue(context, [radius])
    lengths = cable_kinematics(q_rad=q, radius_m=radius, arm=arm).cable_lengths_m[0]
    payouts = lengths - straight_cable_lengths_m(arm=arm) - 1e-4  # 0.1 mm stretch each
    payouts[0] += 2e-3  # cable 1 released by 2 mm: slack
    system.spool_payouts.FixValue(context, payouts)
    tensions = system.tensions.Eval(context)
    assert tensions[0] == 0.0
    unstretched = straight_cable_lengths_m(arm=arm) + payouts
    expected = arm.cable_axial_rigidity_N / unstretched[1:] * (lengths[1:] - unstretched[1:])
    np.testing.assert_allclose(tensions[1:], expected, rtol=1e-12)
    # Every cable released: no tension, no force.
    system.spool_payouts.FixValue(context, np.full(arm.num_cables, 1.0))
    np.testing.assert_array_equal(system.tensions.Eval(context), 0.0)
    np.testing.assert_array_equal(system.cable_generalized_force.Eval(context), 0.0)


def test_the_cables_reject_a_radius_outside_the_range_after_one_inside(arm) -> None:
    """The range check runs once per radius: a radius out of range (or NaN) after one in
    range is still refused, in any context."""
    system = CableActuation(arm=arm, friction_speed_m_per_s=1e-3)
    for radius in (0.07, math.nan):
        context = system.CreateDefaultContext()
        system.plant_state.FixValue(context, np.zeros(2 * arm.num_angles))
        system.spool_payouts.FixValue(context, np.zeros(arm.num_cables))
        system.reel_in_speeds.FixValue(context, np.zeros(arm.num_cables))
        system.radius.FixValue(context, [0.04])
        system.tensions.Eval(context)
        system.radius.FixValue(context, [radius])
        with pytest.raises(InputError, match="radius_m"):
            system.tensions.Eval(context)


def test_cable_and_spring_generalized_forces_are_minus_J_transpose_T(params, rng) -> None:
    """In the plant's order and signs: Q' = P Q with Q = -J_Lc^T T_c and -J_Ls^T T_s; the
    plant gets their sum."""
    station = build_station(params)
    arm_plant = station.arm_plant
    arm, P = arm_plant.arm, arm_plant.model_to_plant
    system = CableActuation(arm=arm, friction_speed_m_per_s=1e-3)
    context = system.CreateDefaultContext()
    system.reel_in_speeds.FixValue(context, np.zeros(arm.num_cables))
    radius = 0.045
    system.radius.FixValue(context, [radius])
    for q in random_angles(arm, rng, 3) * 0.3:
        system.plant_state.FixValue(context, np.concatenate([P @ q, np.zeros(arm.num_angles)]))
        kin = cable_kinematics(q_rad=q, radius_m=radius, arm=arm)
        payouts = kin.cable_lengths_m[0] - straight_cable_lengths_m(arm=arm) - 5e-4  # all taut
        system.spool_payouts.FixValue(context, payouts)
        T = system.tensions.Eval(context)
        assert np.all(T > 0.0)
        cable_force = system.cable_generalized_force.Eval(context)
        np.testing.assert_allclose(cable_force, P @ (-kin.J_Lc[0].T @ T), rtol=1e-10, atol=1e-12)
        forces = system.spring_forces.Eval(context)
        np.testing.assert_allclose(system.spring_lengths.Eval(context), kin.spring_lengths_m[0])
        spring_force = system.spring_generalized_force.Eval(context)
        np.testing.assert_allclose(
            spring_force, P @ (-kin.J_Ls[0].T @ forces), rtol=1e-10, atol=1e-12
        )
        np.testing.assert_array_equal(
            system.generalized_force.Eval(context), cable_force + spring_force
        )


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_the_screw_stops_at_the_ends_of_its_range(params, direction) -> None:
    screw = ScrewMechanism.from_params(params)
    system = VariableDiameterScrew(screw=screw, initial_radius_m=0.045, period_s=0.01)
    context = system.CreateDefaultContext()
    system.motor_speed_command.FixValue(context, [direction * 1e4])  # far beyond the range
    simulator = Simulator(system, context)
    simulator.AdvanceTo(60.0)
    end = params.unit.radius_max_m if direction > 0 else params.unit.radius_min_m
    assert system.radius.Eval(context)[0] == pytest.approx(end, abs=1e-12)
    assert system.radius_rate.Eval(context)[0] == 0.0
    h_end = screw.unit.h_min_m if direction > 0 else screw.unit.h_max_m
    assert system.h.Eval(context)[0] == pytest.approx(h_end, abs=1e-12)


def test_the_screw_follows_its_command_inside_the_range(params) -> None:
    screw = ScrewMechanism.from_params(params)
    system = VariableDiameterScrew(screw=screw, initial_radius_m=0.04, period_s=0.01)
    context = system.CreateDefaultContext()
    motor_speed = 100.0  # rad/s
    system.motor_speed_command.FixValue(context, [motor_speed])
    Simulator(system, context).AdvanceTo(1.0)
    rod_angle = (
        screw.rod_angle_rad(h_m=screw.unit.h_m(radius_m=0.04))
        + motor_speed / screw.motor_gear_ratio
    )
    np.testing.assert_allclose(
        system.h.Eval(context)[0], screw.h_m(rod_angle_rad=rod_angle), rtol=1e-12
    )


def test_the_drives_reel_in_speeds_are_r_s_times_their_spool_speeds(params) -> None:
    """The reel-in speeds (a state of their own, read by the cables every plant step) are
    r_s theta_dot of the spools' speeds, while the spools move and after a reset."""
    model = CableDriveModel.from_params(params)
    start = np.zeros(6)
    drives = CableDrives(model=model, initial_payouts_m=start, period_s=0.005)
    context = drives.CreateDefaultContext()
    drives.payout_targets.FixValue(context, start + np.array([-4, -2, 0, 1, 3, 5]) * 1e-3)
    drives.tensions.FixValue(context, np.full(6, 10.0))
    Simulator(drives, context).AdvanceTo(0.02)  # mid-move
    speeds = drives.speeds(context)
    assert np.abs(speeds).max() > 1.0  # [rad/s]
    np.testing.assert_array_equal(
        drives.reel_in_speeds.Eval(context), model.spool_radius_m * speeds
    )
    drives.set_payouts(context, payouts_m=np.full(6, 1e-3))
    np.testing.assert_array_equal(drives.reel_in_speeds.Eval(context), np.zeros(6))


def test_the_segment_loop_takes_the_gains_of_the_radius_it_measures(params) -> None:
    """A controller that measured 30 mm and then 55 mm commands at 55 mm what one that
    measured 55 mm from the start commands: the gains, kept with the rod angles, are
    computed anew when the measured radius changes."""
    m = params.chain.num_segments

    def command(*radii_m: float) -> np.ndarray:
        controller = ArmController(params=params, period_s=0.01, initial_radius_m=0.04)
        context = controller.CreateDefaultContext()
        controller.segment_targets.FixValue(context, np.full(2 * m, 0.05))
        controller.joint_state.FixValue(context, np.zeros(8 * m))
        controller.radius_target.FixValue(context, [radii_m[-1]])
        for radius in radii_m:
            controller.radius.FixValue(context, [radius])
            update = controller.EvalUniquePeriodicDiscreteUpdate(context)
        return update.get_vector(1).CopyToVector()

    gains = ArmController(params=params, period_s=0.01, initial_radius_m=0.04).segment_gains
    assert gains(radius_m=0.030) != gains(radius_m=0.055)  # the schedule moves between them
    np.testing.assert_array_equal(command(0.030, 0.055), command(0.055))


def test_a_damped_arm_held_by_its_drives_comes_to_rest(params) -> None:
    simulation = StationSimulation(params)
    simulation.hold(holding=True)
    plant = simulation.station.arm_plant.plant
    plant.SetVelocities(simulation.station.plant_context(simulation.context), np.full(8, 0.5))
    simulation.advance(duration_s=0.2)
    moving = np.abs(simulation.snapshot().v_rad_per_s).max()
    assert moving > 1e-3
    assert simulation.settle(timeout_s=5.0, speed_tolerance_rad_per_s=1e-6)


def test_meshcat_on_localhost_records_a_replay(params, tmp_path) -> None:
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    assert "localhost" in meshcat.web_url()
    html = tmp_path / "replay.html"
    run = run_scenario(params, duration_s=0.2, meshcat=meshcat, html_path=html)
    text = html.read_text()
    assert text.startswith("<!DOCTYPE html>")
    # The replay's commands are embedded as base64 msgpack; the animation must move the
    # cables and corner blocks, not only the plant's bodies.
    commands = [base64.b64decode(b) for b in re.findall(r"base64,([A-Za-z0-9+/=]+)\"", text)]
    animation = b"".join(c for c in commands if b"set_animation" in c)
    assert b"/vdscsm/cables/cable_1_1/joint_1" in animation and b".scale" in animation
    assert b"/vdscsm/corner_blocks/unit_1/block_1" in animation
    assert run.final.time_s == pytest.approx(0.2)
    assert not list(tmp_path.glob(".*.tmp"))  # written atomically


def test_the_screw_motor_stalls_at_a_hard_stop(params) -> None:
    """Its current: the no-load current while it turns, the driver's current limit while it
    is commanded on against the open end's stop (what homing finds the stop by)."""
    builder = DiagramBuilder()
    physics = add_arm_physics(builder, params=params)
    arm = physics.arm_plant.arm
    payouts = spool_payouts_m(
        segment_bends_rad=np.zeros(2 * arm.num_segments),
        radius_m=params.unit.radius_m,
        pretension_N=params.station.pretension_N,
        arm=arm,
    )
    opening = 3e3  # [rad/s] at the motor: from 40 mm to the open end in about 8 s
    physics.connect_commands(
        builder,
        payout_targets=builder.AddSystem(ConstantVectorSource(payouts)).get_output_port(),
        screw_motor_speed=builder.AddSystem(ConstantVectorSource([opening])).get_output_port(),
    )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    currents = physics.motor_currents.get_system().GetMyContextFromRoot(context)
    screw = physics.screw.GetMyContextFromRoot(context)
    simulator.AdvanceTo(0.1)
    motor = params.screw.motor
    assert physics.motor_currents.Eval(currents)[-1] == motor.no_load_current_A
    simulator.AdvanceTo(12.0)
    assert physics.screw.radius.Eval(screw)[0] == pytest.approx(params.unit.radius_max_m)
    assert physics.motor_currents.Eval(currents)[-1] == params.station.drive_current_limit_A
