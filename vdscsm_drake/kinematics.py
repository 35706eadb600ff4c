"""Chain kinematics: Table I, eq. (8)-(11), batched over configurations.

Frames (monogram notation, conventions note):
- A, the arm frame: origin at the centre of the first joint (the driving box's exit hole
  plane lies d_A behind it), X along the arm axis in the straight pose, Z "radial" (up in
  the horizontal load tests, gravity along -Z), Y = Z x X.
- D_0 ... D_4m, the D-H frames of Table I. D_0 sits at the first joint centre with x_D0 = X,
  z_D0 = Y (the first pitch axis); theta_i turns about z_{i-1}.
- E, the end frame: at the end point, a distance j beyond the last joint centre, with x along
  the last unit's axis, y its pitch axis and z its yaw axis, so that R_AE = I and
  p_AE = [2 m j, 0, 0] in the straight pose.

Generalised coordinates q = [phi_1, psi_1, ..., phi_2m, psi_2m] (pitch, yaw of each joint;
see ``joint``). Because the crosses are orthogonal (Table I: alpha alternates +-90 deg, 0),
joint k's two D-H rows take (phi_k, psi_k) for odd k and (psi_k, phi_k) for even k; all
signs are +1. Table I's 12 rows are this table for m = 3.

Every function takes q of shape (4m,) or (N, 4m) and returns arrays with the same leading
shape.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from vdscsm_drake.compiled import kernel, writable
from vdscsm_drake.joint import is_yaw_first, universal_joint_transform

if TYPE_CHECKING:
    from vdscsm_drake.arm import Arm

# X_AD0: D_0 at the first joint centre with x_D0 = X_A, y_D0 = -Z_A, z_D0 = Y_A.
X_AD0 = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


@kernel
def dh_link_into(theta, a, cos_alpha, sin_alpha, d, out):
    """eq. (8): writes the D-H transform ^{i}T_{i+1} of one row into ``out`` (4, 4).

    [[c, -lambda s, mu s, a c], [s, lambda c, -mu c, a s], [0, mu, lambda, d], [0, 0, 0, 1]]
    with s, c of theta and mu = sin(alpha), lambda = cos(alpha).
    """
    s, c = np.sin(theta), np.cos(theta)
    out[0, 0], out[0, 1], out[0, 2], out[0, 3] = c, -cos_alpha * s, sin_alpha * s, a * c
    out[1, 0], out[1, 1], out[1, 2], out[1, 3] = s, cos_alpha * c, -sin_alpha * c, a * s
    out[2, 0], out[2, 1], out[2, 2], out[2, 3] = 0.0, sin_alpha, cos_alpha, d
    out[3, 0], out[3, 1], out[3, 2], out[3, 3] = 0.0, 0.0, 0.0, 1.0


@kernel
def _dh_links(theta, a, cos_alpha, sin_alpha, d, out):
    for k in range(theta.size):
        dh_link_into(theta[k], a[k], cos_alpha[k], sin_alpha[k], d[k], out[k])


def dh_link_transform(
    *, theta_rad: np.ndarray, a_m: np.ndarray, alpha_rad: np.ndarray, d_m: np.ndarray
) -> np.ndarray:
    """eq. (8) (``dh_link_into``) for arrays: ^{i}T_{i+1}, shape (*theta.shape, 4, 4), with
    a, alpha and d broadcast to the shape of theta."""
    theta, a, alpha, d = (
        np.array(x, dtype=float).ravel()
        for x in np.broadcast_arrays(theta_rad, a_m, alpha_rad, d_m)
    )
    T = np.empty((theta.size, 4, 4))
    _dh_links(theta, a, np.cos(alpha), np.sin(alpha), d, T)
    return T.reshape(*np.shape(theta_rad), 4, 4)


@dataclass(frozen=True)
class DHTable:
    """Table I for m segments: row i (1-based) is the link from D_{i-1} to D_i."""

    a_m: np.ndarray  # (4m,) link lengths a_i [m]
    alpha_rad: np.ndarray  # (4m,) twists alpha_i [rad]
    d_m: np.ndarray  # (4m,) offsets d_i [m]
    angle_index: np.ndarray  # (4m,) theta_i = q[angle_index[i]]
    row_of_angle: np.ndarray  # (4m,) the inverse permutation: q_k = theta[row_of_angle[k]]
    # (4m, 4) the constants of eq. (8) per row, [a_i, cos(alpha_i), sin(alpha_i), d_i], as
    # the kernels take them.
    link_constants: np.ndarray


def dh_table(*, num_segments: int, joint_pitch_m: float) -> DHTable:
    """Table I generated for m segments with joint pitch j = d_A + d_B.

    Rows alternate (a = 0, alpha = +90 or -90 deg): the proximal shaft of a joint, and
    (a = j, alpha = 0): its distal shaft and the link to the next joint centre. alpha is
    +90 deg at rows 1, 5, 9, ... and -90 deg at rows 3, 7, 11, ... as in the paper's table.
    The cosines of +-90 deg are taken as exactly 0, as the table means them.
    """
    rows = 4 * num_segments
    index = np.arange(rows)
    first_of_joint = index % 2 == 0
    a = np.where(first_of_joint, 0.0, joint_pitch_m)
    quarter_sign = np.where(index % 4 == 0, 1.0, -1.0)
    alpha = np.where(first_of_joint, quarter_sign * 0.5 * np.pi, 0.0)
    d = np.zeros(rows)
    joint = index // 2
    # The proximal shaft's row turns pitch (q[2 joint]) unless the joint is yaw-first.
    pitch_row = first_of_joint != is_yaw_first(joint)
    angle_index = np.where(pitch_row, 2 * joint, 2 * joint + 1)
    return DHTable(
        a_m=a,
        alpha_rad=alpha,
        d_m=d,
        angle_index=angle_index,
        row_of_angle=np.argsort(angle_index),
        link_constants=np.stack(
            [a, np.where(first_of_joint, 0.0, 1.0), np.where(first_of_joint, quarter_sign, 0.0), d],
            axis=1,
        ),
    )


class ChainPose(NamedTuple):
    """Forward kinematics of every D-H frame and of the end, for N configurations.

    ``X_AD_rows[i]`` is the pose X_ADi of D-H frame D_i for every configuration; this
    frame-first layout keeps each configuration's chain on contiguous memory per frame,
    and the properties present the usual configuration-first views without copying.
    """

    X_AD_rows: np.ndarray  # (4m+1, N, 4, 4)

    @property
    def X_AD(self) -> np.ndarray:
        """Poses of D_0 ... D_4m in A, (N, 4m+1, 4, 4)."""
        return self.X_AD_rows.transpose(1, 0, 2, 3)

    @property
    def R_AE(self) -> np.ndarray:
        """End orientation in A, (N, 3, 3): x along the last unit, y its pitch, z its yaw axis."""
        R_AD_end = self.X_AD_rows[-1, :, :3, :3]
        # X_DE turns D_4m by +90 deg about x: x_E = x_D, y_E = z_D, z_E = -y_D.
        return R_AD_end @ R_DE

    @property
    def p_AE(self) -> np.ndarray:
        """End position in A, (N, 3) [m]."""
        return self.X_AD_rows[-1, :, :3, 3]

    @property
    def X_AE(self) -> np.ndarray:
        """End pose in A, (N, 4, 4)."""
        X = self.X_AD_rows[-1].copy()
        X[:, :3, :3] = self.R_AE
        return X

    @property
    def p_AJ(self) -> np.ndarray:
        """Joint centres 1 ... 2m in A (the origins of D_0, D_2, ...), (N, 2m, 3) [m]."""
        return self.X_AD_rows[0:-1:2, :, :3, 3].transpose(1, 0, 2)


@kernel
def chain_poses_into(q_rad, angle_index, link_constants, X_out):
    """eq. (9)-(10): X_out[i, n] = X_AD0 ^0T_1 ... ^{i-1}T_i for configuration q_rad[n],
    X_out (4m+1, N, 4, 4); the last frame is T_end in the arm frame A. ``link_constants``
    is ``DHTable.link_constants``."""
    link = np.empty((4, 4))
    for n in range(q_rad.shape[0]):
        X_out[0, n] = X_AD0
        for i in range(angle_index.size):
            a, cos_alpha, sin_alpha, d = link_constants[i]
            dh_link_into(q_rad[n, angle_index[i]], a, cos_alpha, sin_alpha, d, link)
            before, after = X_out[i, n], X_out[i + 1, n]
            for r in range(3):
                for c in range(4):
                    after[r, c] = (
                        before[r, 0] * link[0, c]
                        + before[r, 1] * link[1, c]
                        + before[r, 2] * link[2, c]
                    )
                after[r, 3] += before[r, 3]
            after[3, 0], after[3, 1], after[3, 2], after[3, 3] = 0.0, 0.0, 0.0, 1.0


def forward_kinematics(*, q_rad: np.ndarray, arm: Arm) -> ChainPose:
    """eq. (9)-(10): T_end = ^0T_1 ^1T_2 ... ^{4m-1}T_{4m} in the arm frame A
    (``chain_poses_into``).

    q is (4m,) or (N, 4m); the pose is always batched (N = 1 for one configuration).
    """
    q = writable(arm.check_angles(q_rad))
    if q.ndim == 1:
        q = q[None]
    X = np.empty((q.shape[1] + 1, q.shape[0], 4, 4))
    chain_poses_into(q, arm.dh.angle_index, arm.dh.link_constants, X)
    return ChainPose(X_AD_rows=X)


@kernel
def chain_jacobian_into(X_AD_rows, row_of_angle, J_out):
    """eq. (11): J_out[n] = J_AE (6, 4m) of configuration n, from the chain poses X_AD_rows
    (4m+1, N, 4, 4). Column q_k is [z; z x (p_AE - o)] for the D-H axis z through o that
    q_k turns about (row ``row_of_angle[k]``)."""
    last = X_AD_rows.shape[0] - 1
    for n in range(X_AD_rows.shape[1]):
        end = X_AD_rows[last, n]
        for k in range(row_of_angle.size):
            frame = X_AD_rows[row_of_angle[k], n]
            zx, zy, zz = frame[0, 2], frame[1, 2], frame[2, 2]
            rx, ry, rz = end[0, 3] - frame[0, 3], end[1, 3] - frame[1, 3], end[2, 3] - frame[2, 3]
            J_out[n, 0, k], J_out[n, 1, k], J_out[n, 2, k] = zx, zy, zz
            J_out[n, 3, k] = zy * rz - zz * ry
            J_out[n, 4, k] = zz * rx - zx * rz
            J_out[n, 5, k] = zx * ry - zy * rx


def geometric_jacobian(*, pose: ChainPose, arm: Arm) -> np.ndarray:
    """eq. (11): J_AE (N, 6, 4m), the end's spatial velocity in A, V_AE = J_AE q_dot
    (``chain_jacobian_into``).

    Rows are [w_AE; v_AE] (Drake's order): angular velocity of E, then the velocity of the
    end point, both expressed in A.
    """
    X = pose.X_AD_rows
    J = np.empty((X.shape[1], 6, arm.num_angles))
    chain_jacobian_into(X, arm.dh.row_of_angle, J)
    return J


# X_DE: the end frame E is the last D-H frame D_4m turned by +90 deg about its x axis.
R_DE = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


# Hole frame H_0 of the driving box's exit in A: z_H = X, x_H = Y, y_H = Z, at x = -d_A.
R_AH0 = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def hole_frames_by_eq2(*, q_rad: np.ndarray, arm: Arm) -> np.ndarray:
    """Poses X_AH_k of the hole frames of the box exit (k = 0) and units 1 ... 2m in A, as
    the product of eq. (2) transforms, (2m + 1, 4, 4) for one configuration q (4m,).

    This is the chain of Fig. 8 written with eq. (2) instead of Table I; the two agree.
    """
    q = arm.check_angles(q_rad).reshape(arm.num_angles)
    X = np.eye(4)
    X[:3, :3] = R_AH0
    X[0, 3] = -arm.d_a_m
    frames = [X]
    for joint in range(arm.num_joints):
        X = X @ universal_joint_transform(
            phi_rad=q[2 * joint],
            psi_rad=q[2 * joint + 1],
            d_a_m=arm.d_a_m,
            d_b_m=arm.d_b_m,
            yaw_first=bool(is_yaw_first(joint)),
        )
        frames.append(X)
    return np.stack(frames)


def unit_centres_of_mass(*, pose: ChainPose, arm: Arm) -> tuple[np.ndarray, np.ndarray]:
    """Centres of mass of units 1 ... 2m: the D-H frames that carry them and their positions
    in A, (N, 2m, 3) [m] (``unit_centres_into``)."""
    X = pose.X_AD_rows
    centres = np.empty((X.shape[1], arm.num_joints, 3))
    unit_centres_into(X, arm.com_fraction, arm.joint_pitch_m, centres)
    return 2 * np.arange(1, arm.num_joints + 1), centres


@kernel
def unit_centres_into(X_AD_rows, com_fraction, joint_pitch, out):
    """out[n, k] = the centre of mass of unit k + 1 in A [m]. Unit k lies between joint
    centres k and k + 1, along the x axis of D-H frame D_{2k} (whose origin is joint
    centre k + 1); its centre of mass is ``com_fraction`` of the pitch from joint centre k.
    """
    back = (1.0 - com_fraction) * joint_pitch
    for n in range(out.shape[0]):
        for k in range(out.shape[1]):
            frame = X_AD_rows[2 * (k + 1), n]
            for axis in range(3):
                out[n, k, axis] = frame[axis, 3] - back * frame[axis, 0]


@kernel
def point_load_terms_into(X_AD_rows, frame_rows, points, forces, torque, row_of_angle, Q, K):
    """Generalized forces of constant forces at points on the chain (eq. 14 and 17: J^T F)
    and their stiffness K = -dQ/dq (the H_H G and H_X F_e terms of eq. 19): Q[n] (4m,)
    [N m] and K[n] (4m, 4m) [N m/rad] in the order of q, for configuration n.

    Args: the chain poses X_AD_rows (4m+1, N, 4, 4); frame_rows (P,), the D-H frame D_i
    that carries each point; points and forces (N, P, 3) in A [m, N]; a constant torque
    (3,) on the end frame, in A [N m].

    For a force f at point p carried past the D-H axis z_b through o_b (b < the row of p's
    frame), with r = p - o_b, Q_b = f . (z_b x r), and d2p/dtheta_a dtheta_b =
    z_a x (z_b x r) for a <= b, so

        -K_ab = z_a . V_b,   V_b = sum_p (z_b x r) x f = sum_p r (z_b . f) - z_b (r . f),

    with K symmetric. A constant torque M on the end frame gives Q_b = z_b . M and
    dQ_b/dtheta_a = (z_a x z_b) . M for a < b, which is not symmetric: such a torque has no
    potential. Rows b are D-H rows; ``row_of_angle`` puts them in the order of q.
    """
    rows = row_of_angle.size
    V = np.empty((rows, 3))
    Q_rows = np.empty(rows)
    for n in range(points.shape[0]):
        for b in range(rows):
            frame = X_AD_rows[b, n]
            zx, zy, zz = frame[0, 2], frame[1, 2], frame[2, 2]
            ox, oy, oz = frame[0, 3], frame[1, 3], frame[2, 3]
            q_b = zx * torque[0] + zy * torque[1] + zz * torque[2]
            vx = vy = vz = 0.0
            for p in range(frame_rows.size):
                if b >= frame_rows[p]:
                    continue
                fx, fy, fz = forces[n, p, 0], forces[n, p, 1], forces[n, p, 2]
                rx, ry, rz = points[n, p, 0] - ox, points[n, p, 1] - oy, points[n, p, 2] - oz
                q_b += (
                    fx * (zy * rz - zz * ry) + fy * (zz * rx - zx * rz) + fz * (zx * ry - zy * rx)
                )
                z_f = zx * fx + zy * fy + zz * fz
                r_f = rx * fx + ry * fy + rz * fz
                vx += rx * z_f - zx * r_f
                vy += ry * z_f - zy * r_f
                vz += rz * z_f - zz * r_f
            Q_rows[b] = q_b
            V[b, 0], V[b, 1], V[b, 2] = vx, vy, vz
        for i in range(rows):
            a = row_of_angle[i]
            Q[n, i] = Q_rows[a]
            z_a = X_AD_rows[a, n]
            for j in range(rows):
                b = row_of_angle[j]
                low, high = (a, b) if a <= b else (b, a)
                z_low = X_AD_rows[low, n]
                k_ab = -(
                    z_low[0, 2] * V[high, 0] + z_low[1, 2] * V[high, 1] + z_low[2, 2] * V[high, 2]
                )
                if a > b:  # the torque's non-symmetric part, K[a, b] for b < a
                    z_b = X_AD_rows[b, n]
                    # z_b . (z_a x M)
                    k_ab -= (
                        z_b[0, 2] * (z_a[1, 2] * torque[2] - z_a[2, 2] * torque[1])
                        + z_b[1, 2] * (z_a[2, 2] * torque[0] - z_a[0, 2] * torque[2])
                        + z_b[2, 2] * (z_a[0, 2] * torque[1] - z_a[1, 2] * torque[0])
                    )
                K[n, i, j] = k_ab
