"""Whitney inverse kinematics: every reachable target solved, unreachable ones reported."""

import numpy as np
import pytest

from tests.arms import arm_with_segments
from tests.numerics import random_angles
from vdscsm_drake.arm import Arm
from vdscsm_drake.errors import InputError
from vdscsm_drake.ik import (
    STATUS_BEYOND_REACH,
    STATUS_NOT_CONVERGED,
    STATUS_SOLVED,
    arc_start_rad,
    whitney_ik,
)
from vdscsm_drake.kinematics import forward_kinematics, geometric_jacobian


@pytest.mark.parametrize(("segments", "count"), [(2, 1000), (6, 200)])
def test_random_reachable_targets_are_all_solved(rng, segments: int, count: int) -> None:
    arm = arm_with_segments(segments)
    targets = forward_kinematics(q_rad=random_angles(arm, rng, count), arm=arm).p_AE
    result = whitney_ik(arm=arm, p_AE_target_m=targets)
    assert result.success.all()
    assert (result.status == STATUS_SOLVED).all()
    # Checked independently: forward kinematics of the returned angles, within the limits.
    error = np.linalg.norm(forward_kinematics(q_rad=result.q_rad, arm=arm).p_AE - targets, axis=1)
    assert error.max() < 1e-5  # 0.01 mm
    np.testing.assert_allclose(error, result.residual_m, atol=1e-15)
    assert np.abs(result.q_rad).max() <= arm.joint_limit_rad


def test_a_single_target_and_a_given_start(arm) -> None:
    target = np.array([0.5, 0.1, -0.2])
    result = whitney_ik(arm=arm, p_AE_target_m=target, q_initial_rad=np.full(arm.num_angles, 0.1))
    assert result.q_rad.shape == (1, arm.num_angles)
    assert result.success[0]
    assert result.residual_m[0] < 1e-6


def test_targets_beyond_reach_and_outside_the_limits_are_reported(arm) -> None:
    targets = np.array([[0.9, 0.0, 0.0], [0.0, 0.0, 0.0], [-0.1, 0.0, 0.0], [0.5, 0.1, -0.2]])
    result = whitney_ik(arm=arm, p_AE_target_m=targets)
    np.testing.assert_array_equal(result.success, [False, False, False, True])
    np.testing.assert_array_equal(
        result.status,
        [STATUS_BEYOND_REACH, STATUS_NOT_CONVERGED, STATUS_NOT_CONVERGED, STATUS_SOLVED],
    )
    assert result.residual_m[:3].min() > 1e-3
    assert np.abs(result.q_rad).max() <= arm.joint_limit_rad


def test_position_and_orientation_targets(rng) -> None:
    arm = arm_with_segments(3)
    goal = forward_kinematics(q_rad=random_angles(arm, rng, 50), arm=arm)
    result = whitney_ik(arm=arm, p_AE_target_m=goal.p_AE, R_AE_target=goal.R_AE)
    assert result.success.all()
    reached = forward_kinematics(q_rad=result.q_rad, arm=arm)
    assert np.linalg.norm(reached.p_AE - goal.p_AE, axis=1).max() < 1e-6
    cos_angle = (np.trace(np.swapaxes(reached.R_AE, 1, 2) @ goal.R_AE, axis1=1, axis2=2) - 1) / 2
    assert np.arccos(np.clip(cos_angle, -1, 1)).max() < 1e-5


def test_the_closest_pose_over_all_starts_is_returned(arm) -> None:
    targets = np.array([[0.0, 0.0, 0.0], [-0.1, 0.2, 0.0], [0.2, 0.0, 0.4]])
    first_start_only = whitney_ik(arm=arm, p_AE_target_m=targets, restarts=0)
    with_restarts = whitney_ik(arm=arm, p_AE_target_m=targets, restarts=8)
    assert not with_restarts.success.any()
    assert np.all(with_restarts.residual_m <= first_start_only.residual_m + 1e-12)
    assert np.all(with_restarts.iterations > first_start_only.iterations)


def _reference_first_start(
    arm: Arm, target: np.ndarray, R_target: np.ndarray | None, q: np.ndarray
) -> tuple[np.ndarray, int, bool]:
    """The damped eq. (12) iteration of the module docstring written plainly with numpy, for
    one target from one start, at whitney_ik's default tolerances: (q, iterations, solved)."""
    limit, weight = arm.joint_limit_rad, 0.1

    def error_and_jacobian(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pose = forward_kinematics(q_rad=q, arm=arm)
        J = geometric_jacobian(pose=pose, arm=arm)[0]
        position_error = target - pose.p_AE[0]
        if R_target is None:
            return position_error, J[3:]
        R = R_target @ pose.R_AE[0].T
        angle = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
        axis_times_sin = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2
        rotation_error = axis_times_sin * (angle / np.sin(angle) if np.sin(angle) > 1e-9 else 1)
        return np.concatenate([weight * rotation_error, position_error]), np.vstack(
            [weight * J[:3], J[3:]]
        )

    e, J = error_and_jacobian(q)
    mu_scale, used = 1.0, 0
    while True:
        solved = np.linalg.norm(e[-3:]) < 1e-6 and (
            R_target is None or np.linalg.norm(e[:3]) / weight < 1e-5
        )
        if solved or mu_scale > 1e12 or used == 60:
            return q, used, solved
        frozen = (np.abs(q) >= limit) & (J.T @ e * q > 0)
        J_free = J * ~frozen
        A = J_free @ J_free.T + mu_scale * (e @ e + 1e-9) * np.eye(e.size)
        q_trial = np.clip(q + J_free.T @ np.linalg.solve(A, e), -limit, limit)
        e_trial, J_trial = error_and_jacobian(q_trial)
        if e_trial @ e_trial < e @ e:
            q, e, J, mu_scale = q_trial, e_trial, J_trial, max(mu_scale * 0.3, 1e-6)
        else:
            mu_scale *= 10
        used += 1


@pytest.mark.parametrize(("segments", "with_orientation"), [(2, False), (3, True), (6, False)])
def test_the_compiled_iteration_matches_a_plain_reference(
    rng, segments: int, with_orientation: bool
) -> None:
    arm = arm_with_segments(segments)
    # Half near corners of the limit box, where iterates are clipped and angles frozen.
    corners = arm.joint_limit_rad * rng.choice([-1.0, 1.0], (6, arm.num_angles))
    q = np.concatenate([random_angles(arm, rng, 6), rng.uniform(0.9, 1.0, (6, 1)) * corners])
    goal = forward_kinematics(q_rad=q, arm=arm)
    R_goal = goal.R_AE if with_orientation else None
    result = whitney_ik(arm=arm, p_AE_target_m=goal.p_AE, R_AE_target=R_goal, restarts=0)
    starts = arc_start_rad(p_AE_targets_m=goal.p_AE, arm=arm)
    for k in range(len(starts)):
        q, used, solved = _reference_first_start(
            arm, goal.p_AE[k], None if R_goal is None else R_goal[k], starts[k]
        )
        assert result.iterations[k] == used
        assert result.success[k] == solved
        # Round-off (Cholesky against LU) grows to ~1e-9 rad on poses pressed into the limits.
        np.testing.assert_allclose(result.q_rad[k], q, rtol=0, atol=1e-7)
    assert result.success.mean() > 0.8  # most targets solved from the first start
    assert 1 <= np.median(result.iterations) <= 10
    assert (np.abs(result.q_rad) <= arm.joint_limit_rad).all()


def test_a_target_gets_the_same_answer_alone_and_in_a_batch(arm, rng) -> None:
    targets = np.concatenate(
        [
            forward_kinematics(q_rad=random_angles(arm, rng, 5), arm=arm).p_AE,
            [[0.9, 0.0, 0.0], [0.0, 0.0, 0.0]],  # beyond reach, not reachable in the limits
        ]
    )
    # Without restarts: the random starts depend on which other targets are still unsolved.
    batch = whitney_ik(arm=arm, p_AE_target_m=targets, restarts=0)
    np.testing.assert_array_equal(batch.success, [True] * 5 + [False] * 2)
    for k, target in enumerate(targets):
        alone = whitney_ik(arm=arm, p_AE_target_m=target, restarts=0)
        np.testing.assert_array_equal(alone.q_rad[0], batch.q_rad[k])
        assert alone.iterations[0] == batch.iterations[k]
        assert alone.status[0] == batch.status[k]
        assert alone.residual_m[0] == batch.residual_m[k]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"p_AE_target_m": [0.5, np.nan, 0.0]}, "p_AE_target_m has 1 of 3 values out of range"),
        ({"p_AE_target_m": [0.5, 0.0]}, "expected (3,) or (N, 3)"),
        ({"p_AE_target_m": [0.5, 0.1, 0.0], "max_iterations": 2.5}, "max_iterations = 2.5"),
        ({"p_AE_target_m": [0.5, 0.1, 0.0], "restarts": -1}, "restarts = -1"),
        ({"p_AE_target_m": [0.5, 0.1, 0.0], "tolerance_m": 0.0}, "tolerance_m = 0 m"),
        (
            {"p_AE_target_m": [0.5, 0.1, 0.0], "q_initial_rad": np.full(8, 0.6)},
            "q_initial_rad has 8 of 8",
        ),
    ],
)
def test_bad_arguments_are_rejected(arm, kwargs: dict, message: str) -> None:
    with pytest.raises(InputError) as raised:
        whitney_ik(arm=arm, **kwargs)
    assert message in str(raised.value)
