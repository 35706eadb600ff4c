"""Stiffness-constrained statics: the radius for a stiffness, the stiffest under a cap."""

import numpy as np
import pytest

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
    assert design.radius_m <= 0.035 + 1e-9
