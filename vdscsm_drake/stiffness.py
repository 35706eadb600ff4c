"""Stiffness (Section III.C, eq. 19-22): joint stiffness, end compliance, end stiffness.

Joint stiffness, eq. (20) and eq. (22) (the paper's simplification):

    K_theta = J_Lc^T K_c J_Lc + J_Ls^T K_s J_Ls,   K_c = diag(E A / l_s),   K_s = k_a I,

with l_s the cable's length from spool to anchor. eq. (19) adds the Hessian terms: the
tension-weighted second derivatives of the cable and spring lengths and the stiffness of
gravity and of the end load; here they come from ``statics.statics_terms``, whose
K = -dQ/dq is exactly the matrix inside eq. (19).

Why the springs are needed: 3m cables cannot constrain 4m angles, so J_Lc^T K_c J_Lc has
rank 3m at most and is singular; there are m bending modes (the two joints of a segment
bending against each other) that leave every cable length unchanged to first order. The
6m springs, three at every joint, give each joint its own stiffness, so J_Ls^T K_s J_Ls
alone is positive definite and so is K_theta.

What eq. (20) drops: a cable under tension T across a pin joint shortens as the joint
bends either way (the span is concave in the joint angle: d2L/dtheta2 = -d_A d_B / j in
the plane of the hole at the straight pose), so T d2L/dq2 is a negative stiffness, the
tendon-driven analogue of a column under compression. It is small against E A / l_s r_c^2
but not against the spring-held bending modes: the tensions that hold the arm against
gravity can soften them by tens of per cent, and at a low enough spring rate buckle them
(hence the default 5000 N/m). ``StiffnessReport.dropped_term_ratio`` measures it as the
largest relative change of joint stiffness in any direction.

End compliance and stiffness: C = J_AE K_theta^-1 J_AE^T (6 x 6, rows [w; v] as in
``kinematics``). The directional stiffness along a unit vector d of the arm frame is
1 / (d^T C_p d) with C_p the translational block (the quantity that eq. 23 measures). In
the straight pose the end cannot move along the arm axis, d^T C_p d = 0 and the stiffness
along X is infinite: it is returned as ``inf``, not as an error. The 6 x 6 end stiffness
K_r is the pseudo-inverse of C, i.e. the inverse on the directions the end can move in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import cable_kinematics, unstretched_lengths_from_payout_m
from vdscsm_drake.kinematics import ChainPose, forward_kinematics, geometric_jacobian
from vdscsm_drake.statics import (
    Loads,
    cable_and_spring_stiffness,
    holding_tensions,
    statics_terms,
)

# The arm frame's X, Y and Z, the directions of the paper's Figs. 12-15.
ARM_AXES = np.eye(3)


def joint_stiffness_eq20(
    *, q_rad: np.ndarray, radius_m: np.ndarray | float, arm: Arm
) -> np.ndarray:
    """eq. (20) with eq. (22): K_theta (N, 4m, 4m) [N m/rad], every cable taut.

    K_c = E A / l_s with l_s = L_c(q), the cable's current length from spool to anchor
    (it differs from the unstretched length by the strain, about 1e-4).
    """
    kin = cable_kinematics(q_rad=q_rad, radius_m=radius_m, arm=arm)
    cable_rate = arm.cable_axial_rigidity_N / kin.cable_lengths_m  # K_c
    return cable_and_spring_stiffness(cables=kin, cable_rate_N_per_m=cable_rate, arm=arm)


def end_compliance(*, K_theta: np.ndarray, pose: ChainPose, arm: Arm) -> np.ndarray:
    """C = J_AE K_theta^-1 J_AE^T (N, 6, 6) at ``pose``: end twist per end wrench, rows
    [w; v], of a joint stiffness K_theta (N, 4m, 4m)."""
    J_AE = geometric_jacobian(pose=pose, arm=arm)
    return J_AE @ np.linalg.solve(K_theta, np.swapaxes(J_AE, 1, 2))


def directional_stiffness_N_per_m(
    *, compliance: np.ndarray, directions: np.ndarray = ARM_AXES
) -> np.ndarray:
    """1 / (d^T C_p d) for each unit direction d (rows of ``directions``), (N, D) [N/m].

    A direction the end cannot move in (|d^T C_p d| below 1e-12 of the largest compliance)
    has infinite stiffness. A negative value means the joint stiffness is not positive
    definite and the end is unstable along d (possible for eq. 19 under load, never for
    eq. 20).
    """
    C_p = compliance[:, 3:, 3:]
    along = np.einsum("di,nij,dj->nd", directions, C_p, directions)
    scale = np.abs(C_p).max(axis=(1, 2), keepdims=True)[:, :, 0]
    rigid = np.abs(along) <= 1e-12 * scale
    with np.errstate(divide="ignore"):
        return np.where(rigid, np.inf, 1.0 / np.where(rigid, 1.0, along))


def end_stiffness(*, compliance: np.ndarray) -> np.ndarray:
    """K_r (N, 6, 6): the pseudo-inverse of C, the stiffness on the directions the end can
    move in (the straight pose cannot move along or twist about its axis)."""
    return np.linalg.pinv(compliance, rcond=1e-10, hermitian=True)


def end_directional_stiffness_N_per_m(
    *, K_theta: np.ndarray, pose: ChainPose, arm: Arm, directions: np.ndarray = ARM_AXES
) -> np.ndarray:
    """The end's stiffness along each direction (rows of ``directions``) of a joint
    stiffness K_theta (N, 4m, 4m) at ``pose``: C = J K_theta^-1 J^T, then 1 / (d^T C_p d),
    (N, D) [N/m]."""
    compliance = end_compliance(K_theta=K_theta, pose=pose, arm=arm)
    return directional_stiffness_N_per_m(compliance=compliance, directions=directions)


def directional_stiffness_eq20(
    *,
    q_rad: np.ndarray,
    radius_m: np.ndarray | float,
    arm: Arm,
    directions: np.ndarray = ARM_AXES,
) -> np.ndarray:
    """eq. (20) directional stiffness along ``directions`` (default X, Y, Z of the arm
    frame), (N, D) [N/m]."""
    return end_directional_stiffness_N_per_m(
        K_theta=joint_stiffness_eq20(q_rad=q_rad, radius_m=radius_m, arm=arm),
        pose=forward_kinematics(q_rad=q_rad, arm=arm),
        arm=arm,
        directions=directions,
    )


@dataclass(frozen=True)
class StiffnessReport:
    """The end stiffness of one pose by eq. (20) and by eq. (19), and how they differ."""

    q_rad: np.ndarray  # (4m,)
    radius_m: float
    cable_tensions_N: np.ndarray  # (3m,) used for the Hessian terms of eq. (19)
    tensions_hold_pose: bool  # whether those tensions hold the pose in equilibrium
    K_theta_eq20: np.ndarray  # (4m, 4m) [N m/rad]
    K_theta_eq19: np.ndarray  # (4m, 4m) [N m/rad]
    end_stiffness_eq20: np.ndarray  # (6, 6) K_r, rows and columns [w; v]
    end_stiffness_eq19: np.ndarray  # (6, 6)
    directional_eq20_N_per_m: np.ndarray  # (3,) along X, Y, Z
    directional_eq19_N_per_m: np.ndarray  # (3,); negative where eq19_stable is False
    # Whether K_theta of eq. (19) is positive definite (its symmetric part): a pose and
    # tensions whose Hessian terms make it indefinite are unstable.
    eq19_stable: bool
    holding_residual_N_m: float  # max |residual| of the tensions used, 0 when given
    # The size of the terms eq. (20) drops: the largest |lambda| of K20^-1 (K19 - K20), i.e.
    # the largest relative change of joint stiffness in any direction of q. (A spectral-norm
    # ratio ||K19 - K20|| / ||K20|| hides them: they act mostly on the soft bending modes
    # that only the springs hold.)
    dropped_term_ratio: float


def stiffness_report(
    *,
    arm: Arm,
    q_rad: np.ndarray,
    radius_m: float,
    loads: Loads,
    cable_tensions_N: np.ndarray | None = None,
    tension_min_N: float = 0.0,
) -> StiffnessReport:
    """eq. (20) and eq. (19) at one pose under ``loads``.

    The Hessian terms of eq. (19) need the cable tensions. Without ``cable_tensions_N``
    they are the tensions that best hold the pose under the loads (``holding_tensions``
    with tensions >= ``tension_min_N``); ``tensions_hold_pose`` and
    ``holding_residual_N_m`` say whether they hold it exactly. eq. (19) away from an
    equilibrium describes no physical state, so read it only where they do. Both equations
    use K_c = E A / L_c(q) for every cable, also for one at zero tension (taken as just
    taut).
    """
    q = arm.check_angles(q_rad).reshape(arm.num_angles)
    held, residual = True, 0.0
    if cable_tensions_N is None:
        holding = holding_tensions(
            arm=arm, q_rad=q, radius_m=radius_m, loads=loads, tension_min_N=tension_min_N
        )
        cable_tensions_N, held = holding.cable_tensions_N, holding.feasible
        residual = float(np.abs(holding.residual_N_m).max())
    terms = statics_terms(
        q_rad=q, radius_m=radius_m, arm=arm, loads=loads, cable_tensions=cable_tensions_N
    )
    K19 = terms.stiffness_N_m_per_rad
    K20 = joint_stiffness_eq20(q_rad=q, radius_m=radius_m, arm=arm)
    C20 = end_compliance(K_theta=K20, pose=terms.pose, arm=arm)
    C19 = end_compliance(K_theta=K19, pose=terms.pose, arm=arm)
    ratio = np.abs(np.linalg.eigvals(np.linalg.solve(K20[0], K19[0] - K20[0]))).max()
    return StiffnessReport(
        q_rad=q,
        radius_m=float(radius_m),
        cable_tensions_N=np.asarray(cable_tensions_N, dtype=float),
        tensions_hold_pose=bool(held),
        K_theta_eq20=K20[0],
        K_theta_eq19=K19[0],
        end_stiffness_eq20=end_stiffness(compliance=C20)[0],
        end_stiffness_eq19=end_stiffness(compliance=0.5 * (C19 + np.swapaxes(C19, 1, 2)))[0],
        directional_eq20_N_per_m=directional_stiffness_N_per_m(compliance=C20)[0],
        directional_eq19_N_per_m=directional_stiffness_N_per_m(compliance=C19)[0],
        eq19_stable=bool(np.linalg.eigvalsh(0.5 * (K19[0] + K19[0].T))[0] > 0.0),
        holding_residual_N_m=residual,
        dropped_term_ratio=float(ratio),
    )


def planar_bend(*, arm: Arm, theta_rad: float) -> np.ndarray:
    """The paper's pose "joint angle theta" (Section IV): every pitch theta, every yaw 0."""
    q = np.zeros(arm.num_angles)
    q[0::2] = theta_rad
    return q


def directional_stiffness_held(
    *,
    arm: Arm,
    q_rad: np.ndarray,
    radius_m: float,
    unstretched_lengths_m: np.ndarray,
    loads: Loads,
) -> np.ndarray:
    """eq. (19) for an arm whose spools are held: directional end stiffness along X, Y, Z
    (3,) [N/m] from K = -dQ/dq of ``statics_terms`` with elastic cables of unstretched
    lengths u, so a taut cable stiffens with E A / u and a slack one not at all, with the
    Hessian terms of its tensions, the springs and the loads. This is what an eq. (23)
    measurement on a held arm sees at an equilibrium."""
    terms = statics_terms(
        q_rad=q_rad,
        radius_m=radius_m,
        arm=arm,
        loads=loads,
        unstretched_lengths_m=unstretched_lengths_m,
    )
    K = terms.stiffness_N_m_per_rad
    symmetric = 0.5 * (K + np.swapaxes(K, 1, 2))
    return end_directional_stiffness_N_per_m(K_theta=symmetric, pose=terms.pose, arm=arm)[0]


def least_held_stiffness_N_m_per_rad(
    *, arm: Arm, q_rad: np.ndarray, payouts_m: np.ndarray, radius_m: float, loads: Loads
) -> float:
    """The least eigenvalue of the symmetric part of K = -dQ/dq (eq. 19) of the arm held by
    spools at these pay-outs [N m/rad]: positive where the held pose is stable."""
    u = unstretched_lengths_from_payout_m(payout_m=payouts_m, arm=arm)
    K = statics_terms(
        q_rad=q_rad, radius_m=radius_m, arm=arm, loads=loads, unstretched_lengths_m=u
    ).stiffness_N_m_per_rad[0]
    return float(np.linalg.eigvalsh(0.5 * (K + K.T))[0])
