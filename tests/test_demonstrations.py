"""Aperture passing and grasping by expansion (Section V.C)."""

import numpy as np
import pytest

from analysis.demonstrations import RING_X_M, Z_AXIS, grasp_by_expansion, plan_apertures
from vdscsm_drake.arm import Arm
from vdscsm_drake.screw_mechanism import ScrewMechanism
from vdscsm_drake.statics import STANDARD_GRAVITY_M_PER_S2
from vdscsm_drake.stiffness_design import directional_stiffness_eq20_along


def test_ring_radii_respect_the_clearance_and_stiffness_is_the_models(params) -> None:
    clearance = 0.005
    plan = plan_apertures(params=params, ring_radii_m=(0.070, 0.040), clearance_m=clearance)
    assert plan.complete
    for ring in plan.rings:
        assert ring.passable
        assert ring.radius_m <= ring.ring_radius_m - clearance + 1e-9
        assert ring.radius_m >= params.unit.radius_min_m
    # Past the second ring every radius obeys its cap; before the first, only r_max.
    path_x = plan.path_x_m
    assert np.all(plan.radius_m[path_x >= RING_X_M[1]] <= 0.040 - clearance + 1e-9)
    # The reported stiffness is eq. (20) of the plan's own held poses and radii.
    arm = Arm.from_params(params)
    for q, radius, k in zip(plan.q_rad, plan.radius_m, plan.stiffness_z_N_per_m, strict=True):
        assert k == pytest.approx(
            directional_stiffness_eq20_along(arm=arm, q_rad=q, radius_m=radius, direction=Z_AXIS)
        )


def test_a_ring_too_small_is_impassable(params) -> None:
    plan = plan_apertures(params=params, ring_radii_m=(0.070, 0.030), clearance_m=0.005)
    assert not plan.complete
    assert plan.rings[0].passable and not plan.rings[1].passable
    assert plan.rings[0].reached and not plan.rings[1].reached
    assert np.all(np.isnan(plan.radius_m[plan.path_x_m >= RING_X_M[1]]))


def test_grasp_force_balances_the_cup_and_the_torque_is_the_screw_models(params) -> None:
    grasp = grasp_by_expansion(params=params, cup_radius_m=0.032, cup_mass_kg=0.1, friction=0.3)
    assert grasp.reachable
    assert 0.3 * grasp.radial_force_N == pytest.approx(0.1 * STANDARD_GRAVITY_M_PER_S2)
    screw = ScrewMechanism.from_params(params)
    pressed = screw.statics(
        motor_torque_N_m=grasp.motor_torque_equal_share_N_m, h_m=screw.unit.h_m(radius_m=0.032)
    )
    assert float(pressed.radial_force_per_unit_N) == pytest.approx(grasp.radial_force_N)
    assert grasp.motor_torque_distal_only_N_m == pytest.approx(
        grasp.motor_torque_equal_share_N_m / screw.num_units
    )
    assert not grasp_by_expansion(params=params, cup_radius_m=0.016, cup_mass_kg=0.1).reachable
