"""MathematicalProgram IK on the plant, re-verified with the model."""

from dataclasses import replace

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from tests.numerics import random_angles
from vdscsm_drake.drake_ik import drake_ik
from vdscsm_drake.errors import InputError
from vdscsm_drake.ik import arc_start_rad, whitney_ik
from vdscsm_drake.kinematics import forward_kinematics
from vdscsm_drake.plant import add_arm_plant


@pytest.fixture(scope="module")
def arm_plant():
    from vdscsm_drake.params import load_params

    return add_arm_plant(DiagramBuilder(), params=load_params(), time_step_s=0.005)


def _check(result, target, arm) -> None:
    p = forward_kinematics(q_rad=result.q_rad, arm=arm).p_AE[0]
    assert np.linalg.norm(p - target) < 1e-4  # 0.1 mm, by the model
    assert result.residual_m == pytest.approx(np.linalg.norm(p - target))
    assert np.all(np.abs(result.q_rad) <= arm.joint_limit_rad + 1e-9)
    assert result.solver in ("SNOPT", "IPOPT")


def test_a_tight_tolerance_is_met(arm_plant, rng) -> None:
    """SNOPT's feasibility tolerance follows tolerance_m: 10 nm is met, by the model."""
    arm = arm_plant.arm
    for q in random_angles(arm, rng, 10):
        target = forward_kinematics(q_rad=q, arm=arm).p_AE[0]
        result = drake_ik(arm_plant=arm_plant, p_AE_target_m=target, tolerance_m=1e-8)
        assert result.success and result.residual_m < 1e-8, result


def test_reachable_targets_are_solved_from_the_arc_and_from_a_near_straight_guess(
    arm_plant, rng
) -> None:
    arm = arm_plant.arm
    solved = 0
    for index, q in enumerate(random_angles(arm, rng, 40)):
        target = forward_kinematics(q_rad=q, arm=arm).p_AE[0]
        guess = None if index % 2 else np.full(arm.num_angles, 0.01)
        result = drake_ik(arm_plant=arm_plant, p_AE_target_m=target, q_initial_rad=guess)
        if result.success:
            _check(result, target, arm)
            solved += 1
    assert solved >= 39


def test_whitney_is_the_fallback_when_snopt_misses_from_the_arc(arm_plant, monkeypatch) -> None:
    """The first solve (from the arc) is made to fail; the second starts from Whitney's."""
    import vdscsm_drake.drake_ik as module

    arm = arm_plant.arm
    target = forward_kinematics(q_rad=np.full(arm.num_angles, 0.1), arm=arm).p_AE[0]
    solve_from, starts = module._solve_from, []

    def failing_first(arm_plant, target, guess, **options):
        starts.append(guess)
        result = solve_from(arm_plant, target, guess, **options)
        return replace(result, success=False) if len(starts) == 1 else result

    monkeypatch.setattr(module, "_solve_from", failing_first)
    result = drake_ik(arm_plant=arm_plant, p_AE_target_m=target)
    assert result.success and len(starts) == 2
    np.testing.assert_allclose(starts[0], arc_start_rad(p_AE_targets_m=target, arm=arm)[0])
    whitney = whitney_ik(arm=arm, p_AE_target_m=target).q_rad[0]
    np.testing.assert_allclose(starts[1], whitney)


def test_equal_bend_constraint_holds(arm_plant, rng) -> None:
    arm = arm_plant.arm
    for q in random_angles(arm, rng, 10):
        q[2::4], q[3::4] = q[0::4], q[1::4]  # a pose with equal bends is reachable so
        target = forward_kinematics(q_rad=q, arm=arm).p_AE[0]
        result = drake_ik(arm_plant=arm_plant, p_AE_target_m=target, equal_bend=True)
        assert result.success
        _check(result, target, arm)
        np.testing.assert_allclose(result.q_rad[2::4], result.q_rad[0::4], atol=1e-9)
        np.testing.assert_allclose(result.q_rad[3::4], result.q_rad[1::4], atol=1e-9)


def test_a_target_out_of_reach_is_not_a_success(arm_plant) -> None:
    result = drake_ik(arm_plant=arm_plant, p_AE_target_m=np.array([2.0, 0.0, 0.0]))
    assert not result.success
    assert result.residual_m > 1.0
    assert result.solver_status != "kSolutionFound"


def test_bad_targets_are_refused(arm_plant) -> None:
    with pytest.raises(InputError, match="p_AE_target_m has shape"):
        drake_ik(arm_plant=arm_plant, p_AE_target_m=np.zeros(2))
    with pytest.raises(InputError, match="tolerance_m"):
        drake_ik(arm_plant=arm_plant, p_AE_target_m=np.zeros(3), tolerance_m=0.0)


def test_the_program_is_built_once_per_plant_and_answers_as_a_new_one(
    arm_plant, rng, monkeypatch
) -> None:
    """Solving only updates the kept program's target and guess: the answers are those of
    a program built for the target."""
    import vdscsm_drake.drake_ik as module

    arm = arm_plant.arm
    targets = forward_kinematics(q_rad=random_angles(arm, rng, 6), arm=arm).p_AE
    build, builds = module._build_program, []

    def counted(*args, **options):
        builds.append(options)
        return build(*args, **options)

    monkeypatch.setattr(module, "_build_program", counted)
    module._PROGRAMS.clear()
    kept = [drake_ik(arm_plant=arm_plant, p_AE_target_m=t) for t in targets]
    assert builds == [{"equal_bend": False}]
    for target, answer in zip(targets, kept, strict=True):
        module._PROGRAMS.clear()
        fresh = drake_ik(arm_plant=arm_plant, p_AE_target_m=target)
        assert answer.success and fresh.success
        np.testing.assert_allclose(answer.q_rad, fresh.q_rad, atol=1e-12)


def test_threads_solving_on_one_plant_get_their_own_answers(arm_plant, rng) -> None:
    from concurrent.futures import ThreadPoolExecutor

    arm = arm_plant.arm
    targets = forward_kinematics(q_rad=random_angles(arm, rng, 12), arm=arm).p_AE
    serial = [drake_ik(arm_plant=arm_plant, p_AE_target_m=t) for t in targets]
    with ThreadPoolExecutor(max_workers=4) as pool:
        parallel = list(pool.map(lambda t: drake_ik(arm_plant=arm_plant, p_AE_target_m=t), targets))
    for one, other in zip(serial, parallel, strict=True):
        assert one.success == other.success
        np.testing.assert_allclose(one.q_rad, other.q_rad, atol=1e-12)
