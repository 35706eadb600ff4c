"""Statics-constrained inverse kinematics with MathematicalProgram (eq. 8-10 and 18).

Decision variables: the joint angles q (4m) and the cable tensions T (3m); the radius is
fixed. Constraints: the end point at the target (eq. 8-10), the equilibrium of eq. (18)
with gravity, the springs and the end load,

    Q(q, T) = Q_loads(q) - J_Lc(q)^T T - J_Ls(q)^T T_s(q) = 0    (4m equations),

the tension bounds T_min <= T <= T_max (the drives' continuous limit by default: motor,
gearhead and spool, ``drive.cable_tension_limit_N``) and the joint limits. The cables only
pull (T_min >= 0), and each cable acts on every joint it crosses, so the two joints of a
segment are not independent: the 4m equations in 3m tensions restrict the poses that can
be held. Objective: the least sum of squared tensions.

The constraints carry their analytic gradients: d(p_AE)/dq is the translational part of
the geometric Jacobian (eq. 11), dQ/dq at fixed tensions is minus the stiffness of eq.
(19) without the cables' own elasticity, and dQ/dT = -J_Lc^T. The initial guess is
Whitney's pose with the tensions that best hold it (``statics.holding_tensions``); if that
start fails, Whitney from seeded random poses gives the next ones.

Every result is verified with the model: end position error, equilibrium residual and
tension bounds. A target the arm cannot hold is reported infeasible with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import MathematicalProgram, SnoptSolver, Solve

from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import unstretched_lengths_from_payout_m
from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.ik import whitney_ik
from vdscsm_drake.kinematics import forward_kinematics, geometric_jacobian
from vdscsm_drake.progress import Progress
from vdscsm_drake.statics import (
    Loads,
    forward_statics,
    holding_tensions,
    statics_terms,
    tension_upper_bound_N,
)
from vdscsm_drake.unit_conversions import M_TO_MM

# What a solution must meet, by the model.
POSITION_TOLERANCE_M = 1e-4
EQUILIBRIUM_TOLERANCE_N_M = 1e-6


@dataclass(frozen=True)
class StaticsIkResult:
    """A held pose for one target, verified with the model."""

    q_rad: np.ndarray  # (4m,)
    cable_tensions_N: np.ndarray  # (3m,)
    success: bool  # every check below passed
    reason: str  # what was found, or why the target cannot be held
    solver: str
    solver_status: str
    position_residual_m: float  # ||p_AE(q) - target||
    equilibrium_residual_N_m: float  # max |Q(q, T)|
    tensions_within_bounds: bool
    within_limits: bool


def statics_ik(
    *,
    arm: Arm,
    p_AE_target_m: np.ndarray,
    radius_m: float,
    loads: Loads,
    tension_min_N: float = 0.0,
    tension_max_N: float | None = None,
    restarts: int = 3,
    seed: int = 0,
    progress: Progress | None = None,
) -> StaticsIkResult:
    """The least-tension pose that puts the end at ``p_AE_target_m`` (3,) [m] and holds
    it under ``loads`` with tensions in [tension_min_N, tension_max_N] [N], trying
    ``restarts`` seeded random starts after Whitney's if that one fails; ``progress``
    gets the starts tried out of 1 + ``restarts``."""
    target = np.asarray(p_AE_target_m, dtype=float)
    if target.shape != (3,):
        raise InputError(f"p_AE_target_m has shape {target.shape}: expected (3,)")
    check_in_range("p_AE_target_m", target, unit="m")
    arm.unit.check_radius(radius_m)
    upper = tension_upper_bound_N(arm=arm, tension_min_N=tension_min_N, tension_max_N=tension_max_N)
    n, c = arm.num_angles, arm.num_cables
    if np.linalg.norm(target) > arm.arm_length_m:
        return _infeasible(
            arm,
            f"the target is {np.linalg.norm(target) * 1e3:.1f} mm from the first joint,"
            f" beyond the arm's reach of {arm.arm_length_m * 1e3:.1f} mm",
        )
    program = MathematicalProgram()
    q = program.NewContinuousVariables(n, "q")
    T = program.NewContinuousVariables(c, "T")
    program.AddBoundingBoxConstraint(-arm.joint_limit_rad, arm.joint_limit_rad, q)
    program.AddBoundingBoxConstraint(tension_min_N, upper, T)

    def constraint(x: np.ndarray) -> np.ndarray:
        values = ExtractValue(x)[:, 0] if x.dtype == object else x
        value, jacobian = reach_and_balance(
            q_rad=values[:n],
            cable_tensions_N=values[n:],
            radius_m=radius_m,
            arm=arm,
            loads=loads,
            target_m=target,
        )
        return with_gradient(x=x, value=value, jacobian=jacobian)

    program.AddConstraint(constraint, np.zeros(3 + n), np.zeros(3 + n), np.concatenate([q, T]))
    program.AddQuadraticCost(2.0 * np.eye(c) / upper**2, np.zeros(c), T)  # sum (T / T_max)^2
    program.SetSolverOption(SnoptSolver().solver_id(), "Major feasibility tolerance", 1e-10)

    def verify(q_try: np.ndarray, T_try: np.ndarray) -> tuple[float, float, bool, bool, bool]:
        """Position error, equilibrium residual, tension bounds, joint limits and whether
        they all pass: the model's checks."""
        position = float(np.linalg.norm(forward_kinematics(q_rad=q_try, arm=arm).p_AE[0] - target))
        residual = statics_terms(
            q_rad=q_try, radius_m=radius_m, arm=arm, loads=loads, cable_tensions=T_try
        ).generalized_force_N_m[0]
        bounded = bool(np.all(T_try >= tension_min_N - 1e-9) and np.all(T_try <= upper + 1e-9))
        within = bool(np.all(np.abs(q_try) <= arm.joint_limit_rad + 1e-9))
        unbalanced = float(np.abs(residual).max())
        passed = (
            position < POSITION_TOLERANCE_M
            and unbalanced < EQUILIBRIUM_TOLERANCE_N_M
            and bounded
            and within
        )
        return position, unbalanced, bounded, within, passed

    # Starts: Whitney's pose, then Whitney from seeded random poses, each with the tensions
    # that best hold it; the first verified solution is kept, else the closest point.
    rng = np.random.default_rng(seed)
    best, reached = None, False
    for attempt in range(1 + restarts):
        first = None if attempt == 0 else rng.uniform(-arm.joint_limit_rad, arm.joint_limit_rad, n)
        whitney = whitney_ik(arm=arm, p_AE_target_m=target, q_initial_rad=first)
        reached |= bool(whitney.success[0])
        q0 = whitney.q_rad[0]
        T0 = holding_tensions(
            arm=arm,
            q_rad=q0,
            radius_m=radius_m,
            loads=loads,
            tension_min_N=tension_min_N,
            tension_max_N=upper,
        ).cable_tensions_N
        result = Solve(program, np.concatenate([q0, T0]))
        q_sol, T_sol = result.GetSolution(q), result.GetSolution(T)
        checks = verify(q_sol, T_sol)
        score = checks[0] * M_TO_MM + checks[1]
        if best is None or checks[4] or score < best[0]:
            best = (score, result, q_sol, T_sol, checks)
        if progress is not None:
            progress(attempt + 1, 1 + restarts)
        if checks[4]:
            break
    _, result, q_sol, T_sol, checks = best
    position, equilibrium_residual, bounded, within, success = checks
    if success:
        reason = f"held with tensions up to {T_sol.max():.2f} N"
    elif not reached:
        reason = "no pose inside the joint limits reaches the target (Whitney IK found none)"
    else:
        reason = (
            f"the arm cannot hold the target under the load with tensions in"
            f" [{tension_min_N:g}, {upper:.4g}] N: the best point leaves"
            f" {equilibrium_residual:.3g} N m unbalanced and {position * 1e3:.3g} mm of error"
        )
    return StaticsIkResult(
        q_rad=q_sol,
        cable_tensions_N=T_sol,
        success=bool(success),
        reason=reason,
        solver=result.get_solver_id().name(),
        solver_status=result.get_solution_result().name,
        position_residual_m=position,
        equilibrium_residual_N_m=equilibrium_residual,
        tensions_within_bounds=bounded,
        within_limits=within,
    )


def reach_and_balance(
    *,
    q_rad: np.ndarray,
    cable_tensions_N: np.ndarray,
    radius_m: float,
    arm: Arm,
    loads: Loads,
    target_m: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The constraint [p_AE(q) - target (mm); Q(q, T) (N m)] (3 + 4m,) and its Jacobian
    with respect to [q; T], (3 + 4m, 4m + 3m), from one model evaluation.

    The end point is in mm so that SNOPT sees position and torque errors on like scales.
    dQ/dq at fixed tensions is minus the stiffness of ``statics_terms`` without the
    cables' own elasticity J_Lc^T diag(E A / L) J_Lc (the tensions are variables here, not
    set by the stretch); dQ/dT = -J_Lc^T.
    """
    terms = statics_terms(
        q_rad=q_rad, radius_m=radius_m, arm=arm, loads=loads, cable_tensions=cable_tensions_N
    )
    J_Lc = terms.cables.J_Lc[0]
    elastic = (J_Lc.T * terms.cable_rate_N_per_m[0]) @ J_Lc
    dQ_dq = -(terms.stiffness_N_m_per_rad[0] - elastic)
    dp_dq = geometric_jacobian(pose=terms.pose, arm=arm)[0, 3:, :] * M_TO_MM
    value = np.concatenate(
        [(terms.pose.p_AE[0] - target_m) * M_TO_MM, terms.generalized_force_N_m[0]]
    )
    jacobian = np.block([[dp_dq, np.zeros((3, arm.num_cables))], [dQ_dq, -J_Lc.T]])
    return value, jacobian


def with_gradient(*, x: np.ndarray, value: np.ndarray, jacobian: np.ndarray) -> np.ndarray:
    """``value`` as floats, or, for AutoDiffXd ``x``, with the derivatives jacobian dx:
    how a constraint written with numpy and an analytic Jacobian feeds MathematicalProgram."""
    if x.dtype != object:
        return value
    return InitializeAutoDiff(value, jacobian @ ExtractGradient(x))[:, 0]


def _infeasible(arm: Arm, reason: str) -> StaticsIkResult:
    return StaticsIkResult(
        q_rad=np.zeros(arm.num_angles),
        cable_tensions_N=np.zeros(arm.num_cables),
        success=False,
        reason=reason,
        solver="none",
        solver_status="not solved",
        position_residual_m=float("nan"),
        equilibrium_residual_N_m=float("nan"),
        tensions_within_bounds=False,
        within_limits=False,
    )


def holdable_targets(
    *, arm: Arm, radius_m: float, loads: Loads, rng: np.random.Generator, count: int
) -> np.ndarray:
    """``count`` targets the arm can hold (count, 3) [m]: end points of stable equilibria
    within the joint limits of random spool pay-outs in [-4, 0] mm (for tests and
    benchmarks: a random reachable point is mostly not holdable, 3m tensions for 4m
    angles)."""
    targets = []
    while len(targets) < count:
        payout = rng.uniform(-4e-3, 0.0, arm.num_cables)
        u = unstretched_lengths_from_payout_m(payout_m=payout, arm=arm)
        eq = forward_statics(arm=arm, radius_m=radius_m, unstretched_lengths_m=u, loads=loads)
        if eq.converged[0] and eq.stable[0] and eq.within_limits[0]:
            targets.append(eq.p_AE_m[0])
    return np.array(targets)
