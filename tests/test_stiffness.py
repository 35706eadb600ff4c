"""Stiffness: eq. (20), the role of the springs, eq. (19) terms, and the paper's results."""

import numpy as np
import pytest

from tests.arms import arm_with_segments
from tests.numerics import central_difference, random_angles
from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import cable_kinematics, joint_spans, tension_hessian
from vdscsm_drake.kinematics import forward_kinematics
from vdscsm_drake.params import load_params
from vdscsm_drake.statics import Loads
from vdscsm_drake.stiffness import (
    directional_stiffness_eq20,
    end_compliance,
    end_stiffness,
    joint_stiffness_eq20,
    planar_bend,
    stiffness_report,
)


@pytest.mark.parametrize("segments", [1, 2, 3])
def test_cables_alone_are_singular_and_springs_make_k_theta_positive_definite(
    rng, segments
) -> None:
    with_springs = arm_with_segments(segments)
    no_springs = Arm.from_params(
        load_params(
            overrides=[
                f"chain: {{num_segments: {segments}}}",
                "springs: {axial_stiffness_N_per_m: 0}",
            ]
        )
    )
    q = random_angles(with_springs, rng, 10)
    for K in joint_stiffness_eq20(q_rad=q, radius_m=0.04, arm=no_springs):
        eigenvalues = np.linalg.eigvalsh(K)
        assert np.sum(eigenvalues > 1e-9 * eigenvalues.max()) == 3 * segments  # rank 3m < 4m
    for K in joint_stiffness_eq20(q_rad=q, radius_m=0.04, arm=with_springs):
        np.testing.assert_allclose(K, K.T, atol=1e-12)
        assert np.linalg.eigvalsh(K).min() > 0.0


def test_tension_hessian_matches_finite_differences_of_j_transpose_t(arm, rng) -> None:
    q = random_angles(arm, rng, 4)
    tensions, springs = (
        rng.uniform(0, 50, (4, arm.num_cables)),
        rng.uniform(-5, 5, (4, arm.num_springs)),
    )
    spans = joint_spans(q_rad=q, radius_m=0.045, arm=arm, second_derivatives=True)
    H = tension_hessian(
        span_second_derivatives=spans[3:],
        cable_tensions_N=tensions,
        spring_tensions_N=springs,
        arm=arm,
    )

    def j_transpose_t(angles: np.ndarray) -> np.ndarray:
        kin = cable_kinematics(q_rad=angles, radius_m=0.045, arm=arm)
        return np.einsum("nc,nci->ni", tensions, kin.J_Lc) + np.einsum(
            "ns,nsi->ni", springs, kin.J_Ls
        )

    np.testing.assert_allclose(H, central_difference(j_transpose_t, q, step=1e-6), atol=1e-8)


def test_the_straight_pose_is_infinitely_stiff_along_its_axis(arm) -> None:
    stiffness = directional_stiffness_eq20(q_rad=np.zeros(arm.num_angles), radius_m=0.04, arm=arm)[
        0
    ]
    assert np.isinf(stiffness[0])
    assert np.all(np.isfinite(stiffness[1:])) and np.all(stiffness[1:] > 0)


def test_end_stiffness_is_the_inverse_compliance_where_the_end_can_move(arm, rng) -> None:
    q = random_angles(arm, rng, 3)
    pose = forward_kinematics(q_rad=q, arm=arm)
    C = end_compliance(
        K_theta=joint_stiffness_eq20(q_rad=q, radius_m=0.04, arm=arm), pose=pose, arm=arm
    )
    K_r = end_stiffness(compliance=C)
    np.testing.assert_allclose(K_r @ C @ K_r, K_r, rtol=1e-6, atol=1e-6 * np.abs(K_r).max())
    np.testing.assert_allclose(C @ K_r @ C, C, rtol=1e-6, atol=1e-9 * np.abs(C).max())
    # m = 2 has 8 angles for a 6-dof end: a general pose can move in every direction.
    np.testing.assert_allclose(K_r, np.linalg.inv(C), rtol=1e-6)


def test_eq19_reduces_to_eq20_without_tension_or_load(arm) -> None:
    report = stiffness_report(
        arm=arm,
        q_rad=np.zeros(arm.num_angles),
        radius_m=0.04,
        loads=Loads(gravity_m_per_s2=[0, 0, 0]),
        cable_tensions_N=np.zeros(arm.num_cables),
    )
    assert report.dropped_term_ratio < 1e-12
    np.testing.assert_allclose(report.K_theta_eq19, report.K_theta_eq20, atol=1e-9)


def test_the_dropped_terms_soften_the_spring_held_modes(arm) -> None:
    """Holding a bend against its springs (no gravity: the paper's setting, where the pose
    is held exactly) takes tensions whose eq. (19) terms are small against the cable
    stiffness but not against the bending modes that only the springs hold."""
    report = stiffness_report(
        arm=arm,
        q_rad=planar_bend(arm=arm, theta_rad=np.pi / 18),
        radius_m=0.03,
        loads=Loads(gravity_m_per_s2=[0, 0, 0]),
    )
    assert report.tensions_hold_pose and report.holding_residual_N_m < 1e-9
    assert report.eq19_stable
    assert 0.05 < report.dropped_term_ratio < 1.0
    assert np.linalg.norm(report.K_theta_eq19 - report.K_theta_eq20, 2) < 0.05 * np.linalg.norm(
        report.K_theta_eq20, 2
    )
    assert np.all(report.directional_eq19_N_per_m < report.directional_eq20_N_per_m)


def test_an_unstable_eq19_is_reported_as_negative_not_rigid(arm) -> None:
    """Under gravity the planar bend is not an equilibrium; the best-fit tensions can make
    eq. (19) indefinite, which must show as instability, never as infinite stiffness."""
    report = stiffness_report(
        arm=arm_with_segments(3),
        q_rad=planar_bend(arm=arm_with_segments(3), theta_rad=np.pi / 18),
        radius_m=0.03,
        loads=Loads(),
    )
    assert not report.tensions_hold_pose and report.holding_residual_N_m > 0.1
    assert not report.eq19_stable
    assert np.all(np.isfinite(report.directional_eq19_N_per_m))
    assert report.directional_eq19_N_per_m.min() < 0


# The paper's stiffness study: m = 3, Section IV.
PAPER_RADII_M = np.linspace(0.0296, 0.060, 32)


def _study(theta_rad: float) -> np.ndarray:
    arm = arm_with_segments(3)
    q = np.tile(planar_bend(arm=arm, theta_rad=theta_rad), (PAPER_RADII_M.size, 1))
    return directional_stiffness_eq20(q_rad=q, radius_m=PAPER_RADII_M, arm=arm)


def test_paper_fig12_lateral_stiffness_grows_about_four_times_and_x_is_far_stiffer() -> None:
    stiffness = _study(1e-3)  # "theta ~ 0": the straight pose itself is singular along X
    growth = stiffness[-1] / stiffness[0]
    assert growth[1] == pytest.approx(4.0, rel=0.1) and growth[2] == pytest.approx(4.0, rel=0.1)
    assert np.all(stiffness[:, 0] > 1e3 * stiffness[:, 1:].max(axis=1))


def test_paper_fig13_all_three_grow_about_four_times() -> None:
    growth = _study(np.pi / 18)[-1] / _study(np.pi / 18)[0]
    np.testing.assert_allclose(growth, 4.0, rtol=0.1)


def _slopes(theta_rad: float) -> np.ndarray:
    stiffness = _study(theta_rad)
    log_r = np.log(PAPER_RADII_M)
    return np.array([np.polyfit(log_r, np.log(stiffness[:, axis]), 1)[0] for axis in range(3)])


@pytest.mark.parametrize("theta_rad", [1e-3, np.pi / 36, np.pi / 18])
def test_log_log_slope_against_radius_is_about_two(theta_rad: float) -> None:
    np.testing.assert_allclose(_slopes(theta_rad), 2.0, atol=0.15)


def test_the_square_law_weakens_for_x_and_z_in_stronger_bends() -> None:
    """At theta = pi/12 the in-plane directions scale with r^1.77 (a finding of the model;
    the paper states the square law for its radius sweeps at theta ~ 0 and pi/18)."""
    slopes = _slopes(np.pi / 12)
    assert slopes[1] == pytest.approx(2.0, abs=0.02)
    assert 1.6 < slopes[0] < 1.9 and 1.6 < slopes[2] < 1.9
