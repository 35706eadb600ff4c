"""Stiffness-constrained statics: the radius for a stiffness, the stiffest under a cap."""

import numpy as np
import pytest

from tests.numerics import central_difference
from vdscsm_drake.statics import Loads, statics_terms
from vdscsm_drake.stiffness_design import (
    directional_stiffness_eq20_along,
    smallest_radius_for_stiffness,
    stiffest_within_radius,
)

TARGET = np.array([0.64, 0.0, -0.06])
LOAD = Loads.with_hanging_mass(mass_kg=0.2)
Z = np.array([0.0, 0.0, 1.0])


def _verify(arm, design) -> None:
    """The model's own checks of a returned design."""
    from vdscsm_drake.kinematics import forward_kinematics

    p = forward_kinematics(q_rad=design.q_rad, arm=arm).p_AE[0]
    assert np.linalg.norm(p - TARGET) < 1e-4
    Q = statics_terms(
        q_rad=design.q_rad,
        radius_m=design.radius_m,
        arm=arm,
        loads=LOAD,
        cable_tensions=design.cable_tensions_N,
    ).generalized_force_N_m[0]
    assert np.abs(Q).max() < 1e-6
    assert np.all(design.cable_tensions_N >= -1e-9)
    assert np.all(design.cable_tensions_N <= arm.cable_tension_limit_N + 1e-9)
    k = directional_stiffness_eq20_along(
        arm=arm, q_rad=design.q_rad, radius_m=design.radius_m, direction=Z
    )
    assert design.stiffness_N_per_m == pytest.approx(k)


def test_smallest_radius_meets_the_stiffness_and_a_smaller_one_does_not(arm) -> None:
    design = smallest_radius_for_stiffness(
        arm=arm, p_AE_target_m=TARGET, loads=LOAD, direction=Z, stiffness_min_N_per_m=300.0
    )
    assert design.success, design.reason
    _verify(arm, design)
    assert design.stiffness_N_per_m >= 300.0 * (1 - 1e-6)
    assert arm.unit.radius_min_m < design.radius_m < arm.unit.radius_max_m
    # Capped 1 mm below it, the stiffest pose is less stiff than required.
    capped = stiffest_within_radius(
        arm=arm, p_AE_target_m=TARGET, loads=LOAD, direction=Z, radius_max_m=design.radius_m - 1e-3
    )
    assert capped.success and capped.stiffness_N_per_m < 300.0


def test_a_stiffness_beyond_the_widest_radius_is_infeasible(arm) -> None:
    design = smallest_radius_for_stiffness(
        arm=arm, p_AE_target_m=TARGET, loads=LOAD, direction=Z, stiffness_min_N_per_m=5000.0
    )
    assert not design.success
    assert "no radius up to 60.0 mm reaches 5000 N/m" in design.reason


def test_stiffest_within_a_cap_respects_it(arm) -> None:
    design = stiffest_within_radius(
        arm=arm, p_AE_target_m=TARGET, loads=LOAD, direction=Z, radius_max_m=0.035
    )
    assert design.success, design.reason
    _verify(arm, design)
    # Stiffness grows with r here (r_c^2), so the stiffest pose under the cap sits at it.
    assert design.radius_m == pytest.approx(0.035, abs=1e-9)
    assert design.optimal


def test_reach_and_balance_jacobian_matches_central_differences(arm, rng) -> None:
    from vdscsm_drake.statics_ik_program import reach_and_balance

    loads = Loads(
        gravity_m_per_s2=np.array([0.0, 0.0, -9.80665]),
        end_force_N=np.array([0.3, -0.2, -1.5]),
        end_torque_N_m=np.array([0.05, 0.0, -0.02]),
    )
    q = rng.uniform(-0.3, 0.3, arm.num_angles)
    T = rng.uniform(5.0, 40.0, arm.num_cables)
    x = np.concatenate([q, T])

    def f(v: np.ndarray) -> np.ndarray:
        return reach_and_balance(
            q_rad=v[: arm.num_angles],
            cable_tensions_N=v[arm.num_angles :],
            radius_m=0.045,
            arm=arm,
            loads=loads,
            target_m=TARGET,
        )[0]

    _, jacobian = reach_and_balance(
        q_rad=q, cable_tensions_N=T, radius_m=0.045, arm=arm, loads=loads, target_m=TARGET
    )
    steps = np.r_[np.full(arm.num_angles, 1e-6), np.full(arm.num_cables, 1e-4)]
    numeric = central_difference(f, x, step=steps)
    np.testing.assert_allclose(jacobian, numeric, rtol=1e-5, atol=1e-6)
