"""The studies of analysis/: their numbers against independent computations."""

import math

import numpy as np
import pytest

from analysis.decoupling import cable_paths, decoupling_cases
from analysis.spring_energy import spring_generalized_forces
from analysis.stiffness_studies import scaling_law, stiffness_sweep, study_arm
from vdscsm_drake.joint import span_lengths
from vdscsm_drake.stiffness import directional_stiffness_eq20, planar_bend


def test_decoupling_with_and_without_the_synchronous_exit(params, arm) -> None:
    straight = np.zeros(arm.num_angles)
    lengths, xi = cable_paths(arm=arm, q_rad=straight, radius_m=0.06, exit_radius_m=0.06)
    np.testing.assert_allclose(
        lengths, arm.box_length_m + 2 * np.repeat([1, 2], 3) * arm.joint_pitch_m
    )
    np.testing.assert_allclose(xi, 0.0, atol=1e-7)
    # A fixed exit at 29.6 mm: the first span slants by the radius difference.
    offset = 0.06 - 0.0296
    fixed, xi_fixed = cable_paths(arm=arm, q_rad=straight, radius_m=0.06, exit_radius_m=0.0296)
    np.testing.assert_allclose(
        fixed - lengths, math.hypot(arm.joint_pitch_m, offset) - arm.joint_pitch_m, rtol=1e-12
    )
    np.testing.assert_allclose(xi_fixed, math.atan2(offset, arm.joint_pitch_m), rtol=1e-9)
    cases = {(c.pose, c.synchronous): c for c in decoupling_cases(params=params, samples=5)}
    assert np.abs(cases[("straight", True)].length_change_m).max() < 1e-12
    assert np.abs(cases[("straight", False)].length_change_m).max() > 1e-3


def test_spring_forces_by_differences_match_the_span_derivatives(arm) -> None:
    theta = np.linspace(0.02, 0.25, 7)
    forces = spring_generalized_forces(arm=arm, theta_rad=theta, radius_m=0.045)
    chords, d_chords = span_lengths(
        phi_rad=theta[:, None],
        psi_rad=0.0,
        hole_angle_rad=arm.cable_hole_angles_rad[0],
        hole_radius_m=0.045,
        d_a_m=arm.d_a_m,
        d_b_m=arm.d_b_m,
    )
    analytic = arm.spring_stiffness_N_per_m * ((chords - arm.joint_pitch_m) * d_chords[..., 0]).sum(
        axis=1
    )
    np.testing.assert_allclose(forces.Q_a_theta, analytic, rtol=1e-6)


def test_bending_is_orders_of_magnitude_below_axial(arm) -> None:
    radii = np.linspace(0.0296, 0.06, 5)
    against_r = spring_generalized_forces(arm=arm, theta_rad=np.pi / 18, radius_m=radii)
    assert np.all(np.abs(against_r.Q_a_r) > 1e5 * np.abs(against_r.Q_b_r))
    small, large = spring_generalized_forces(
        arm=arm, theta_rad=np.array([0.02, 0.2]), radius_m=0.045
    ).Q_b_theta
    assert large / small == pytest.approx(1000.0, rel=0.05)  # Q_b,theta grows as theta^3


def test_stiffness_sweep_agrees_with_the_stiffness_model(params) -> None:
    arm = study_arm(params)
    assert arm.num_segments == 3
    sweep = stiffness_sweep(arm=arm, radius_m=np.array([0.03, 0.05]), theta_rad=np.pi / 18)
    q = np.tile(planar_bend(arm=arm, theta_rad=np.pi / 18), (2, 1))
    np.testing.assert_allclose(
        sweep.eq20_N_per_m,
        directional_stiffness_eq20(q_rad=q, radius_m=np.array([0.03, 0.05]), arm=arm),
    )
    assert np.all(sweep.dropped_term_ratio > 0)


def test_the_scaling_law_is_in_the_hole_radius(params) -> None:
    base, inset = scaling_law(params=params, hole_inset_m=0.010)
    np.testing.assert_allclose(base.slope_vs_radius, base.slope_vs_hole_radius)  # inset 0
    np.testing.assert_allclose(inset.slope_vs_hole_radius[0], 2.0, atol=0.01)
    assert np.all(inset.slope_vs_radius[0] > 2.4)
    np.testing.assert_allclose(base.growth[0], (0.060 / 0.0296) ** 2, rtol=1e-3)
