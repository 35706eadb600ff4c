"""Statics (Section III.B, eq. 13-18): loads, equilibrium, holding tensions.

Generalized forces (N m, one per angle of q), by virtual work (eq. 15-18):

    Q(q) = J_X^T F_e - J_Lc^T T_c - J_Ls^T T_s + sum_k J_k^T m_k g,

with F_e the end wrench (torque and force, eq. 14), T_c the 3m cable tensions (eq. 13 at
every joint), T_s the 6m spring forces (eq. 16, axial part) and m_k g the weight of unit k
at its centre of mass. The arm is in equilibrium where Q(q) = 0. Sign conventions:

- cable tension T_c >= 0 pulls the units together; an elastic cable of unstretched length
  u carries T_c = (E A / u) max(L_c(q) - u, 0): it goes slack rather than push;
- spring force T_s = k_a (L_s - (d_A + d_B)) - preload is positive in tension; the springs
  are taken as attached at both ends (they resist stretching and compression alike);
- a spool pay-out p (cable released from the spool) gives u = (straight length) + p, so
  p = 0 is a cable that is just taut in the straight pose and p < 0 pre-tensions it.

The stiffness K(q) = -dQ/dq is the matrix inside eq. (19); ``stiffness`` builds on it.
The equilibrium for given unstretched lengths and loads is in ``forward_statics``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import lsq_linear

from vdscsm_drake.arm import Arm, ArmConstants, joint_own_angles
from vdscsm_drake.cables import (
    CableKinematics,
    cable_kinematics_of,
    cable_tension,
    hole_radii_m,
    spring_tension,
    tension_hessian_into,
)
from vdscsm_drake.compiled import kernel, writable
from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.hole_friction import (
    cable_sliding_array,
    frictional,
    span_shares,
    spool_tension,
)
from vdscsm_drake.kinematics import (
    ChainPose,
    chain_poses_into,
    point_load_terms_into,
    unit_centres_into,
)

STANDARD_GRAVITY_M_PER_S2 = 9.80665


def standard_gravity_m_per_s2() -> np.ndarray:
    """Standard gravity along -Z of the arm frame, (3,) [m/s^2] (a new array)."""
    return np.array([0.0, 0.0, -STANDARD_GRAVITY_M_PER_S2])


def _vector3(value: object, name: str) -> np.ndarray:
    vector = np.asarray(value, dtype=float)
    if vector.shape != (3,) or not (
        math.isfinite(vector[0]) and math.isfinite(vector[1]) and math.isfinite(vector[2])
    ):
        raise InputError(f"{name} = {value!r}: expected three finite numbers")
    return vector


@dataclass(frozen=True)
class Loads:
    """External loads, in the arm frame A: gravity and a wrench on the end frame."""

    # Acceleration of gravity [m/s^2]; default -Z (the horizontal arm of the load tests).
    gravity_m_per_s2: np.ndarray = field(default_factory=standard_gravity_m_per_s2)
    end_force_N: np.ndarray = field(default_factory=lambda: np.zeros(3))  # at the end point
    end_torque_N_m: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        for name in ("gravity_m_per_s2", "end_force_N", "end_torque_N_m"):
            object.__setattr__(self, name, _vector3(getattr(self, name), name))

    @classmethod
    def with_hanging_mass(cls, *, mass_kg: float, gravity_m_per_s2: object = None) -> Loads:
        """Gravity plus a mass hung at the end point (a force m g, no torque)."""
        check_in_range("mass_kg", mass_kg, low=0.0, unit="kg")
        if gravity_m_per_s2 is None:
            gravity_m_per_s2 = standard_gravity_m_per_s2()
        gravity = _vector3(gravity_m_per_s2, "gravity_m_per_s2")
        return cls(gravity_m_per_s2=gravity, end_force_N=mass_kg * gravity)


def cable_tensions_N(
    *,
    cable_lengths_m: np.ndarray,
    unstretched_lengths_m: np.ndarray,
    arm: Arm,
    pull_only: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Elastic cable tensions T = (E A / u) (L - u), zero where slack, and dT/dL (N/m)
    (``cables.cable_tension``), over arrays of the same shape."""
    lengths, unstretched = np.broadcast_arrays(
        np.asarray(cable_lengths_m, dtype=float), np.asarray(unstretched_lengths_m, dtype=float)
    )
    tensions, rates = np.empty(lengths.shape), np.empty(lengths.shape)
    _cable_tensions_into(
        writable(lengths).ravel(),
        writable(unstretched).ravel(),
        arm.cable_axial_rigidity_N,
        pull_only,
        tensions.reshape(-1),
        rates.reshape(-1),
    )
    return tensions, rates


@kernel
def _cable_tensions_into(lengths, unstretched, axial_rigidity, pull_only, tensions, rates):
    for k in range(lengths.size):
        tensions[k], rates[k] = cable_tension(lengths[k], unstretched[k], axial_rigidity, pull_only)


def spring_tensions_N(*, spring_lengths_m: np.ndarray, arm: Arm) -> np.ndarray:
    """Axial spring forces T_a = k_a (L_s - (d_A + d_B)) - preload, positive in tension
    (``cables.spring_tension``)."""
    return spring_tension(
        np.asarray(spring_lengths_m, dtype=float),
        arm.spring_stiffness_N_per_m,
        arm.joint_pitch_m,
        arm.spring_preload_N,
    )


@dataclass(frozen=True)
class StaticsTerms:
    """Everything the equilibrium needs at N configurations."""

    pose: ChainPose
    cables: CableKinematics
    cable_tensions_N: np.ndarray  # (N, 3m)
    spring_tensions_N: np.ndarray  # (N, 6m)
    generalized_force_N_m: np.ndarray  # Q(q), (N, 4m): zero at an equilibrium
    stiffness_N_m_per_rad: np.ndarray  # K = -dQ/dq, (N, 4m, 4m): inside eq. (19)
    load_generalized_force_N_m: np.ndarray  # gravity and end wrench alone, (N, 4m)
    # Potential energy of cables, springs, gravity and the end force [J], (N,); Q = -dU/dq
    # when the end torque is zero. NaN with given cable tensions (no stretch to store it).
    potential_energy_J: np.ndarray
    # dT/dL of each cable were it taut [N/m], and its stretch L - u [m] (NaN with given
    # tensions), (N, 3m): what a Newton step needs to predict which cables go slack.
    cable_rate_N_per_m: np.ndarray
    cable_stretch_m: np.ndarray


def statics_terms(
    *,
    q_rad: np.ndarray,
    radius_m: np.ndarray | float,
    arm: Arm,
    loads: Loads,
    unstretched_lengths_m: np.ndarray | None = None,
    cable_tensions: np.ndarray | None = None,
    pull_only: bool = True,
    cable_sliding: np.ndarray | float = 0.0,
) -> StaticsTerms:
    """Q(q) and K(q) with elastic cables (``unstretched_lengths_m``) or with given tensions
    (``statics_terms_kernel``).

    With given ``cable_tensions`` (N, 3m) the cables are held at those tensions and their
    stiffness is E A / L_c(q), as eq. (20) takes it; with unstretched lengths u the tensions
    follow from the stretch and the stiffness is E A / u for taut cables, 0 for slack ones.
    ``cable_sliding`` s in [-1, 1] of every cable, (3m,) or (N, 3m): +1 for one being
    reeled in, -1 paid out, 0 at rest; with hole friction it sets the tension along each
    cable (``hole_friction``) and the tensions are those at the spools.
    """
    q = writable(arm.check_angles(q_rad)).reshape(-1, arm.num_angles)
    if (unstretched_lengths_m is None) == (cable_tensions is None):
        raise TypeError("give exactly one of unstretched_lengths_m and cable_tensions")
    n = q.shape[0]
    elastic = unstretched_lengths_m is not None
    given = unstretched_lengths_m if elastic else cable_tensions
    values = writable(np.broadcast_to(given, (n, arm.num_cables)))
    hole_radius = hole_radii_m(radius_m=radius_m, count=n, arm=arm)
    (X, L_c, J_Lc, L_s, J_Ls, tensions, springs, Q, K, load_Q, energy, rate, stretch) = (
        statics_terms_kernel(
            q,
            hole_radius,
            values,
            elastic,
            pull_only,
            cable_sliding_array(cable_sliding, count=n, arm=arm),
            arm.constants,
            loads.gravity_m_per_s2,
            loads.end_force_N,
            loads.end_torque_N_m,
        )
    )
    return StaticsTerms(
        pose=ChainPose(X_AD_rows=X),
        cables=CableKinematics(cable_lengths_m=L_c, J_Lc=J_Lc, spring_lengths_m=L_s, J_Ls=J_Ls),
        cable_tensions_N=tensions,
        spring_tensions_N=springs,
        generalized_force_N_m=Q,
        stiffness_N_m_per_rad=K,
        load_generalized_force_N_m=load_Q,
        potential_energy_J=energy,
        cable_rate_N_per_m=rate,
        cable_stretch_m=stretch,
    )


@kernel
def statics_terms_kernel(
    q,
    hole_radius,
    cable_values,
    elastic,
    pull_only,
    sliding,
    arm_fields,
    gravity,
    end_force,
    end_torque,
):
    """Everything of ``StaticsTerms`` at the configurations q (N, 4m), with corner-block
    hole radii r_c (N,), for the arm ``arm_fields`` (``Arm.constants``) and loads in A:
    eq. (9)-(10) for the chain, eq. (3)-(6) for the spans, then, by virtual work (eq. 15-18),

        Q = J_X^T F_e + sum_k J_k^T m_k g - J_Lc^T T_c - J_Ls^T T_s,
        K = -dQ/dq = J_Lc^T K_c J_Lc + J_Ls^T K_s J_Ls + H_Lc^T T_c + H_Ls^T T_s + K_loads,

    the matrix inside eq. (19). ``cable_values`` (N, 3m) are the unstretched lengths u
    (``elastic``: T from the stretch by ``cables.cable_tension``, rate E A / u for a taut
    cable) or the tensions (rate E A / L_c, no stretch). With hole friction (mu > 0) and
    cables sliding, ``sliding`` (N, 3m) s of every cable, the cable terms are
    ``frictional_cable_terms``: T_c is then the tension at the spool and U is NaN (friction
    has no potential).

    Returns (X_AD_rows, L_c, J_Lc, L_s, J_Ls, T_c, T_s, Q, K, Q_loads, U, rate, stretch)
    with U the potential energy of cables, springs, gravity and the end force [J] (NaN with
    given tensions) and rate the E A / u (or E A / L_c) of every cable were it taut.
    """
    arm = ArmConstants(*arm_fields)
    n, angles = q.shape
    joints, cables = arm.cable_crosses_joint.shape
    springs = 3 * joints
    X = np.empty((angles + 1, n, 4, 4))
    chain_poses_into(q, arm.angle_index, arm.link_constants, X)
    spans, L_c, J_Lc, L_s, J_Ls = cable_kinematics_of(q, hole_radius, arm_fields)
    tensions, rate = np.empty((n, cables)), np.empty((n, cables))
    full_rate, stretch = np.empty((n, cables)), np.empty((n, cables))
    energy = np.zeros(n)
    rigidity = arm.cable_axial_rigidity_N
    for i in range(n):
        for c in range(cables):
            if elastic:
                u = cable_values[i, c]
                tensions[i, c], rate[i, c] = cable_tension(L_c[i, c], u, rigidity, pull_only)
                full_rate[i, c], stretch[i, c] = rigidity / u, L_c[i, c] - u
                if rate[i, c] > 0.0:
                    energy[i] += 0.5 * tensions[i, c] * tensions[i, c] / rate[i, c]
            else:
                tensions[i, c] = cable_values[i, c]
                rate[i, c] = full_rate[i, c] = rigidity / L_c[i, c]
                stretch[i, c] = np.nan
        if not elastic:
            energy[i] = np.nan
    pitch = arm.d_a_m + arm.d_b_m
    k_a = arm.spring_stiffness_N_per_m
    spring_forces = spring_tension(L_s, k_a, pitch, arm.spring_preload_N)
    load_Q, load_K, work = load_terms_kernel(X, arm_fields, gravity, end_force, end_torque)
    Q = load_Q.copy()
    hessian = np.empty((n, angles, angles))
    J_pull = J_Lc  # what the cable tensions pull on the chain with: -J_pull^T T_c
    if frictional(arm_fields, sliding):
        K = cable_and_spring_stiffness_kernel(J_Lc, np.zeros((n, cables)), J_Ls, k_a)
        J_pull = np.empty((n, cables, angles))
        for i in range(n):
            share = frictional_cable_terms(
                q[i], hole_radius[i], spans, i, L_c[i], J_Lc[i], cable_values[i], elastic,
                pull_only, sliding[i], arm_fields, tensions[i], J_pull[i], K[i],
            )  # fmt: skip
            tension_hessian_into(
                spans[3, :, :, i : i + 1],
                spans[4, :, :, i : i + 1],
                spans[5, :, :, i : i + 1],
                tensions[i : i + 1],
                spring_forces[i : i + 1],
                arm.span_angle_index,
                arm.span_angle_sign,
                share,
                hessian[i : i + 1],
            )
            energy[i] = np.nan
    else:
        K = cable_and_spring_stiffness_kernel(J_Lc, rate, J_Ls, k_a)
        tension_hessian_into(
            spans[3],
            spans[4],
            spans[5],
            tensions,
            spring_forces,
            arm.span_angle_index,
            arm.span_angle_sign,
            arm.cable_crosses_joint,
            hessian,
        )
    for i in range(n):
        for s in range(springs):
            extension = L_s[i, s] - pitch
            energy[i] += (0.5 * k_a * extension - arm.spring_preload_N) * extension
        energy[i] -= work[i]
        for k in range(angles):
            pulled = 0.0
            for c in range(cables):
                pulled += J_pull[i, c, k] * tensions[i, c]
            for s in range(springs):
                pulled += J_Ls[i, s, k] * spring_forces[i, s]
            Q[i, k] -= pulled
            for m in range(angles):
                K[i, k, m] += hessian[i, k, m] + load_K[i, k, m]
    return (
        X,
        L_c,
        J_Lc,
        L_s,
        J_Ls,
        tensions,
        spring_forces,
        Q,
        K,
        load_Q,
        energy,
        full_rate,
        stretch,
    )


@kernel
def frictional_cable_terms(
    q, hole_radius, spans, i, L_c, J_Lc, values, elastic, pull_only, sliding, arm_fields,
    tensions, J_pull, K,
):  # fmt: skip
    """The cables of configuration i with hole friction (``hole_friction``): every span of
    cable c carries its spool tension T_c times its share r_j (``span_shares``), so the
    cable pulls with -J_pull^T T, J_pull = sum_j r_j dl_j/dq, and adds to K = -dQ/dq

        J_pull dT/dq^T + T sum_j dl_j/dq dr_j/dq^T

    (the share-weighted Hessian of the spans is ``tension_hessian_into``'s, with the
    shares for ``cable_crosses_joint``). Elastic (``values`` u): T = (E A / u)(L - u) / w,
    w = (box + sum_j r_j l_j) / L, while taut; given (``values`` T): dT/dq = (E A / L) / w
    dL/dq, as eq. (20) takes a cable held at a tension (so K is not -dQ/dq there, as
    without friction). Writes ``tensions`` (3m,), ``J_pull`` (3m, 4m) and adds to ``K``
    (4m, 4m); returns the shares (2m, 3m)."""
    arm = ArmConstants(*arm_fields)
    cables, angles = J_Lc.shape
    share, d_share = span_shares(
        joint_own_angles(q, arm_fields), hole_radius, sliding, arm_fields, True
    )
    for c in range(cables):
        J_pull[c] = 0.0
        d_weighted = np.zeros(angles)  # d(box + sum_j r_j l_j)/dq
        weighted = arm.box_length_m
        for j in range(share.shape[0]):
            if arm.cable_crosses_joint[j, c] == 0.0:
                continue
            a, b = arm.span_angle_index[0, j], arm.span_angle_index[1, j]
            dl_a, dl_b = spans[1, j, c, i], arm.span_angle_sign[1, j, 0] * spans[2, j, c, i]
            J_pull[c, a] += share[j, c] * dl_a
            J_pull[c, b] += share[j, c] * dl_b
            weighted += share[j, c] * spans[0, j, c, i]
            d_weighted += spans[0, j, c, i] * d_share[j, c]
        d_weighted += J_pull[c]
        mean_ratio = weighted / L_c[c]
        d_mean_ratio = (d_weighted - mean_ratio * J_Lc[c]) / L_c[c]
        rigidity = arm.cable_axial_rigidity_N
        if elastic:
            tension, rate = cable_tension(L_c[c], values[c], rigidity, pull_only)
            tension = spool_tension(tension, L_c[c], weighted)
            d_tension = (rate * J_Lc[c] - tension * d_mean_ratio) / mean_ratio
        else:
            tension = values[c]
            d_tension = (rigidity / L_c[c]) / mean_ratio * J_Lc[c]
        tensions[c] = tension
        for a in range(angles):
            for b in range(angles):
                K[a, b] += J_pull[c, a] * d_tension[b]
        for j in range(share.shape[0]):
            if arm.cable_crosses_joint[j, c] == 0.0:
                continue
            a, b = arm.span_angle_index[0, j], arm.span_angle_index[1, j]
            dl_a, dl_b = spans[1, j, c, i], arm.span_angle_sign[1, j, 0] * spans[2, j, c, i]
            for k in range(angles):
                K[a, k] += tension * dl_a * d_share[j, c, k]
                K[b, k] += tension * dl_b * d_share[j, c, k]
    return share


def cable_and_spring_stiffness(
    *, cables: CableKinematics, cable_rate_N_per_m: np.ndarray, arm: Arm
) -> np.ndarray:
    """The two terms of eq. (20), J_Lc^T K_c J_Lc + J_Ls^T K_s J_Ls (N, 4m, 4m) [N m/rad]:
    every cable of axial rate K_c (N, 3m) [N/m] and every spring (eq. 22, K_s = k_a I)
    along its length, at the pose of ``cables`` (``cable_and_spring_stiffness_kernel``)."""
    rate = np.broadcast_to(cable_rate_N_per_m, cables.cable_lengths_m.shape)
    return cable_and_spring_stiffness_kernel(
        writable(cables.J_Lc),
        writable(rate),
        writable(cables.J_Ls),
        float(arm.spring_stiffness_N_per_m),
    )


@kernel
def cable_and_spring_stiffness_kernel(J_Lc, cable_rate, J_Ls, spring_rate):
    """eq. (20) with eq. (22): J_Lc^T diag(K_c) J_Lc + k_a J_Ls^T J_Ls for every
    configuration of the batch (N, 4m, 4m)."""
    n, cables, angles = J_Lc.shape
    K = np.zeros((n, angles, angles))
    for i in range(n):
        for c in range(cables):
            for a in range(angles):
                weighted = cable_rate[i, c] * J_Lc[i, c, a]
                if weighted != 0.0:
                    for b in range(angles):
                        K[i, a, b] += weighted * J_Lc[i, c, b]
        for s in range(J_Ls.shape[1]):
            for a in range(angles):
                weighted = spring_rate * J_Ls[i, s, a]
                if weighted != 0.0:
                    for b in range(angles):
                        K[i, a, b] += weighted * J_Ls[i, s, b]
    return K


def load_terms(
    *, pose: ChainPose, arm: Arm, loads: Loads
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Generalized force of gravity and the end wrench (N, 4m), its stiffness -dQ/dq
    (N, 4m, 4m), and the work potential sum f . p of gravity and the end force (N,) [J]
    (the end torque has none) (``load_terms_kernel``)."""
    return load_terms_kernel(
        pose.X_AD_rows,
        arm.constants,
        loads.gravity_m_per_s2,
        loads.end_force_N,
        loads.end_torque_N_m,
    )


@kernel
def load_terms_kernel(X_AD_rows, arm_fields, gravity, end_force, end_torque):
    """``load_terms`` at the chain poses X_AD_rows: the weight m g of every unit at its
    centre of mass (``kinematics.unit_centres_into``) and the end force at the end point,
    by ``kinematics.point_load_terms_into``."""
    arm = ArmConstants(*arm_fields)
    angles, n = X_AD_rows.shape[0] - 1, X_AD_rows.shape[1]
    units = angles // 2
    frame_rows = np.empty(units + 1, dtype=np.int64)
    points = np.empty((n, units + 1, 3))
    forces = np.empty((n, units + 1, 3))
    unit_centres_into(X_AD_rows, arm.com_fraction, arm.d_a_m + arm.d_b_m, points[:, :units])
    work = np.zeros(n)
    for k in range(units + 1):
        frame_rows[k] = 2 * (k + 1) if k < units else angles
        for i in range(n):
            for axis in range(3):
                if k == units:
                    points[i, k, axis] = X_AD_rows[angles, i, axis, 3]
                    forces[i, k, axis] = end_force[axis]
                else:
                    forces[i, k, axis] = arm.unit_mass_kg * gravity[axis]
                work[i] += points[i, k, axis] * forces[i, k, axis]
    Q, K = np.empty((n, angles)), np.empty((n, angles, angles))
    point_load_terms_into(X_AD_rows, frame_rows, points, forces, end_torque, arm.row_of_angle, Q, K)
    return Q, K, work


@kernel
def terms_at_tensions_kernel(q, hole_radius, tensions, arm_fields, gravity, end_force, end_torque):
    """``statics_terms_kernel`` at one configuration q (4m,) with the cable tensions T
    (3m,) given (not from a stretch), hole radius r_c, no hole friction."""
    return statics_terms_kernel(
        q.reshape(1, -1),
        np.full(1, hole_radius),
        tensions.reshape(1, -1),
        False,
        True,
        np.zeros((1, tensions.size)),
        arm_fields,
        gravity,
        end_force,
        end_torque,
    )


@kernel
def hung_mass_fit_kernel(q, hole_radius, tensions, arm_fields, gravity, end_force, end_torque):
    """eq. (18) with a mass m hung at the end besides the loads: Q(q, T; m) = Q_0 + m G,
    G = J_p^T g the end point's share of a unit weight; the least-squares m =
    -(G . Q_0) / (G . G) at one configuration q (4m,) with the cable tensions T (3m,)."""
    terms = terms_at_tensions_kernel(
        q, hole_radius, tensions, arm_fields, gravity, end_force, end_torque
    )
    none = np.zeros(3)
    unit_weight, _, _ = load_terms_kernel(terms[0], arm_fields, none, gravity, none)
    G, Q_0 = unit_weight[0], terms[7][0]
    return -np.dot(G, Q_0) / np.dot(G, G)


@dataclass(frozen=True)
class Holding:
    """The tensions that best hold a pose, and whether they hold it."""

    cable_tensions_N: np.ndarray  # (3m,) inside the bounds
    spring_tensions_N: np.ndarray  # (6m,) set by the pose
    residual_N_m: np.ndarray  # (4m,) generalized force left unbalanced, per angle
    feasible: bool  # every |residual| below tolerance
    message: str  # what holds the pose, or which angle cannot be held and by how much


def tension_upper_bound_N(*, arm: Arm, tension_min_N: float, tension_max_N: float | None) -> float:
    """The upper tension bound (the drives' continuous limit when None), both bounds checked:
    0 <= tension_min_N < tension_max_N [N]."""
    upper = arm.cable_tension_limit_N if tension_max_N is None else tension_max_N
    check_in_range("tension_min_N", tension_min_N, low=0.0, unit="N")
    check_in_range("tension_max_N", upper, low=tension_min_N, unit="N", low_open=True)
    return upper


def holding_tensions(
    *,
    arm: Arm,
    q_rad: np.ndarray,
    radius_m: float,
    loads: Loads,
    tension_min_N: float = 0.0,
    tension_max_N: float | None = None,
    tolerance_N_m: float = 1e-9,
) -> Holding:
    """Cable tensions in [tension_min_N, tension_max_N] that best hold the pose ``q_rad``.

    The pose fixes the spring forces, so the tensions must satisfy J_Lc^T T_c = b with
    b = Q_loads - J_Ls^T T_s: 4m equations in 3m tensions, solved by bounded least squares.
    Near the straight pose equal tensions in a group of three cables make almost no moment,
    so the pose says almost nothing about them (a pre-tension is invisible in it) and least
    squares alone would pile on tension to shave the residual: a pose that cannot be held
    gets the least-tension fit (``_least_tension_fits``), one that can gets its exact
    tensions, and ``tension_min_N`` sets a pre-tension floor. The
    default upper bound is the drives' continuous limit ``arm.cable_tension_limit_N``.

    A pose is held when every angle's residual is below ``tolerance_N_m``; otherwise the
    message names the angle with the largest residual. A pose that only a pushing cable
    could hold comes back infeasible.
    """
    q = arm.check_angles(q_rad).reshape(arm.num_angles)
    upper = tension_upper_bound_N(arm=arm, tension_min_N=tension_min_N, tension_max_N=tension_max_N)
    terms = statics_terms(
        q_rad=q, radius_m=radius_m, arm=arm, loads=loads, cable_tensions=np.zeros(arm.num_cables)
    )
    J_Lc = terms.cables.J_Lc[0]
    b = terms.generalized_force_N_m[0]  # loads minus springs, with zero cable tension
    # If some tensions hold the pose exactly, they are unique (J_Lc has full rank away
    # from the straight pose) and are the answer; if none do, the least-tension fit is.
    least, exact = _least_tension_fits(J_Lc.T, b, low=tension_min_N, high=upper)
    held_exactly = np.abs(b - J_Lc.T @ exact).max() < tolerance_N_m
    tensions = exact if held_exactly else least
    residual = b - J_Lc.T @ tensions
    worst = int(np.argmax(np.abs(residual)))
    feasible = bool(np.abs(residual).max() < tolerance_N_m)
    if feasible:
        message = f"held: largest residual {np.abs(residual).max():.2e} N m"
    else:
        at_bound = np.flatnonzero(
            np.isclose(tensions, tension_min_N, atol=1e-9) | np.isclose(tensions, upper, rtol=1e-9)
        )
        message = (
            f"cannot be held: {angle_name(worst)} is left with {residual[worst]:+.4g} N m"
            f" unbalanced; cables at a tension bound: {[cable_name(c) for c in at_bound]}"
        )
    return Holding(
        cable_tensions_N=tensions,
        spring_tensions_N=terms.spring_tensions_N[0],
        residual_N_m=residual,
        feasible=feasible,
        message=message,
    )


def _least_tension_fits(
    A: np.ndarray, b: np.ndarray, *, low: float, high: float
) -> tuple[np.ndarray, np.ndarray]:
    """Two bounded least-squares solutions of A x = b: one that prefers small x where A
    barely constrains it (a Tikhonov term of 1e-6 of A's largest singular value), and that
    one corrected by an undamped solve, which removes what the damping left of the
    residual wherever the bounds allow."""
    n = A.shape[1]
    damping = 1e-6 * np.linalg.norm(A, 2)
    least = lsq_linear(
        np.vstack([A, damping * np.eye(n)]),
        np.concatenate([b, np.zeros(n)]),
        bounds=(low, high),
        method="bvls",
        tol=1e-14,
    ).x
    correction = lsq_linear(
        A, b - A @ least, bounds=(low - least, high - least), method="bvls", tol=1e-14
    ).x
    return least, least + correction


def angle_name(index: int) -> str:
    """'phi_2 (pitch of joint 2)' for the angle at ``index`` of q."""
    joint, which = divmod(index, 2)
    symbol, axis = ("phi", "pitch") if which == 0 else ("psi", "yaw")
    return f"{symbol}_{joint + 1} ({axis} of joint {joint + 1})"


def cable_name(index: int) -> str:
    """'cable 1.2' (segment 1, hole 2; the README's numbering) for the cable at ``index``."""
    segment, hole = divmod(index, 3)
    return f"cable {segment + 1}.{hole + 1}"
