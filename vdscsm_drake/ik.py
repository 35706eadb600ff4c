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

The iteration is one compiled kernel (``whitney_starts_into``) that loops over the
targets, one target at a time, on the forward kinematics and Jacobian kernels of
``kinematics``; ``whitney_ik`` checks the input, draws the starts and calls it once per
round of starts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vdscsm_drake.arm import Arm
from vdscsm_drake.compiled import kernel, writable
from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.kinematics import chain_jacobian_into, chain_poses_into
from vdscsm_drake.linear_solve import cholesky_solve_into

STATUS_SOLVED = "solved"
STATUS_BEYOND_REACH = "beyond_reach"
STATUS_NOT_CONVERGED = "not_converged"
# The kernel's status codes, indices into _STATUS_OF_CODE.
_SOLVED, _NOT_CONVERGED, _BEYOND_REACH = 0, 1, 2
_STATUS_OF_CODE = np.array([STATUS_SOLVED, STATUS_NOT_CONVERGED, STATUS_BEYOND_REACH])


@dataclass(frozen=True)
class IkResult:
    """Outcome per target; always batched (N = 1 for one target)."""

    q_rad: np.ndarray  # (N, 4m), always inside the joint limits
    success: np.ndarray  # residuals below tolerance, checked by forward kinematics
    status: np.ndarray  # STATUS_SOLVED, STATUS_BEYOND_REACH or STATUS_NOT_CONVERGED
    iterations: np.ndarray  # damped least-squares iterations over all starts
    residual_m: np.ndarray  # ||p_AE(q) - target|| [m]
    orientation_residual_rad: np.ndarray  # angle of R_AE(q)^T R_target, 0 without one [rad]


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
    frame at ``R_AE_target``), by the damped eq. (12) iteration (``whitney_starts_into``).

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
    targets = writable(targets)
    n = targets.shape[0]
    # No rows: no orientation target (the kernel then iterates on the position alone).
    R_target = (
        np.empty((0, 3, 3))
        if R_AE_target is None
        else writable(np.broadcast_to(np.asarray(R_AE_target, dtype=float), (n, 3, 3)))
    )
    limit = arm.joint_limit_rad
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
    # Over all starts, the kernel keeps the solved pose or else the one closest to the
    # target, with its errors from forward kinematics (beyond-reach targets keep their
    # start, evaluated without iterating).
    q = q_start.copy()
    cost = np.full(n, np.inf)
    residual = np.empty(n)
    orientation_residual = np.zeros(n)
    iterations = np.zeros(n, dtype=np.int64)
    code = np.empty(n, dtype=np.int8)
    todo, start = np.arange(n), q_start
    rng = None
    for attempt in range(restarts + 1):
        if attempt > 0:
            todo = np.flatnonzero(code == _NOT_CONVERGED)
            if rng is None:
                rng = np.random.default_rng(seed)
            start = rng.uniform(-limit, limit, (todo.size, arm.num_angles))
        unsolved = whitney_starts_into(
            start,
            todo,
            targets,
            R_target,
            arm.arm_length_m * (1.0 + 1e-12),
            float(orientation_weight_m_per_rad),
            float(limit),
            float(tolerance_m),
            float(orientation_tolerance_rad),
            int(max_iterations),
            arm.dh.angle_index,
            arm.dh.link_constants,
            arm.dh.row_of_angle,
            q,
            cost,
            residual,
            orientation_residual,
            iterations,
            code,
        )
        if unsolved == 0:
            break
    return IkResult(
        q_rad=q,
        success=code == _SOLVED,
        status=_STATUS_OF_CODE[code],
        iterations=iterations,
        residual_m=residual,
        orientation_residual_rad=orientation_residual,
    )


def arc_start_rad(*, p_AE_targets_m: np.ndarray, arm: Arm) -> np.ndarray:
    """Equal small bends at every joint, in the plane that holds the arm axis and the target:
    q (N, 4m) [rad] for targets p_AE (N, 3) [m] in the arm frame (``arc_start_into``).

    The chain then lies near a circular arc whose chord points at the target, i.e. whose
    total bend is twice the target's angle from the arm axis, spread over the 2m joints and
    the end link. Positive pitch moves the end towards -Z and positive yaw towards +Y. This
    start saves about two iterations over the straight pose.
    """
    targets = writable(np.asarray(p_AE_targets_m, dtype=float).reshape(-1, 3))
    q = np.empty((targets.shape[0], arm.num_angles))
    arc_start_into(targets, arm.num_joints, arm.joint_limit_rad, q)
    return q


@kernel
def arc_start_into(p_targets, num_joints, limit, q_out):
    """``arc_start_rad`` of targets p_targets (N, 3) into q_out (N, 4m): a bend of
    min(2 atan2(lateral, x) / (2m + 1), limit) per joint, split into pitch and yaw in
    proportion to the target's -z and y."""
    for n in range(p_targets.shape[0]):
        x, y, z = p_targets[n, 0], p_targets[n, 1], p_targets[n, 2]
        lateral = np.hypot(y, z)
        bend = min(2.0 * np.arctan2(lateral, x) / (num_joints + 1), limit)
        scale = bend / max(lateral, 1e-12)
        for k in range(0, q_out.shape[1], 2):
            q_out[n, k] = -scale * z
            q_out[n, k + 1] = scale * y


@kernel
def whitney_starts_into(
    starts,
    todo,
    p_target,
    R_target,
    reach_m,
    weight,
    limit,
    tolerance_m,
    orientation_tolerance_rad,
    max_iterations,
    angle_index,
    link_constants,
    row_of_angle,
    q,
    cost,
    residual_m,
    orientation_residual_rad,
    iterations,
    status,
):
    """One round of starts: the damped eq. (12) iteration for target ``todo[i]`` from
    ``starts[i]`` (4m,), for every i.

    Per start, with the stacked error e (``_error_and_jacobian_into``) and cost e^T e:
    stop when e is inside both tolerances, when mu_scale > 1e12 (the damping has run away:
    a local minimum) or after ``max_iterations`` steps (none for a target farther than
    ``reach_m`` from the first joint); otherwise zero the Jacobian columns of the angles at
    a limit that J^T e pushes outward, solve (J J^T + mu I) x = e with
    mu = mu_scale (cost + 1e-9) (the damping grows with the squared error, Sugihara's rule,
    and with refused steps), clip q + J^T x to the limits and take it if it lowers the cost
    (mu_scale x 0.3, down to 1e-6) or refuse it (mu_scale x 10).

    Updates the caller's arrays at the target's index: ``iterations`` += the steps,
    ``status`` = _SOLVED, _NOT_CONVERGED or _BEYOND_REACH, and, if the start converged or
    its cost is below ``cost``, the pose ``q``, its ``cost``, ``residual_m`` and
    ``orientation_residual_rad``. ``R_target`` (N, 3, 3) holds the orientation targets, or
    no rows for position alone. Returns how many of these targets are within reach and
    not converged.
    """
    angles = starts.shape[1]
    rows = 6 if R_target.shape[0] > 0 else 3
    X = np.empty((angles + 1, 1, 4, 4))
    q_now, q_trial = np.empty((1, angles)), np.empty((1, angles))
    e_now, e_trial = np.empty(rows), np.empty(rows)
    J_now, J_trial = np.empty((1, 6, angles)), np.empty((1, 6, angles))
    # The stacked Jacobian [w J_w; J_v] (or J_v) with the frozen angles' columns zeroed.
    J_free = np.empty((rows, angles))
    row_weight = np.ones(rows)
    row_weight[: rows - 3] = weight
    A = np.empty((rows, rows))
    x = np.empty(rows)
    # What every evaluation of the error shares: the targets, the weight, the chain, X.
    chain = (p_target, R_target, weight, angle_index, link_constants, row_of_angle, X)
    unsolved = 0
    for i in range(todo.size):
        t = todo[i]
        p = p_target[t]
        reachable = np.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]) <= reach_m
        budget = max_iterations if reachable else 0
        q_now[0] = starts[i]
        cost_now = _error_and_jacobian_into(q_now, t, chain, J_now, e_now)
        mu_scale = 1.0
        used = 0
        while True:
            converged = _converged(e_now, weight, tolerance_m, orientation_tolerance_rad)
            if converged or mu_scale > 1e12 or used >= budget:
                break
            for k in range(angles):
                for r in range(rows):
                    J_free[r, k] = row_weight[r] * J_now[0, 6 - rows + r, k]
                if abs(q_now[0, k]) >= limit:  # J^T e pushing further out: frozen
                    gradient = 0.0
                    for r in range(rows):
                        gradient += J_free[r, k] * e_now[r]
                    if gradient * q_now[0, k] > 0.0:
                        J_free[:, k] = 0.0
            mu = mu_scale * (cost_now + 1e-9)
            for r in range(rows):
                for s in range(r + 1):
                    total = 0.0
                    for k in range(angles):
                        total += J_free[r, k] * J_free[s, k]
                    A[r, s] = total
                A[r, r] += mu
            cost_trial = np.inf  # a refused step, unless the solve and the trial succeed
            if cholesky_solve_into(A, e_now, x):
                for k in range(angles):
                    step = 0.0
                    for r in range(rows):
                        step += J_free[r, k] * x[r]
                    q_trial[0, k] = min(max(q_now[0, k] + step, -limit), limit)
                cost_trial = _error_and_jacobian_into(q_trial, t, chain, J_trial, e_trial)
            if cost_trial < cost_now:
                q_now, q_trial = q_trial, q_now
                e_now, e_trial = e_trial, e_now
                J_now, J_trial = J_trial, J_now
                cost_now = cost_trial
                mu_scale = max(mu_scale * 0.3, 1e-6)
            else:
                mu_scale *= 10.0
            used += 1
        iterations[t] += used
        if not reachable:
            status[t] = _BEYOND_REACH
        elif converged:
            status[t] = _SOLVED
        else:
            status[t] = _NOT_CONVERGED
            unsolved += 1
        if converged or cost_now < cost[t]:
            q[t] = q_now[0]
            cost[t] = cost_now
            residual_m[t] = np.sqrt(
                e_now[rows - 3] ** 2 + e_now[rows - 2] ** 2 + e_now[rows - 1] ** 2
            )
            if rows == 6:
                orientation_residual_rad[t] = (
                    np.sqrt(e_now[0] ** 2 + e_now[1] ** 2 + e_now[2] ** 2) / weight
                )
    return unsolved


@kernel
def _error_and_jacobian_into(q_row, t, chain, J, error):
    """Forward kinematics (eq. 9-10) of q_row (1, 4m) into the buffer X, the Jacobian
    J_AE (eq. 11) into J (1, 6, 4m), and the stacked error of target t into ``error``:
    [w log(R_target R_AE^T); p_target - p_AE], or the position error alone when it has 3
    rows. ``chain`` is (p_target, R_target, weight, angle_index, link_constants,
    row_of_angle, X). Returns the cost e^T e."""
    p_target, R_target, weight, angle_index, link_constants, row_of_angle, X = chain
    chain_poses_into(q_row, angle_index, link_constants, X)
    chain_jacobian_into(X, row_of_angle, J)
    end = X[X.shape[0] - 1, 0]
    rows = error.size
    for r in range(3):
        error[rows - 3 + r] = p_target[t, r] - end[r, 3]
    if rows == 6:
        # R_AE = R_AD_end R_DE: its columns are x_D, z_D and -y_D of the last D-H frame.
        goal = R_target[t]
        R = np.empty((3, 3))
        for r in range(3):
            for c in range(3):
                R[r, c] = goal[r, 0] * end[c, 0] + goal[r, 1] * end[c, 2] - goal[r, 2] * end[c, 1]
        # The rotation vector (axis times angle) of R.
        cos_angle = min(max(0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0), -1.0), 1.0)
        angle = np.arccos(cos_angle)
        sin_angle = np.sin(angle)
        scale = 0.5 * weight * (angle / sin_angle if sin_angle > 1e-9 else 1.0)
        error[0] = scale * (R[2, 1] - R[1, 2])
        error[1] = scale * (R[0, 2] - R[2, 0])
        error[2] = scale * (R[1, 0] - R[0, 1])
    total = 0.0
    for r in range(rows):
        total += error[r] * error[r]
    return total


@kernel
def _converged(error, weight, tolerance_m, orientation_tolerance_rad):
    """Whether the stacked error (see ``_error_and_jacobian_into``) is inside both
    tolerances."""
    rows = error.size
    position = error[rows - 3] ** 2 + error[rows - 2] ** 2 + error[rows - 1] ** 2
    if position >= tolerance_m**2:
        return False
    if rows == 3:
        return True
    rotation = (error[0] / weight) ** 2 + (error[1] / weight) ** 2 + (error[2] / weight) ** 2
    return rotation < orientation_tolerance_rad**2
