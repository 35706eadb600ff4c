"""The end-position control mode, its estimates and the radius-aware dynamics (issue 14):
held poses against forward statics, the simulated and the prototype station (on the
digital twin) holding the paper's load tests, refusals, gain scheduling, unit inertia."""

import copy
import itertools
import math

import numpy as np
import pytest
from pydrake.multibody.tree import RotationalInertia, SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from analysis.diameter_change import run_diameter_change
from analysis.load_tests import LOAD_TEST_CASES, run_load_test
from analysis.step_response import STEP_RADII_M, settling_spread, step_response
from systems.controller import ArmController
from systems.hardware import ArmHardware, open_hardware
from systems.motion_capture_replay import MotionCaptureReplay, read_motion_capture
from systems.simulation import StationSimulation
from systems.statics_estimates import StaticsEstimates
from tests.can_rig import one_cycle
from vdscsm_drake.arm import Arm
from vdscsm_drake.cable_drive_model import CableDriveModel
from vdscsm_drake.cables import unstretched_lengths_from_payout_m
from vdscsm_drake.end_hold import hold_end, horizontal_end_target_m, track_held_pose
from vdscsm_drake.errors import InputError
from vdscsm_drake.forward_statics import forward_statics
from vdscsm_drake.kinematics import forward_kinematics
from vdscsm_drake.params import load_params
from vdscsm_drake.plant import add_arm_plant
from vdscsm_drake.statics import Loads
from vdscsm_drake.unit_inertia import UnitMasses, unit_central_inertia_kg_m2

TWIN = "hardware: {bus: !SimulatedDrivers {reset_time_s: 0.05}, startup_wait_s: 0.06}"
END_MODE = "station: {control_target: end_position}"


def test_a_held_pose_is_what_forward_statics_of_its_pay_outs_settles_to(arm) -> None:
    """Feedforward against statics: the pay-outs of the held pose, under the same load,
    have that pose as their equilibrium, with the end at the target."""
    target = horizontal_end_target_m(arm=arm)
    for radius, mass in LOAD_TEST_CASES:
        loads = Loads.with_hanging_mass(mass_kg=mass)
        held = hold_end(
            arm=arm, p_AE_target_m=target, radius_m=radius, loads=loads, tension_min_N=5.0
        )
        assert held.held, held.reason
        assert held.cable_tensions_N.min() >= 5.0 - 1e-9 and held.least_stiffness_N_m_per_rad > 0
        equilibrium = forward_statics(
            arm=arm,
            radius_m=radius,
            unstretched_lengths_m=unstretched_lengths_from_payout_m(
                payout_m=held.payouts_m, arm=arm
            ),
            loads=loads,
        )
        assert equilibrium.converged[0] and equilibrium.stable[0]
        np.testing.assert_allclose(equilibrium.q_rad[0], held.q_rad, atol=1e-9)
        np.testing.assert_allclose(equilibrium.p_AE_m[0], target, atol=1e-9)
        np.testing.assert_allclose(
            equilibrium.cable_tensions_N[0], held.cable_tensions_N, rtol=1e-7
        )


def test_the_tracking_step_converges_quadratically(arm) -> None:
    """From a held pose, a moved target, radius and payload: Newton's residuals square."""
    target = horizontal_end_target_m(arm=arm)
    held = hold_end(
        arm=arm,
        p_AE_target_m=target,
        radius_m=0.046,
        loads=Loads.with_hanging_mass(mass_kg=0.5),
        tension_min_N=5.0,
    )
    q, tensions = held.q_rad, held.cable_tensions_N
    moved = target + np.array([0.0, 0.0005, -0.001])
    loads = Loads.with_hanging_mass(mass_kg=0.52)
    residuals = []
    for _ in range(4):
        step = track_held_pose(
            arm=arm,
            q_rad=q,
            cable_tensions_N=tensions,
            p_AE_target_m=moved,
            radius_m=0.0465,
            loads=loads,
            tension_min_N=5.0,
        )
        assert step.held
        residuals.append(step.residual)
        q, tensions = step.q_rad, step.cable_tensions_N
    assert residuals[0] > 0.1
    for before, after in itertools.pairwise(residuals[:3]):
        assert after < 10.0 * before**2
    assert residuals[3] < 1e-10
    np.testing.assert_allclose(forward_kinematics(q_rad=q, arm=arm).p_AE[0], moved, atol=1e-12)


@pytest.mark.parametrize(
    ("target", "radius", "mass", "overrides", "reason"),
    [
        ([0.66, 0.0, 0.0], 0.04, 0.2, [], "beyond the arm's reach"),
        ([0.645, 0.0, 0.0], 0.03, 3.0, [], "cannot hold the target under the load"),
        ([0.30, 0.0, 0.55], 0.04, 0.2, [], "no pose inside the joint limits reaches the target"),
        ([0.50, 0.0, -0.35], 0.04, 0.2, [], "the pose that holds the target buckles"),
        ([0.645, 0.0, 0.0], 0.06, 1.0, ["springs: {axial_stiffness_N_per_m: 1000.0}"], "buckles"),
    ],
)
def test_a_target_the_arm_cannot_hold_is_refused_with_the_reason(
    target, radius, mass, overrides, reason
) -> None:
    arm = Arm.from_params(load_params(overrides=overrides))
    held = hold_end(
        arm=arm,
        p_AE_target_m=np.array(target),
        radius_m=radius,
        loads=Loads.with_hanging_mass(mass_kg=mass),
        tension_min_N=5.0,
    )
    assert not held.held and reason in held.reason
    assert np.all(np.isnan(held.payouts_m))


@pytest.fixture(scope="module")
def load_test():
    """The paper's load-test sequence on the simulated station, the end held horizontal."""
    return run_load_test(params=load_params())


def test_the_simulated_station_holds_the_end_horizontal_within_1_mm(load_test) -> None:
    for phase in load_test.phases:
        assert phase.settled, phase
        error = np.linalg.norm(phase.state.end_position_m - load_test.end_target_m)
        assert error < 1e-3, (phase.radius_m, phase.mass_kg, error)
        assert abs(phase.state.end_position_m[2]) < 1e-3  # horizontal: z = 0


def test_the_settled_load_test_is_the_equilibrium_of_its_spools(load_test, arm) -> None:
    """Simulation against statics: the settled plant is forward statics of its pay-outs."""
    for phase in load_test.phases:
        state = phase.state
        equilibrium = forward_statics(
            arm=arm,
            radius_m=state.radius_m,
            unstretched_lengths_m=unstretched_lengths_from_payout_m(
                payout_m=state.spool_payouts_m, arm=arm
            ),
            loads=Loads.with_hanging_mass(mass_kg=phase.mass_kg),
        )
        np.testing.assert_allclose(state.q_rad, equilibrium.q_rad[0], atol=1e-4)
        np.testing.assert_allclose(state.end_position_m, equilibrium.p_AE_m[0], atol=5e-5)


def test_the_end_stays_within_2_mm_while_the_diameter_opens_under_load(params) -> None:
    run = run_diameter_change(params=params)
    assert math.isfinite(run.reached_time_s)  # the screw got to 60 mm
    assert run.largest_end_error_m < 2e-3, run.largest_end_error_m


def _twin_case(radius_m: float, mass_kg: float, *overrides: str):
    """The prototype build on the digital twin (lockstep), the end held horizontal with
    ``mass_kg`` hung at ``radius_m``, after 8 s; (simulation, interface, twin) with the
    interface open (the caller closes it)."""
    params = load_params(
        overrides=[
            TWIN,
            END_MODE,
            f"unit: {{radius_m: {radius_m}}}",
            f"station: {{payload_kg: {mass_kg}}}",
            *overrides,
        ]
    )
    interface = open_hardware(params)
    simulation = StationSimulation(params, interface=interface)
    twin = interface.simulator.arm
    twin.set_payload_mass(mass_kg=mass_kg)
    interface.enable_motion()
    simulation.advance(duration_s=8.0)
    return simulation, interface, twin


@pytest.mark.parametrize(("radius", "mass"), LOAD_TEST_CASES)
def test_the_prototype_build_holds_the_load_test_on_its_own_estimates(radius, mass) -> None:
    """No plant truth in the loop: the twin's true end within 2 mm of the target, and the
    host's estimates within 10 % (payload) and 1 mm (end) of the twin's truth."""
    simulation, interface, twin = _twin_case(radius, mass)
    with interface:
        assert interface.fault is None
        root = simulation.station.diagram.GetMyContextFromRoot(simulation.context)
        payload = simulation.station.diagram.GetOutputPort("payload_estimate").Eval(root)[0]
        estimated = simulation.snapshot().end_position_m
        truth = twin.end_position_m()
    target = horizontal_end_target_m(arm=Arm.from_params(simulation.params))
    assert np.linalg.norm(truth - target) < 2e-3, truth - target
    assert abs(payload / mass - 1.0) < 0.10, payload
    assert np.linalg.norm(estimated - truth) < 1e-3, estimated - truth


def test_a_refused_target_sends_no_motion_command() -> None:
    """An end target the arm cannot hold reaches the prototype build's controller: it goes
    on holding the target it held (its pay-outs move by no more than the tracking of that
    target does, the arm stays), and the status names the reason. The simulation's
    ``command`` refuses it before anything is sent."""
    simulation, interface, twin = _twin_case(0.032, 0.2)
    with interface:
        station = simulation.station
        controller_context = station.controller_context(simulation.context)
        held_payouts = station.controller.payout_targets.Eval(controller_context).copy()
        end_before = twin.end_position_m()
        held_target = simulation.end_target_status.held_target_m
        far = [0.3, 0.0, 0.55]
        with pytest.raises(
            InputError, match=r"end_target_m = \[0\.3, 0\.0, 0\.55\].*no pose inside the joint"
        ):
            simulation.command(end_target_m=np.array(far))
        simulation.diagram.GetInputPort("end_target").FixValue(simulation.context, far)
        simulation.advance(duration_s=0.5)
        assert interface.fault is None
        status = simulation.end_target_status
        assert status.refused_target_m == tuple(far) and status.held_target_m == held_target
        assert "Newton's method found no pose that holds the target" in status.reason
        # The target far away would move the pay-outs by centimetres; holding moves them
        # by micrometres, and the end not at all.
        np.testing.assert_allclose(
            station.controller.payout_targets.Eval(controller_context), held_payouts, atol=2e-5
        )
        np.testing.assert_allclose(twin.end_position_m(), end_before, atol=5e-5)


def test_an_estimate_that_does_not_converge_is_a_latched_fault(rig) -> None:
    with rig.interface() as interface:
        hardware = ArmHardware(interface=interface, period_s=0.01)
        context = hardware.CreateDefaultContext()
        hardware.payout_targets.FixValue(context, interface.initial_payouts_m)
        hardware.screw_motor_speed.FixValue(context, [0.0])
        hardware.estimate_converged.FixValue(context, [1.0])
        interface.enable_motion()
        hardware.EvalUniquePeriodicDiscreteUpdate(context)
        assert interface.fault is None
        hardware.estimate_converged.FixValue(context, [0.0])
        hardware.EvalUniquePeriodicDiscreteUpdate(context)
        assert interface.fault is not None
        assert "estimates: the pose of the measured pay-outs did not converge" in (
            interface.fault.reason
        )
        assert not interface.motion_enabled
        one_cycle(interface)  # no motion command after the fault either
        assert not interface.motion_enabled


def _estimates_at(params, *, payouts, currents, radius):
    estimates = StaticsEstimates(params=params, period_s=0.01)
    context = estimates.CreateDefaultContext()
    estimates.spool_payouts.FixValue(context, payouts)
    estimates.cable_currents.FixValue(context, currents)
    estimates.radius.FixValue(context, [radius])
    return estimates, context


def test_the_estimates_recover_a_hidden_payload_and_its_sag(params, arm) -> None:
    """A hidden truth: the equilibrium of given pay-outs under 0.7 kg, with the currents
    that hold its tensions. The estimates start from no payload and find the mass, the
    sagged pose and the end point."""
    radius, mass = 0.046, 0.7
    held = hold_end(
        arm=arm,
        p_AE_target_m=horizontal_end_target_m(arm=arm),
        radius_m=radius,
        loads=Loads.with_hanging_mass(mass_kg=0.5),
        tension_min_N=5.0,
    )
    truth = forward_statics(
        arm=arm,
        radius_m=radius,
        unstretched_lengths_m=unstretched_lengths_from_payout_m(payout_m=held.payouts_m, arm=arm),
        loads=Loads.with_hanging_mass(mass_kg=mass),
    )
    assert truth.p_AE_m[0, 2] < -1e-3  # 200 g more than the pose was held for: it sags
    drive = CableDriveModel.from_params(params)
    currents = truth.cable_tensions_N[0] * drive.spool_radius_m / drive.torque_per_amp_N_m_per_A
    estimates, context = _estimates_at(
        params, payouts=held.payouts_m, currents=currents, radius=radius
    )
    for _ in range(600):  # 6 s, twelve time constants of the payload filter
        context.SetDiscreteState(estimates.EvalUniquePeriodicDiscreteUpdate(context))
    payload = estimates.payload.Eval(context)[0]
    assert payload == pytest.approx(mass, rel=1e-3)
    assert estimates.estimate_converged.Eval(context)[0] == 1.0
    q = estimates.joint_state.Eval(context)[: arm.num_angles]
    np.testing.assert_allclose(q, truth.q_rad[0], atol=1e-5)
    np.testing.assert_allclose(estimates.end_position.Eval(context), truth.p_AE_m[0], atol=1e-5)
    np.testing.assert_allclose(estimates.cable_tensions.Eval(context), truth.cable_tensions_N[0])


def test_a_fresh_motion_capture_sample_is_the_end_estimate(params, tmp_path) -> None:
    path = tmp_path / "mocap.csv"
    path.write_text(
        "run_id,time_s,end_x_m,end_y_m,end_z_m\nr,0.0,0.64,0.001,-0.002\nr,0.1,0.641,0.0,-0.003\n"
    )
    samples = read_motion_capture(path=path)
    builder = DiagramBuilder()
    replay = builder.AddSystem(MotionCaptureReplay(samples=samples, max_age_s=0.05))
    estimates = builder.AddSystem(StaticsEstimates(params=params, period_s=0.01))
    builder.Connect(replay.end_position_measured, estimates.end_position_measured)
    for port in (estimates.spool_payouts, estimates.cable_currents, estimates.radius):
        builder.ExportInput(port, port.get_name())
    builder.ExportOutput(estimates.end_position, "end_position")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    diagram.GetInputPort("spool_payouts").FixValue(context, np.zeros(6))
    diagram.GetInputPort("cable_currents").FixValue(context, np.zeros(6))
    diagram.GetInputPort("radius").FixValue(context, [0.04])
    end = diagram.GetOutputPort("end_position")
    for time_s, expected in ((0.0, [0.64, 0.001, -0.002]), (0.12, [0.641, 0.0, -0.003])):
        context.SetTime(time_s)
        np.testing.assert_array_equal(end.Eval(context), expected)
    context.SetTime(0.2)  # the last sample is 0.1 s old: the model's end point again
    model = forward_statics(
        arm=Arm.from_params(params),
        radius_m=0.04,
        unstretched_lengths_m=unstretched_lengths_from_payout_m(
            payout_m=np.zeros(6), arm=Arm.from_params(params)
        ),
        loads=Loads(),
    )
    np.testing.assert_allclose(end.Eval(context), model.p_AE_m[0], atol=1e-9)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("time_s,x\n0,1\n", "the header must name the columns"),
        ("time_s,end_x_m,end_y_m,end_z_m\n0,1,2\n", "line 2 is not a row of numbers"),
        ("time_s,end_x_m,end_y_m,end_z_m\n0.1,1,2,3\n0.1,1,2,3\n", "line 3: the times must"),
        ("time_s,end_x_m,end_y_m,end_z_m\n", "no samples"),
    ],
)
def test_a_bad_motion_capture_file_names_the_parameter_and_the_line(
    tmp_path, text, message
) -> None:
    path = tmp_path / "mocap.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=f"hardware.motion_capture_csv = .*{message}"):
        read_motion_capture(path=path, name="hardware.motion_capture_csv")
    with pytest.raises(InputError, match="no such file"):
        load_params(overrides=[f"hardware: {{motion_capture_csv: {tmp_path / 'none.csv'}}}"])


def test_scheduled_gains_settle_alike_across_the_radius_range(params) -> None:
    """The 2 % settling time of a 5 deg segment step at 30, 45 and 60 mm within a factor
    1.5 with the gains scheduled on r, and closer together than with fixed gains (both
    spreads are reported by the ``gain_schedule`` study of ``vdscsm reproduce``)."""
    spreads = {}
    for schedule in ("stiffness", "fixed"):
        responses = [
            step_response(params=params, radius_m=r, schedule=schedule) for r in STEP_RADII_M
        ]
        assert all(math.isfinite(r.settling_time_s) for r in responses), schedule
        spreads[schedule] = settling_spread(responses=responses)
    assert spreads["stiffness"] <= 1.5, spreads
    assert spreads["stiffness"] < spreads["fixed"], spreads


@pytest.mark.parametrize("radius", [0.0296, 0.060])
def test_a_units_inertia_is_the_hand_calculation(params, radius) -> None:
    """The plant's unit inertia at the radius against its parts summed by Drake: the fixed
    part a solid cylinder (radius b, length j), two thin disks (radius b) at +-h/2, three
    point masses at r 120 deg apart, twelve thin rods from the disks' rims to the blocks,
    about the centre of mass ``com_fraction`` j along the unit, to 1e-9."""
    builder = DiagramBuilder()
    arm_plant = add_arm_plant(builder, params=params, time_step_s=0.005)
    context = arm_plant.plant.CreateDefaultContext()
    arm_plant.set_unit_radius(context, radius_m=radius)
    unit = params.unit
    b, j, l = unit.disk_radius_m, arm_plant.arm.joint_pitch_m, unit.rod_length_m  # noqa: E741
    h = 2 * math.sqrt(l**2 - (radius - b) ** 2)
    m_d, m_b, m_r = unit.disk_mass_kg, unit.corner_block_mass_kg, unit.rod_mass_kg
    z = np.array([0.0, 0.0, unit.com_fraction * j])  # the centre of mass in the body frame
    axis = [0.0, 0.0, 1.0]
    parts = SpatialInertia.SolidCylinderWithMass(
        unit.mass_kg - 2 * m_d - 3 * m_b - 12 * m_r, b, j, axis
    ).Shift(-z)
    for side in (1.0, -1.0):  # a disk: a cylinder 1 nm thick (its thickness adds 1e-20)
        centre = z + np.array([0.0, 0.0, side * h / 2])
        parts += SpatialInertia.SolidCylinderWithMass(m_d, b, 1e-9, axis).Shift(-centre)
    for k in range(3):
        azimuth = 2 * math.pi * k / 3
        radial = np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
        block = SpatialInertia.MakeFromCentralInertia(
            m_b, z + radius * radial, RotationalInertia(0.0, 0.0, 0.0)
        )
        parts += block
        for side in (1.0, -1.0):
            rim, corner = b * radial + [0.0, 0.0, side * h / 2], radius * radial
            rod = SpatialInertia.ThinRodWithMass(
                m_r, l, (corner - rim) / np.linalg.norm(corner - rim)
            ).Shift(-(z + 0.5 * (rim + corner)))
            for _ in range(2):  # two rods join each block to each disk
                parts += rod
    for body in arm_plant.units:
        plant_inertia = body.CalcSpatialInertiaInBodyFrame(context)
        assert plant_inertia.get_mass() == pytest.approx(unit.mass_kg, rel=1e-12)
        np.testing.assert_allclose(
            plant_inertia.CopyToFullMatrix6(), parts.CopyToFullMatrix6(), rtol=0, atol=1e-9
        )


def test_the_units_inertia_follows_the_screw_in_a_simulation(params) -> None:
    simulation = StationSimulation(
        load_params(overrides=["simulation: {radius_target_m: [0.05]}", "unit: {radius_m: 0.04}"])
    )
    arm_plant = simulation.station.arm_plant
    plant, unit = arm_plant.plant, arm_plant.units[0]
    masses = UnitMasses.from_params(params)
    simulation.advance(duration_s=0.5)
    radius = simulation.snapshot().radius_m
    assert 0.0405 < radius < 0.05  # moving
    inertia = unit.CalcSpatialInertiaInBodyFrame(
        plant.GetMyContextFromRoot(simulation.context)
    ).CalcRotationalInertia()
    axial, transverse = unit_central_inertia_kg_m2(masses=masses, radius_m=radius)
    # About the body origin (the joint centre): the transverse moment gains m c^2.
    shift = params.unit.mass_kg * (params.unit.com_fraction * arm_plant.arm.joint_pitch_m) ** 2
    assert inertia.get_moments()[2] == pytest.approx(axial, rel=1e-12)
    assert inertia.get_moments()[0] == pytest.approx(transverse + shift, rel=1e-12)


def test_the_controller_holds_its_pay_outs_while_the_estimate_has_not_converged() -> None:
    params = load_params(overrides=[END_MODE])
    arm = Arm.from_params(params)
    controller = ArmController(params=params, period_s=0.01, initial_radius_m=0.04)
    context = controller.CreateDefaultContext()
    target = horizontal_end_target_m(arm=arm)
    inputs = {
        "end_target": target,
        "radius_target": [0.04],
        "radius": [0.04],
        "end_position": target,
        "payload": [0.2],
        "estimate_converged": [1.0],
    }
    for name, value in inputs.items():
        controller.GetInputPort(name).FixValue(context, value)

    def period() -> np.ndarray:
        # (get_mutable_state marks what depends on the state out of date)
        controller.CalcForcedUnrestrictedUpdate(context, context.get_mutable_state())
        return controller.payout_targets.Eval(context).copy()

    held = period()  # the target accepted: its held pose
    status = controller.end_target_status.Eval(context)
    assert status.held_target_m == tuple(target) and not status.paused
    controller.end_position.FixValue(context, target - [0.0, 0.0, 0.005])  # 5 mm low
    controller.estimate_converged.FixValue(context, [0.0])
    for _ in range(5):
        np.testing.assert_array_equal(period(), held)
    status = controller.end_target_status.Eval(context)
    assert status.paused and "the estimate did not converge" in status.reason
    controller.estimate_converged.FixValue(context, [1.0])
    assert not np.array_equal(period(), held)  # the integral lifts the end again
    status = controller.end_target_status.Eval(context)
    assert not status.paused and status.reason.startswith("held again")


def test_the_end_mode_computes_its_estimate_once_a_period(monkeypatch) -> None:
    """The controller's update reads the estimate, the estimates' update stores it: one
    forward statics for both (the estimates take no input that the controller's update
    changes), and the status is copied as itself (frozen, of immutable fields)."""
    calls = []
    compute = StaticsEstimates._CalcEstimate

    def counted(self, context, value) -> None:
        calls.append(context.get_time())
        compute(self, context, value)

    monkeypatch.setattr(StaticsEstimates, "_CalcEstimate", counted)
    simulation = StationSimulation(load_params(overrides=[END_MODE]))
    simulation.advance(duration_s=0.05)
    calls.clear()
    simulation.advance(duration_s=0.1)
    assert len(calls) == 10 and len(set(calls)) == 10  # one per period, each at its own
    status = simulation.end_target_status
    assert copy.deepcopy(status) is status and status.held_target_m


def test_an_estimate_beyond_the_joint_limits_says_so_and_keeps_the_last_one(params) -> None:
    """Every cable slack and 3 kg believed hung: forward statics ends beyond the joint
    limits. The estimate reports it, and the update keeps the last converged q."""
    estimates, context = _estimates_at(
        params, payouts=np.full(6, 0.05), currents=np.zeros(6), radius=0.04
    )
    stored = context.get_discrete_state(0).get_value().copy()
    stored[-1] = 3.0  # the payload estimate
    context.SetDiscreteState(0, stored)
    assert estimates.estimate_converged.Eval(context)[0] == 0.0
    assert np.abs(estimates.joint_state.Eval(context)[:8]).max() > params.chain.joint_limit_rad
    context.SetDiscreteState(estimates.EvalUniquePeriodicDiscreteUpdate(context))
    np.testing.assert_array_equal(context.get_discrete_state(0).get_value(), stored)
