"""Statics-constrained inverse kinematics (eq. 8-10 and 18): Newton's method on the KKT
conditions, with SNOPT (MathematicalProgram) as the fallback.

Decision variables: the joint angles q (4m) and the cable tensions T (3m); the radius is
fixed. Constraints: the end point at the target (eq. 8-10), the equilibrium of eq. (18)
with gravity, the springs and the end load,

    Q(q, T) = Q_loads(q) - J_Lc(q)^T T - J_Ls(q)^T T_s(q) = 0    (4m equations),

the tension bounds T_min <= T <= T_max (the drives' continuous limit by default: motor,
gearhead and spool, ``drive.cable_tension_limit_N``) and the joint limits. The cables only
pull (T_min >= 0), and each cable acts on every joint it crosses, so the two joints of a
segment are not independent: the 4m equations in 3m tensions restrict the poses that can
be held. Objective: the least sum of squared tensions, sum (T / T_max)^2.

Newton's method (``solver="auto"``, the default) is ``statics_ik_newton``; SNOPT
(``statics_ik_program``) runs when no Newton answer is accepted (a target that cannot be
held; an answer with a joint at its limit, or a cable at T_max that step 2 does not run
into from a vertex) or with ``solver="SNOPT"``; ``solver="newton"`` never runs SNOPT (a
control loop's budget: see ``end_hold``). A warm start (``q_initial_rad`` with
``cable_tensions_initial_N``, e.g. the last answer for a nearby target) starts Newton's
step 2 there and skips step 1 unless that fails.

The problem is not convex: other arm shapes reach the same target held by other cables,
each a local minimum. SNOPT returns the one its path from Whitney's pose falls into,
Newton the least-tension vertex reached from the straight pose, refined. On the
benchmark's 200 targets Newton returned SNOPT's answer on 134 and a lower-tension one on
the other 66 (there SNOPT pretensions all six cables: a sum of squares about 20 times
Newton's), never a higher one.

Every result is verified with the model: end position error, equilibrium residual and
tension bounds. A target the arm cannot hold is reported infeasible with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import unstretched_lengths_from_payout_m
from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.forward_statics import forward_statics
from vdscsm_drake.progress import Progress
from vdscsm_drake.statics import Loads, tension_upper_bound_N
from vdscsm_drake.statics_ik_newton import newton
from vdscsm_drake.statics_ik_program import Checks, Problem, snopt

Solver = Literal["auto", "newton", "SNOPT"]


@dataclass(frozen=True)
class StaticsIkResult:
    """A held pose for one target, verified with the model."""

    q_rad: np.ndarray  # (4m,)
    cable_tensions_N: np.ndarray  # (3m,)
    success: bool  # every check below passed
    reason: str  # what was found, or why the target cannot be held
    solver: str  # "newton", or the MathematicalProgram's solver ("SNOPT")
    solver_status: str  # "converged" for Newton, else the SolutionResult
    position_residual_m: float  # ||p_AE(q) - target||
    equilibrium_residual_N_m: float  # max |Q(q, T)|
    tensions_within_bounds: bool
    within_limits: bool
    newton_iterations: int  # batched model evaluations of Newton's method, 0 if not run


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
    q_initial_rad: np.ndarray | None = None,
    cable_tensions_initial_N: np.ndarray | None = None,
    solver: Solver = "auto",
) -> StaticsIkResult:
    """The least-tension pose that puts the end at ``p_AE_target_m`` (3,) [m] and holds
    it under ``loads`` with tensions in [tension_min_N, tension_max_N] [N].

    Args:
        restarts, seed: SNOPT's seeded random starts after Whitney's if that one fails.
        progress: gets the starts tried out of 1 + ``restarts`` (an accepted Newton answer
            counts as the first).
        q_initial_rad, cable_tensions_initial_N: a warm start for Newton's method, (4m,)
            [rad] and (3m,) [N], both or neither: e.g. the answer for a nearby target.
        solver: "auto" (Newton's method, SNOPT if no Newton answer is accepted),
            "newton" (Newton's method alone: milliseconds, for a control loop) or "SNOPT"
            (SNOPT alone).
    """
    target = np.asarray(p_AE_target_m, dtype=float)
    if target.shape != (3,):
        raise InputError(f"p_AE_target_m has shape {target.shape}: expected (3,)")
    check_in_range("p_AE_target_m", target, unit="m")
    arm.unit.check_radius(radius_m)
    upper = tension_upper_bound_N(arm=arm, tension_min_N=tension_min_N, tension_max_N=tension_max_N)
    start = _warm_start(arm, q_initial_rad, cable_tensions_initial_N)
    if solver not in ("auto", "newton", "SNOPT"):
        raise InputError(f"solver is {solver!r}: expected 'auto', 'newton' or 'SNOPT'")
    if np.linalg.norm(target) > arm.arm_length_m:
        return _infeasible(
            arm,
            f"the target is {np.linalg.norm(target) * 1e3:.1f} mm from the first joint,"
            f" beyond the arm's reach of {arm.arm_length_m * 1e3:.1f} mm",
        )
    problem = Problem(
        arm=arm,
        target_m=target,
        radius_m=radius_m,
        loads=loads,
        tension_min_N=tension_min_N,
        tension_max_N=upper,
    )
    iterations = 0
    if solver != "SNOPT":
        answer, iterations = newton(problem, start)
        if answer is not None:
            if progress is not None:
                progress(1, 1 + restarts)
            q, tensions, checks = answer
            return _result(problem, q, tensions, checks, "newton", "converged", True, iterations)
        if solver == "newton":
            return _infeasible(
                arm,
                "Newton's method found no pose that holds the target under the load with"
                f" tensions in [{tension_min_N:g}, {upper:.4g}] N strictly inside the joint"
                " limits",
                iterations=iterations,
            )
    q, tensions, checks, name, status, reached = snopt(
        problem, restarts=restarts, seed=seed, progress=progress
    )
    return _result(problem, q, tensions, checks, name, status, reached, iterations)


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


def _warm_start(
    arm: Arm, q_initial_rad: np.ndarray | None, cable_tensions_initial_N: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray] | None:
    """The checked warm start (q, T), or None without one."""
    if q_initial_rad is None and cable_tensions_initial_N is None:
        return None
    if q_initial_rad is None or cable_tensions_initial_N is None:
        raise InputError(
            "give q_initial_rad and cable_tensions_initial_N together (a warm start is a"
            " pose with its tensions), or neither"
        )
    q = arm.check_angles(q_initial_rad, name="q_initial_rad")
    if q.shape != (arm.num_angles,):
        raise InputError(f"q_initial_rad has shape {q.shape}: expected ({arm.num_angles},)")
    check_in_range("q_initial_rad", q, unit="rad")
    tensions = np.asarray(cable_tensions_initial_N, dtype=float)
    if tensions.shape != (arm.num_cables,):
        raise InputError(
            f"cable_tensions_initial_N has shape {tensions.shape}: expected ({arm.num_cables},)"
        )
    check_in_range("cable_tensions_initial_N", tensions, unit="N")
    return q.copy(), tensions.copy()


def _result(
    problem: Problem,
    q: np.ndarray,
    T: np.ndarray,
    checks: Checks,
    solver: str,
    status: str,
    reached: bool,
    iterations: int,
) -> StaticsIkResult:
    """The result with the reason: held, not reached by Whitney IK, or not held."""
    if checks.passed:
        reason = f"held with tensions up to {T.max():.2f} N"
    elif not reached:
        reason = "no pose inside the joint limits reaches the target (Whitney IK found none)"
    else:
        reason = (
            f"the arm cannot hold the target under the load with tensions in"
            f" [{problem.tension_min_N:g}, {problem.tension_max_N:.4g}] N: the best point"
            f" leaves {checks.unbalanced_N_m:.3g} N m unbalanced and"
            f" {checks.position_m * 1e3:.3g} mm of error"
        )
    return StaticsIkResult(
        q_rad=q,
        cable_tensions_N=T,
        success=checks.passed,
        reason=reason,
        solver=solver,
        solver_status=status,
        position_residual_m=checks.position_m,
        equilibrium_residual_N_m=checks.unbalanced_N_m,
        tensions_within_bounds=checks.bounded,
        within_limits=checks.within,
        newton_iterations=iterations,
    )


def _infeasible(arm: Arm, reason: str, *, iterations: int = 0) -> StaticsIkResult:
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
        newton_iterations=iterations,
    )
