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

Every result is checked again with the model, and success is the model's verdict: the
residual ||p_AE(q) - target|| from ``kinematics.forward_kinematics`` below
``tolerance_m``, the joint limits, and the equal bends if asked for. The solver's own
status is reported next to it: SNOPT may hold a point that meets every constraint yet not
certify that it is the nearest to the guess ("current point cannot be improved"), which
is still a solution of the IK problem; an infeasible target meets no constraint check.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import SnoptSolver, Solve

from vdscsm_drake.cables import equal_bend_matrix
from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.ik import arc_start_rad, whitney_ik
from vdscsm_drake.kinematics import forward_kinematics
from vdscsm_drake.plant import ArmPlant

# Weight of the distance to the initial guess [1/rad^2]: small against the constraints.
_GUESS_WEIGHT = 1e-3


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


def _solve_from(
    arm_plant: ArmPlant,
    target: np.ndarray,
    guess: np.ndarray,
    *,
    equal_bend: bool,
    tolerance_m: float,
) -> DrakeIkResult:
    """The program solved from ``guess`` (model order), verified with the model."""
    arm, plant = arm_plant.arm, arm_plant.plant
    P = arm_plant.model_to_plant
    S = equal_bend_matrix(arm=arm)
    if equal_bend:
        guess = S @ np.linalg.lstsq(S, guess, rcond=None)[0]
    limit = np.full(arm.num_angles, arm.joint_limit_rad)

    ik = InverseKinematics(plant, with_joint_limits=False)
    q_vars, program = ik.q(), ik.get_mutable_prog()
    ik.AddPositionConstraint(
        frameB=arm_plant.end_frame(),
        p_BQ=np.zeros(3),
        frameA=plant.world_frame(),
        p_AQ_lower=target,
        p_AQ_upper=target,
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
    guess_plant = P @ guess
    # SNOPT's default feasibility tolerance (1e-6, relative) is the size of the accepted
    # residual; tighten it so that the solver meets the target well inside tolerance_m.
    program.SetSolverOption(SnoptSolver().solver_id(), "Major feasibility tolerance", 1e-10)
    program.AddQuadraticErrorCost(_GUESS_WEIGHT * np.eye(arm.num_angles), guess_plant, q_vars)
    result = Solve(program, guess_plant)
    q = P.T @ result.GetSolution(q_vars)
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
