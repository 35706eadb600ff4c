"""Statics-constrained IK: every solution re-verified by the model; infeasible requests."""

import numpy as np
import pytest

from vdscsm_drake.kinematics import forward_kinematics
from vdscsm_drake.statics import Loads, statics_terms
from vdscsm_drake.statics_ik import holdable_targets, statics_ik

LOAD = Loads.with_hanging_mass(mass_kg=0.2)
RADIUS_M = 0.045


def _holdable_targets(arm, rng, count: int) -> np.ndarray:
    return holdable_targets(arm=arm, radius_m=RADIUS_M, loads=LOAD, rng=rng, count=count)


def test_held_targets_are_solved_and_verified_by_the_model(arm, rng) -> None:
    for target in _holdable_targets(arm, rng, 8):
        result = statics_ik(arm=arm, p_AE_target_m=target, radius_m=RADIUS_M, loads=LOAD)
        assert result.success, result.reason
        # Independent checks with the model.
        p = forward_kinematics(q_rad=result.q_rad, arm=arm).p_AE[0]
        assert np.linalg.norm(p - target) < 1e-4
        Q = statics_terms(
            q_rad=result.q_rad,
            radius_m=RADIUS_M,
            arm=arm,
            loads=LOAD,
            cable_tensions=result.cable_tensions_N,
        ).generalized_force_N_m[0]
        assert np.abs(Q).max() < 1e-6
        assert np.all(result.cable_tensions_N >= 0.0)
        assert np.all(result.cable_tensions_N <= arm.cable_tension_limit_N + 1e-9)
        assert np.all(np.abs(result.q_rad) <= arm.joint_limit_rad + 1e-9)


def test_out_of_reach_is_infeasible_with_the_reason(arm) -> None:
    result = statics_ik(arm=arm, p_AE_target_m=np.array([0.7, 0, 0]), radius_m=RADIUS_M, loads=LOAD)
    assert not result.success and "beyond the arm's reach" in result.reason


@pytest.mark.parametrize(
    ("load", "tension_max_N"),
    [(Loads.with_hanging_mass(mass_kg=5.0), None), (LOAD, 5.0)],
)
def test_a_load_too_heavy_for_the_tension_bounds_is_infeasible(
    arm, rng, load, tension_max_N
) -> None:
    target = _holdable_targets(arm, rng, 1)[0]
    result = statics_ik(
        arm=arm, p_AE_target_m=target, radius_m=RADIUS_M, loads=load, tension_max_N=tension_max_N
    )
    assert not result.success
    assert "cannot hold the target under the load" in result.reason
