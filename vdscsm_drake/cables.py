"""Cables and springs over the whole chain: lengths, J_Lc, J_Ls and the chain-level eq. (7).

Routing (conventions note):
- cable (k, i), k = 1..m, i = 1..3, passes at hole angle beta_{k,i}, runs from its spool
  through the driving box (``box_length_m``), crosses joints 1..2k and is anchored on unit
  2k. Its length is the box length plus the eq. (3)-(5) spans of those joints. Index
  3 (k-1) + (i-1).
- the synchronous variable-diameter mechanism of the box keeps the cable exit at the same
  r_c, so joint 1 (box to unit 1) uses the same r_c as every other joint.
- one axial spring per joint and per hole of group 1 (holes 1-3, Fig. 10b); its length is
  that joint's span at beta_{1,i}. Index 3 (joint - 1) + (i-1), 6m springs in all.

Everything is batched: q of shape (4m,) or (N, 4m), radius a scalar or shape (N,); results
always carry the batch axis (N = 1 for one configuration).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vdscsm_drake.arm import Arm, ArmConstants, joint_own_angles
from vdscsm_drake.compiled import kernel, writable
from vdscsm_drake.errors import InputError
from vdscsm_drake.hole_friction import frictional, span_shares, spool_tension
from vdscsm_drake.joint import STATIONARY_STEP, pseudo_inverse_step, span_at_hole


@dataclass(frozen=True)
class CableKinematics:
    """Lengths and Jacobians of all cables and springs at N configurations."""

    cable_lengths_m: np.ndarray  # (N, 3m) L_c
    J_Lc: np.ndarray  # (N, 3m, 4m) dL_c/dq [m/rad]
    spring_lengths_m: np.ndarray  # (N, 6m) L_s
    J_Ls: np.ndarray  # (N, 6m, 4m) dL_s/dq [m/rad]


def joint_spans(
    *,
    q_rad: np.ndarray,
    radius_m: np.ndarray | float,
    arm: Arm,
    second_derivatives: bool = False,
) -> tuple[np.ndarray, ...]:
    """Spans of every joint at every cable hole angle, eq. (3)-(6) (``cable_kinematics_into``).

    Args:
        q_rad: (N, 4m) joint angles.
        radius_m: corner-block radius, a scalar or (N,) [m].
        second_derivatives: also return the second derivatives.
    Returns:
        lengths (2m, 3m, N) [m] and their derivatives with respect to phi'_j and psi'_j,
        each (2m, 3m, N) [m/rad]; with ``second_derivatives`` also d2/dphi'2,
        d2/dphi'dpsi' and d2/dpsi'2 [m/rad^2].
    """
    q = writable(q_rad)
    buffers = cable_kinematics_buffers(count=q.shape[0], arm=arm)
    cable_kinematics_into(
        q, hole_radii_m(radius_m=radius_m, count=q.shape[0], arm=arm), arm.constants, *buffers
    )
    spans = buffers[0]
    return tuple(spans) if second_derivatives else tuple(spans[:3])


def hole_radii_m(*, radius_m: np.ndarray | float, count: int, arm: Arm) -> np.ndarray:
    """r_c = r - hole inset of every configuration, (count,) [m], for r a scalar or
    (count,) inside the operating range (checked)."""
    arm.unit.check_radius(radius_m)
    radii = np.empty(count)
    radii[:] = arm.hole_radius_m(radius_m=radius_m)
    return radii


def cable_kinematics_buffers(*, count: int, arm: Arm) -> tuple[np.ndarray, ...]:
    """Empty (spans, L_c, J_Lc, L_s, J_Ls) for ``cable_kinematics_into`` at ``count``
    configurations."""
    joints, cables, angles = arm.num_joints, arm.num_cables, arm.num_angles
    return (
        np.empty((6, joints, cables, count)),
        np.empty((count, cables)),
        np.empty((count, cables, angles)),
        np.empty((count, 3 * joints)),
        np.empty((count, 3 * joints, angles)),
    )


@kernel
def cable_kinematics_into(q_rad, hole_radius, arm_fields, spans, L_c, J_Lc, L_s, J_Ls):
    """The spans (``span_table_into``, in the joints' own angles q' = ``span_angle_sign`` *
    q[``span_angle_index``], each joint in its eq. (2) frame, see ``joint``) and L_c, J_Lc,
    L_s, J_Ls (``cable_terms_into``) at configurations q (N, 4m) with hole radii r_c (N,),
    written into the arrays of ``cable_kinematics_buffers``."""
    arm = ArmConstants(*arm_fields)
    n = q_rad.shape[0]
    joints = arm.cable_crosses_joint.shape[0]
    q_prime = np.empty((2, joints, n))
    for i in range(n):
        q_prime[:, :, i] = joint_own_angles(q_rad[i], arm_fields).T
    span_table_into(
        q_prime, hole_radius, arm.span_hole_cos, arm.span_hole_sin, arm.d_a_m, arm.d_b_m, spans
    )
    cable_terms_into(
        spans[0],
        spans[1],
        spans[2],
        arm.span_angle_index,
        arm.span_angle_sign,
        arm.cable_crosses_joint,
        arm.box_length_m,
        L_c,
        J_Lc,
        L_s,
        J_Ls,
    )


@kernel
def cable_kinematics_of(q_rad, hole_radius, arm_fields):
    """``cable_kinematics_into`` into new arrays, for kernels: (spans, L_c, J_Lc, L_s,
    J_Ls)."""
    arm = ArmConstants(*arm_fields)
    n, angles = q_rad.shape
    joints, cables = arm.cable_crosses_joint.shape
    spans, L_c = np.empty((6, joints, cables, n)), np.empty((n, cables))
    J_Lc, L_s = np.empty((n, cables, angles)), np.empty((n, 3 * joints))
    J_Ls = np.empty((n, 3 * joints, angles))
    cable_kinematics_into(q_rad, hole_radius, arm_fields, spans, L_c, J_Lc, L_s, J_Ls)
    return spans, L_c, J_Lc, L_s, J_Ls


@kernel
def span_table_into(q_prime, hole_radius, hole_cos, hole_sin, d_a, d_b, out):
    """eq. (3)-(6) of every joint j at every hole column h for every configuration n:
    out[:, j, h, n] = ``span_at_hole`` at the joint's own angles q'[:, j, n] and the hole
    at r_c [cos, sin] of beta'_{j,h} (``Arm.span_hole_cos``, ``span_hole_sin``)."""
    for n in range(q_prime.shape[2]):
        for j in range(q_prime.shape[1]):
            sf, cf = np.sin(q_prime[0, j, n]), np.cos(q_prime[0, j, n])
            ss, cs = np.sin(q_prime[1, j, n]), np.cos(q_prime[1, j, n])
            for h in range(hole_cos.shape[1]):
                terms = span_at_hole(
                    sf,
                    cf,
                    ss,
                    cs,
                    hole_cos[j, h] * hole_radius[n],
                    hole_sin[j, h] * hole_radius[n],
                    d_a,
                    d_b,
                )
                for t in range(6):
                    out[t, j, h, n] = terms[t]


def cable_kinematics(
    *, q_rad: np.ndarray, radius_m: np.ndarray | float, arm: Arm
) -> CableKinematics:
    """L_c, J_Lc (3m x 4m), L_s and J_Ls (6m x 4m) at the given joint angles and radius
    (``cable_kinematics_into``).

    q is (4m,) or (N, 4m); the results always carry the batch axis (N = 1 for one q).
    """
    q = writable(arm.check_angles(q_rad)).reshape(-1, arm.num_angles)
    hole_radius = hole_radii_m(radius_m=radius_m, count=q.shape[0], arm=arm)
    buffers = cable_kinematics_buffers(count=q.shape[0], arm=arm)
    cable_kinematics_into(q, hole_radius, arm.constants, *buffers)
    _, L_c, J_Lc, L_s, J_Ls = buffers
    return CableKinematics(cable_lengths_m=L_c, J_Lc=J_Lc, spring_lengths_m=L_s, J_Ls=J_Ls)


def cable_lengths_m(*, q_rad: np.ndarray, radius_m: float, arm: Arm) -> np.ndarray:
    """L_c alone (N, 3m) [m]: the box length plus the spans of the joints each cable
    crosses, eq. (3)-(5); what a controller needs without the Jacobians."""
    q = arm.check_angles(q_rad).reshape(-1, arm.num_angles)
    return cable_kinematics(q_rad=q, radius_m=radius_m, arm=arm).cable_lengths_m


@kernel
def cable_terms_into(
    spans, d_phi, d_psi, angle_index, angle_sign, crosses, box_length, L_c, J_Lc, L_s, J_Ls
):
    """L_c, J_Lc, L_s and J_Ls of configuration n from the joint spans (2m, 3m, N) and
    their derivatives in the joints' own angles.

    A cable's length is the box length plus the spans of the joints it crosses
    (``crosses``); q'_j = (q[phi_index_j], sign_j q[psi_index_j]), so dL/dq[phi_index_j] =
    dL/dphi'_j and dL/dq[psi_index_j] = sign_j dL/dpsi'_j. Spring 3j + i sits at hole i of
    group 1 of joint j and depends on that joint only (J_Ls is block-diagonal).
    """
    joints, cables = spans.shape[0], spans.shape[1]
    for n in range(spans.shape[2]):
        J_Lc[n] = 0.0
        J_Ls[n] = 0.0
        for c in range(cables):
            length = box_length
            for j in range(joints):
                if crosses[j, c] != 0.0:
                    length += spans[j, c, n]
                    J_Lc[n, c, angle_index[0, j]] = d_phi[j, c, n]
                    J_Lc[n, c, angle_index[1, j]] = angle_sign[1, j, 0] * d_psi[j, c, n]
            L_c[n, c] = length
        for j in range(joints):
            for i in range(3):
                L_s[n, 3 * j + i] = spans[j, i, n]
                J_Ls[n, 3 * j + i, angle_index[0, j]] = d_phi[j, i, n]
                J_Ls[n, 3 * j + i, angle_index[1, j]] = angle_sign[1, j, 0] * d_psi[j, i, n]


def tension_hessian(
    *,
    span_second_derivatives: tuple[np.ndarray, np.ndarray, np.ndarray],
    cable_tensions_N: np.ndarray,
    spring_tensions_N: np.ndarray,
    arm: Arm,
) -> np.ndarray:
    """H_Lc^T T_c + H_Ls^T T_s of eq. (19): sum_c T_c d2L_c/dq2 + sum_s T_s d2L_s/dq2
    (``tension_hessian_into``).

    Args:
        span_second_derivatives: the last three outputs of ``joint_spans`` with
            ``second_derivatives=True``, each (2m, 3m, N).
        cable_tensions_N: (N, 3m); spring_tensions_N: (N, 6m).
    Returns:
        (N, 4m, 4m) [N m/rad^2 = N m].
    """
    d2_phi, d2_cross, d2_psi = (writable(d2) for d2 in span_second_derivatives)
    n = d2_phi.shape[2]
    hessian = np.empty((n, arm.num_angles, arm.num_angles))
    tension_hessian_into(
        d2_phi,
        d2_cross,
        d2_psi,
        writable(np.broadcast_to(cable_tensions_N, (n, arm.num_cables))),
        writable(np.broadcast_to(spring_tensions_N, (n, arm.num_springs))),
        arm.span_angle_index,
        arm.span_angle_sign,
        arm.cable_crosses_joint,
        hessian,
    )
    return hessian


@kernel
def tension_hessian_into(
    d2_phi, d2_cross, d2_psi, cable_tensions, spring_tensions, angle_index, angle_sign, crosses, out
):
    """out[n] = sum_c T_c d2L_c/dq2 + sum_s T_s d2L_s/dq2 for configuration n. Every length
    is a sum of spans, each of which depends on one joint, so the result is block-diagonal
    with a 2 x 2 block per joint; the tension pulling on a span is that of the cables that
    cross the joint, plus the spring over hole i of group 1 (the hole angle of cable i)."""
    joints, cables = d2_phi.shape[0], d2_phi.shape[1]
    for n in range(d2_phi.shape[2]):
        out[n] = 0.0
        for j in range(joints):
            a, b, sign = angle_index[0, j], angle_index[1, j], angle_sign[1, j, 0]
            h_aa = h_ab = h_bb = 0.0
            for c in range(cables):
                weight = crosses[j, c] * cable_tensions[n, c]
                if c < 3:
                    weight += spring_tensions[n, 3 * j + c]
                h_aa += weight * d2_phi[j, c, n]
                h_ab += weight * d2_cross[j, c, n]
                h_bb += weight * d2_psi[j, c, n]
            out[n, a, a] = h_aa
            out[n, a, b] = out[n, b, a] = sign * h_ab
            out[n, b, b] = h_bb  # sign^2 = 1


@kernel
def cable_tension(length, unstretched_length, axial_rigidity, pull_only):
    """An elastic cable of unstretched length u stretched to L: T = (E A / u) (L - u) and
    dT/dL = E A / u, both 0 where it is slack (L <= u) if it only pulls [N, N/m]."""
    rate = axial_rigidity / unstretched_length
    stretch = length - unstretched_length
    if pull_only and not stretch > 0.0:  # slack (a NaN stretch too, as numpy's where)
        return 0.0, 0.0
    return rate * stretch, rate


@kernel
def spring_tension(length, stiffness, free_length, preload):
    """eq. (16), axial part: T_a = k_a (L_s - (d_A + d_B)) - preload, positive in tension,
    for a spring whose free length between the units is the joint pitch [N]."""
    return stiffness * (length - free_length) - preload


@kernel
def chain_forces_into(
    q_prime,
    v_prime,
    hole_radius,
    unstretched_lengths,
    cable_damping,
    sliding,
    arm_fields,
    tensions,
    cable_force,
    spring_lengths,
    spring_forces,
    spring_force,
):
    """One evaluation of every cable and spring on the Drake plant, in its joint angles q'
    (2m, 2) and rates v' (2m, 2) (the plant's positions and velocities, joint by joint),
    with the holes at r_c, for the arm ``arm_fields`` (``Arm.constants``).

    Cable c: its length L (box plus the spans it crosses, eq. 3-5) and ``cable_tension``
    at its unstretched length u, plus the damping c dL/dt while taut, never pushing:
    T = max(T_elastic + c dL/dt, 0) where T_elastic > 0, else 0. With hole friction
    (mu > 0) the span of joint j carries T r_j (``hole_friction.span_shares``, the cables
    sliding with ``sliding`` (3m,)) and T_elastic is divided by the mean ratio w
    (``hole_friction``). Spring 3j + i:
    joint j's span at hole i of group 1 and ``spring_tension``. Writes the spool tensions
    (3m,) [N], the cables' generalized force -sum_j T r_j dl_j/dq' (2m, 2) [N m], the
    spring lengths and forces (6m,) [m, N] and the springs' generalized force
    -J_Ls^T T_s (2m, 2) [N m].
    """
    arm = ArmConstants(*arm_fields)
    crosses, hole_cos, hole_sin = arm.cable_crosses_joint, arm.span_hole_cos, arm.span_hole_sin
    d_a, d_b = arm.d_a_m, arm.d_b_m
    joints, cables = crosses.shape[0], crosses.shape[1]
    terms = np.empty((joints, cables, 3))
    for j in range(joints):
        sf, cf = np.sin(q_prime[j, 0]), np.cos(q_prime[j, 0])
        ss, cs = np.sin(q_prime[j, 1]), np.cos(q_prime[j, 1])
        for h in range(cables):
            length, d_phi, d_psi, _, _, _ = span_at_hole(
                sf, cf, ss, cs, hole_cos[j, h] * hole_radius, hole_sin[j, h] * hole_radius, d_a, d_b
            )
            terms[j, h, 0], terms[j, h, 1], terms[j, h, 2] = length, d_phi, d_psi
    with_friction = frictional(arm_fields, sliding)
    shares = crosses
    if with_friction:
        shares, _ = span_shares(q_prime, hole_radius, sliding, arm_fields, False)
    cable_force[:] = 0.0
    for c in range(cables):
        length, rate_of_length, weighted = arm.box_length_m, 0.0, arm.box_length_m
        for j in range(joints):
            if crosses[j, c] != 0.0:
                length += terms[j, c, 0]
                rate_of_length += terms[j, c, 1] * v_prime[j, 0] + terms[j, c, 2] * v_prime[j, 1]
                weighted += shares[j, c] * terms[j, c, 0]
        tension, _ = cable_tension(length, unstretched_lengths[c], arm.cable_axial_rigidity_N, True)
        if with_friction:
            tension = spool_tension(tension, length, weighted)
        if tension > 0.0:
            tension = max(tension + cable_damping * rate_of_length, 0.0)
        tensions[c] = tension
        for j in range(joints):
            if crosses[j, c] != 0.0:
                cable_force[j, 0] -= tension * shares[j, c] * terms[j, c, 1]
                cable_force[j, 1] -= tension * shares[j, c] * terms[j, c, 2]
    pitch = d_a + d_b
    for j in range(joints):
        spring_force[j, 0] = spring_force[j, 1] = 0.0
        for i in range(3):
            force = spring_tension(
                terms[j, i, 0], arm.spring_stiffness_N_per_m, pitch, arm.spring_preload_N
            )
            spring_lengths[3 * j + i], spring_forces[3 * j + i] = terms[j, i, 0], force
            spring_force[j, 0] -= force * terms[j, i, 1]
            spring_force[j, 1] -= force * terms[j, i, 2]


def straight_cable_lengths_m(*, arm: Arm) -> np.ndarray:
    """Cable lengths in the straight pose: box length plus 2k spans of d_A + d_B, (3m,) [m]."""
    segment = np.repeat(np.arange(1, arm.num_segments + 1), 3)
    return arm.box_length_m + 2 * segment * arm.joint_pitch_m


@kernel
def unstretched_length_from_payout(payout, straight_length):
    """u = straight-pose cable length + pay-out (positive pay-out releases cable) [m];
    scalars or arrays."""
    return straight_length + payout


@kernel
def unstretched_length(length, tension, axial_rigidity):
    """u = L / (1 + T / E A): the unstretched length of a cable that tension T stretches to
    length L (the inverse of T = (E A / u) (L - u), ``cable_tension``) [m]; scalars or
    arrays."""
    return length / (1.0 + tension / axial_rigidity)


def unstretched_lengths_from_payout_m(*, payout_m: np.ndarray, arm: Arm) -> np.ndarray:
    """u = straight-pose cable length + pay-out [m] (``unstretched_length_from_payout``)."""
    shape = np.broadcast_shapes(np.shape(payout_m), (arm.num_cables,))
    return unstretched_length_from_payout(
        writable(np.broadcast_to(payout_m, shape)), straight_cable_lengths_m(arm=arm)
    )


def unstretched_lengths_m(
    *, cable_lengths_m: np.ndarray, tension_N: np.ndarray | float, arm: Arm
) -> np.ndarray:
    """u = L / (1 + T / E A) for arrays (``unstretched_length``) [m]."""
    return unstretched_length(
        np.asarray(cable_lengths_m, dtype=float),
        np.asarray(tension_N, dtype=float),
        float(arm.cable_axial_rigidity_N),
    )


def stretched_lengths_m(
    *, unstretched_lengths_m: np.ndarray, tension_N: np.ndarray | float, arm: Arm
) -> np.ndarray:
    """L = u (1 + T / E A), the inverse of ``unstretched_lengths_m`` [m]."""
    return np.asarray(unstretched_lengths_m, dtype=float) * (
        1.0 + np.asarray(tension_N, dtype=float) / arm.cable_axial_rigidity_N
    )


def equal_bend_matrix(*, arm: Arm) -> np.ndarray:
    """S (4m x 2m): q = S x gives both joints of segment s the angles (phi_s, psi_s) of x."""
    S = np.zeros((arm.num_angles, 2 * arm.num_segments))
    for joint in range(arm.num_joints):
        segment = joint // 2
        S[2 * joint, 2 * segment] = 1.0
        S[2 * joint + 1, 2 * segment + 1] = 1.0
    return S


@dataclass(frozen=True)
class CableInverse:
    """Joint angles from cable lengths (the chain-level eq. 7), batched like the lengths."""

    q_rad: np.ndarray  # (N, 4m), equal bend in the two joints of each segment
    iterations: np.ndarray
    residual_m: np.ndarray  # norm of the cable-length error at q
    converged: np.ndarray


def joint_angles_from_cable_lengths(
    *,
    cable_lengths_m: np.ndarray,
    radius_m: np.ndarray | float,
    arm: Arm,
    tolerance_m: float = 1e-12,
    max_iterations: int = 50,
    segment_bends_start_rad: np.ndarray | None = None,
) -> CableInverse:
    """eq. (7) over the chain: the angles whose cable lengths are ``cable_lengths_m``.

    3m cable lengths cannot fix 4m angles, so this assumes the two joints of a segment bend
    equally (they are driven by the same cables); the 2m segment angles are then found by
    iterating with the pseudo-inverse of J_Lc S (3m x 2m), from straight or from
    ``segment_bends_start_rad`` (2m, e.g. the last answer when tracking a moving arm). A
    set of lengths that no such pose produces is reported with ``converged = False`` and
    its residual.
    """
    lengths = writable(np.asarray(cable_lengths_m, dtype=float).reshape(-1, arm.num_cables))
    S = equal_bend_matrix(arm=arm)
    start = np.zeros((lengths.shape[0], 2 * arm.num_segments))
    if segment_bends_start_rad is not None:
        start[:] = segment_bends_start_rad
    data = (
        lengths,
        hole_radii_m(radius_m=radius_m, count=lengths.shape[0], arm=arm),
        arm.constants,
        S,
    )
    x, iterations, residual = segment_bends_from_lengths(
        data, start, float(tolerance_m), int(max_iterations)
    )
    return CableInverse(
        q_rad=x @ S.T, iterations=iterations, residual_m=residual, converged=residual < tolerance_m
    )


@kernel
def segment_bends_from_lengths(data, x_start, tolerance, max_iterations):
    """The chain-level eq. (7) for every problem i: ``joint.pseudo_inverse_step`` until the
    cable-length error is below tolerance or the step vanishes (a least-squares point that
    no step improves). Returns x (N, 2m), the iterations (N,) and the error norms (N,)."""
    n = x_start.shape[0]
    x, iterations, residual = x_start.copy(), np.zeros(n, dtype=np.int64), np.empty(n)
    for i in range(n):
        for _ in range(max_iterations + 1):
            error, jacobian = _cable_length_residual(x[i], data, i)
            residual[i] = np.sqrt(np.dot(error, error))
            if not residual[i] >= tolerance or iterations[i] == max_iterations:
                break  # inside tolerance, or NaN (not converged either way)
            iterations[i] += 1
            if pseudo_inverse_step(x[i], error, jacobian) <= STATIONARY_STEP:
                error, jacobian = _cable_length_residual(x[i], data, i)
                residual[i] = np.sqrt(np.dot(error, error))
                break
    return x, iterations, residual


@kernel
def _cable_length_residual(x, data, i):
    """The chain-level eq. (7) for problem i: (L_i - L_c(S x), J_Lc S) at the equal-bend
    pose q = S x."""
    lengths, hole_radius, arm_fields, S = data
    q = (S @ x).reshape(1, -1)
    _, L_c, J_Lc, _, _ = cable_kinematics_of(q, hole_radius[i : i + 1], arm_fields)
    return lengths[i] - L_c[0], J_Lc[0] @ S


def spool_payouts_m(
    *, segment_bends_rad: np.ndarray, radius_m: float, pretension_N: float, arm: Arm
) -> np.ndarray:
    """The spool pay-outs that pose the arm at these segment bends [phi_s, psi_s] (both
    joints of a segment alike) with ``pretension_N`` in every cable, (3m,) [m]
    (``payouts_at_bends_into``)."""
    arm.unit.check_radius(radius_m)
    payouts = np.empty(arm.num_cables)
    payouts_at_bends_into(
        writable(segment_bends_rad),
        float(arm.hole_radius_m(radius_m=radius_m)),
        float(pretension_N),
        equal_bend_matrix(arm=arm),
        straight_cable_lengths_m(arm=arm),
        arm.constants,
        payouts,
    )
    return payouts


def payouts_at_pose_m(
    *, q_rad: np.ndarray, cable_tensions_N: np.ndarray, radius_m: float, arm: Arm
) -> np.ndarray:
    """The spool pay-outs whose cables, stretched to their lengths at q (4m,) (eq. 3-5),
    carry these tensions (3m,): u = L(q) / (1 + T / E A), pay-out = u - straight-pose
    length, (3m,) [m] (``payouts_at_pose_into``)."""
    q = arm.check_angles(q_rad)
    tensions = np.asarray(cable_tensions_N, dtype=float)
    for name, value, size in (
        ("q_rad", q, arm.num_angles),
        ("cable_tensions_N", tensions, arm.num_cables),
    ):
        if value.shape != (size,):
            raise InputError(f"{name} has shape {value.shape}: expected ({size},), one pose")
    arm.unit.check_radius(radius_m)
    payouts = np.empty(arm.num_cables)
    payouts_at_pose_into(
        writable(q).reshape(1, arm.num_angles),
        float(arm.hole_radius_m(radius_m=radius_m)),
        writable(tensions),
        straight_cable_lengths_m(arm=arm),
        arm.constants,
        payouts,
    )
    return payouts


@kernel
def payouts_at_bends_into(
    bends, hole_radius, pretension, equal_bend, straight_lengths, arm_fields, payouts
):
    """The pay-outs (3m) that pose the arm at the segment bends (2m), q = S bends
    (``equal_bend_matrix``), with holes at r_c and the pre-tension in every cable
    (``payouts_at_pose_into``)."""
    q = (equal_bend @ bends).reshape(1, -1)
    tensions = np.full(payouts.shape[0], pretension)
    payouts_at_pose_into(q, hole_radius, tensions, straight_lengths, arm_fields, payouts)


@kernel
def payouts_at_pose_into(q, hole_radius, tensions, straight_lengths, arm_fields, payouts):
    """The pay-outs (3m) whose cables, stretched to their lengths at q (1, 4m) (eq. 3-5)
    with holes at r_c, carry the tensions (3m): those lengths L as unstretched lengths u at
    the tensions (``unstretched_length``), less the straight-pose lengths (the inverse of
    ``unstretched_length_from_payout``)."""
    arm = ArmConstants(*arm_fields)
    _, L_c, _, _, _ = cable_kinematics_of(q, np.full(1, hole_radius), arm_fields)
    for c in range(L_c.shape[1]):
        u = unstretched_length(L_c[0, c], tensions[c], arm.cable_axial_rigidity_N)
        payouts[c] = u - straight_lengths[c]


def joint_angles_from_payouts(
    *,
    payouts_m: np.ndarray,
    radius_m: float,
    pretension_N: float,
    arm: Arm,
    segment_bends_start_rad: np.ndarray | None = None,
) -> CableInverse:
    """The inverse of ``spool_payouts_m``: the equal-bend pose whose cables, stretched by
    ``pretension_N``, take these pay-outs (``joint_angles_from_cable_lengths``)."""
    lengths = stretched_lengths_m(
        unstretched_lengths_m=unstretched_lengths_from_payout_m(payout_m=payouts_m, arm=arm),
        tension_N=pretension_N,
        arm=arm,
    )
    return joint_angles_from_cable_lengths(
        cable_lengths_m=lengths,
        radius_m=radius_m,
        arm=arm,
        segment_bends_start_rad=segment_bends_start_rad,
    )
