"""Whitney inverse kinematics: every reachable target solved, unreachable ones reported."""

import numpy as np
import pytest

from tests.arms import arm_with_segments
from tests.numerics import random_angles
from vdscsm_drake.errors import InputError
from vdscsm_drake.ik import STATUS_BEYOND_REACH, STATUS_NOT_CONVERGED, STATUS_SOLVED, whitney_ik
from vdscsm_drake.kinematics import forward_kinematics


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
