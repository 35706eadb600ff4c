"""The MultibodyPlant against the model, and the station's stability check."""

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder

from systems.station import INPUT_PORTS, OUTPUT_PORTS, build_station
from systems.visualization import hole_points_W
from tests.numerics import random_angles
from vdscsm_drake.cables import joint_spans
from vdscsm_drake.errors import InputError
from vdscsm_drake.kinematics import forward_kinematics, geometric_jacobian
from vdscsm_drake.params import load_params
from vdscsm_drake.plant import add_arm_plant, stable_time_step_s


def _plant(num_segments: int):
    params = load_params(overrides=[f"chain: {{num_segments: {num_segments}}}"])
    arm_plant = add_arm_plant(DiagramBuilder(), params=params, time_step_s=0.005)
    return params, arm_plant, arm_plant.plant.CreateDefaultContext()


@pytest.mark.parametrize("num_segments", [1, 2, 3])
def test_plant_kinematics_and_jacobian_match_the_model(num_segments, rng) -> None:
    _, arm_plant, context = _plant(num_segments)
    plant, arm = arm_plant.plant, arm_plant.arm
    end, world = arm_plant.end_frame(), plant.world_frame()
    for q in random_angles(arm, rng, 5):
        plant.SetPositions(context, arm_plant.plant_positions(q))
        pose = forward_kinematics(q_rad=q, arm=arm)
        X_WE = end.CalcPoseInWorld(context)
        np.testing.assert_allclose(X_WE.translation(), pose.p_AE[0], atol=1e-9)
        np.testing.assert_allclose(X_WE.rotation().matrix(), pose.R_AE[0], atol=1e-9)
        J_plant = plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, end, np.zeros(3), world, world
        )
        np.testing.assert_allclose(
            J_plant @ arm_plant.model_to_plant, geometric_jacobian(pose=pose, arm=arm)[0], atol=1e-9
        )


def test_model_to_plant_is_a_signed_permutation(rng) -> None:
    _, arm_plant, _ = _plant(2)
    P = arm_plant.model_to_plant
    np.testing.assert_array_equal(np.abs(P).sum(axis=0), 1.0)
    np.testing.assert_allclose(P @ P.T, np.eye(P.shape[0]))
    q = random_angles(arm_plant.arm, rng, 1)[0]
    np.testing.assert_allclose(arm_plant.model_angles(arm_plant.plant_positions(q)), q)


def test_drawn_cable_spans_have_the_model_span_lengths(rng) -> None:
    """The Meshcat holes, placed on the plant's bodies, are the model's holes (eq. 3-5)."""
    _, arm_plant, context = _plant(2)
    plant, arm = arm_plant.plant, arm_plant.arm
    radius = 0.045
    for q in random_angles(arm, rng, 3):
        plant.SetPositions(context, arm_plant.plant_positions(q))
        points = hole_points_W(
            arm=arm,
            poses=plant.get_body_poses_output_port().Eval(context),
            unit_body_indices=[int(body.index()) for body in arm_plant.units],
            radius_m=radius,
        )
        drawn = np.linalg.norm(points[1:] - points[:-1], axis=2)  # (2m, 3m)
        spans = joint_spans(q_rad=q[None], radius_m=radius, arm=arm)[0][:, :, 0]
        np.testing.assert_allclose(drawn, spans, atol=1e-12)


def _port_sizes(diagram) -> tuple[dict[str, int], dict[str, int]]:
    """{name: size} of the inputs and of the outputs (0 for an abstract one)."""
    return tuple(
        {port(i).get_name(): port(i).size() for i in range(count)}
        for port, count in (
            (diagram.get_input_port, diagram.num_input_ports()),
            (diagram.get_output_port, diagram.num_output_ports()),
        )
    )


def test_station_exports_the_documented_ports(params) -> None:
    inputs, outputs = _port_sizes(build_station(params).diagram)
    m = params.chain.num_segments
    assert inputs == {"segment_targets": 2 * m, "end_target": 3, "radius_target": 1}
    assert outputs == {
        "joint_state": 8 * m,
        "radius_measured": 1,
        "cable_tensions": 3 * m,
        "spool_payouts_measured": 3 * m,
        "motor_currents": 3 * m + 1,
        "end_position": 3,
        "end_target_status": 0,
    }
    assert set(inputs) == set(INPUT_PORTS)
    assert set(outputs) == {*OUTPUT_PORTS, "end_target_status"}
    # With estimates (the end-position mode here; the prototype build always): their
    # payload out and their optional end-position measurement in.
    end_mode = load_params(overrides=["station: {control_target: end_position}"])
    with_estimates, estimated = _port_sizes(build_station(end_mode).diagram)
    assert with_estimates == {**inputs, "end_position_measured": 4}
    assert estimated == {**outputs, "payload_estimate": 1}


def test_stable_time_step_needs_damping_and_is_checked() -> None:
    damped, arm_plant, _ = _plant(2)
    undamped = load_params(overrides=["station: {joint_damping_N_m_s_per_rad: 0.0}"])
    with_damping = stable_time_step_s(arm_plant=arm_plant, params=damped)
    without = stable_time_step_s(arm_plant=arm_plant, params=undamped)
    assert without < damped.station.plant_time_step_s < with_damping
    with pytest.raises(InputError, match=r"station\.plant_time_step_s = 0\.005 s is too long"):
        build_station(undamped)


def test_control_period_must_be_a_whole_number_of_plant_steps() -> None:
    with pytest.raises(InputError, match="whole multiple"):
        load_params(overrides=["station: {plant_time_step_s: 0.004, control_period_s: 0.01}"])


def test_station_end_position_is_the_model_end_point(params, rng) -> None:
    station = build_station(params)
    context = station.diagram.CreateDefaultContext()
    arm_plant = station.arm_plant
    q = random_angles(arm_plant.arm, rng, 1)[0]
    arm_plant.plant.SetPositions(station.plant_context(context), arm_plant.plant_positions(q))
    np.testing.assert_allclose(
        station.diagram.GetOutputPort("end_position").Eval(context),
        forward_kinematics(q_rad=q, arm=arm_plant.arm).p_AE[0],
        atol=1e-12,
    )
    state = station.diagram.GetOutputPort("joint_state").Eval(context)
    np.testing.assert_allclose(state[: arm_plant.arm.num_angles], q, atol=1e-15)


def test_a_statically_unstable_arm_is_refused_with_its_reason() -> None:
    weak = load_params(overrides=["springs: {axial_stiffness_N_per_m: 0.0}"])
    with pytest.raises(InputError, match="statically unstable"):
        build_station(weak)
