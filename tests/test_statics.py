"""Statics: equilibrium residuals, pull-only cables, holding tensions, and the tangent
stiffness against the model's own response to a perturbed load (eq. 23 on the model)."""

import numpy as np
import pytest

from tests.arms import arm_with_segments
from tests.numerics import central_difference
from vdscsm_drake.cables import cable_kinematics, unstretched_lengths_from_payout_m
from vdscsm_drake.errors import InputError
from vdscsm_drake.forward_statics import forward_statics
from vdscsm_drake.kinematics import forward_kinematics, geometric_jacobian, unit_centres_of_mass
from vdscsm_drake.statics import (
    STANDARD_GRAVITY_M_PER_S2,
    Loads,
    holding_tensions,
    load_terms,
    statics_terms,
)
from vdscsm_drake.stiffness import directional_stiffness_N_per_m, end_compliance, stiffness_report


def _payout(arm, value_m: float) -> np.ndarray:
    return unstretched_lengths_from_payout_m(payout_m=np.full(arm.num_cables, value_m), arm=arm)


def test_generalized_forces_are_the_virtual_work_of_eq15(arm, rng) -> None:
    """Q = -dU/dq for cables, springs, gravity and an end force, by finite differences."""
    loads = Loads(gravity_m_per_s2=[0.5, -1.0, -9.0], end_force_N=[0.3, -0.4, -2.0])
    u = _payout(arm, -2e-4)
    q = rng.uniform(-0.2, 0.2, (4, arm.num_angles))
    terms = statics_terms(q_rad=q, radius_m=0.04, arm=arm, loads=loads, unstretched_lengths_m=u)

    def energy_and_force(angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        at = statics_terms(
            q_rad=angles, radius_m=0.04, arm=arm, loads=loads, unstretched_lengths_m=u
        )
        return at.potential_energy_J, at.generalized_force_N_m

    dU, dQ = central_difference(energy_and_force, q, step=1e-6)
    np.testing.assert_allclose(terms.generalized_force_N_m, -dU, atol=1e-7)
    np.testing.assert_allclose(terms.stiffness_N_m_per_rad, -dQ, atol=1e-5)


def test_end_wrench_enters_as_j_transpose(arm, rng) -> None:
    """eq. (14): tau = J^T F_e for a force and a torque on the end."""
    q = rng.uniform(-0.3, 0.3, (3, arm.num_angles))
    pose = forward_kinematics(q_rad=q, arm=arm)
    wrench = np.array([0.2, -0.1, 0.3, 1.0, -2.0, 0.5])  # [torque; force], Drake's order
    loads = Loads(gravity_m_per_s2=[0, 0, 0], end_torque_N_m=wrench[:3], end_force_N=wrench[3:])
    Q, _, _ = load_terms(pose=pose, arm=arm, loads=loads)
    np.testing.assert_allclose(
        Q, geometric_jacobian(pose=pose, arm=arm).transpose(0, 2, 1) @ wrench, atol=1e-14
    )


def test_gravity_acts_at_every_unit_centre_of_mass(arm, rng) -> None:
    q = rng.uniform(-0.3, 0.3, (2, arm.num_angles))
    pose = forward_kinematics(q_rad=q, arm=arm)
    _, centres = unit_centres_of_mass(pose=pose, arm=arm)
    _, _, work = load_terms(pose=pose, arm=arm, loads=Loads())
    weight = arm.unit_mass_kg * np.array([0, 0, -STANDARD_GRAVITY_M_PER_S2])
    np.testing.assert_allclose(work, centres.sum(axis=1) @ weight, rtol=1e-14)
    # Straight pose: the centres are half a pitch past each joint centre.
    straight = forward_kinematics(q_rad=np.zeros(arm.num_angles), arm=arm)
    _, centres = unit_centres_of_mass(pose=straight, arm=arm)
    np.testing.assert_allclose(
        centres[0, :, 0], (np.arange(arm.num_joints) + 0.5) * arm.joint_pitch_m
    )


@pytest.mark.parametrize("segments", [1, 2, 3, 6])
@pytest.mark.parametrize("mass_kg", [0.0, 0.2, 0.5])
def test_forward_statics_reaches_a_stable_equilibrium(rng, segments: int, mass_kg: float) -> None:
    arm = arm_with_segments(segments)
    u = unstretched_lengths_from_payout_m(payout_m=rng.uniform(-4e-4, 0.0, arm.num_cables), arm=arm)
    loads = Loads.with_hanging_mass(mass_kg=mass_kg)
    eq = forward_statics(arm=arm, radius_m=0.045, unstretched_lengths_m=u, loads=loads)
    assert eq.converged.all() and eq.stable.all()
    assert eq.residual_N_m.max() < 1e-9
    # Recompute independently: the returned angles balance every generalized force.
    terms = statics_terms(
        q_rad=eq.q_rad, radius_m=0.045, arm=arm, loads=loads, unstretched_lengths_m=u
    )
    assert np.abs(terms.generalized_force_N_m).max() < 1e-9
    np.testing.assert_allclose(eq.cable_tensions_N, terms.cable_tensions_N)
    # Pull-only: slack cables carry nothing, and no tension is negative.
    assert eq.cable_tensions_N.min() >= 0.0
    lengths = cable_kinematics(q_rad=eq.q_rad, radius_m=0.045, arm=arm).cable_lengths_m
    slack = lengths <= u
    np.testing.assert_array_equal(eq.slack, slack)
    np.testing.assert_array_equal(eq.cable_tensions_N[slack], 0.0)


def test_a_hanging_mass_pulls_the_end_down_and_loads_the_top_cables(arm) -> None:
    u = _payout(arm, -2e-4)
    light = forward_statics(
        arm=arm, radius_m=0.04, unstretched_lengths_m=u, loads=Loads.with_hanging_mass(mass_kg=0.1)
    )
    heavy = forward_statics(
        arm=arm, radius_m=0.04, unstretched_lengths_m=u, loads=Loads.with_hanging_mass(mass_kg=0.5)
    )
    assert heavy.p_AE_m[0, 2] < light.p_AE_m[0, 2] < 0.0
    top = [0, 3]  # hole 1 of each group sits near the top (beta_0 = 90 deg)
    assert np.all(heavy.cable_tensions_N[0, top] > light.cable_tensions_N[0, top])


def _group_one_paid_out(arm) -> np.ndarray:
    """Segment 1's cables 2 mm longer than their straight path, segment 2's pre-tensioned.

    Bending cannot lengthen all three spans of a joint (their sum is concave in the joint
    angles), so segment 1's cables would have to push.
    """
    payout = np.full(arm.num_cables, -1e-3)
    payout[:3] = 2e-3
    return unstretched_lengths_from_payout_m(payout_m=payout, arm=arm)


def test_bilateral_cables_may_push(arm) -> None:
    """With pull_only=False a cable left longer than its path is in compression."""
    u = _group_one_paid_out(arm)
    loads = Loads(gravity_m_per_s2=[0, 0, 0])
    pushing = forward_statics(
        arm=arm, radius_m=0.04, unstretched_lengths_m=u, loads=loads, pull_only=False
    )
    assert pushing.converged[0] and pushing.cable_tensions_N[0, :3].max() < -1.0
    pulling = forward_statics(arm=arm, radius_m=0.04, unstretched_lengths_m=u, loads=loads)
    assert pulling.converged[0]
    np.testing.assert_array_equal(pulling.cable_tensions_N[0, :3], 0.0)
    assert pulling.slack[0, :3].all()


def test_holding_tensions_reproduce_the_load_torques(arm) -> None:
    u = _payout(arm, -3e-4)
    loads = Loads.with_hanging_mass(mass_kg=0.3)
    eq = forward_statics(arm=arm, radius_m=0.05, unstretched_lengths_m=u, loads=loads)
    held = holding_tensions(arm=arm, q_rad=eq.q_rad[0], radius_m=0.05, loads=loads)
    assert held.feasible, held.message
    np.testing.assert_allclose(held.cable_tensions_N, eq.cable_tensions_N[0], atol=1e-6)
    # J_Lc^T T_c + J_Ls^T T_s equals the generalized force of gravity and the end load.
    terms = statics_terms(
        q_rad=eq.q_rad, radius_m=0.05, arm=arm, loads=loads, cable_tensions=held.cable_tensions_N
    )
    kin = terms.cables
    balance = kin.J_Lc[0].T @ held.cable_tensions_N + kin.J_Ls[0].T @ held.spring_tensions_N
    np.testing.assert_allclose(balance, terms.load_generalized_force_N_m[0], atol=1e-9)


def test_a_pose_that_needs_a_pushing_cable_is_infeasible(arm) -> None:
    """Bilateral cables (rods) holding a mass push with the lower cables; the pose they
    settle in can only be held by those pushes, so pull-only tensions cannot hold it."""
    u = _payout(arm, 0.0)
    loads = Loads.with_hanging_mass(mass_kg=0.3)
    pushed = forward_statics(
        arm=arm, radius_m=0.04, unstretched_lengths_m=u, loads=loads, pull_only=False
    )
    assert pushed.converged[0] and pushed.cable_tensions_N[0].min() < -1.0
    held = holding_tensions(arm=arm, q_rad=pushed.q_rad[0], radius_m=0.04, loads=loads)
    assert not held.feasible
    assert "cannot be held: phi_" in held.message and "N m unbalanced" in held.message
    assert np.abs(held.residual_N_m).max() > 1e-2
    assert held.cable_tensions_N.min() >= 0.0


def test_tension_bounds_are_respected(arm) -> None:
    u = _payout(arm, -3e-4)
    loads = Loads.with_hanging_mass(mass_kg=0.3)
    eq = forward_statics(arm=arm, radius_m=0.05, unstretched_lengths_m=u, loads=loads)
    cap = 0.5 * eq.cable_tensions_N.max()
    held = holding_tensions(
        arm=arm, q_rad=eq.q_rad[0], radius_m=0.05, loads=loads, tension_max_N=cap
    )
    assert not held.feasible
    assert held.cable_tensions_N.max() <= cap + 1e-9
    assert "cable 1.1" in held.message


@pytest.mark.parametrize("radius_m", [0.03, 0.04, 0.05])
def test_eq19_stiffness_equals_the_response_to_a_perturbed_load(arm, radius_m: float) -> None:
    """eq. (23) on the model: K_p = dF / dx from re-solved equilibria against eq. (19).

    Central differences with dF = 1 mN leave an error of order (dF / F)^2 ~ 1e-6 of the
    stiffness, unless a cable changes between slack and taut inside +-dF; the tolerance
    1e-5 allows for that margin only.
    """
    u = _payout(arm, -2e-4)
    base = np.array([0.0, 0.0, -0.2 * STANDARD_GRAVITY_M_PER_S2])

    def solve(force: np.ndarray):
        eq = forward_statics(
            arm=arm, radius_m=radius_m, unstretched_lengths_m=u, loads=Loads(end_force_N=force)
        )
        assert eq.converged[0]
        return eq

    eq = solve(base)
    terms = statics_terms(
        q_rad=eq.q_rad,
        radius_m=radius_m,
        arm=arm,
        loads=Loads(end_force_N=base),
        unstretched_lengths_m=u,
    )
    compliance = end_compliance(K_theta=terms.stiffness_N_m_per_rad, pose=terms.pose, arm=arm)
    model = directional_stiffness_N_per_m(compliance=compliance)[0]
    dF = 1e-3
    for axis in range(3):
        push = np.zeros(3)
        push[axis] = dF
        moved = solve(base + push).p_AE_m[0, axis] - solve(base - push).p_AE_m[0, axis]
        assert 2 * dF / moved == pytest.approx(model[axis], rel=1e-5)


def test_bad_statics_input_is_rejected(arm) -> None:
    with pytest.raises(InputError, match="unstretched_lengths_m has 1 of 6 values out of range"):
        forward_statics(
            arm=arm, radius_m=0.04, unstretched_lengths_m=np.r_[0.1, np.full(5, 0.8)], loads=Loads()
        )
    with pytest.raises(InputError, match="end_force_N"):
        Loads(end_force_N=[1.0, 2.0])
    with pytest.raises(InputError, match="mass_kg = -1 kg"):
        Loads.with_hanging_mass(mass_kg=-1.0)


def test_stiffness_of_an_end_torque_is_its_non_symmetric_derivative(arm, rng) -> None:
    loads = Loads(gravity_m_per_s2=[0.0, 0.0, -9.0], end_torque_N_m=[0.4, -0.3, 0.2])
    q = rng.uniform(-0.3, 0.3, (3, arm.num_angles))
    pose = forward_kinematics(q_rad=q, arm=arm)
    _, K, _ = load_terms(pose=pose, arm=arm, loads=loads)
    dQ = central_difference(
        lambda angles: load_terms(
            pose=forward_kinematics(q_rad=angles, arm=arm), arm=arm, loads=loads
        )[0],
        q,
        step=1e-6,
    )
    np.testing.assert_allclose(K, -dQ, atol=1e-7)
    assert np.abs(K - np.swapaxes(K, 1, 2)).max() > 1e-3  # a torque has no potential


@pytest.mark.parametrize(("segments", "count"), [(2, 30), (6, 4)])
def test_forward_statics_with_large_pay_ins(rng, segments: int, count: int) -> None:
    """Cables reeled in by up to 20 mm bend the arm far from straight and load the drives."""
    arm = arm_with_segments(segments)
    for _ in range(count):
        u = unstretched_lengths_from_payout_m(
            payout_m=rng.uniform(-0.02, 0.0, arm.num_cables), arm=arm
        )
        loads = Loads.with_hanging_mass(mass_kg=float(rng.uniform(0.0, 0.5)))
        radius = float(rng.uniform(arm.unit.radius_min_m, arm.unit.radius_max_m))
        eq = forward_statics(arm=arm, radius_m=radius, unstretched_lengths_m=u, loads=loads)
        assert eq.converged[0] and eq.stable[0] and eq.residual_N_m[0] < 1e-9
        np.testing.assert_array_equal(
            eq.over_tension_limit[0], eq.cable_tensions_N[0] > arm.cable_tension_limit_N
        )


def test_the_reported_eq19_stiffness_equals_the_perturbed_response(arm) -> None:
    """``stiffness_report`` with the equilibrium's tensions (what ``vdscsm stiffness`` and
    the studies use) against eq. (23) on the model. Pre-tension keeps every cable taut, so
    the only difference is K_c = E A / L_c against E A / u, a relative 1e-3 at most (the
    strain); the tolerance 2e-3 allows for it."""
    u = _payout(arm, -1e-3)
    base = np.array([0.0, 0.0, -0.1 * STANDARD_GRAVITY_M_PER_S2])
    loads = Loads(end_force_N=base)
    eq = forward_statics(arm=arm, radius_m=0.05, unstretched_lengths_m=u, loads=loads)
    assert not eq.slack.any()
    report = stiffness_report(
        arm=arm,
        q_rad=eq.q_rad[0],
        radius_m=0.05,
        loads=loads,
        cable_tensions_N=eq.cable_tensions_N[0],
    )
    assert report.eq19_stable
    dF = 1e-3
    for axis in range(3):
        push = np.zeros(3)
        push[axis] = dF
        ends = [
            forward_statics(
                arm=arm,
                radius_m=0.05,
                unstretched_lengths_m=u,
                loads=Loads(end_force_N=base + sign * push),
            ).p_AE_m[0, axis]
            for sign in (1.0, -1.0)
        ]
        assert 2 * dF / (ends[0] - ends[1]) == pytest.approx(
            report.directional_eq19_N_per_m[axis], rel=2e-3
        )


def test_bilateral_cables_are_never_reported_slack(arm) -> None:
    u = _group_one_paid_out(arm)
    pushing = forward_statics(
        arm=arm, radius_m=0.04, unstretched_lengths_m=u, loads=Loads(), pull_only=False
    )
    assert not pushing.slack.any()
