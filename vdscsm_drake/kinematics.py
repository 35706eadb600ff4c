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

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vdscsm_drake.joint import is_yaw_first, universal_joint_transform

if TYPE_CHECKING:
    from vdscsm_drake.arm import Arm

# X_AD0: D_0 at the first joint centre with x_D0 = X_A, y_D0 = -Z_A, z_D0 = Y_A.
X_AD0 = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


def dh_link_transform(
    *, theta_rad: np.ndarray, a_m: np.ndarray, alpha_rad: np.ndarray, d_m: np.ndarray
) -> np.ndarray:
    """eq. (8): the D-H transform ^{i}T_{i+1}, shape (*theta.shape, 4, 4).

    [[c, -lambda s, mu s, a c], [s, lambda c, -mu c, a s], [0, mu, lambda, d], [0, 0, 0, 1]]
    with s, c of theta and mu = sin(alpha), lambda = cos(alpha); a, alpha and d broadcast
    to the shape of theta.
    """
    theta = np.asarray(theta_rad, dtype=float)
    s, c = np.sin(theta), np.cos(theta)
    mu, lam = np.sin(alpha_rad), np.cos(alpha_rad)
    T = np.empty((*theta.shape, 4, 4))  # every entry is written below
    T[..., 0, 0] = c
    T[..., 0, 1] = -lam * s
    T[..., 0, 2] = mu * s
    T[..., 0, 3] = a_m * c
    T[..., 1, 0] = s
    T[..., 1, 1] = lam * c
    T[..., 1, 2] = -mu * c
    T[..., 1, 3] = a_m * s
    T[..., 2, 0] = 0.0
    T[..., 2, 1] = mu
    T[..., 2, 2] = lam
    T[..., 2, 3] = d_m
    T[..., 3, :3] = 0.0
    T[..., 3, 3] = 1.0
    return T


@dataclass(frozen=True)
class DHTable:
    """Table I for m segments: row i (1-based) is the link from D_{i-1} to D_i."""

    a_m: np.ndarray  # (4m,) link lengths a_i [m]
    alpha_rad: np.ndarray  # (4m,) twists alpha_i [rad]
    d_m: np.ndarray  # (4m,) offsets d_i [m]
    angle_index: np.ndarray  # (4m,) theta_i = q[angle_index[i]]
    row_of_angle: np.ndarray  # (4m,) the inverse permutation: q_k = theta[row_of_angle[k]]
    # eq. (8) is affine in (cos theta, sin theta): vec(T_i) = [cos, sin, 1] @ link_basis[i],
    # with link_basis (4m, 3, 16) taken from eq. (8) itself at theta = 0, pi/2 and pi.
    link_basis: np.ndarray


def dh_table(*, num_segments: int, joint_pitch_m: float) -> DHTable:
    """Table I generated for m segments with joint pitch j = d_A + d_B.

    Rows alternate (a = 0, alpha = +90 or -90 deg): the proximal shaft of a joint, and
    (a = j, alpha = 0): its distal shaft and the link to the next joint centre. alpha is
    +90 deg at rows 1, 5, 9, ... and -90 deg at rows 3, 7, 11, ... as in the paper's table.
    """
    rows = 4 * num_segments
    index = np.arange(rows)
    first_of_joint = index % 2 == 0
    a = np.where(first_of_joint, 0.0, joint_pitch_m)
    alpha = np.where(first_of_joint, np.where(index % 4 == 0, 0.5 * np.pi, -0.5 * np.pi), 0.0)
    d = np.zeros(rows)
    joint = index // 2
    # The proximal shaft's row turns pitch (q[2 joint]) unless the joint is yaw-first.
    pitch_row = first_of_joint != is_yaw_first(joint)
    angle_index = np.where(pitch_row, 2 * joint, 2 * joint + 1)

    def link_at(theta: float) -> np.ndarray:
        T = dh_link_transform(theta_rad=np.full(rows, theta), a_m=a, alpha_rad=alpha, d_m=d)
        return T.reshape(rows, 16)

    at_zero, at_quarter, at_half = link_at(0.0), link_at(0.5 * np.pi), link_at(np.pi)
    constant = 0.5 * (at_zero + at_half)
    return DHTable(
        a_m=a,
        alpha_rad=alpha,
        d_m=d,
        angle_index=angle_index,
        row_of_angle=np.argsort(angle_index),
        link_basis=np.stack([at_zero - constant, at_quarter - constant, constant], axis=1),
    )


@dataclass(frozen=True)
class ChainPose:
    """Forward kinematics of every D-H frame and of the end, for N configurations.

    ``X_AD_rows[i]`` is the pose X_ADi of D-H frame D_i for every configuration; this
    frame-first layout keeps each matrix product on contiguous memory, and the properties
    present the usual configuration-first views without copying.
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


def forward_kinematics(*, q_rad: np.ndarray, arm: Arm) -> ChainPose:
    """eq. (9)-(10): T_end = ^0T_1 ^1T_2 ... ^{4m-1}T_{4m} in the arm frame A.

    q is (4m,) or (N, 4m); the pose is always batched (N = 1 for one configuration).
    """
    q = arm.check_angles(q_rad)
    table = arm.dh
    theta = q.reshape(-1, q.shape[-1]).T[table.angle_index]  # (4m, N), contiguous
    basis = np.stack([np.cos(theta), np.sin(theta), np.ones_like(theta)], axis=-1)
    links = (basis @ table.link_basis).reshape(*theta.shape, 4, 4)  # eq. (8) for every row
    rows, n = theta.shape
    X = np.empty((rows + 1, n, 4, 4))
    X[0] = X_AD0
    for i in range(rows):
        np.matmul(X[i], links[i], out=X[i + 1])
    return ChainPose(X_AD_rows=X)


def geometric_jacobian(*, pose: ChainPose, arm: Arm) -> np.ndarray:
    """eq. (11): J_AE (N, 6, 4m), the end's spatial velocity in A, V_AE = J_AE q_dot.

    Rows are [w_AE; v_AE] (Drake's order): angular velocity of E, then the velocity of the
    end point, both expressed in A. Column q_k is [z; z x (p_AE - o)] for the D-H axis z
    through o that q_k turns about.
    """
    X = pose.X_AD_rows
    z = X[:-1, :, :3, 2]  # (4m, N, 3): the axis of D-H row i
    lever = X[-1, :, :3, 3] - X[:-1, :, :3, 3]
    J_rows = np.concatenate([z, _cross(z, lever)], axis=2)  # (4m, N, 6)
    return J_rows[arm.dh.row_of_angle].transpose(1, 2, 0)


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
    in A, (N, 2m, 3) [m].

    Unit k lies between joint centres k and k + 1, along the x axis of D-H frame D_{2k}
    (whose origin is joint centre k + 1); its centre of mass is ``arm.com_fraction`` of the
    pitch from joint centre k.
    """
    rows = 2 * np.arange(1, arm.num_joints + 1)
    X = pose.X_AD_rows[rows]  # (2m, N, 4, 4)
    back = (1.0 - arm.com_fraction) * arm.joint_pitch_m
    return rows, (X[..., :3, 3] - back * X[..., :3, 0]).transpose(1, 0, 2)


def external_load_terms(
    *,
    pose: ChainPose,
    arm: Arm,
    frame_rows: np.ndarray,
    points_A_m: np.ndarray,
    forces_A_N: np.ndarray,
    end_torque_A_N_m: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Generalized forces of constant forces at points on the chain (eq. 14 and 17: J^T F)
    and their stiffness K = -dQ/dq (the H_H G and H_X F_e terms of eq. 19).

    Args:
        frame_rows: (P,) the D-H frame D_i that carries each point.
        points_A_m: (N, P, 3) the points in A [m].
        forces_A_N: (N, P, 3) or broadcastable, the force on each point, in A [N].
        end_torque_A_N_m: optional (3,) constant torque on the end frame, in A [N m].

    For a force f at point p carried past the D-H axis z_b through o_b, with r = p - o_b,
    Q_b = f . (z_b x r), and d2p/dtheta_a dtheta_b = z_a x (z_b x r) for a <= b, so

        -K_ab = z_a . V_b,   V_b = sum_p (z_b x r) x f = sum_p r (z_b . f) - z_b (r . f),

    with K symmetric. A constant torque M on the end frame gives Q_b = z_b . M and
    dQ_b/dtheta_a = (z_a x z_b) . M for a < b, which is not symmetric: such a torque has no
    potential.

    Returns Q (N, 4m) [N m] and K (N, 4m, 4m) [N m/rad], in the order of q.
    """
    X = pose.X_AD_rows
    z = X[:-1, :, :3, 2].transpose(1, 0, 2)  # (N, R, 3): axis of D-H row b
    o = X[:-1, :, :3, 3].transpose(1, 0, 2)  # (N, R, 3): a point on that axis
    rows = z.shape[1]
    forces = np.broadcast_to(forces_A_N, points_A_m.shape)[:, :, None, :]  # (N, P, 1, 3)
    carried = _carried(rows, tuple(int(row) for row in frame_rows))  # (P, R, 1)
    lever = (points_A_m[:, :, None, :] - o[:, None, :, :]) * carried  # (N, P, R, 3)
    z_p = z[:, None, :, :]
    Q = (_cross(z_p, lever) * forces).sum(axis=(1, 3))
    V = (lever * (z_p * forces).sum(axis=3, keepdims=True)).sum(axis=1) - z * (
        (lever * forces).sum(axis=(1, 3))
    )[:, :, None]
    G = z @ V.transpose(0, 2, 1)  # G[a, b] = sum_p f . d2p/dtheta_a dtheta_b (a <= b)
    upper = _upper_triangle(rows)
    K = -np.where(upper, G, np.swapaxes(G, 1, 2))
    if end_torque_A_N_m is not None:
        torque = np.asarray(end_torque_A_N_m, dtype=float)
        Q = Q + z @ torque
        G_torque = z @ (z @ _skew(torque)).transpose(0, 2, 1)  # z_a . (z_b x M)
        K = K - np.where(upper, 0.0, np.swapaxes(G_torque, 1, 2))  # K[b, a], a < b
    order = arm.dh.row_of_angle
    return Q[:, order], K[:, order][:, :, order]


@functools.cache
def _carried(rows: int, frame_rows: tuple[int, ...]) -> np.ndarray:
    """(P, R, 1): 1.0 where D-H row b moves point p (b < the row of p's frame), else 0.0."""
    carried = (np.arange(rows)[None, :] < np.array(frame_rows)[:, None]).astype(float)[:, :, None]
    carried.flags.writeable = False
    return carried


@functools.cache
def _upper_triangle(size: int) -> np.ndarray:
    """Boolean (size, size) mask of the upper triangle with its diagonal."""
    mask = np.triu(np.ones((size, size), dtype=bool))
    mask.flags.writeable = False
    return mask


def _skew(v: np.ndarray) -> np.ndarray:
    """[v]x with a @ [v]x = a x v for row vectors a."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


_NEXT, _AFTER_NEXT = np.array([1, 2, 0]), np.array([2, 0, 1])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis, broadcasting (np.cross costs several times more here)."""
    return a[..., _NEXT] * b[..., _AFTER_NEXT] - a[..., _AFTER_NEXT] * b[..., _NEXT]
