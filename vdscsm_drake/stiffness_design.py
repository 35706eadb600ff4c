"""Stiffness-constrained statics with MathematicalProgram: the radius for a stiffness.

Two questions about a target held under a load (the statics of ``statics_ik``: end point
on the target, eq. (18) in equilibrium, tensions within bounds, joint limits), with the
radius r as a decision variable too:

- ``smallest_radius_for_stiffness``: the smallest r whose held pose has at least
  ``stiffness_min_N_per_m`` along ``direction`` (eq. 20);
- ``stiffest_within_radius``: the largest stiffness along ``direction`` when r is capped,
  e.g. by an aperture the arm must pass.

The stiffness is eq. (20), the paper's model, along a unit direction of the arm frame
(``stiffness.directional_stiffness_N_per_m``). Its gradient, and the equilibrium's
gradient in r, are central differences; the rest is analytic (``statics_ik``). Every
answer is verified with the model, and one the arm cannot meet is reported infeasible.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import ExtractValue
from pydrake.solvers import MathematicalProgram, SnoptSolver, Solve

from vdscsm_drake.arm import Arm
from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.kinematics import forward_kinematics
from vdscsm_drake.statics import Loads, statics_terms
from vdscsm_drake.statics_ik import statics_ik
from vdscsm_drake.statics_ik_program import (
    EQUILIBRIUM_TOLERANCE_N_M,
    POSITION_TOLERANCE_M,
    reach_and_balance,
    with_gradient,
)
from vdscsm_drake.stiffness import directional_stiffness_eq20
from vdscsm_drake.unit_conversions import M_TO_MM

_RADIUS_STEP_M = 1e-7  # central differences in r
_ANGLE_STEP_RAD = 1e-7  # central differences of the stiffness in q


@dataclass(frozen=True)
class StiffnessDesign:
    """A held pose and radius, verified with the model."""

    radius_m: float
    q_rad: np.ndarray  # (4m,)
    cable_tensions_N: np.ndarray  # (3m,)
    stiffness_N_per_m: float  # eq. (20) along the direction
    success: bool  # the model's checks: held, on target, in range (and stiff enough)
    # SNOPT certified the optimum (the smallest radius or the largest stiffness); a
    # feasible point it could not improve is still reported, with this False.
    optimal: bool
    reason: str
    solver: str
    solver_status: str


def directional_stiffness_eq20_along(
    *, arm: Arm, q_rad: np.ndarray, radius_m: float, direction: np.ndarray
) -> float:
    """eq. (20) end stiffness along a direction (3,) of the arm frame, normalised [N/m]."""
    along = _unit_vector(direction)[None]
    stiffness = directional_stiffness_eq20(
        q_rad=q_rad, radius_m=radius_m, arm=arm, directions=along
    )
    return float(stiffness[0, 0])


def smallest_radius_for_stiffness(
    *,
    arm: Arm,
    p_AE_target_m: np.ndarray,
    loads: Loads,
    direction: np.ndarray,
    stiffness_min_N_per_m: float,
) -> StiffnessDesign:
    """The smallest radius whose held pose at the target is at least this stiff."""
    check_in_range(
        "stiffness_min_N_per_m", stiffness_min_N_per_m, low=0.0, unit="N/m", low_open=True
    )
    return _design(
        arm=arm,
        target=p_AE_target_m,
        loads=loads,
        direction=direction,
        radius_range=(arm.unit.radius_min_m, arm.unit.radius_max_m),
        stiffness_min=stiffness_min_N_per_m,
    )


def stiffest_within_radius(
    *, arm: Arm, p_AE_target_m: np.ndarray, loads: Loads, direction: np.ndarray, radius_max_m: float
) -> StiffnessDesign:
    """The stiffest held pose at the target with the radius at most ``radius_max_m``."""
    check_in_range(
        "radius_max_m",
        radius_max_m,
        low=arm.unit.radius_min_m,
        unit="m",
        hint="at least unit.radius_min_m: the arm cannot be thinner",
    )
    return _design(
        arm=arm,
        target=p_AE_target_m,
        loads=loads,
        direction=direction,
        radius_range=(arm.unit.radius_min_m, min(radius_max_m, arm.unit.radius_max_m)),
        stiffness_min=None,
    )


def _design(
    *,
    arm: Arm,
    target: np.ndarray,
    loads: Loads,
    direction: np.ndarray,
    radius_range: tuple[float, float],
    stiffness_min: float | None,
) -> StiffnessDesign:
    target = np.asarray(target, dtype=float)
    d = _unit_vector(direction)
    n, c = arm.num_angles, arm.num_cables
    upper = arm.cable_tension_limit_N
    # The start: the statics IK at the middle of the allowed radii, else at either end.
    for start_radius in (float(np.mean(radius_range)), *radius_range):
        start = statics_ik(arm=arm, p_AE_target_m=target, radius_m=start_radius, loads=loads)
        if start.success:
            break
    else:
        return _failed(
            arm, start_radius, f"the target cannot be held at any allowed radius: {start.reason}"
        )

    program = MathematicalProgram()
    q = program.NewContinuousVariables(n, "q")
    T = program.NewContinuousVariables(c, "T")
    r = program.NewContinuousVariables(1, "r")
    program.AddBoundingBoxConstraint(-arm.joint_limit_rad, arm.joint_limit_rad, q)
    program.AddBoundingBoxConstraint(0.0, upper, T)
    program.AddBoundingBoxConstraint(radius_range[0], radius_range[1], r)
    variables = np.concatenate([q, T, r])

    def balance(values: np.ndarray) -> np.ndarray:
        terms = statics_terms(
            q_rad=values[:n], radius_m=values[-1], arm=arm, loads=loads, cable_tensions=values[n:-1]
        )
        return terms.generalized_force_N_m[0]

    def reach_and_balance_with_radius(x: np.ndarray) -> np.ndarray:
        values = ExtractValue(x)[:, 0] if x.dtype == object else x
        value, jacobian = reach_and_balance(
            q_rad=values[:n],
            cable_tensions_N=values[n:-1],
            radius_m=values[-1],
            arm=arm,
            loads=loads,
            target_m=target,
        )
        # The end point does not depend on r; the balance does, through r_c.
        dQ_dr = _radius_derivative(balance, values, arm)
        column = np.concatenate([np.zeros(3), dQ_dr])[:, None]
        return with_gradient(x=x, value=value, jacobian=np.hstack([jacobian, column]))

    def stiffness(x: np.ndarray) -> np.ndarray:
        values = ExtractValue(x)[:, 0] if x.dtype == object else x
        angles, radius = values[:n], values[-1]
        k = directional_stiffness_eq20_along(arm=arm, q_rad=angles, radius_m=radius, direction=d)

        def along(v: np.ndarray) -> np.ndarray:
            return np.array(
                [
                    directional_stiffness_eq20_along(
                        arm=arm, q_rad=v[:n], radius_m=v[-1], direction=d
                    )
                ]
            )

        gradient = np.zeros(values.size)
        for index in range(n):
            step = np.zeros(values.size)
            step[index] = _ANGLE_STEP_RAD
            gradient[index] = (along(values + step) - along(values - step))[0] / (
                2 * _ANGLE_STEP_RAD
            )
        gradient[-1] = _radius_derivative(along, values, arm)[0]
        return with_gradient(x=x, value=np.array([k]), jacobian=gradient[None, :])

    program.AddConstraint(
        reach_and_balance_with_radius, np.zeros(3 + n), np.zeros(3 + n), variables
    )
    if stiffness_min is None:
        program.AddCost(lambda x: -stiffness(x)[0] / 100.0, variables)
    else:
        program.AddConstraint(stiffness, [stiffness_min], [np.inf], variables)
        program.AddLinearCost([M_TO_MM], 0.0, r)  # r in mm
    program.SetSolverOption(SnoptSolver().solver_id(), "Major feasibility tolerance", 1e-10)
    result = Solve(program, np.concatenate([start.q_rad, start.cable_tensions_N, [start_radius]]))
    values = result.GetSolution(variables)
    angles, tensions, radius = values[:n], values[n:-1], float(values[-1])

    # Verified with the model.
    position = float(np.linalg.norm(forward_kinematics(q_rad=angles, arm=arm).p_AE[0] - target))
    unbalanced = float(np.abs(balance(values)).max())
    k = directional_stiffness_eq20_along(arm=arm, q_rad=angles, radius_m=radius, direction=d)
    checks = {
        "position": position < POSITION_TOLERANCE_M,
        "equilibrium": unbalanced < EQUILIBRIUM_TOLERANCE_N_M,
        "tensions": bool(np.all(tensions >= -1e-9) and np.all(tensions <= upper + 1e-9)),
        "radius": radius_range[0] - 1e-9 <= radius <= radius_range[1] + 1e-9,
        "limits": bool(np.all(np.abs(angles) <= arm.joint_limit_rad + 1e-9)),
        "stiffness": stiffness_min is None or k >= stiffness_min * (1 - 1e-6),
    }
    success = all(checks.values())
    widest = None
    if not success and stiffness_min is not None:
        # Is the requirement beyond the stiffest held pose the allowed radii give?
        stiffest = _design(
            arm=arm,
            target=target,
            loads=loads,
            direction=d,
            radius_range=radius_range,
            stiffness_min=None,
        )
        if stiffest.success:
            widest = stiffest.stiffness_N_per_m
    if success:
        reason = f"r = {radius * 1e3:.2f} mm gives {k:.4g} N/m"
    elif widest is not None and widest < stiffness_min:
        reason = (
            f"no radius up to {radius_range[1] * 1e3:.1f} mm reaches {stiffness_min:.4g} N/m"
            f" along {d.round(3).tolist()} while holding the target (the stiffest held pose"
            f" gives {widest:.4g} N/m)"
        )
    else:
        failed = [name for name, ok in checks.items() if not ok]
        reason = (
            f"no solution found: {', '.join(failed)} not met ({result.get_solution_result().name})"
        )
    return StiffnessDesign(
        radius_m=radius,
        q_rad=angles,
        cable_tensions_N=tensions,
        stiffness_N_per_m=k,
        success=success,
        optimal=bool(result.is_success()),
        reason=reason,
        solver=result.get_solver_id().name(),
        solver_status=result.get_solution_result().name,
    )


def _unit_vector(direction: np.ndarray) -> np.ndarray:
    d = np.asarray(direction, dtype=float)
    if d.shape != (3,) or not np.linalg.norm(d) > 0:
        raise InputError(f"direction = {direction!r}: expected a non-zero 3-vector")
    return d / np.linalg.norm(d)


def _radius_derivative(
    function: Callable[[np.ndarray], np.ndarray], values: np.ndarray, arm: Arm
) -> np.ndarray:
    """d function / dr by a central difference, one-sided at the ends of the radius range."""
    radius = values[-1]
    low = max(radius - _RADIUS_STEP_M, arm.unit.radius_min_m)
    high = min(radius + _RADIUS_STEP_M, arm.unit.radius_max_m)
    below, above = values.copy(), values.copy()
    below[-1], above[-1] = low, high
    return (function(above) - function(below)) / (high - low)


def _failed(arm: Arm, radius_m: float, reason: str) -> StiffnessDesign:
    return StiffnessDesign(
        radius_m=radius_m,
        q_rad=np.zeros(arm.num_angles),
        cable_tensions_N=np.zeros(arm.num_cables),
        stiffness_N_per_m=float("nan"),
        success=False,
        optimal=False,
        reason=reason,
        solver="none",
        solver_status="not solved",
    )
