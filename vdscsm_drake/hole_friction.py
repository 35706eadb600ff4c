"""Capstan friction of the cables in their holes (Fig. 6, Section II.C).

The paper names the friction between cable and cable hole as what attenuates the cable
force along the arm and costs control accuracy (Fig. 6), and neglects it in the statics
(Section III.B); ``cables.hole_friction_coefficient`` mu = 0, the default, is that model.

Every cable passes two holes at every joint it crosses: it leaves the proximal unit (the
driving box, at joint 1) along that unit's axis and turns by xi_A into the span, then by
xi_B from the span into the distal unit's axis: xi is Fig. 6's angle between the cable and
the hole axis (``hole_wraps``). At its anchor, on the distal unit of its last joint, it does
not slide. Across a hole where it slides, the capstan law gives the tension distal of it
(``capstan_ratio``):

    T_distal = T_proximal exp(-s mu xi),

with s = +1 for a cable sliding towards its spool (reeled in: friction holds back what the
spool pulls), s = -1 for one sliding away from it (paid out: the arm pulls it through), and
|s| < 1 for a regularised, partly sliding one. The span of joint j therefore carries the
spool's tension T times r_j = exp(-mu sum of s xi over the holes before it)
(``span_shares``), and the cable's generalized force is -sum_j T r_j dl_j/dq (virtual work
over the spans, eq. 15, each at its own tension). An elastic cable's stretch is that of its
parts at their tensions, so its spool tension is

    T = (E A / u) (L - u) / w,  w = (box length + sum_j r_j l_j) / L,

``cables.cable_tension`` at w = 1 (mu = 0).

A cable slides the way its spool moves, along its whole length: one s per cable for all
its holes. Statics takes s as given (``statics.statics_terms``: the loading branch of a
cycle has every cable sliding the way its spool moves, the unloading branch the other way;
between them lies the band where friction holds the arm). The plant regularises it on the
spool's speed, s = tanh(v / v_s) (``regularised_sliding``): the spool's speed rather than
the cable's at each hole, because the joints' vibration at the plant step, not the slow
pay-out, would set the sign at the holes, and friction that flips sign every step averages
out. The regularised friction does not stick: an arm that stops creeps to the frictionless
equilibrium (the band's middle) instead of staying where friction held it.
"""

from __future__ import annotations

import numpy as np

from vdscsm_drake.arm import Arm, ArmConstants, joint_own_angles
from vdscsm_drake.compiled import kernel, writable
from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.joint import span_vector


@kernel
def capstan_ratio(friction, wrap, sliding):
    """The capstan law at one hole: the tension distal of it per the tension proximal of
    it, exp(-s mu xi), for a cable that turns by xi [rad] there and slides with s in
    [-1, 1] (+1 towards the spool) [-]."""
    return np.exp(-sliding * friction * wrap)


@kernel
def spool_tension(elastic_tension, cable_length, weighted_length):
    """T = T_e / w: the spool tension of an elastic cable whose stretch alone would give
    T_e = (E A / u)(L - u) (``cables.cable_tension``), with w = (box + sum_j r_j l_j) / L
    the mean of its tension along it per the spool's (``weighted_length`` the sum) [N]."""
    return elastic_tension * cable_length / weighted_length


@kernel
def hole_wraps(sin_phi, cos_phi, sin_psi, cos_psi, hole_x, hole_y, d_a, d_b):
    """Fig. 6's angle xi between the cable and the hole axis at both ends of the span of a
    hole at [x, y, 0] of an eq. (2) (pitch-first) joint, and their derivatives.

    xi_A is the angle between the span Delta (``joint.span_vector``) and the proximal unit's
    axis z; xi_B that between Delta and the distal unit's axis, the third column of the
    joint's rotation, n = [sin(psi), -sin(phi) cos(psi), cos(phi) cos(psi)]. Each is
    atan2(|Delta x a|, Delta . a), whose derivative is taken as 0 where the cable runs along
    the axis (the straight pose, where xi has a kink).

    Returns (xi_A, dxi_A/dphi, dxi_A/dpsi, xi_B, dxi_B/dphi, dxi_B/dpsi) [rad, -].
    """
    sf, cf, ss, cs = sin_phi, cos_phi, sin_psi, cos_psi
    u, w, dx, dy, dz = span_vector(sf, cf, ss, cs, hole_x, hole_y, d_a, d_b)
    delta = np.array([dx, dy, dz])
    d_delta = np.array([[0.0, -(dz - d_a), dy + hole_y], [u, sf * w, -cf * w]])
    proximal = np.array([0.0, 0.0, 1.0])
    distal = np.array([ss, -sf * cs, cf * cs])
    d_proximal = np.zeros((2, 3))
    d_distal = np.array([[0.0, -cf * cs, -sf * cs], [cs, sf * ss, -cf * ss]])
    xi_a, dxi_a = _angle_to_axis(delta, d_delta, proximal, d_proximal)
    xi_b, dxi_b = _angle_to_axis(delta, d_delta, distal, d_distal)
    return xi_a, dxi_a[0], dxi_a[1], xi_b, dxi_b[0], dxi_b[1]


@kernel
def _angle_to_axis(delta, d_delta, axis, d_axis):
    """The angle between delta and the unit vector ``axis`` and its derivatives along the
    two joint angles, from the derivatives (2, 3) of both."""
    cross = np.cross(delta, axis)
    sine_part = np.sqrt(np.dot(cross, cross))
    cosine_part = np.dot(delta, axis)
    angle = np.arctan2(sine_part, cosine_part)
    squared = sine_part * sine_part + cosine_part * cosine_part
    derivative = np.zeros(2)
    if sine_part > 0.0:
        for a in range(2):
            d_cross = np.cross(d_delta[a], axis) + np.cross(delta, d_axis[a])
            d_sine = np.dot(cross, d_cross) / sine_part
            d_cosine = np.dot(d_delta[a], axis) + np.dot(delta, d_axis[a])
            derivative[a] = (cosine_part * d_sine - sine_part * d_cosine) / squared
    return angle, derivative


@kernel
def frictional(arm_fields, sliding):
    """Whether hole friction acts: mu > 0 and some cable slides (s != 0)."""
    return ArmConstants(*arm_fields).hole_friction_coefficient > 0.0 and np.any(sliding != 0.0)


@kernel
def span_shares(q_prime, hole_radius, sliding, arm_fields, derivatives):
    """r_j of every cable at every joint it crosses, and (``derivatives``) its derivative
    along q, at one configuration: the joints' own angles q' (2m, 2), hole radius r_c and
    one s per cable (3m,) for all its holes. Returns share (2m, 3m), r_j where cable c
    crosses joint j and 0 elsewhere (``cable_crosses_joint`` of a frictionless arm), and
    d share / dq (2m, 3m, 4m; zeros without ``derivatives``)."""
    arm = ArmConstants(*arm_fields)
    joints, cables = arm.cable_crosses_joint.shape
    share, d_share = np.zeros((joints, cables)), np.zeros((joints, cables, 2 * joints))
    for c in range(cables):
        ratio, d_wrap = 1.0, np.zeros(2 * joints)  # d(sum of xi before the span)/dq
        for j in range(joints):
            if arm.cable_crosses_joint[j, c] == 0.0:
                break
            wraps = _wraps_of(q_prime, j, c, hole_radius, arm_fields)
            a, b = arm.span_angle_index[0, j], arm.span_angle_index[1, j]
            sign = arm.span_angle_sign[1, j, 0]
            ratio *= capstan_ratio(arm.hole_friction_coefficient, wraps[0], sliding[c])
            share[j, c] = ratio
            if derivatives:
                d_wrap[a] += wraps[1]
                d_wrap[b] += sign * wraps[2]
                d_share[j, c] = -sliding[c] * arm.hole_friction_coefficient * ratio * d_wrap
            ratio *= capstan_ratio(arm.hole_friction_coefficient, wraps[3], sliding[c])
            if derivatives:
                d_wrap[a] += wraps[4]
                d_wrap[b] += sign * wraps[5]
    return share, d_share


@kernel
def regularised_sliding(reel_in_speed, friction_speed):
    """s = tanh(v / v_s) of a cable whose spool reels it in at v [m/s] (negative paying
    out): the plant's friction, regularised on the spool's speed by v_s [m/s]."""
    return np.tanh(reel_in_speed / friction_speed)


@kernel
def _wraps_of(q_prime, j, c, hole_radius, arm_fields):
    """``hole_wraps`` of cable c at joint j, in the joint's own angles q' (2m, 2)."""
    arm = ArmConstants(*arm_fields)
    sf, cf = np.sin(q_prime[j, 0]), np.cos(q_prime[j, 0])
    ss, cs = np.sin(q_prime[j, 1]), np.cos(q_prime[j, 1])
    x, y = arm.span_hole_cos[j, c] * hole_radius, arm.span_hole_sin[j, c] * hole_radius
    return hole_wraps(sf, cf, ss, cs, x, y, arm.d_a_m, arm.d_b_m)


def span_tension_shares(
    *, arm: Arm, q_rad: np.ndarray, radius_m: float, cable_sliding: np.ndarray | float
) -> np.ndarray:
    """r_j: the tension of the span of every joint j of every cable c per its spool's,
    (2m, 3m) [-], 0 where c does not cross j (``span_shares``); the last nonzero entry of a
    column is what reaches the cable's anchor."""
    q = arm.check_angles(q_rad).reshape(arm.num_angles)
    arm.unit.check_radius(radius_m)
    share, _ = span_shares(
        joint_own_angles(writable(q), arm.constants),
        float(arm.hole_radius_m(radius_m=radius_m)),
        cable_sliding_array(cable_sliding, count=1, arm=arm)[0],
        arm.constants,
        False,
    )
    return share


def cable_sliding_array(cable_sliding: np.ndarray | float, *, count: int, arm: Arm) -> np.ndarray:
    """s of every cable at ``count`` configurations, (count, 3m), from a scalar, (3m,) or
    (count, 3m), each in [-1, 1] (checked)."""
    check_in_range("cable_sliding", cable_sliding, low=-1.0, high=1.0)
    try:
        return writable(np.broadcast_to(cable_sliding, (count, arm.num_cables)))
    except ValueError:
        raise InputError(
            f"cable_sliding has shape {np.shape(cable_sliding)}: expected one number,"
            f" ({arm.num_cables},) or ({count}, {arm.num_cables})"
        ) from None
