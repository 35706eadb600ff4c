"""Inverse kinematics on the Drake plant with ``InverseKinematics`` / MathematicalProgram.

The decision variables are the plant's positions q' = P q (``plant.ArmPlant``); the end
point of the plant's end frame must equal the target (eq. 8-10 through Drake's kinematics),
every angle stays inside +-``chain.joint_limit_rad`` (a bounding box: the plant itself has
no joint stops), and, optionally, the two joints of each segment bend alike
(phi_{2s-1} = phi_{2s}, psi_{2s-1} = psi_{2s}: the pose the segment's three cables set
when the springs share the bend equally). The 4m angles are redundant for a 3-D target, so
the cost ||q - q_guess||^2 picks the solution nearest the initial guess: the planar arc
towards the target (``ik.arc_start_rad``, Whitney's own first start), and, when SNOPT does
not reach the target from it, Whitney's solution (``ik.whitney_ik``); either is projected
onto equal bends when they are asked for. The arc start spares most targets Whitney's own
solve (docs/performance.md has the times); a target that cannot be reached
costs both solves.

The program is built once per plant (and per ``equal_bend``) and kept: a solve only sets
the position constraint's bounds to the target and the cost's coefficients to the guess,
then calls the solver Drake chose for the program (SNOPT from the drake wheel). That
makes ``drake_ik`` faster than Drake's plain ``InverseKinematics`` built per target
(``benchmarks/peers.py``). The kept programs are updated in place, one solve at a time
per plant (a lock), so concurrent callers on one plant wait for each other.

Every result is checked again with the model, and success is the model's verdict: the
residual ||p_AE(q) - target|| from ``kinematics.forward_kinematics`` below
``tolerance_m``, the joint limits, and the equal bends if asked for. The solver's own
status is reported next to it: SNOPT may hold a point that meets every constraint yet not
certify that it is the nearest to the guess ("current point cannot be improved"), which
is still a solution of the IK problem; an infeasible target meets no constraint check.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.inverse_kinematics import InverseKinematics, PositionConstraint
from pydrake.solvers import (
    Binding,
    ChooseBestSolver,
    MakeSolver,
    MathematicalProgram,
    QuadraticCost,
    SnoptSolver,
    SolverInterface,
)

from vdscsm_drake.cables import equal_bend_matrix
from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.ik import arc_start_rad, whitney_ik
from vdscsm_drake.kinematics import forward_kinematics
from vdscsm_drake.plant import ArmPlant

# Weight of the distance to the initial guess [1/rad^2]: small against the constraints.
_GUESS_WEIGHT = 1e-3
# SNOPT's default major feasibility tolerance (1e-6, relative) is about the size of the
# residual it accepts; each solve tightens it so that the solver meets the target well
# inside tolerance_m: to this, or to 1 % of tolerance_m when that is smaller (at 1e-8 the
# residuals were at most 2e-8 m on the benchmark's 200 targets, m = 2 and 6; 1e-10 met
# them to round-off in about 5 % more time).
_FEASIBILITY_TOLERANCE = 1e-8
_SNOPT = SnoptSolver().solver_id()


@dataclass(frozen=True)
class DrakeIkResult:
    """One target's solution, re-verified with the model."""

    q_rad: np.ndarray  # (4m,) model order
    success: bool  # by the model: residual below tolerance, joint limits (and equal bends)
    solver: str  # e.g. "SNOPT" or "IPOPT"
    solver_status: str  # the solver's SolutionResult, e.g. "kSolutionFound"
    residual_m: float  # ||p_AE(q) - target|| by the model's forward kinematics [m]
    within_limits: bool


def drake_ik(
    *,
    arm_plant: ArmPlant,
    p_AE_target_m: np.ndarray,
    equal_bend: bool = False,
    q_initial_rad: np.ndarray | None = None,
    tolerance_m: float = 1e-6,
) -> DrakeIkResult:
    """Joint angles that put the end point at ``p_AE_target_m`` (3,) [m], in the arm frame.

    Args:
        equal_bend: constrain both joints of every segment to the same (phi, psi).
        q_initial_rad: the initial guess (4m,); default the planar arc towards the target
            (``ik.arc_start_rad``), then Whitney's solution if SNOPT misses from the arc.
        tolerance_m: largest end-position error of a success, by the model [m], > 0.
    """
    arm = arm_plant.arm
    target = np.asarray(p_AE_target_m, dtype=float)
    if target.shape != (3,):
        raise InputError(f"p_AE_target_m has shape {target.shape}: expected (3,)")
    check_in_range("p_AE_target_m", target, unit="m")  # rejects NaN
    check_in_range("tolerance_m", tolerance_m, low=0.0, unit="m", low_open=True)
    if q_initial_rad is not None:
        guess = arm.check_angles(q_initial_rad, name="q_initial_rad").reshape(arm.num_angles)
        return _solve_from(arm_plant, target, guess, equal_bend=equal_bend, tolerance_m=tolerance_m)
    # The planar arc towards the target first (cheap); Whitney's solution if SNOPT does not
    # reach the target from it (from the straight pose it mostly does not).
    attempt = _solve_from(
        arm_plant,
        target,
        arc_start_rad(p_AE_targets_m=target, arm=arm)[0],
        equal_bend=equal_bend,
        tolerance_m=tolerance_m,
    )
    if attempt.success:
        return attempt
    guess = whitney_ik(arm=arm, p_AE_target_m=target).q_rad[0]
    return _solve_from(arm_plant, target, guess, equal_bend=equal_bend, tolerance_m=tolerance_m)


@dataclass(frozen=True)
class _Program:
    """One plant's IK program, built once: the position constraint (its bounds set to each
    target), the joint-limit box, the equal bends if asked for and the cost to the guess
    (its coefficients set to each guess), with the solver Drake chose for it."""

    ik: InverseKinematics  # keeps the program's plant context alive
    program: MathematicalProgram  # its decision variables are the plant's positions q'
    position: Binding[PositionConstraint]
    guess_cost: Binding[QuadraticCost]
    guess_hessian: np.ndarray  # of the cost, 2 w I
    solver: SolverInterface
    lock: threading.Lock  # the program is updated per solve: one solve at a time


# Programs by (plant, equal_bend); an entry holds its plant, so an id is not reused while
# it is here. Bounded: the oldest go first.
_PROGRAMS: dict[tuple[int, bool], _Program] = {}
_PROGRAMS_KEPT = 8
_PROGRAMS_LOCK = threading.Lock()


def _program(arm_plant: ArmPlant, *, equal_bend: bool) -> _Program:
    """The cached program of ``arm_plant``, built at its first use."""
    key = (id(arm_plant.plant), equal_bend)
    with _PROGRAMS_LOCK:
        if key not in _PROGRAMS:
            _PROGRAMS[key] = _build_program(arm_plant, equal_bend=equal_bend)
            while len(_PROGRAMS) > _PROGRAMS_KEPT:
                _PROGRAMS.pop(next(iter(_PROGRAMS)))
        return _PROGRAMS[key]


def _build_program(arm_plant: ArmPlant, *, equal_bend: bool) -> _Program:
    """The program of the module docstring with a placeholder target and guess."""
    arm, plant = arm_plant.arm, arm_plant.plant
    P = arm_plant.model_to_plant
    limit = np.full(arm.num_angles, arm.joint_limit_rad)
    ik = InverseKinematics(plant, with_joint_limits=False)
    q_vars, program = ik.q(), ik.get_mutable_prog()
    position = ik.AddPositionConstraint(
        frameB=arm_plant.end_frame(),
        p_BQ=np.zeros(3),
        frameA=plant.world_frame(),
        p_AQ_lower=np.zeros(3),
        p_AQ_upper=np.zeros(3),
    )
    program.AddBoundingBoxConstraint(-limit, limit, q_vars)  # |q'| = |q| under P
    if equal_bend:
        # q[4s] - q[4s + 2] = 0 and q[4s + 1] - q[4s + 3] = 0 (model order, q = P^T q').
        differences = np.zeros((2 * arm.num_segments, arm.num_angles))
        for row in range(2 * arm.num_segments):
            segment, angle = divmod(row, 2)
            differences[row, 4 * segment + angle] = 1.0
            differences[row, 4 * segment + 2 + angle] = -1.0
        program.AddLinearEqualityConstraint(
            differences @ P.T, np.zeros(2 * arm.num_segments), q_vars
        )
    weight = _GUESS_WEIGHT * np.eye(arm.num_angles)
    guess_cost = program.AddQuadraticErrorCost(weight, np.zeros(arm.num_angles), q_vars)
    return _Program(
        ik=ik,
        program=program,
        position=position,
        guess_cost=guess_cost,
        guess_hessian=2.0 * weight,
        solver=MakeSolver(ChooseBestSolver(program)),
        lock=threading.Lock(),
    )


def _solve_from(
    arm_plant: ArmPlant,
    target: np.ndarray,
    guess: np.ndarray,
    *,
    equal_bend: bool,
    tolerance_m: float,
) -> DrakeIkResult:
    """The program solved from ``guess`` (model order), verified with the model."""
    arm = arm_plant.arm
    P = arm_plant.model_to_plant
    if equal_bend:
        S = equal_bend_matrix(arm=arm)
        guess = S @ np.linalg.lstsq(S, guess, rcond=None)[0]
    guess_plant = P @ guess
    program = _program(arm_plant, equal_bend=equal_bend)
    with program.lock:
        program.position.evaluator().set_bounds(target, target)
        # ||q' - g||^2 w = q'^T (2 w I) q' / 2 - 2 w g . q' + w g . g
        program.guess_cost.evaluator().UpdateCoefficients(
            program.guess_hessian,
            -2.0 * _GUESS_WEIGHT * guess_plant,
            _GUESS_WEIGHT * float(guess_plant @ guess_plant),
            is_convex=True,
        )
        program.program.SetSolverOption(
            _SNOPT, "Major feasibility tolerance", min(_FEASIBILITY_TOLERANCE, 0.01 * tolerance_m)
        )
        result = program.solver.Solve(program.program, guess_plant)
        q = P.T @ result.get_x_val()
    residual = float(np.linalg.norm(forward_kinematics(q_rad=q, arm=arm).p_AE[0] - target))
    within = bool(np.all(np.abs(q) <= arm.joint_limit_rad + 1e-9))
    bends_equal = not equal_bend or bool(np.allclose(S @ np.linalg.pinv(S) @ q, q, atol=1e-9))
    return DrakeIkResult(
        q_rad=q,
        success=bool(residual < tolerance_m and within and bends_equal),
        solver=result.get_solver_id().name(),
        solver_status=result.get_solution_result().name,
        residual_m=residual,
        within_limits=within,
    )
