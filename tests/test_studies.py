"""The studies of analysis/: their numbers against independent computations."""

import math

import numpy as np
import pytest

from analysis.decoupling import cable_paths, decoupling_cases
from analysis.spring_energy import spring_generalized_forces
from analysis.stiffness_studies import (
    COINCIDENT_RTOL,
    coincident_groups,
    scaling_law,
    stiffness_sweep,
    study_arm,
)
from vdscsm_drake.cables import cable_kinematics
from vdscsm_drake.joint import span_lengths
from vdscsm_drake.kinematics import forward_kinematics, geometric_jacobian
from vdscsm_drake.stiffness import planar_bend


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
    # Bent, with the synchronous exit, the paths are the model's cable routing.
    bent = planar_bend(arm=arm, theta_rad=np.pi / 18)
    lengths, _ = cable_paths(arm=arm, q_rad=bent, radius_m=0.05, exit_radius_m=0.05)
    np.testing.assert_allclose(
        lengths, cable_kinematics(q_rad=bent, radius_m=0.05, arm=arm).cable_lengths_m[0], atol=1e-12
    )
    cases = {(c.pose, c.synchronous): c for c in decoupling_cases(params=params, samples=5)}
    assert np.abs(cases[("straight", True)].length_change_m).max() < 1e-12
    assert np.abs(cases[("straight", False)].length_change_m).max() > 1e-3


def test_spring_forces_by_differences_match_analytic_derivatives(arm) -> None:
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
    dL = d_chords[..., 0]
    k, free = arm.spring_stiffness_N_per_m, arm.joint_pitch_m
    axial = k * ((chords - free) * dL).sum(axis=1)
    # Arc-excess bending: E_b = k/2 sum (L (c - 1))^2 with c = (theta/2) / sin(theta/2).
    half = 0.5 * theta[:, None]
    c = half / np.sin(half)
    dc = 0.5 * (np.sin(half) - half * np.cos(half)) / np.sin(half) ** 2
    bending = k * (chords * (c - 1) * ((c - 1) * dL + chords * dc)).sum(axis=1)
    beam = (k * free**3 / 3) * (
        theta[:, None] / chords - 0.5 * theta[:, None] ** 2 * dL / chords**2
    ).sum(axis=1)
    np.testing.assert_allclose(
        forces.by_angle_N_m, np.stack([axial, bending, beam], axis=1), rtol=1e-6
    )


def test_arc_excess_bending_is_orders_of_magnitude_below_axial_and_a_beam_is_not(arm) -> None:
    radii = np.linspace(0.0296, 0.06, 5)
    against_r = spring_generalized_forces(arm=arm, theta_rad=np.pi / 18, radius_m=radii).by_radius_N
    assert np.all(np.abs(against_r[:, 0]) > 1e5 * np.abs(against_r[:, 1]))
    small, large = spring_generalized_forces(
        arm=arm, theta_rad=np.array([0.02, 0.2]), radius_m=0.045
    ).by_angle_N_m[:, 1]
    assert large / small == pytest.approx(1000.0, rel=0.05)  # dE_b/dtheta grows as theta^3
    beam = spring_generalized_forces(arm=arm, theta_rad=np.pi / 18, radius_m=0.045).by_angle_N_m
    assert abs(beam[2]) > abs(beam[0])  # the beam reading's bending term dominates


def test_stiffness_sweep_agrees_with_eq20_built_from_its_parts(params) -> None:
    arm = study_arm(params)
    assert arm.num_segments == 3
    radii = np.array([0.03, 0.05])
    sweep = stiffness_sweep(arm=arm, radius_m=radii, theta_rad=np.pi / 18)
    q = planar_bend(arm=arm, theta_rad=np.pi / 18)
    for radius, k20, k19, stable, held in zip(
        radii,
        sweep.eq20_N_per_m,
        sweep.eq19_N_per_m,
        sweep.eq19_stable,
        sweep.tensions_hold_pose,
        strict=True,
    ):
        kin = cable_kinematics(q_rad=q, radius_m=radius, arm=arm)
        J_Lc, J_Ls = kin.J_Lc[0], kin.J_Ls[0]
        K = J_Lc.T @ np.diag(arm.cable_axial_rigidity_N / kin.cable_lengths_m[0]) @ J_Lc
        K += arm.spring_stiffness_N_per_m * J_Ls.T @ J_Ls
        J_v = geometric_jacobian(pose=forward_kinematics(q_rad=q, arm=arm), arm=arm)[0, 3:]
        C_p = J_v @ np.linalg.solve(K, J_v.T)
        np.testing.assert_allclose(k20, 1.0 / np.diag(C_p), rtol=1e-10)
        # eq. (19) at a pose its tensions hold: stable, finite, positive.
        assert held and stable and np.all(np.isfinite(k19)) and np.all(k19 > 0)
    assert np.all(sweep.holding_residual_N_m < 1e-9)


def test_the_scaling_law_is_in_the_hole_radius(params) -> None:
    base, inset = scaling_law(params=params, hole_inset_m=0.010)
    np.testing.assert_allclose(base.slope_vs_radius[0], 2.0, atol=0.01)
    np.testing.assert_allclose(inset.slope_vs_hole_radius[0], 2.0, atol=0.01)
    assert np.all(inset.slope_vs_radius[0] > 2.4)
    np.testing.assert_allclose(base.growth[0], (0.060 / 0.0296) ** 2, rtol=1e-3)


def test_curves_on_one_another_are_grouped_and_the_others_left_out() -> None:
    base = np.array([1.0, 10.0, 100.0, np.inf])
    near = base * (1 + 0.5 * COINCIDENT_RTOL)
    curves = {"Y": base, "Z": near, "X": base * 3, "Z2": near * (1 + 0.5 * COINCIDENT_RTOL)}
    # Y ~ Z ~ Z2 by links (Y and Z2 differ by about the tolerance), X on none.
    assert coincident_groups(curves=curves) == [["Y", "Z", "Z2"]]
    assert coincident_groups(curves={"a": base, "b": base * (1 + 2 * COINCIDENT_RTOL)}) == []
