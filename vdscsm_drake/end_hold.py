"""Holding the end where it is asked: the feedforward of the end-position control mode.

From an end target, the radius and the payload, the pose that the arm can hold there and
the spool pay-outs that put it there:

- the pose is the loaded equilibrium of statics-constrained IK (``statics_ik``: the least
  tension that holds the end at the target, every cable at least ``tension_min_N``, so
  every cable stays taut and the held pose is locally unique);
- it must be stable: the stiffness K = -dQ/dq of the held arm (eq. 19 with the cables'
  elasticity at their unstretched lengths, the Hessian terms of the tensions, the springs
  and the loads) positive definite. Tensions soften the spring-held bending modes, and a
  pose where they buckle is refused;
- the pay-outs come from the cables' unstretched lengths at that pose,
  u = L(q) / (1 + T / E A) (``cables.payouts_at_pose_m``): forward statics of those lengths
  under the same loads is that pose again.

A full solve (``hold_end``) takes milliseconds; a control loop at 100 Hz tracks a target,
a radius and a payload that change a little every period with one warm-started Newton
step (``track_held_pose``) on the model's analytic Jacobians (``reach_and_balance``, one
compiled call), and
solves afresh only when the step cannot keep the pose held.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vdscsm_drake.arm import Arm, ArmConstants
from vdscsm_drake.cables import payouts_at_pose_m
from vdscsm_drake.compiled import kernel, writable
from vdscsm_drake.kinematics import chain_jacobian_into
from vdscsm_drake.statics import Loads, tension_upper_bound_N, terms_at_tensions_kernel
from vdscsm_drake.statics_ik import Solver, statics_ik
from vdscsm_drake.statics_ik_program import reach_and_balance_kernel
from vdscsm_drake.stiffness import least_held_stiffness_N_m_per_rad

# How far short of the full reach the horizontal hold puts the end [m]. The straight arm
# itself cannot be held under a load (3m cables for 4m angles: the springs must take the
# difference between a segment's two joints, so they bend), and the closer to full reach
# the larger the bends per mm (the straight pose is singular along the arm). 5 mm: every
# load test (200 g to 1 kg, 30 to 60 mm) held by Newton's method with tensions below 104 N.
HORIZONTAL_SHORTFALL_M = 0.005
_MAX_STEP_RAD = 0.05  # largest angle change of one tracking step


def horizontal_end_target_m(*, arm: Arm) -> np.ndarray:
    """The end target of the load tests, "the manipulator in a horizontal position"
    (Section V.B): on the arm's straight-pose axis (y = z = 0, the height of the straight
    pose's end point), ``HORIZONTAL_SHORTFALL_M`` short of the full reach, (3,) [m]."""
    return np.array([arm.arm_length_m - HORIZONTAL_SHORTFALL_M, 0.0, 0.0])


@dataclass(frozen=True)
class HeldPose:
    """The pose that holds the end at a target, or why there is none."""

    held: bool  # a stable held pose was found; False: refused, with the reason
    reason: str
    q_rad: np.ndarray  # (4m,)
    cable_tensions_N: np.ndarray  # (3m,)
    payouts_m: np.ndarray  # (3m,) the spool pay-outs that hold it
    least_stiffness_N_m_per_rad: float  # least eigenvalue of the held arm's K (NaN if none)


def hold_end(
    *,
    arm: Arm,
    p_AE_target_m: np.ndarray,
    radius_m: float,
    loads: Loads,
    tension_min_N: float,
    tension_max_N: float | None = None,
    q_initial_rad: np.ndarray | None = None,
    cable_tensions_initial_N: np.ndarray | None = None,
    solver: Solver = "auto",
) -> HeldPose:
    """The stable least-tension pose that holds the end at ``p_AE_target_m`` (3,) [m]
    under ``loads``, and its pay-outs; refused (``held`` False) with the reason when the
    target is out of reach, cannot be held within the tension bounds and joint limits, or
    is held only by a pose that buckles.

    ``solver`` and the warm start are ``statics_ik``'s (``"newton"`` in a control loop).
    """
    result = statics_ik(
        arm=arm,
        p_AE_target_m=p_AE_target_m,
        radius_m=radius_m,
        loads=loads,
        tension_min_N=tension_min_N,
        tension_max_N=tension_max_N,
        q_initial_rad=q_initial_rad,
        cable_tensions_initial_N=cable_tensions_initial_N,
        solver=solver,
    )
    nothing = np.full(arm.num_cables, np.nan)
    if not result.success:
        return HeldPose(
            False, result.reason, result.q_rad, result.cable_tensions_N, nothing, np.nan
        )
    payouts = payouts_at_pose_m(
        q_rad=result.q_rad, cable_tensions_N=result.cable_tensions_N, radius_m=radius_m, arm=arm
    )
    least = least_held_stiffness_N_m_per_rad(
        arm=arm, q_rad=result.q_rad, payouts_m=payouts, radius_m=radius_m, loads=loads
    )
    if least <= 0.0:
        return HeldPose(
            False,
            "the pose that holds the target buckles: the held arm's stiffness has an"
            f" eigenvalue of {least:.3g} N m/rad (the tensions soften the spring-held"
            " bending modes more than the springs stiffen them)",
            result.q_rad,
            result.cable_tensions_N,
            nothing,
            least,
        )
    return HeldPose(True, result.reason, result.q_rad, result.cable_tensions_N, payouts, least)


@dataclass(frozen=True)
class TrackingStep:
    """One warm-started Newton step of the held pose."""

    q_rad: np.ndarray  # (4m,) after the step
    cable_tensions_N: np.ndarray  # (3m,) after the step
    residual: float  # max |[end error (mm); Q (N m)]| before the step
    held: bool  # the step kept every tension in bounds and every angle inside the limits


def track_held_pose(
    *,
    arm: Arm,
    q_rad: np.ndarray,
    cable_tensions_N: np.ndarray,
    p_AE_target_m: np.ndarray,
    radius_m: float,
    loads: Loads,
    tension_min_N: float,
    tension_max_N: float | None = None,
) -> TrackingStep:
    """One Newton step of [p_AE(q) - target (mm); Q(q, T)] = 0 (``reach_and_balance``) from
    a held pose, in q and the tensions above ``tension_min_N`` (the others stay there): the
    minimum-norm step in (q, T / T_max), no angle changed by more than 0.05 rad
    (``tracking_step_kernel``). A tension that would fall below the bound stops at it.
    ``held`` is False when a tension would exceed T_max, an angle would leave the joint
    limits, or fewer than three tensions are free (the equations would be
    over-determined): solve afresh (``hold_end``) then.
    """
    upper = tension_upper_bound_N(arm=arm, tension_min_N=tension_min_N, tension_max_N=tension_max_N)
    q, tensions, residual, held = tracking_step_kernel(
        writable(q_rad),
        writable(cable_tensions_N),
        writable(p_AE_target_m),
        float(arm.hole_radius_m(radius_m=radius_m)),
        arm.constants,
        loads.gravity_m_per_s2,
        loads.end_force_N,
        loads.end_torque_N_m,
        float(tension_min_N),
        float(upper),
        float(arm.joint_limit_rad),
        _MAX_STEP_RAD,
    )
    return TrackingStep(q, tensions, float(residual), bool(held))


@kernel
def tracking_step_kernel(
    q,
    tensions,
    target,
    hole_radius,
    arm_fields,
    gravity,
    end_force,
    end_torque,
    tension_min,
    tension_max,
    joint_limit,
    max_step,
):
    """``track_held_pose`` at one configuration: the model's terms with the tensions given
    (``terms_at_tensions_kernel``), the Jacobian of eq. (11), ``reach_and_balance_kernel``, and
    the minimum-norm step x = A^T (A A^T)^-1 (-v) of the free columns A (tensions scaled by
    T_max), or least squares when fewer columns than rows. Returns (q, T, max |v| before
    the step, held)."""
    arm = ArmConstants(*arm_fields)
    n = q.shape[0]
    terms = terms_at_tensions_kernel(
        q, hole_radius, tensions, arm_fields, gravity, end_force, end_torque
    )
    X = terms[0]
    J = np.empty((1, 6, n))
    chain_jacobian_into(X, arm.row_of_angle, J)
    value, jacobian = reach_and_balance_kernel(
        X[n, :, :3, 3], target, terms[7], terms[8], terms[2], terms[11], J[:, 3:, :]
    )
    v, full = value[0], jacobian[0]
    free = np.flatnonzero(tensions > tension_min + 1e-9)
    A = np.empty((v.shape[0], n + free.shape[0]))
    A[:, :n] = full[:, :n]
    for j in range(free.shape[0]):
        A[:, n + j] = full[:, n + free[j]] * tension_max
    if A.shape[1] >= A.shape[0]:
        step = -(A.T @ np.linalg.solve(A @ A.T, v))
    else:
        step = -np.linalg.solve(A.T @ A, A.T @ v)
    scale = min(1.0, max_step / max(np.abs(step[:n]).max(), 1e-300))
    q_new = q + scale * step[:n]
    tensions_new = tensions.copy()
    for j in range(free.shape[0]):
        tensions_new[free[j]] = max(
            tensions[free[j]] + scale * step[n + j] * tension_max, tension_min
        )
    held = free.shape[0] >= 3 and tensions_new.max() <= tension_max
    held = held and np.abs(q_new).max() < joint_limit
    return q_new, tensions_new, np.abs(v).max(), held
