"""Statics-constrained IK: every solution re-verified by the model; Newton's answers are
KKT points that SNOPT accepts as its own; SNOPT as the fallback; infeasible requests."""

from types import SimpleNamespace

import numpy as np
import pytest

import vdscsm_drake.statics_ik_newton as statics_ik_newton
import vdscsm_drake.statics_ik_program as statics_ik_program
from vdscsm_drake.errors import InputError
from vdscsm_drake.kinematics import forward_kinematics
from vdscsm_drake.statics import Loads, statics_terms
from vdscsm_drake.statics_ik import holdable_targets, statics_ik
from vdscsm_drake.statics_ik_program import reach_and_balance

LOAD = Loads.with_hanging_mass(mass_kg=0.2)
RADIUS_M = 0.045


def _holdable_targets(arm, rng, count: int) -> np.ndarray:
    return holdable_targets(arm=arm, radius_m=RADIUS_M, loads=LOAD, rng=rng, count=count)


def _solve(arm, target, **options):
    return statics_ik(arm=arm, p_AE_target_m=target, radius_m=RADIUS_M, loads=LOAD, **options)


def _objective(arm, result) -> float:
    return float(np.sum((result.cable_tensions_N / arm.cable_tension_limit_N) ** 2))


def test_held_targets_are_solved_and_verified_by_the_model(arm, rng) -> None:
    for target in _holdable_targets(arm, rng, 8):
        result = _solve(arm, target)
        assert result.success, result.reason
        assert result.solver == "newton" and result.newton_iterations > 0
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


def test_newton_answers_meet_the_kkt_conditions(arm, rng) -> None:
    """Stationarity of the Lagrangian of sum (T / T_max)^2 on the free variables, zero
    constraint residual, multipliers of the slack cables (held at T_min = 0) that make it
    a minimum, and a positive definite reduced Hessian; all recomputed here from
    ``reach_and_balance``."""
    n = arm.num_angles
    for target in _holdable_targets(arm, rng, 6):
        result = _solve(arm, target)
        assert result.solver == "newton"
        T = result.cable_tensions_N
        value, jacobian = reach_and_balance(
            q_rad=result.q_rad,
            cable_tensions_N=T,
            radius_m=RADIUS_M,
            arm=arm,
            loads=LOAD,
            target_m=target,
        )
        gradient = np.concatenate([np.zeros(n), 2.0 * T / arm.cable_tension_limit_N**2])
        held = np.concatenate([np.zeros(n, dtype=bool), T == 0.0])
        assert held.sum() >= 1  # the least-tension pose lets some cables go slack
        multipliers = -np.linalg.lstsq(jacobian[:, ~held].T, gradient[~held], rcond=None)[0]
        stationarity = gradient + jacobian.T @ multipliers
        assert np.abs(value).max() < 1e-8  # mm and N m
        assert np.abs(stationarity[~held]).max() < 1e-9 * np.abs(gradient).max()
        assert np.all(stationarity[held] > 0.0)  # releasing a slack cable adds tension
        # Second order: the Lagrangian's Hessian (central differences of its gradient) is
        # positive definite on the directions the constraints and the slack cables leave.
        x = np.concatenate([result.q_rad, T])
        reduced = _reduced_hessian(
            arm, target, x, multipliers, np.vstack([jacobian, np.eye(len(held))[held]])
        )
        if reduced.size:
            assert np.linalg.eigvalsh(reduced).min() > 0.0


def _lagrangian_gradient(arm, target, x, multipliers) -> np.ndarray:
    """d/d[q; T] of sum (T / T_max)^2 + multipliers . reach_and_balance at x = [q; T]."""
    n = arm.num_angles
    _, jacobian = reach_and_balance(
        q_rad=x[:n], cable_tensions_N=x[n:], radius_m=RADIUS_M, arm=arm, loads=LOAD, target_m=target
    )
    gradient = np.concatenate([np.zeros(n), 2.0 * x[n:] / arm.cable_tension_limit_N**2])
    return gradient + jacobian.T @ multipliers


def _reduced_hessian(arm, target, x, multipliers, active, step=1e-6) -> np.ndarray:
    """Z^T H Z, Z a basis of the null space of the ``active`` rows, H by central
    differences of the Lagrangian's gradient along Z."""
    _, singular, vt = np.linalg.svd(active)
    basis = vt[int(np.sum(singular > 1e-12 * singular[0])) :].T
    columns = [
        _lagrangian_gradient(arm, target, x + step * z, multipliers)
        - _lagrangian_gradient(arm, target, x - step * z, multipliers)
        for z in basis.T
    ]
    if not columns:
        return np.zeros((0, 0))
    reduced = basis.T @ np.array(columns).T / (2.0 * step)
    return 0.5 * (reduced + reduced.T)


def test_newton_returns_snopts_answer_or_one_with_less_tension(arm, rng, monkeypatch) -> None:
    """From Whitney's pose SNOPT (today's program) lands on Newton's answer or on a local
    minimum of higher tension; started at Newton's answer, SNOPT stays there: the answer
    is the least-tension held pose of the same program."""
    same = 0
    for target in _holdable_targets(arm, rng, 8):
        newton = _solve(arm, target)
        snopt = _solve(arm, target, solver="SNOPT")
        assert newton.solver == "newton" and snopt.solver == "SNOPT" and snopt.success
        if np.abs(newton.cable_tensions_N - snopt.cable_tensions_N).max() < 1e-6:
            same += 1
            np.testing.assert_allclose(newton.q_rad, snopt.q_rad, atol=1e-8)
            assert _objective(arm, newton) == pytest.approx(_objective(arm, snopt), rel=1e-9)
        else:
            assert _objective(arm, newton) < _objective(arm, snopt)
        whitney = SimpleNamespace(q_rad=newton.q_rad[None], success=np.array([True]))
        monkeypatch.setattr(statics_ik_program, "whitney_ik", lambda whitney=whitney, **_: whitney)
        from_newton = _solve(arm, target, solver="SNOPT")
        monkeypatch.undo()
        assert from_newton.solver_status == "kSolutionFound"
        np.testing.assert_allclose(from_newton.q_rad, newton.q_rad, atol=1e-8)
        np.testing.assert_allclose(from_newton.cable_tensions_N, newton.cable_tensions_N, atol=1e-6)
        assert _objective(arm, from_newton) == pytest.approx(_objective(arm, newton), rel=1e-9)
    assert same >= 4


def test_a_warm_start_converges_in_fewer_iterations(arm, rng) -> None:
    """A controller passes the last answer in: 1 mm and 5 mm away, Newton converges to
    the cold start's answer in fewer batched evaluations."""
    for target in _holdable_targets(arm, rng, 3):
        last = _solve(arm, target)
        for offset_m in ([0.0, 1e-3, 0.0], [0.0, 0.0, -1e-3], [0.0, 5e-3, 0.0]):
            nearby = target + np.array(offset_m)
            cold = _solve(arm, nearby)
            warm = _solve(
                arm,
                nearby,
                q_initial_rad=last.q_rad,
                cable_tensions_initial_N=last.cable_tensions_N,
            )
            assert cold.solver == warm.solver == "newton" and warm.success
            assert warm.newton_iterations < cold.newton_iterations
            np.testing.assert_allclose(warm.q_rad, cold.q_rad, atol=1e-8)
            np.testing.assert_allclose(warm.cable_tensions_N, cold.cable_tensions_N, atol=1e-6)


def test_a_tension_bound_newton_cannot_hold_falls_back_to_snopt(arm, rng) -> None:
    """With T_max below the least-tension answer's largest tension, the answer needs a
    cable at T_max: SNOPT solves it, as SNOPT alone does."""
    for target in _holdable_targets(arm, rng, 2):
        cap = 0.9 * _solve(arm, target).cable_tensions_N.max()
        result = _solve(arm, target, tension_max_N=cap)
        alone = _solve(arm, target, tension_max_N=cap, solver="SNOPT")
        assert result.solver == "SNOPT" and result.newton_iterations > 0
        assert result.success == alone.success and result.reason == alone.reason
        np.testing.assert_allclose(result.cable_tensions_N, alone.cable_tensions_N)
        if result.success:
            assert np.isclose(result.cable_tensions_N, cap, rtol=1e-6).any()


def test_a_rejected_newton_answer_falls_back_to_snopt(arm, rng, monkeypatch) -> None:
    target = _holdable_targets(arm, rng, 1)[0]
    monkeypatch.setattr(statics_ik_newton, "_kkt_newton", lambda *_: (None, 1))
    result = _solve(arm, target)
    assert result.success and result.solver == "SNOPT"
    assert result.solver_status == "kSolutionFound"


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
    assert not result.success and result.solver == "SNOPT"
    assert "cannot hold the target under the load" in result.reason


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"q_initial_rad": np.zeros(8)}, "give q_initial_rad and cable_tensions_initial_N"),
        (
            {"q_initial_rad": np.zeros(7), "cable_tensions_initial_N": np.zeros(6)},
            "q_initial_rad has shape",
        ),
        (
            {"q_initial_rad": np.zeros(8), "cable_tensions_initial_N": np.zeros(5)},
            "cable_tensions_initial_N has shape",
        ),
        (
            {"q_initial_rad": np.zeros(8), "cable_tensions_initial_N": np.full(6, np.nan)},
            "cable_tensions_initial_N",
        ),
        ({"solver": "ipopt"}, "solver is 'ipopt'"),
    ],
)
def test_bad_warm_starts_and_solvers_are_refused(arm, options, message) -> None:
    with pytest.raises(InputError, match=message):
        _solve(arm, np.array([0.6, 0.0, -0.05]), **options)
