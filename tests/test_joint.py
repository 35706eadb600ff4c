"""One universal joint: eq. (2) transform, eq. (3)-(6) spans and J_d, eq. (7) inverse."""

import numpy as np
import pytest

from tests.numerics import central_difference
from vdscsm_drake.joint import (
    hole_group_angles,
    joint_angles_from_spans,
    span_lengths,
    universal_joint_transform,
)

D_A, D_B = 0.08125, 0.08125


def _rotation(axis: str, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    R = np.eye(4)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def _translate_z(distance: float) -> np.ndarray:
    T = np.eye(4)
    T[2, 3] = distance
    return T


@pytest.mark.parametrize("yaw_first", [False, True])
def test_eq2_is_translate_rotate_rotate_translate(rng, yaw_first: bool) -> None:
    for phi, psi in rng.uniform(-0.6, 0.6, (20, 2)):
        order = [("y", psi), ("x", phi)] if yaw_first else [("x", phi), ("y", psi)]
        expected = (
            _translate_z(D_A) @ _rotation(*order[0]) @ _rotation(*order[1]) @ _translate_z(D_B)
        )
        X = universal_joint_transform(
            phi_rad=phi, psi_rad=psi, d_a_m=D_A, d_b_m=D_B, yaw_first=yaw_first
        )
        np.testing.assert_allclose(X, expected, atol=1e-15)


@pytest.mark.parametrize("yaw_first", [False, True])
def test_spans_are_distances_between_the_holes_of_eq2(rng, yaw_first: bool) -> None:
    beta = rng.uniform(-np.pi, np.pi, 30)
    angles = rng.uniform(-0.5, 0.5, (30, 2))
    r_c = rng.uniform(0.02, 0.06, 30)
    lengths, _ = span_lengths(
        phi_rad=angles[:, 0],
        psi_rad=angles[:, 1],
        hole_angle_rad=beta,
        hole_radius_m=r_c,
        d_a_m=D_A,
        d_b_m=D_B,
        yaw_first=yaw_first,
    )
    X = universal_joint_transform(
        phi_rad=angles[:, 0], psi_rad=angles[:, 1], d_a_m=D_A, d_b_m=D_B, yaw_first=yaw_first
    )
    hole = np.stack([r_c * np.cos(beta), r_c * np.sin(beta), np.zeros(30), np.ones(30)], axis=1)
    distal_hole_in_proximal = np.einsum("nij,nj->ni", X, hole)
    np.testing.assert_allclose(
        lengths, np.linalg.norm(distal_hole_in_proximal - hole, axis=1), atol=1e-15
    )


def test_every_span_is_d_a_plus_d_b_in_the_straight_pose() -> None:
    beta = np.linspace(-np.pi, np.pi, 13)
    for yaw_first in (False, True):
        lengths, _ = span_lengths(
            phi_rad=0.0,
            psi_rad=0.0,
            hole_angle_rad=beta,
            hole_radius_m=0.045,
            d_a_m=D_A,
            d_b_m=D_B,
            yaw_first=yaw_first,
        )
        np.testing.assert_allclose(lengths, D_A + D_B, atol=1e-15)


@pytest.mark.parametrize("yaw_first", [False, True])
def test_j_d_matches_finite_differences(rng, yaw_first: bool) -> None:
    beta = hole_group_angles(0.3)
    step = 1e-6
    kwargs = dict(
        hole_angle_rad=beta, hole_radius_m=0.04, d_a_m=D_A, d_b_m=D_B, yaw_first=yaw_first
    )
    for phi, psi in rng.uniform(-0.5, 0.5, (20, 2)):
        _, J_d = span_lengths(phi_rad=phi, psi_rad=psi, **kwargs)
        numeric = central_difference(
            lambda angles: span_lengths(phi_rad=angles[0], psi_rad=angles[1], **kwargs)[0],
            [phi, psi],
            step=step,
        )
        assert J_d.shape == (3, 2)
        np.testing.assert_allclose(J_d, numeric, atol=1e-9)


@pytest.mark.parametrize("yaw_first", [False, True])
def test_eq7_recovers_the_angles_from_the_spans(rng, yaw_first: bool) -> None:
    beta = hole_group_angles(np.pi / 2)
    angles = rng.uniform(-0.5, 0.5, (200, 2))
    radius = rng.uniform(0.0296, 0.06, (200, 1))
    spans, _ = span_lengths(
        phi_rad=angles[:, :1],
        psi_rad=angles[:, 1:],
        hole_angle_rad=beta,
        hole_radius_m=radius,
        d_a_m=D_A,
        d_b_m=D_B,
        yaw_first=yaw_first,
    )
    solution = joint_angles_from_spans(
        spans_m=spans,
        hole_angles_rad=beta,
        hole_radius_m=radius[:, 0],
        d_a_m=D_A,
        d_b_m=D_B,
        yaw_first=yaw_first,
    )
    assert solution.converged.all()
    assert solution.residual.max() < 1e-12
    assert 1 <= solution.iterations.max() <= 10
    np.testing.assert_allclose(solution.x, angles, atol=1e-9)


def test_eq7_reports_spans_that_no_pose_produces() -> None:
    beta = hole_group_angles(np.pi / 2)
    # All three spans 20 mm shorter than straight: a universal joint cannot shrink.
    solution = joint_angles_from_spans(
        spans_m=np.full(3, D_A + D_B - 0.02),
        hole_angles_rad=beta,
        hole_radius_m=0.04,
        d_a_m=D_A,
        d_b_m=D_B,
    )
    assert not solution.converged
    assert solution.residual > 1e-3


def test_eq13_per_joint_adds_up_to_the_chain_j_lc_transpose(arm, rng) -> None:
    """J_Lc^T T over the chain is the sum of eq. (13), J_d^T f, over the joints crossed."""
    from vdscsm_drake.cables import cable_kinematics
    from vdscsm_drake.joint import joint_torques_N_m

    q = rng.uniform(-0.4, 0.4, arm.num_angles)
    tensions = rng.uniform(0.0, 40.0, arm.num_cables)
    chain = cable_kinematics(q_rad=q, radius_m=0.04, arm=arm).J_Lc[0].T @ tensions
    beta = arm.cable_hole_angles_rad.reshape(-1)
    for joint in range(arm.num_joints):
        crossing = arm.cable_crosses_joint[joint] > 0
        _, J_d = span_lengths(
            phi_rad=q[2 * joint],
            psi_rad=q[2 * joint + 1],
            hole_angle_rad=beta[crossing],
            hole_radius_m=0.04,
            d_a_m=arm.d_a_m,
            d_b_m=arm.d_b_m,
            yaw_first=joint % 2 == 1,
        )
        np.testing.assert_allclose(
            joint_torques_N_m(J_d=J_d, tensions_N=tensions[crossing]),
            chain[2 * joint : 2 * joint + 2],
            atol=1e-12,
        )
