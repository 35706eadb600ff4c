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

from vdscsm_drake.arm import Arm
from vdscsm_drake.joint import PseudoInverseSolution, solve_by_pseudo_inverse, span_lengths_at_hole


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
    """Spans of every joint at every cable hole angle, eq. (3)-(6).

    Each joint is evaluated in its own eq. (2) frame (see ``joint``): with angles
    q' = (phi', psi') = ``arm.span_angle_sign`` * q[``arm.span_angle_index``].

    Args:
        q_rad: (N, 4m) joint angles.
        radius_m: corner-block radius, a scalar or (N,) [m].
        second_derivatives: also return the second derivatives.
    Returns:
        lengths (2m, 3m, N) [m] and their derivatives with respect to phi'_j and psi'_j,
        each (2m, 3m, N) [m/rad]; with ``second_derivatives`` also d2/dphi'2,
        d2/dphi'dpsi' and d2/dpsi'2 [m/rad^2]. The layout is configuration-last, so that
        every operation runs over long contiguous rows.
    """
    q_prime = arm.span_angle_sign * q_rad.T[arm.span_angle_index]  # (2, 2m, N)
    return spans_in_joint_frames(
        q_prime_rad=q_prime, radius_m=radius_m, arm=arm, second_derivatives=second_derivatives
    )


def spans_in_joint_frames(
    *,
    q_prime_rad: np.ndarray,
    radius_m: np.ndarray | float,
    arm: Arm,
    holes: slice = slice(None),
    second_derivatives: bool = False,
) -> tuple[np.ndarray, ...]:
    """``joint_spans`` from the joints' own angles q' (2, 2m, N), the Drake plant's
    positions, for the hole columns ``holes`` (all 3m by default; springs use the first 3)."""
    sin, cos = np.sin(q_prime_rad)[:, :, None, :], np.cos(q_prime_rad)[:, :, None, :]
    arm.unit.check_radius(radius_m)
    hole_radius = arm.hole_radius_m(radius_m=radius_m)
    return span_lengths_at_hole(
        sin_phi=sin[0],
        cos_phi=cos[0],
        sin_psi=sin[1],
        cos_psi=cos[1],
        hole_x_m=arm.span_hole_cos[:, holes, None] * hole_radius,
        hole_y_m=arm.span_hole_sin[:, holes, None] * hole_radius,
        d_a_m=arm.d_a_m,
        d_b_m=arm.d_b_m,
        second_derivatives=second_derivatives,
    )


def cable_kinematics(
    *, q_rad: np.ndarray, radius_m: np.ndarray | float, arm: Arm
) -> CableKinematics:
    """L_c, J_Lc (3m x 4m), L_s and J_Ls (6m x 4m) at the given joint angles and radius.

    q is (4m,) or (N, 4m); the results always carry the batch axis (N = 1 for one q).
    """
    q = arm.check_angles(q_rad).reshape(-1, arm.num_angles)
    return assemble_cable_kinematics(*joint_spans(q_rad=q, radius_m=radius_m, arm=arm), arm=arm)


def cable_lengths_m(*, q_rad: np.ndarray, radius_m: float, arm: Arm) -> np.ndarray:
    """L_c alone (N, 3m) [m]: the box length plus the spans of the joints each cable
    crosses, eq. (3)-(5); what a controller needs without the Jacobians."""
    q = arm.check_angles(q_rad).reshape(-1, arm.num_angles)
    return cable_lengths_from_spans(joint_spans(q_rad=q, radius_m=radius_m, arm=arm)[0], arm=arm)


def cable_lengths_from_spans(spans: np.ndarray, *, arm: Arm) -> np.ndarray:
    """(N, 3m) cable lengths from the spans (2m, 3m, N) of ``joint_spans`` or
    ``spans_in_joint_frames``: the box length plus the spans of the joints each crosses."""
    return arm.box_length_m + (spans * arm.cable_crosses_joint[:, :, None]).sum(axis=0).T


def assemble_cable_kinematics(
    spans: np.ndarray, d_phi_prime: np.ndarray, d_psi_prime: np.ndarray, *, arm: Arm
) -> CableKinematics:
    """Cable and spring lengths and Jacobians from the output of ``joint_spans``."""
    joints, cables, n = spans.shape
    crosses = arm.cable_crosses_joint[:, :, None]  # (2m, 3m, 1)
    cable_lengths = cable_lengths_from_spans(spans, arm=arm)
    # q'_j = (q[phi_index_j], sign_j q[psi_index_j]), so dL/dq[phi_index_j] = dL/dphi'_j and
    # dL/dq[psi_index_j] = sign_j dL/dpsi'_j. A cable feels only the joints it crosses.
    phi_index, psi_index = arm.span_angle_index
    d_psi = d_psi_prime * arm.span_angle_sign[1, :, :, None]
    J_Lc = np.empty((n, cables, 2 * joints))
    J_Lc[:, :, phi_index] = (d_phi_prime * crosses).T
    J_Lc[:, :, psi_index] = (d_psi * crosses).T
    # Springs sit at the holes of group 1 (the first three hole angles) of every joint;
    # spring 3j + i depends on joint j only, so J_Ls is block-diagonal.
    spring_lengths = spans[:, :3].transpose(2, 0, 1).reshape(n, 3 * joints)
    J_Ls = np.zeros((n, joints, 3, 2 * joints))
    joint = np.arange(joints)
    J_Ls[:, joint, :, phi_index] = d_phi_prime[:, :3].transpose(0, 2, 1)
    J_Ls[:, joint, :, psi_index] = d_psi[:, :3].transpose(0, 2, 1)
    return CableKinematics(
        cable_lengths_m=cable_lengths,
        J_Lc=J_Lc,
        spring_lengths_m=spring_lengths,
        J_Ls=J_Ls.reshape(n, 3 * joints, 2 * joints),
    )


def tension_hessian(
    *,
    span_second_derivatives: tuple[np.ndarray, np.ndarray, np.ndarray],
    cable_tensions_N: np.ndarray,
    spring_tensions_N: np.ndarray,
    arm: Arm,
) -> np.ndarray:
    """H_Lc^T T_c + H_Ls^T T_s of eq. (19): sum_c T_c d2L_c/dq2 + sum_s T_s d2L_s/dq2.

    Args:
        span_second_derivatives: the last three outputs of ``joint_spans`` with
            ``second_derivatives=True``, each (2m, 3m, N).
        cable_tensions_N: (N, 3m); spring_tensions_N: (N, 6m).
    Returns:
        (N, 4m, 4m) [N m/rad^2 = N m]. Every length is a sum of spans, each of which depends
        on one joint, so the result is block-diagonal with a 2 x 2 block per joint.
    """
    joints = arm.num_joints
    n = cable_tensions_N.shape[0]
    # The tension pulling on each span: the cables that cross the joint, plus the spring
    # that sits over hole i of group 1 (the same hole angle as cable i).
    weight = arm.cable_crosses_joint[:, :, None] * cable_tensions_N.T[None, :, :]
    weight[:, :3] += spring_tensions_N.reshape(n, joints, 3).transpose(1, 2, 0)
    d2_phi, d2_cross, d2_psi = ((weight * d2).sum(axis=1) for d2 in span_second_derivatives)
    phi_index, psi_index = arm.span_angle_index
    psi_sign = arm.span_angle_sign[1, :, 0]
    hessian = np.zeros((n, 2 * joints, 2 * joints))
    hessian[:, phi_index, phi_index] = d2_phi.T
    hessian[:, phi_index, psi_index] = (psi_sign[:, None] * d2_cross).T
    hessian[:, psi_index, phi_index] = (psi_sign[:, None] * d2_cross).T
    hessian[:, psi_index, psi_index] = d2_psi.T  # sign^2 = 1
    return hessian


def straight_cable_lengths_m(*, arm: Arm) -> np.ndarray:
    """Cable lengths in the straight pose: box length plus 2k spans of d_A + d_B, (3m,) [m]."""
    segment = np.repeat(np.arange(1, arm.num_segments + 1), 3)
    return arm.box_length_m + 2 * segment * arm.joint_pitch_m


def unstretched_lengths_from_payout_m(*, payout_m: np.ndarray, arm: Arm) -> np.ndarray:
    """u = straight-pose cable length + pay-out (positive pay-out releases cable) [m]."""
    return straight_cable_lengths_m(arm=arm) + np.asarray(payout_m, dtype=float)


def payouts_from_unstretched_lengths_m(
    *, unstretched_lengths_m: np.ndarray, arm: Arm
) -> np.ndarray:
    """The inverse of ``unstretched_lengths_from_payout_m``: u - straight-pose length [m]."""
    return np.asarray(unstretched_lengths_m, dtype=float) - straight_cable_lengths_m(arm=arm)


def unstretched_lengths_m(
    *, cable_lengths_m: np.ndarray, tension_N: np.ndarray | float, arm: Arm
) -> np.ndarray:
    """u = L / (1 + T / E A): the unstretched length of a cable that tension T stretches to
    length L (the inverse of T = (E A / u) (L - u), ``statics.cable_tensions_N``) [m]."""
    return np.asarray(cable_lengths_m, dtype=float) / (
        1.0 + np.asarray(tension_N, dtype=float) / arm.cable_axial_rigidity_N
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
    lengths2 = np.asarray(cable_lengths_m, dtype=float).reshape(-1, arm.num_cables)
    S = equal_bend_matrix(arm=arm)
    start = np.zeros((lengths2.shape[0], 2 * arm.num_segments))
    if segment_bends_start_rad is not None:
        start[:] = segment_bends_start_rad

    def residual_and_jacobian(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        kin = cable_kinematics(q_rad=x @ S.T, radius_m=radius_m, arm=arm)
        return lengths2 - kin.cable_lengths_m, kin.J_Lc @ S

    solution: PseudoInverseSolution = solve_by_pseudo_inverse(
        residual_and_jacobian,
        x_initial=start,
        tolerance=tolerance_m,
        max_iterations=max_iterations,
    )
    return CableInverse(
        q_rad=solution.x @ S.T,
        iterations=solution.iterations,
        residual_m=solution.residual,
        converged=solution.converged,
    )


def spool_payouts_m(
    *, segment_bends_rad: np.ndarray, radius_m: float, pretension_N: float, arm: Arm
) -> np.ndarray:
    """The spool pay-outs that pose the arm at these segment bends [phi_s, psi_s] (both
    joints of a segment alike) with ``pretension_N`` in every cable, (3m,) [m]: the cable
    lengths L (eq. 3-5) as unstretched lengths u at the pre-tension, as pay-outs."""
    q = equal_bend_matrix(arm=arm) @ np.asarray(segment_bends_rad, dtype=float)
    lengths = cable_lengths_m(q_rad=q, radius_m=radius_m, arm=arm)[0]
    u = unstretched_lengths_m(cable_lengths_m=lengths, tension_N=pretension_N, arm=arm)
    return payouts_from_unstretched_lengths_m(unstretched_lengths_m=u, arm=arm)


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
