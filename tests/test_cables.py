"""Cables and springs over the chain: routing, lengths, J_Lc, J_Ls and the chain eq. (7)."""

import itertools

import numpy as np
import pytest

from tests.arms import arm_with_segments
from tests.numerics import central_difference, random_angles
from vdscsm_drake.cables import (
    cable_kinematics,
    equal_bend_matrix,
    joint_angles_from_cable_lengths,
    payouts_at_pose_m,
    spool_payouts_m,
    straight_cable_lengths_m,
    unstretched_lengths_from_payout_m,
)
from vdscsm_drake.errors import InputError
from vdscsm_drake.kinematics import hole_frames_by_eq2


def _cable_lengths_from_hole_positions(arm, q: np.ndarray, hole_radius: float) -> np.ndarray:
    """Box length plus the hole-to-hole distances, with every hole frame taken from the
    product of eq. (2) transforms: independent of the span formulas and of the routing
    tables in Arm."""
    frames = hole_frames_by_eq2(q_rad=q, arm=arm)
    lengths = []
    for segment, angles in enumerate(arm.cable_hole_angles_rad, start=1):
        for beta in angles:
            hole = np.array([hole_radius * np.cos(beta), hole_radius * np.sin(beta), 0.0, 1.0])
            points = [frame @ hole for frame in frames[: 2 * segment + 1]]
            spans = [np.linalg.norm(b[:3] - a[:3]) for a, b in itertools.pairwise(points)]
            lengths.append(arm.box_length_m + sum(spans))
    return np.array(lengths)


def test_hole_angles_follow_the_conventions(arm) -> None:
    # beta_{k,i} = 90 deg + 120 deg (i - 1) + (k - 1.5) * 15 deg for the prototype.
    expected = np.radians([[82.5, 202.5, 322.5], [97.5, 217.5, 337.5]])
    np.testing.assert_allclose(np.mod(arm.cable_hole_angles_rad, 2 * np.pi), expected, atol=1e-12)


@pytest.mark.parametrize("segments", [1, 2, 3, 6])
def test_straight_pose_lengths(segments: int) -> None:
    arm = arm_with_segments(segments)
    kin = cable_kinematics(q_rad=np.zeros(arm.num_angles), radius_m=0.045, arm=arm)
    segment = np.repeat(np.arange(1, segments + 1), 3)
    expected = arm.box_length_m + 2 * segment * (arm.d_a_m + arm.d_b_m)
    np.testing.assert_allclose(kin.cable_lengths_m[0], expected, atol=1e-15)
    np.testing.assert_allclose(straight_cable_lengths_m(arm=arm), expected, atol=1e-15)
    np.testing.assert_allclose(kin.spring_lengths_m[0], arm.joint_pitch_m, atol=1e-15)


@pytest.mark.parametrize("segments", [1, 2, 3])
def test_bent_cable_lengths_equal_hole_to_hole_distances(rng, segments: int) -> None:
    arm = arm_with_segments(segments)
    for q in random_angles(arm, rng, 20):
        radius = rng.uniform(arm.unit.radius_min_m, arm.unit.radius_max_m)
        expected = _cable_lengths_from_hole_positions(arm, q, radius)
        kin = cable_kinematics(q_rad=q, radius_m=radius, arm=arm)
        np.testing.assert_allclose(kin.cable_lengths_m[0], expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("segments", [2, 3])
def test_j_lc_and_j_ls_match_finite_differences(rng, segments: int) -> None:
    arm = arm_with_segments(segments)
    q = random_angles(arm, rng, 10)
    radius = rng.uniform(arm.unit.radius_min_m, arm.unit.radius_max_m, 10)
    kin = cable_kinematics(q_rad=q, radius_m=radius, arm=arm)

    def lengths(angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        at = cable_kinematics(q_rad=angles, radius_m=radius, arm=arm)
        return at.cable_lengths_m, at.spring_lengths_m

    J_Lc, J_Ls = central_difference(lengths, q, step=1e-6)
    np.testing.assert_allclose(kin.J_Lc, J_Lc, atol=1e-9)
    np.testing.assert_allclose(kin.J_Ls, J_Ls, atol=1e-9)


def test_a_cable_only_feels_the_joints_it_crosses(arm, rng) -> None:
    kin = cable_kinematics(q_rad=random_angles(arm, rng, 5), radius_m=0.04, arm=arm)
    # Segment 1's cables (0-2) end on unit 2: joints 3 and 4 (angles 4-7) do not move them.
    np.testing.assert_array_equal(kin.J_Lc[:, :3, 4:], 0.0)
    assert np.all(np.abs(kin.J_Lc[:, 3:, 4:]).sum(axis=(1, 2)) > 0)
    # Spring 3j + i sits on joint j only.
    for joint in range(arm.num_joints):
        others = np.delete(np.arange(arm.num_angles), [2 * joint, 2 * joint + 1])
        np.testing.assert_array_equal(kin.J_Ls[:, 3 * joint : 3 * joint + 3, others], 0.0)


def test_cables_alone_cannot_hold_every_angle_but_springs_can(arm, rng) -> None:
    kin = cable_kinematics(q_rad=random_angles(arm, rng, 20), radius_m=0.04, arm=arm)
    assert all(np.linalg.matrix_rank(J) == arm.num_cables < arm.num_angles for J in kin.J_Lc)
    both = np.concatenate([kin.J_Lc, kin.J_Ls], axis=1)
    assert all(np.linalg.matrix_rank(J) == arm.num_angles for J in both)


@pytest.mark.parametrize("segments", [1, 2, 6])
def test_angles_to_cable_lengths_to_angles(rng, segments: int) -> None:
    arm = arm_with_segments(segments)
    S = equal_bend_matrix(arm=arm)
    segment_angles = rng.uniform(-arm.joint_limit_rad, arm.joint_limit_rad, (100, 2 * segments))
    q = segment_angles @ S.T
    radius = rng.uniform(arm.unit.radius_min_m, arm.unit.radius_max_m, 100)
    lengths = cable_kinematics(q_rad=q, radius_m=radius, arm=arm).cable_lengths_m
    inverse = joint_angles_from_cable_lengths(cable_lengths_m=lengths, radius_m=radius, arm=arm)
    assert inverse.converged.all()
    assert inverse.residual_m.max() < 1e-12
    np.testing.assert_allclose(inverse.q_rad, q, atol=1e-9)


def test_lengths_that_no_pose_produces_are_reported(arm) -> None:
    lengths = straight_cable_lengths_m(arm=arm) - 0.01  # every cable 10 mm short: impossible
    inverse = joint_angles_from_cable_lengths(cable_lengths_m=lengths, radius_m=0.04, arm=arm)
    assert not inverse.converged[0]
    assert inverse.residual_m[0] > 1e-3


def test_radius_outside_the_range_is_rejected(arm) -> None:
    with pytest.raises(
        InputError, match=r"radius_m = 0.065 m is out of range: must be in \[0.0296, 0.06\] m"
    ):
        cable_kinematics(q_rad=np.zeros(arm.num_angles), radius_m=0.065, arm=arm)


def test_wrong_number_of_angles_is_rejected(arm) -> None:
    with pytest.raises(InputError, match=r"q_rad has shape \(7,\): expected \(8,\) or \(N, 8\)"):
        cable_kinematics(q_rad=np.zeros(7), radius_m=0.04, arm=arm)


def test_pay_outs_at_a_pose_stretch_the_cables_to_its_lengths(arm, rng) -> None:
    """At the pay-outs of a pose and tensions, each cable's unstretched length u stretched by
    its tension, u (1 + T / E A), is its length at the pose (eq. 3-5); at an equal-bend pose
    with the pre-tension in every cable they are the bends' pay-outs, bit for bit (one
    kernel serves both)."""
    q = random_angles(arm, rng, 1)[0]
    tensions = rng.uniform(2.0, 30.0, arm.num_cables)
    payouts = payouts_at_pose_m(q_rad=q, cable_tensions_N=tensions, radius_m=0.045, arm=arm)
    u = unstretched_lengths_from_payout_m(payout_m=payouts, arm=arm)
    lengths = cable_kinematics(q_rad=q, radius_m=0.045, arm=arm).cable_lengths_m[0]
    np.testing.assert_allclose(u * (1 + tensions / arm.cable_axial_rigidity_N), lengths, rtol=1e-14)
    bends = rng.uniform(-0.2, 0.2, 2 * arm.num_segments)
    np.testing.assert_array_equal(
        payouts_at_pose_m(
            q_rad=equal_bend_matrix(arm=arm) @ bends,
            cable_tensions_N=np.full(arm.num_cables, 5.0),
            radius_m=0.045,
            arm=arm,
        ),
        spool_payouts_m(segment_bends_rad=bends, radius_m=0.045, pretension_N=5.0, arm=arm),
    )


@pytest.mark.parametrize(
    ("q_shape", "tension_shape", "message"),
    [
        ((2, 8), (6,), r"q_rad has shape \(2, 8\): expected \(8,\), one pose"),
        ((8,), (), r"cable_tensions_N has shape \(\): expected \(6,\), one pose"),
        ((8,), (5,), r"cable_tensions_N has shape \(5,\): expected \(6,\), one pose"),
    ],
)
def test_pay_outs_at_a_pose_take_one_pose_and_a_tension_per_cable(
    arm, q_shape, tension_shape, message
) -> None:
    with pytest.raises(InputError, match=message):
        payouts_at_pose_m(
            q_rad=np.zeros(q_shape),
            cable_tensions_N=np.full(tension_shape, 5.0),
            radius_m=0.045,
            arm=arm,
        )
