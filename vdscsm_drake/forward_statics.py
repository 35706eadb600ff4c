"""Forward statics (Section III.B, eq. 13-18): the equilibrium angles and tensions of the
arm for given unstretched cable lengths and loads, the q where Q(q) = 0 (``statics``).

A Newton method on Q(q) = 0 (``forward_statics_kernel``) whose steps predict which cables
go slack or taut (``newton_step``, a semi-smooth Newton step) and invert the symmetric
part of K with the absolute values of its eigenvalues (``saddle_free_solve``), so that a
saddle never turns a step uphill. A step is taken only if it lowers the potential energy
enough (Armijo; the residual near the solution or with a non-conservative end torque) and
halved otherwise, so that it converges to a stable equilibrium (``Equilibrium.stable``).

``pose_at_held_tensions`` is the same balance with the cable tensions held instead of the
unstretched lengths (a tension servo: the homing of ``systems.homing``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vdscsm_drake.arm import Arm, ArmConstants
from vdscsm_drake.cables import (
    equal_bend_matrix,
    payouts_at_pose_m,
    segment_bends_from_lengths,
)
from vdscsm_drake.compiled import kernel, writable
from vdscsm_drake.errors import check_in_range
from vdscsm_drake.hole_friction import cable_sliding_array, frictional
from vdscsm_drake.linear_solve import cholesky_solve_into
from vdscsm_drake.statics import Loads, statics_terms, statics_terms_kernel


@dataclass(frozen=True)
class Equilibrium:
    """The outcome of forward statics, per problem of the batch."""

    q_rad: np.ndarray  # (N, 4m)
    cable_tensions_N: np.ndarray  # (N, 3m), zero where slack
    spring_tensions_N: np.ndarray  # (N, 6m)
    p_AE_m: np.ndarray  # (N, 3) end position
    residual_N_m: np.ndarray  # (N,) max |Q| at q
    iterations: np.ndarray  # (N,)
    converged: np.ndarray  # (N,) residual below tolerance
    stable: np.ndarray  # (N,) K positive definite (symmetric part): a stable equilibrium
    slack: np.ndarray  # (N, 3m) pull-only cables gone slack (none for bilateral cables)
    within_limits: np.ndarray  # (N,) every angle inside the joint limits
    over_tension_limit: np.ndarray  # (N, 3m) above the drives' continuous limit


def forward_statics(
    *,
    arm: Arm,
    radius_m: float,
    unstretched_lengths_m: np.ndarray,
    loads: Loads,
    q_initial_rad: np.ndarray | None = None,
    tolerance_N_m: float = 1e-10,
    max_iterations: int = 100,
    pull_only: bool = True,
    cable_sliding: np.ndarray | float = 0.0,
) -> Equilibrium:
    """The equilibrium angles and tensions for given unstretched cable lengths and loads
    (``forward_statics_kernel``).

    A Newton method on Q(q) = 0 that predicts which cables go slack (``newton_step``) and
    takes a step only if it lowers the potential energy enough (Armijo; the residual near
    the solution or with a non-conservative end torque), halving it otherwise, so that it
    converges to a stable equilibrium. The start is one linear eq. (7) step from the
    straight pose towards the equal-bend pose whose cable lengths are the unstretched ones,
    unless ``q_initial_rad`` is given. A problem whose residual stays above
    ``tolerance_N_m`` is returned with ``converged = False``; its angles are then not an
    equilibrium.

    Args:
        unstretched_lengths_m: (3m,) or (N, 3m), see ``cables.unstretched_lengths_from_payout_m``.
        pull_only: False treats the cables as bilateral (they may push), which is useful to
            see which cables a pose would need to push with.
        cable_sliding: s in [-1, 1] of every cable, (3m,) or (N, 3m), with hole friction
            (``hole_friction``): +1 for a cable that was being reeled in to reach this
            state, -1 paid out. The loading and unloading equilibria of a cycle are those
            with s and -s; friction holds the arm anywhere between them. The tensions are
            then those at the spools.
    """
    u = np.asarray(unstretched_lengths_m, dtype=float).reshape(-1, arm.num_cables)
    check_in_range("unstretched_lengths_m", u, low=arm.box_length_m, unit="m", low_open=True)
    check_in_range("tolerance_N_m", tolerance_N_m, low=0.0, unit="N m", low_open=True)
    arm.unit.check_radius(radius_m)
    n = u.shape[0]
    if q_initial_rad is None:
        # One step of eq. (7) from the straight pose towards the equal-bend pose whose cable
        # lengths are u, closely enough for Newton to start from.
        q = equal_bend_start(
            writable(u),
            np.full(n, arm.hole_radius_m(radius_m=radius_m)),
            arm.constants,
            equal_bend_matrix(arm=arm),
            float(arm.joint_limit_rad),
        )
    else:
        q = np.array(np.broadcast_to(arm.check_angles(q_initial_rad), (n, arm.num_angles)))
    q, tensions, springs, p_AE, residual, iterations, stable, stretch = forward_statics_kernel(
        writable(q),
        writable(u),
        cable_sliding_array(cable_sliding, count=n, arm=arm),
        float(arm.hole_radius_m(radius_m=radius_m)),
        arm.constants,
        loads.gravity_m_per_s2,
        loads.end_force_N,
        loads.end_torque_N_m,
        float(tolerance_N_m),
        int(max_iterations),
        bool(pull_only),
    )
    return Equilibrium(
        q_rad=q,
        cable_tensions_N=tensions,
        spring_tensions_N=springs,
        p_AE_m=p_AE,
        residual_N_m=residual,
        iterations=iterations,
        converged=residual < tolerance_N_m,
        stable=stable,
        slack=(stretch <= 0.0) if pull_only else np.zeros_like(tensions, dtype=bool),
        within_limits=np.all(np.abs(q) <= arm.joint_limit_rad, axis=1),
        over_tension_limit=np.abs(tensions) > arm.cable_tension_limit_N,
    )


@dataclass(frozen=True)
class HeldTensions:
    """The arm with its cable tensions held, and the pay-outs that hold them there."""

    q_rad: np.ndarray  # (4m,)
    payouts_m: np.ndarray  # (3m,) the spools' pay-outs at which the cables have the tensions
    residual_N_m: float  # max |Q| at q
    converged: bool  # residual below tolerance


def pose_at_held_tensions(
    *,
    arm: Arm,
    radius_m: float,
    cable_tensions_N: np.ndarray,
    loads: Loads,
    tolerance_N_m: float = 1e-10,
    max_iterations: int = 50,
) -> HeldTensions:
    """eq. (18) with the cable tensions T (3m,) held: the q where Q(q, T) = 0, by Newton's
    method from the straight pose, with K = -dQ/dq at fixed T (``statics_terms`` with
    given tensions, less their stretch term J_Lc^T (E A / L_c) J_Lc), and the pay-outs at
    which the cables, stretched by T, are as long as at q (``cables.payouts_at_pose_m``).
    No hole friction."""
    tensions = np.asarray(cable_tensions_N, dtype=float)
    check_in_range("cable_tensions_N", tensions, low=0.0, unit="N", low_open=True)
    q = np.zeros(arm.num_angles)
    for iteration in range(max_iterations + 1):
        terms = statics_terms(
            q_rad=q, radius_m=radius_m, arm=arm, loads=loads, cable_tensions=tensions
        )
        Q = terms.generalized_force_N_m[0]
        residual = float(np.abs(Q).max())
        if residual < tolerance_N_m or iteration == max_iterations:
            break
        J_Lc, rate = terms.cables.J_Lc[0], terms.cable_rate_N_per_m[0]
        K_held = terms.stiffness_N_m_per_rad[0] - J_Lc.T @ (rate[:, None] * J_Lc)
        step = saddle_free_solve(K_held, Q)
        q = q + step * min(1.0, _MAX_STEP_RAD / max(np.abs(step).max(), 1e-300))
    return HeldTensions(
        q_rad=q,
        payouts_m=payouts_at_pose_m(q_rad=q, cable_tensions_N=tensions, radius_m=radius_m, arm=arm),
        residual_N_m=residual,
        converged=residual < tolerance_N_m,
    )


@kernel
def forward_statics_kernel(
    q_start,
    unstretched,
    sliding,
    hole_radius,
    arm_fields,
    gravity,
    end_force,
    end_torque,
    tolerance,
    max_iterations,
    pull_only,
):
    """Forward statics of every problem i: Newton on Q(q) = 0 from q_start[i] with the
    unstretched lengths unstretched[i] and the cables sliding with sliding[i] (see
    ``forward_statics``).

    A step (``newton_step``, scaled by the current fraction) is taken if it lowers the
    potential energy by at least 1e-4 of what it promises (Q . dq), or, close to the
    solution (the promise below round-off of the energy) or with a non-conservative end
    torque or hole friction, if it lowers the residual max |Q|; otherwise the fraction is
    halved. A problem
    stops when its residual is below ``tolerance`` or the fraction below 1e-10.

    Returns (q, T_c, T_s, p_AE, residual, iterations, stable, stretch) per problem, stable
    where the symmetric part of K at q is positive definite.
    """
    n, angles = q_start.shape
    cables = unstretched.shape[1]
    springs = 3 * ArmConstants(*arm_fields).cable_crosses_joint.shape[0]
    conservative = not (end_torque[0] != 0.0 or end_torque[1] != 0.0 or end_torque[2] != 0.0)
    if frictional(arm_fields, sliding):
        conservative = False
    radius = np.full(1, hole_radius)
    q_out, stable_out = np.empty((n, angles)), np.empty(n, dtype=np.bool_)
    tensions_out, springs_out = np.empty((n, cables)), np.empty((n, springs))
    stretch_out, p_out = np.empty((n, cables)), np.empty((n, 3))
    residual_out, iterations_out = np.empty(n), np.zeros(n, dtype=np.int64)
    for i in range(n):
        q = q_start[i : i + 1].copy()
        u, s = unstretched[i : i + 1], sliding[i : i + 1]
        terms = statics_terms_kernel(
            q, radius, u, True, pull_only, s, arm_fields, gravity, end_force, end_torque
        )
        fraction = 1.0
        for _ in range(max_iterations):
            Q, energy = terms[7][0], terms[10][0]
            residual = np.abs(Q).max()
            if residual < tolerance or fraction <= 1e-10:
                break
            step = fraction * newton_step(
                terms[8][0], Q, terms[2][0], terms[11][0], terms[12][0], pull_only, fraction < 0.5
            )
            trial_q = q + step
            trial = statics_terms_kernel(
                trial_q, radius, u, True, pull_only, s, arm_fields, gravity, end_force, end_torque
            )
            promised = max(np.dot(Q, step), 0.0)
            close = promised < 1e-9 * (abs(energy) + 1e-3)
            if close or not conservative:
                better = np.abs(trial[7][0]).max() < residual
            else:
                better = trial[10][0] <= energy - 1e-4 * promised
            if better:
                q, terms, fraction = trial_q, trial, 1.0
            else:
                fraction *= 0.5
            iterations_out[i] += 1
        K = terms[8][0]
        q_out[i], stable_out[i] = q[0], np.linalg.eigvalsh(0.5 * (K + K.T))[0] > 0.0
        tensions_out[i], springs_out[i] = terms[5][0], terms[6][0]
        stretch_out[i], residual_out[i] = terms[12][0], np.abs(terms[7][0]).max()
        p_out[i] = terms[0][angles, 0, :3, 3]
    return (
        q_out,
        tensions_out,
        springs_out,
        p_out,
        residual_out,
        iterations_out,
        stable_out,
        stretch_out,
    )


@kernel
def equal_bend_start(unstretched, hole_radius, arm_fields, equal_bend, joint_limit):
    """The start of forward statics for every problem i: one step of the chain-level
    eq. (7) (``cables.segment_bends_from_lengths``) from the straight pose towards the
    equal-bend pose whose cable lengths are the unstretched lengths u_i, clipped to the
    joint limits, (N, 4m): close enough for Newton to start from."""
    n = unstretched.shape[0]
    data = (unstretched, hole_radius, arm_fields, equal_bend)
    bends, _, _ = segment_bends_from_lengths(data, np.zeros((n, equal_bend.shape[1])), 1e-12, 1)
    q = np.empty((n, equal_bend.shape[0]))
    for i in range(n):
        q[i] = equal_bend @ bends[i]
    return np.minimum(np.maximum(q, -joint_limit), joint_limit)


# The largest change of any angle in one Newton step [rad]; longer steps are shortened.
_MAX_STEP_RAD = 0.2


@kernel
def newton_step(K, Q, J_Lc, rate, stretch, pull_only, prefer_plain):
    """A Newton step for Q(q + dq) = 0 that predicts which cables go slack or taut.

    Linearising each cable's stretch, T_c(dq) = rate_c max(stretch_c + J_c dq, 0), the step
    solves Q - K_rest dq - J_Lc^T (T(dq) - T) = 0 with the set of taut cables updated until
    it no longer changes (a semi-smooth Newton step), so that a load that slackens cables
    is taken in one step instead of many refused ones. The symmetric part of the matrix is
    inverted with the absolute values of its eigenvalues (``saddle_free_solve``), so that
    a saddle never turns the step uphill; near a stable equilibrium this is the plain
    Newton step K^-1 Q. Where the predicted set makes the step point uphill in energy, or
    ``prefer_plain`` (after refused steps), the plain step is taken. No angle changes by
    more than _MAX_STEP_RAD.
    """
    plain = saddle_free_solve(K, Q)  # with the cables that are taut now: always downhill
    step = plain
    if pull_only:
        cables, angles = J_Lc.shape
        taut = stretch > 0.0
        K_rest, Q_rest = K.copy(), Q.copy()
        for c in range(cables):
            if taut[c]:
                for a in range(angles):
                    Q_rest[a] += J_Lc[c, a] * rate[c] * stretch[c]
                    for b in range(angles):
                        K_rest[a, b] -= J_Lc[c, a] * rate[c] * J_Lc[c, b]
        for _ in range(2 * cables):
            predicted = stretch + J_Lc @ step > 0.0
            if np.all(predicted == taut):
                break
            taut = predicted
            matrix, rhs = K_rest.copy(), Q_rest.copy()
            for c in range(cables):
                if taut[c]:
                    for a in range(angles):
                        rhs[a] -= J_Lc[c, a] * rate[c] * stretch[c]
                        for b in range(angles):
                            matrix[a, b] += J_Lc[c, a] * rate[c] * J_Lc[c, b]
            step = saddle_free_solve(matrix, rhs)
        if np.dot(Q, step) <= 0.0 or prefer_plain:
            step = plain
    longest = np.abs(step).max()
    return step * min(1.0, _MAX_STEP_RAD / max(longest, 1e-300))


@kernel
def saddle_free_solve(matrix, rhs):
    """|sym(matrix)|^-1 rhs, with eigenvalue magnitudes floored at 1e-6 of the largest:
    a Cholesky solve where the symmetric part is positive definite (the usual case near a
    stable equilibrium), an eigendecomposition otherwise."""
    symmetric = 0.5 * (matrix + matrix.T)
    x = np.empty(rhs.size)
    if cholesky_solve_into(symmetric.copy(), rhs, x):
        return x
    eigenvalues, vectors = np.linalg.eigh(symmetric)
    magnitude = np.abs(eigenvalues)
    floor = 1e-6 * magnitude.max()
    return vectors @ ((vectors.T @ rhs) / np.maximum(magnitude, floor))
