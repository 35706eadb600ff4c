"""Chain kinematics: Table I, the D-H chain against eq. (2), and the geometric Jacobian."""

import numpy as np
import pytest

from tests.arms import arm_with_segments
from tests.numerics import central_difference, random_angles
from vdscsm_drake.kinematics import (
    R_AH0,
    dh_link_transform,
    dh_table,
    forward_kinematics,
    geometric_jacobian,
    hole_frames_by_eq2,
)


def test_table_one_for_three_segments() -> None:
    j = 0.1625
    table = dh_table(num_segments=3, joint_pitch_m=j)
    np.testing.assert_allclose(table.a_m, [0, j] * 6)
    np.testing.assert_allclose(np.degrees(table.alpha_rad), [90, 0, -90, 0] * 3)
    np.testing.assert_array_equal(table.d_m, 0.0)
    # Odd joints turn (phi, psi), even joints (psi, phi): orthogonal crosses.
    np.testing.assert_array_equal(table.angle_index, [0, 1, 3, 2, 4, 5, 7, 6, 8, 9, 11, 10])


def test_eq8_is_rz_then_x_translation_then_rx() -> None:
    theta, a, alpha, d = 0.7, 0.12, -0.5 * np.pi, 0.03
    c, s, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    Rz = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, d], [0, 0, 0, 1]])
    Tx = np.eye(4)
    Tx[0, 3] = a
    Rx = np.array([[1, 0, 0, 0], [0, ca, -sa, 0], [0, sa, ca, 0], [0, 0, 0, 1]])
    np.testing.assert_allclose(
        dh_link_transform(theta_rad=np.array(theta), a_m=a, alpha_rad=alpha, d_m=d),
        Rz @ Tx @ Rx,
        atol=1e-15,
    )


def _end_pose_by_eq2(arm, q: np.ndarray) -> np.ndarray:
    """X_AE from the product of eq. (2) transforms: the end point lies d_A beyond the last
    hole plane, and E has x along the unit axis, y its pitch and z its yaw axis."""
    X = hole_frames_by_eq2(q_rad=q, arm=arm)[-1]
    X_end = X.copy()
    X_end[:3, 3] = X[:3, 3] + arm.d_a_m * X[:3, 2]
    X_end[:3, :3] = X[:3, :3] @ R_AH0.T
    return X_end


@pytest.mark.parametrize("segments", [1, 2, 3, 6])
def test_dh_chain_equals_the_product_of_eq2(rng, segments: int) -> None:
    arm = arm_with_segments(segments)
    q = random_angles(arm, rng, 50)
    pose = forward_kinematics(q_rad=q, arm=arm)
    for n in range(50):
        X = _end_pose_by_eq2(arm, q[n])
        np.testing.assert_allclose(pose.p_AE[n], X[:3, 3], atol=1e-9)
        np.testing.assert_allclose(pose.R_AE[n], X[:3, :3], atol=1e-12)


def test_straight_pose_and_a_planar_bend(arm) -> None:
    pose = forward_kinematics(q_rad=np.zeros(arm.num_angles), arm=arm)
    np.testing.assert_allclose(pose.p_AE[0], [0.650, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(pose.R_AE[0], np.eye(3), atol=1e-15)
    np.testing.assert_allclose(pose.p_AJ[0][:, 0], [0.0, 0.1625, 0.325, 0.4875], atol=1e-15)
    # Equal pitch at every joint and no yaw: a planar bend in the X-Z plane, tip downward.
    q = np.zeros(arm.num_angles)
    q[0::2] = np.pi / 18
    bent = forward_kinematics(q_rad=q, arm=arm)
    assert bent.p_AE[0, 1] == pytest.approx(0.0, abs=1e-15)
    assert bent.p_AE[0, 2] < -0.1
    # Yaw alone bends towards +Y.
    q = np.zeros(arm.num_angles)
    q[1::2] = np.pi / 18
    yawed = forward_kinematics(q_rad=q, arm=arm)
    assert yawed.p_AE[0, 2] == pytest.approx(0.0, abs=1e-15)
    assert yawed.p_AE[0, 1] > 0.1


@pytest.mark.parametrize("segments", [2, 6])
def test_geometric_jacobian_matches_finite_differences(rng, segments: int) -> None:
    arm = arm_with_segments(segments)
    q = random_angles(arm, rng, 10)
    pose = forward_kinematics(q_rad=q, arm=arm)
    J = geometric_jacobian(pose=pose, arm=arm)
    assert J.shape == (10, 6, arm.num_angles)

    def position_and_rotation(angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        moved = forward_kinematics(q_rad=angles, arm=arm)
        return moved.p_AE, moved.R_AE

    v, dR = central_difference(position_and_rotation, q, step=1e-6)  # (N, 3, n), (N, 3, 3, n)
    W = np.moveaxis(dR, -1, 1) @ np.swapaxes(pose.R_AE, 1, 2)[:, None]  # skew(w), (N, n, 3, 3)
    w = np.stack([W[..., 2, 1], W[..., 0, 2], W[..., 1, 0]], axis=1)  # (N, 3, n)
    np.testing.assert_allclose(J[:, 3:], v, atol=1e-9)
    np.testing.assert_allclose(J[:, :3], w, atol=1e-9)


def test_batch_equals_one_at_a_time(arm, rng) -> None:
    q = random_angles(arm, rng, 7)
    pose = forward_kinematics(q_rad=q, arm=arm)
    J = geometric_jacobian(pose=pose, arm=arm)
    for n in range(7):
        single = forward_kinematics(q_rad=q[n], arm=arm)
        np.testing.assert_allclose(single.X_AD[0], pose.X_AD[n], rtol=0, atol=1e-15)
        np.testing.assert_allclose(
            geometric_jacobian(pose=single, arm=arm)[0], J[n], rtol=0, atol=1e-15
        )
