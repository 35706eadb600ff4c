"""One cross-shaft universal joint and the cable spans across it (Section III.A, eq. 2-7).

Frames (conventions note, Fig. 8). The hole frame H of a unit has its origin at the centre
of the unit's cable-hole circle, z_H along the arm (distal), x_H along the pitch axis and
y_H along the yaw axis; a hole at angle beta sits at [r_c cos beta, r_c sin beta, 0]. eq. (2)
goes from the proximal hole frame H1 to the distal one H2: translate d_A along z, rotate phi
about x (pitch), rotate psi about the new y (yaw), translate d_B along z.

The chain is made of *orthogonal* universal joints (Section III.A, Table I): in every second
joint the cross is turned by 90 deg about the arm axis, so its proximal shaft is the yaw
axis. Such a joint (``yaw_first=True``) is eq. (2) written in a hole frame turned by 90 deg:
in H it rotates psi about y first, then phi about the new x. phi is therefore always the
pitch angle and psi the yaw angle, whichever shaft is proximal.

All functions broadcast over leading array axes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vdscsm_drake.compiled import kernel, writable
from vdscsm_drake.errors import InputError


# Every second joint (0-based odd index) has its cross turned by 90 deg about the arm axis,
# so its proximal shaft is the yaw axis (Table I: alpha = +90, 0, -90, 0, ... deg).
def is_yaw_first(joint_index: np.ndarray | int) -> np.ndarray | bool:
    """Whether joint ``joint_index`` (0-based) turns yaw before pitch."""
    return np.asarray(joint_index) % 2 == 1


# A yaw-first joint is eq. (2) written in its hole frame turned by +90 deg about z. In that
# frame its angles are (phi', psi') = ORTHOGONAL_ANGLE_MAP @ (phi, psi) = (psi, -phi), and a
# hole at angle beta sits at beta + ORTHOGONAL_HOLE_OFFSET_RAD. Derivatives map back as
# d/d(phi, psi) = d/d(phi', psi') @ ORTHOGONAL_ANGLE_MAP.
ORTHOGONAL_ANGLE_MAP = np.array([[0.0, 1.0], [-1.0, 0.0]])
ORTHOGONAL_HOLE_OFFSET_RAD = -0.5 * math.pi
_QUARTER_TURN_Z = np.array(
    [[0.0, -1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


def _eq2_frame_angles(
    phi: np.ndarray, psi: np.ndarray, yaw_first: bool
) -> tuple[np.ndarray, np.ndarray]:
    """(phi', psi'): the joint's angles in the frame where it is eq. (2) as printed."""
    if not yaw_first:
        return phi, psi
    (a, b), (c, d) = ORTHOGONAL_ANGLE_MAP
    return a * phi + b * psi, c * phi + d * psi


def universal_joint_transform(
    *,
    phi_rad: np.ndarray | float,
    psi_rad: np.ndarray | float,
    d_a_m: float,
    d_b_m: float,
    yaw_first: bool = False,
) -> np.ndarray:
    """eq. (2): the pose X_H1H2 of the distal hole frame in the proximal one, (..., 4, 4)."""
    phi, psi = np.broadcast_arrays(
        np.asarray(phi_rad, dtype=float), np.asarray(psi_rad, dtype=float)
    )
    phi, psi = _eq2_frame_angles(phi, psi, yaw_first)
    sf, cf, ss, cs = np.sin(phi), np.cos(phi), np.sin(psi), np.cos(psi)
    X = np.zeros((*phi.shape, 4, 4))
    X[..., 0, 0] = cs
    X[..., 0, 2] = ss
    X[..., 0, 3] = d_b_m * ss
    X[..., 1, 0] = sf * ss
    X[..., 1, 1] = cf
    X[..., 1, 2] = -sf * cs
    X[..., 1, 3] = -d_b_m * sf * cs
    X[..., 2, 0] = -cf * ss
    X[..., 2, 1] = sf
    X[..., 2, 2] = cf * cs
    X[..., 2, 3] = d_b_m * cf * cs + d_a_m
    X[..., 3, 3] = 1.0
    return _QUARTER_TURN_Z @ X @ _QUARTER_TURN_Z.T if yaw_first else X


def span_lengths(
    *,
    phi_rad: np.ndarray | float,
    psi_rad: np.ndarray | float,
    hole_angle_rad: np.ndarray | float,
    hole_radius_m: np.ndarray | float,
    d_a_m: float,
    d_b_m: float,
    yaw_first: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """eq. (3)-(6): span lengths l_AiBi = f(phi, psi, beta) and their angle derivatives.

    The span of a hole at angle beta is the straight cable from A_i on the proximal unit to
    B_i on the distal one, ||^1B_i - ^1A_i||, both holes at [r_c cos beta, r_c sin beta, 0]
    in their own hole frame. In the straight pose every span is d_A + d_B.

    Returns:
        lengths [m], the broadcast shape of the inputs;
        derivatives [m/rad], that shape plus a last axis [d/dphi, d/dpsi]. For three holes
        at beta, beta + 2 pi/3, beta - 2 pi/3 the last two axes are J_d of eq. (6).
    """
    phi, psi = _eq2_frame_angles(
        np.asarray(phi_rad, dtype=float), np.asarray(psi_rad, dtype=float), yaw_first
    )
    beta = np.asarray(hole_angle_rad, dtype=float) + (
        ORTHOGONAL_HOLE_OFFSET_RAD if yaw_first else 0.0
    )
    lengths, dl_dphi, dl_dpsi = span_lengths_at_hole(
        sin_phi=np.sin(phi),
        cos_phi=np.cos(phi),
        sin_psi=np.sin(psi),
        cos_psi=np.cos(psi),
        hole_x_m=hole_radius_m * np.cos(beta),
        hole_y_m=hole_radius_m * np.sin(beta),
        d_a_m=d_a_m,
        d_b_m=d_b_m,
    )
    derivatives = np.stack([dl_dphi, dl_dpsi], axis=-1)
    return lengths, derivatives @ ORTHOGONAL_ANGLE_MAP if yaw_first else derivatives


@kernel
def span_vector(sin_phi, cos_phi, sin_psi, cos_psi, hole_x, hole_y, d_a, d_b):
    """eq. (2)-(3): the span Delta = ^1B - ^1A of a hole at [x, y, 0] of an eq. (2)
    (pitch-first) joint in the proximal hole frame, with u = d_B cos(psi) - x sin(psi) and
    w = x cos(psi) + d_B sin(psi) (``span_at_hole``). Returns (u, w, Delta_x, Delta_y,
    Delta_z) [m]."""
    sf, cf, ss, cs, x, y = sin_phi, cos_phi, sin_psi, cos_psi, hole_x, hole_y
    u = d_b * cs - x * ss
    w = x * cs + d_b * ss
    return u, w, w - x, y * (cf - 1.0) - sf * u, cf * u + y * sf + d_a


@kernel
def span_at_hole(sin_phi, cos_phi, sin_psi, cos_psi, hole_x, hole_y, d_a, d_b):
    """eq. (3) and its first and second derivatives for a hole at [x, y, 0] of an eq. (2)
    (pitch-first) joint, given the sines and cosines of the joint angles.

    With Delta = ^1B - ^1A = X_H1H2 [x, y, 0, 1] - [x, y, 0, 1] from eq. (2), and
    u = d_B cos(psi) - x sin(psi), w = x cos(psi) + d_B sin(psi):

        Delta     = [w - x, y (cos(phi) - 1) - sin(phi) u, cos(phi) u + y sin(phi) + d_A],
        Delta_phi = [0, -(Delta_z - d_A), Delta_y + y],
        Delta_psi = [u, sin(phi) w, -cos(phi) w],
        dl/dphi   = (d_A Delta_y + y Delta_z) / l,
        dl/dpsi   = (u Delta_x + w (sin(phi) Delta_y - cos(phi) Delta_z)) / l,

    and, with Delta_phiphi = [0, -(Delta_y + y), -(Delta_z - d_A)],
    Delta_phipsi = [0, cos(phi) w, sin(phi) w], Delta_psipsi = [-w, sin(phi) u, -cos(phi) u],
    each second derivative is l_ab = (Delta_a . Delta_b + Delta . Delta_ab - l_a l_b) / l.

    Returns (l, dl/dphi, dl/dpsi, d2l/dphi2, d2l/dphi dpsi, d2l/dpsi2) [m, m/rad, m/rad^2].
    """
    sf, cf, y = sin_phi, cos_phi, hole_y
    u, w, dx, dy, dz = span_vector(sin_phi, cos_phi, sin_psi, cos_psi, hole_x, hole_y, d_a, d_b)
    length = np.sqrt(dx * dx + dy * dy + dz * dz)
    inverse = 1.0 / length
    dl_dphi = (d_a * dy + y * dz) * inverse
    dl_dpsi = (u * dx + w * (sf * dy - cf * dz)) * inverse
    dz_a, dy_y = dz - d_a, dy + y
    d2l_dphi2 = (dz_a * dz_a + dy_y * dy_y - dy * dy_y - dz * dz_a - dl_dphi * dl_dphi) * inverse
    d2l_dphi_dpsi = (w * (dy * cf + dz * sf - dz_a * sf - dy_y * cf) - dl_dphi * dl_dpsi) * inverse
    d2l_dpsi2 = (u * u + w * w - w * dx + u * (sf * dy - cf * dz) - dl_dpsi * dl_dpsi) * inverse
    return length, dl_dphi, dl_dpsi, d2l_dphi2, d2l_dphi_dpsi, d2l_dpsi2


@kernel
def _spans_at_holes(sin_phi, cos_phi, sin_psi, cos_psi, hole_x, hole_y, d_a, d_b, out):
    for k in range(sin_phi.size):
        terms = span_at_hole(
            sin_phi[k], cos_phi[k], sin_psi[k], cos_psi[k], hole_x[k], hole_y[k], d_a, d_b
        )
        for t in range(6):
            out[t, k] = terms[t]


def span_lengths_at_hole(
    *,
    sin_phi: np.ndarray,
    cos_phi: np.ndarray,
    sin_psi: np.ndarray,
    cos_psi: np.ndarray,
    hole_x_m: np.ndarray,
    hole_y_m: np.ndarray,
    d_a_m: float,
    d_b_m: float,
    second_derivatives: bool = False,
) -> tuple[np.ndarray, ...]:
    """eq. (3) and its derivatives (``span_at_hole``) over arrays that broadcast together.

    Returns (l, dl/dphi, dl/dpsi) [m, m/rad, m/rad], and with ``second_derivatives`` also
    (d2l/dphi2, d2l/dphi dpsi, d2l/dpsi2) [m/rad^2], each of the broadcast shape.
    """
    inputs = np.broadcast_arrays(sin_phi, cos_phi, sin_psi, cos_psi, hole_x_m, hole_y_m)
    shape = inputs[0].shape
    flat = [np.array(x, dtype=float).ravel() for x in inputs]
    out = np.empty((6, flat[0].size))
    _spans_at_holes(*flat, float(d_a_m), float(d_b_m), out)
    terms = tuple(row.reshape(shape) for row in out)
    return terms if second_derivatives else terms[:3]


def joint_torques_N_m(*, J_d: np.ndarray, tensions_N: np.ndarray) -> np.ndarray:
    """eq. (13): tau = J_d^T f, the joint torques [tau_phi, tau_psi] that balance cable
    tensions f at one joint, (..., 2) [N m] for J_d (..., k, 2) and f (..., k) [N].

    The cables themselves act on the joint with -J_d^T f (a tension shortens its spans): in
    the chain's equilibrium (``statics``) they enter as -J_Lc^T T_c, the sum of these
    per-joint terms over the joints each cable crosses.
    """
    return np.einsum("...kj,...k->...j", J_d, tensions_N)


def hole_group_angles(first_hole_angle_rad: float) -> np.ndarray:
    """The three hole angles of a group, beta, beta + 2 pi/3, beta + 4 pi/3 (eq. 3-5) [rad]."""
    return first_hole_angle_rad + 2.0 * math.pi / 3.0 * np.arange(3)


# A step this small (in the unknowns' unit, rad here) means the iteration has stopped moving.
STATIONARY_STEP = 1e-13


@dataclass(frozen=True)
class PseudoInverseSolution:
    """The outcome of the eq. (7) iteration, batched like its inputs."""

    x: np.ndarray  # the unknowns, (..., n)
    iterations: np.ndarray  # iterations used per problem, (...)
    residual: np.ndarray  # norm of the final equation error, in the equations' unit, (...)
    converged: np.ndarray  # residual < tolerance, (...)


@kernel
def pseudo_inverse_step(x, error, jacobian):
    """One step of the eq. (7) iteration in place, x <- x + J^+ e; returns |step|."""
    step = np.linalg.pinv(jacobian) @ error
    x += step
    return np.sqrt(np.dot(step, step))


@kernel
def _span_residual(angles, data, i):
    """eq. (7) at one joint: (spans_i - l(angles), J_d) for problem i, with the joint's
    angles mapped into its eq. (2) frame (``angle_map``, ``ORTHOGONAL_ANGLE_MAP`` for a
    yaw-first joint) and back for the derivatives."""
    spans, hole_cos, hole_sin, hole_radius, d_a, d_b, angle_map = data
    phi = angle_map[0, 0] * angles[0] + angle_map[0, 1] * angles[1]
    psi = angle_map[1, 0] * angles[0] + angle_map[1, 1] * angles[1]
    sf, cf, ss, cs = np.sin(phi), np.cos(phi), np.sin(psi), np.cos(psi)
    error, jacobian = np.empty(3), np.empty((3, 2))
    for h in range(3):
        length, d_phi, d_psi, _, _, _ = span_at_hole(
            sf, cf, ss, cs, hole_cos[h] * hole_radius[i], hole_sin[h] * hole_radius[i], d_a, d_b
        )
        error[h] = spans[i, h] - length
        jacobian[h, 0] = d_phi * angle_map[0, 0] + d_psi * angle_map[1, 0]
        jacobian[h, 1] = d_phi * angle_map[0, 1] + d_psi * angle_map[1, 1]
    return error, jacobian


@kernel
def _joint_angles_from_spans(data, x_start, tolerance, max_iterations):
    """eq. (7) for every joint i of the batch: ``pseudo_inverse_step`` until the span error
    is below tolerance or the step vanishes (a least-squares point that no step
    improves). Returns x (N, 2), the iterations (N,) and the error norms (N,)."""
    n = x_start.shape[0]
    x, iterations, residual = x_start.copy(), np.zeros(n, dtype=np.int64), np.empty(n)
    for i in range(n):
        for _ in range(max_iterations + 1):
            error, jacobian = _span_residual(x[i], data, i)
            residual[i] = np.sqrt(np.dot(error, error))
            if not residual[i] >= tolerance or iterations[i] == max_iterations:
                break  # inside tolerance, or NaN (not converged either way)
            iterations[i] += 1
            if pseudo_inverse_step(x[i], error, jacobian) <= STATIONARY_STEP:
                error, jacobian = _span_residual(x[i], data, i)
                residual[i] = np.sqrt(np.dot(error, error))
                break
    return x, iterations, residual


def joint_angles_from_spans(
    *,
    spans_m: np.ndarray,
    hole_angles_rad: np.ndarray,
    hole_radius_m: np.ndarray | float,
    d_a_m: float,
    d_b_m: float,
    yaw_first: bool = False,
    tolerance_m: float = 1e-12,
    max_iterations: int = 50,
) -> PseudoInverseSolution:
    """eq. (7): the joint angles [phi, psi] (x, shape (..., 2)) whose spans are ``spans_m``
    (``pseudo_inverse_step`` until converged).

    Args:
        spans_m: (..., 3) the three span lengths of the joint [m].
        hole_angles_rad: (3,) the hole angles of those spans [rad].
        hole_radius_m: r_c, scalar or broadcastable to the batch [m].
    Iterates from the straight pose with the pseudo-inverse of J_d. A problem whose error
    stays above ``tolerance_m`` (an unattainable or inconsistent target) is reported with
    ``converged = False`` and its least-squares x, never silently.
    """
    spans = np.asarray(spans_m, dtype=float)
    holes = np.asarray(hole_angles_rad, dtype=float)
    if spans.ndim < 1 or spans.shape[-1] != 3 or holes.shape != (3,):
        raise InputError(
            f"spans_m has shape {spans.shape} and hole_angles_rad {holes.shape}: expected"
            " (..., 3) spans at the (3,) hole angles of one joint"
        )
    batch = spans.shape[:-1]
    flat = writable(spans.reshape(-1, 3))
    radius = writable(np.broadcast_to(hole_radius_m, batch).reshape(-1))
    beta = holes + (ORTHOGONAL_HOLE_OFFSET_RAD if yaw_first else 0.0)
    data = (
        flat,
        np.cos(beta),
        np.sin(beta),
        radius,
        float(d_a_m),
        float(d_b_m),
        ORTHOGONAL_ANGLE_MAP if yaw_first else np.eye(2),
    )
    x, iterations, residual = _joint_angles_from_spans(
        data, np.zeros((flat.shape[0], 2)), float(tolerance_m), int(max_iterations)
    )
    return PseudoInverseSolution(
        x=x.reshape(*batch, 2),
        iterations=iterations.reshape(batch),
        residual=residual.reshape(batch),
        converged=residual.reshape(batch) < tolerance_m,
    )
