"""Whitney's resolved-rate inverse kinematics (Section III.A, eq. 11-12), batched.

eq. (12) iterates Delta q = J^+ Delta X. Near a singularity (the straight pose cannot move
along its own axis) the pseudo-inverse blows up, so each step is damped least squares,

    Delta q = J^T (J J^T + mu I)^-1 e,

with Levenberg-Marquardt control of mu: a step that lowers the error is taken and mu
shrinks; one that does not is refused and mu grows. As mu -> 0 this is eq. (12) itself.
Joint limits |q_i| <= limit hold at every iterate: a step is clipped to the box, and an
angle at its limit that the step would push outward is frozen for that step.

A target is solved when the end position (and, if asked, orientation) error of the
returned q, recomputed by forward kinematics, is below tolerance. A target farther from
the first joint than the arm is long is reported beyond reach without iterating. One
inside that sphere that no start solves is reported as not converged, with the closest
pose found over all starts; that is not a proof that it is unreachable (most of the
sphere lies outside the joint-limited workspace), and it is never a success. Failed
targets are retried from random starts inside the limits (seeded, so repeatable).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vdscsm_drake.arm import Arm
from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.kinematics import forward_kinematics, geometric_jacobian

STATUS_SOLVED = "solved"
STATUS_BEYOND_REACH = "beyond_reach"
STATUS_NOT_CONVERGED = "not_converged"


@dataclass(frozen=True)
class IkResult:
    """Outcome per target; always batched (N = 1 for one target)."""

    q_rad: np.ndarray  # (N, 4m), always inside the joint limits
    success: np.ndarray  # residuals below tolerance, checked by forward kinematics
    status: np.ndarray  # STATUS_SOLVED, STATUS_BEYOND_REACH or STATUS_NOT_CONVERGED
    iterations: np.ndarray  # damped least-squares iterations over all starts
    residual_m: np.ndarray  # ||p_AE(q) - target|| [m]
    orientation_residual_rad: np.ndarray  # angle of R_AE(q)^T R_target, 0 without one [rad]


@dataclass(frozen=True)
class _Problem:
    p_target: np.ndarray  # (N, 3)
    R_target: np.ndarray | None  # (N, 3, 3)
    orientation_weight_m_per_rad: float
    limit: float


def whitney_ik(
    *,
    arm: Arm,
    p_AE_target_m: np.ndarray,
    R_AE_target: np.ndarray | None = None,
    q_initial_rad: np.ndarray | None = None,
    tolerance_m: float = 1e-6,
    orientation_tolerance_rad: float = 1e-5,
    orientation_weight_m_per_rad: float = 0.1,
    max_iterations: int = 60,
    restarts: int = 8,
    seed: int = 0,
) -> IkResult:
    """Joint angles that put the end point at ``p_AE_target_m`` (and optionally the end
    frame at ``R_AE_target``).

    Args:
        arm: the arm.
        p_AE_target_m: (3,) or (N, 3) targets in the arm frame A [m].
        R_AE_target: optional (3, 3) or (N, 3, 3) target orientations of the end frame E.
        q_initial_rad: optional (4m,) or (N, 4m) first start; default a planar arc towards
            each target (``arc_start_rad``).
        tolerance_m: position tolerance [m], > 0.
        orientation_tolerance_rad: orientation tolerance when R_AE_target is given [rad].
        orientation_weight_m_per_rad: how rotation error is traded against position error
            in the damped step [m/rad].
        max_iterations: iterations per start, >= 1.
        restarts: random starts tried after the first for targets still unsolved, >= 0.
        seed: seed of those random starts.
    """
    targets = np.asarray(p_AE_target_m, dtype=float)
    targets = targets.reshape(-1, 3) if targets.ndim == 1 and targets.size == 3 else targets
    if targets.ndim != 2 or targets.shape[-1] != 3:
        raise InputError(
            f"p_AE_target_m has shape {np.shape(p_AE_target_m)}: expected (3,) or (N, 3)"
        )
    check_in_range("p_AE_target_m", targets, unit="m")  # rejects NaN
    check_in_range("tolerance_m", tolerance_m, low=0.0, unit="m", low_open=True)
    for name, value, low in (("max_iterations", max_iterations, 1), ("restarts", restarts, 0)):
        if not isinstance(value, int | np.integer) or value < low:
            raise InputError(f"{name} = {value!r}: expected an integer >= {low}")
    n = targets.shape[0]
    R_target = None
    if R_AE_target is not None:
        R_target = np.broadcast_to(np.asarray(R_AE_target, dtype=float), (n, 3, 3))
    limit = arm.joint_limit_rad
    problem = _Problem(targets, R_target, orientation_weight_m_per_rad, limit)

    if q_initial_rad is None:
        q_start = arc_start_rad(p_AE_targets_m=targets, arm=arm)
    else:
        q_given = arm.check_angles(q_initial_rad, name="q_initial_rad")
        check_in_range(
            "q_initial_rad",
            q_given,
            low=-limit,
            high=limit,
            unit="rad",
            hint="chain.joint_limit_rad",
        )
        q_start = np.array(np.broadcast_to(q_given, (n, arm.num_angles)))
    beyond = np.linalg.norm(targets, axis=1) > arm.arm_length_m * (1.0 + 1e-12)
    # Over all starts, keep the solved pose or else the one closest to the target, with
    # its error from forward kinematics (beyond-reach targets keep their start).
    q = q_start.copy()
    error = np.full((n, 6 if R_target is not None else 3), np.inf)
    iterations = np.zeros(n, dtype=int)
    solved = beyond.copy()  # nothing to iterate for targets beyond reach
    rng = None
    for attempt in range(restarts + 1):
        todo = np.flatnonzero(~solved)
        if todo.size == 0:
            break
        if attempt == 0:
            start = q_start[todo]
        else:
            rng = rng or np.random.default_rng(seed)
            start = rng.uniform(-limit, limit, (todo.size, arm.num_angles))
        q_end, used, ok, error_end = _damped_least_squares(
            start,
            _subset(problem, todo),
            arm,
            tolerance_m,
            orientation_tolerance_rad,
            max_iterations,
        )
        keep = ok | (_squared_norm(error_end) < _squared_norm(error[todo]))
        q[todo[keep]], error[todo[keep]] = q_end[keep], error_end[keep]
        iterations[todo] += used
        solved[todo] = ok
    if beyond.any():
        error[beyond] = _evaluate(q[beyond], _subset(problem, beyond), arm)[0]
    residual = np.sqrt(_squared_norm(error[:, -3:]))
    orientation_residual = (
        np.zeros(n)
        if R_target is None
        else np.sqrt(_squared_norm(error[:, :3])) / orientation_weight_m_per_rad
    )
    success = ~beyond & (residual < tolerance_m)
    if R_target is not None:
        success &= orientation_residual < orientation_tolerance_rad
    status = np.where(
        success, STATUS_SOLVED, np.where(beyond, STATUS_BEYOND_REACH, STATUS_NOT_CONVERGED)
    )
    return IkResult(
        q_rad=q,
        success=success,
        status=status,
        iterations=iterations,
        residual_m=residual,
        orientation_residual_rad=orientation_residual,
    )


def arc_start_rad(*, p_AE_targets_m: np.ndarray, arm: Arm) -> np.ndarray:
    """Equal small bends at every joint, in the plane that holds the arm axis and the target:
    q (N, 4m) [rad] for targets p_AE (N, 3) [m] in the arm frame.

    The chain then lies near a circular arc whose chord points at the target, i.e. whose
    total bend is twice the target's angle from the arm axis, spread over the 2m joints and
    the end link. Positive pitch moves the end towards -Z and positive yaw towards +Y. This
    start saves about two iterations over the straight pose.
    """
    targets = np.asarray(p_AE_targets_m, dtype=float).reshape(-1, 3)
    lateral = np.hypot(targets[:, 1], targets[:, 2])
    bend = np.minimum(
        2.0 * np.arctan2(lateral, targets[:, 0]) / (arm.num_joints + 1), arm.joint_limit_rad
    )
    scale = bend / np.maximum(lateral, 1e-12)
    q = np.empty((targets.shape[0], arm.num_angles))
    q[:, 0::2] = (-scale * targets[:, 2])[:, None]
    q[:, 1::2] = (scale * targets[:, 1])[:, None]
    return q


def _subset(problem: _Problem, index: np.ndarray) -> _Problem:
    return _Problem(
        problem.p_target[index],
        None if problem.R_target is None else problem.R_target[index],
        problem.orientation_weight_m_per_rad,
        problem.limit,
    )


def _errors(pose, problem: _Problem) -> tuple[np.ndarray, np.ndarray | None]:
    """Position error target - p_AE (N, 3) and, with an orientation target, the rotation
    error log(R_target R_AE^T) (N, 3)."""
    position_error = problem.p_target - pose.p_AE
    if problem.R_target is None:
        return position_error, None
    return position_error, _rotation_log(problem.R_target @ np.swapaxes(pose.R_AE, -1, -2))


def _rotation_log(R: np.ndarray) -> np.ndarray:
    """The rotation vector (axis times angle) of each R in a batch (N, 3, 3) -> (N, 3)."""
    skew = np.stack(
        [R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1
    )
    cos_angle = np.clip(0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0), -1.0, 1.0)
    angle = np.arccos(cos_angle)
    sin_angle = np.sin(angle)
    scale = np.where(sin_angle > 1e-9, angle / np.where(sin_angle > 1e-9, sin_angle, 1.0), 1.0)
    return 0.5 * scale[:, None] * skew


@dataclass
class _WorkingSet:
    """The targets still being iterated, compacted as others converge."""

    index: np.ndarray  # positions of these targets in the caller's arrays
    problem: _Problem
    q: np.ndarray
    error: np.ndarray  # stacked error, (n, 3) or (n, 6)
    J: np.ndarray  # stacked Jacobian, (n, 3 or 6, 4m)
    cost: np.ndarray  # squared norm of the error
    mu_scale: np.ndarray  # Levenberg-Marquardt multiplier of the damping
    used: np.ndarray  # iterations so far

    def keep(self, mask: np.ndarray) -> None:
        self.index, self.q, self.error, self.J = (
            self.index[mask],
            self.q[mask],
            self.error[mask],
            self.J[mask],
        )
        self.cost, self.mu_scale, self.used = self.cost[mask], self.mu_scale[mask], self.used[mask]
        self.problem = _subset(self.problem, mask)


def _evaluate(q: np.ndarray, problem: _Problem, arm: Arm) -> tuple[np.ndarray, np.ndarray]:
    """Stacked error [w * rotation error; position error] and Jacobian [w * J_w; J_v]."""
    pose = forward_kinematics(q_rad=q, arm=arm)
    J = geometric_jacobian(pose=pose, arm=arm)
    position_error, rotation_error = _errors(pose, problem)
    if rotation_error is None:
        return position_error, J[:, 3:, :]
    w = problem.orientation_weight_m_per_rad
    return np.concatenate([w * rotation_error, position_error], axis=1), np.concatenate(
        [w * J[:, :3, :], J[:, 3:, :]], axis=1
    )


def _damped_least_squares(
    q: np.ndarray,
    problem: _Problem,
    arm: Arm,
    tolerance_m: float,
    orientation_tolerance_rad: float,
    max_iterations: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Runs the damped eq. (12) iteration from q.

    Returns the final q, the iterations used, whether each target was solved, and the final
    stacked error (forward kinematics of that q against the target; see ``_evaluate``).
    """
    n = q.shape[0]
    q_out = q.copy()
    used_out = np.zeros(n, dtype=int)
    solved_out = np.zeros(n, dtype=bool)
    error, J = _evaluate(q, problem, arm)
    error_out = np.empty_like(error)
    work = _WorkingSet(
        index=np.arange(n),
        problem=problem,
        q=q.copy(),
        error=error,
        J=J,
        cost=_squared_norm(error),
        mu_scale=np.ones(n),
        used=np.zeros(n, dtype=int),
    )
    eye = np.eye(error.shape[1])
    limit = problem.limit
    for _ in range(max_iterations + 1):
        solved = _converged(work.error, work.problem, tolerance_m, orientation_tolerance_rad)
        # A start whose damping has run away is stuck in a local minimum: give it up.
        finished = solved | (work.mu_scale > 1e12) | (work.used >= max_iterations)
        if finished.any():
            done = work.index[finished]
            q_out[done], used_out[done], solved_out[done], error_out[done] = (
                work.q[finished],
                work.used[finished],
                solved[finished],
                work.error[finished],
            )
            if finished.all():
                break
            work.keep(~finished)
        Jf = work.J
        at_limit = np.abs(work.q) >= limit
        if at_limit.any():  # freeze the angles that the step would push further out
            gradient = (work.error[:, None, :] @ work.J)[:, 0]  # J^T e
            Jf = Jf * ~(at_limit & (gradient * work.q > 0))[:, None, :]
        # Damping grows with the squared error (Sugihara's rule) and with refused steps.
        mu = work.mu_scale * (work.cost + 1e-9)
        A = Jf @ np.swapaxes(Jf, 1, 2) + mu[:, None, None] * eye
        step = (np.linalg.solve(A, work.error[..., None]).transpose(0, 2, 1) @ Jf)[:, 0]
        q_trial = np.clip(work.q + step, -limit, limit)
        error_trial, J_trial = _evaluate(q_trial, work.problem, arm)
        cost_trial = _squared_norm(error_trial)
        accept = cost_trial < work.cost
        work.q = np.where(accept[:, None], q_trial, work.q)
        work.error = np.where(accept[:, None], error_trial, work.error)
        work.J = np.where(accept[:, None, None], J_trial, work.J)
        work.cost = np.where(accept, cost_trial, work.cost)
        work.mu_scale = np.where(
            accept, np.maximum(work.mu_scale * 0.3, 1e-6), work.mu_scale * 10.0
        )
        work.used += 1
    return q_out, used_out, solved_out, error_out


def _converged(
    error: np.ndarray, problem: _Problem, tolerance_m: float, orientation_tolerance_rad: float
) -> np.ndarray:
    """Whether the stacked error is inside both tolerances."""
    inside = _squared_norm(error[:, -3:]) < tolerance_m**2
    if problem.R_target is None:
        return inside
    rotation = error[:, :3] / problem.orientation_weight_m_per_rad
    return inside & (_squared_norm(rotation) < orientation_tolerance_rad**2)


def _squared_norm(rows: np.ndarray) -> np.ndarray:
    return (rows * rows).sum(axis=1)
