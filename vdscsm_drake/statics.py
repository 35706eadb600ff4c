"""Statics (Section III.B, eq. 13-18): loads, equilibrium, forward statics, holding tensions.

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
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import lsq_linear

from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import (
    CableKinematics,
    assemble_cable_kinematics,
    joint_angles_from_cable_lengths,
    joint_spans,
    tension_hessian,
)
from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.kinematics import (
    ChainPose,
    external_load_terms,
    forward_kinematics,
    unit_centres_of_mass,
)

STANDARD_GRAVITY_M_PER_S2 = 9.80665


def _vector3(value: object, name: str) -> np.ndarray:
    vector = np.asarray(value, dtype=float)
    if vector.shape != (3,) or not np.all(np.isfinite(vector)):
        raise InputError(f"{name} = {value!r}: expected three finite numbers")
    return vector


@dataclass(frozen=True)
class Loads:
    """External loads, in the arm frame A: gravity and a wrench on the end frame."""

    # Acceleration of gravity [m/s^2]; default -Z (the horizontal arm of the load tests).
    gravity_m_per_s2: np.ndarray = field(
        default_factory=lambda: np.array([0.0, 0.0, -STANDARD_GRAVITY_M_PER_S2])
    )
    end_force_N: np.ndarray = field(default_factory=lambda: np.zeros(3))  # at the end point
    end_torque_N_m: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        for name in ("gravity_m_per_s2", "end_force_N", "end_torque_N_m"):
            object.__setattr__(self, name, _vector3(getattr(self, name), name))

    @classmethod
    def with_hanging_mass(cls, *, mass_kg: float, gravity_m_per_s2: object = None) -> Loads:
        """Gravity plus a mass hung at the end point (a force m g, no torque)."""
        check_in_range("mass_kg", mass_kg, low=0.0, unit="kg")
        gravity = cls().gravity_m_per_s2 if gravity_m_per_s2 is None else gravity_m_per_s2
        gravity = _vector3(gravity, "gravity_m_per_s2")
        return cls(gravity_m_per_s2=gravity, end_force_N=mass_kg * gravity)


def cable_tensions_N(
    *,
    cable_lengths_m: np.ndarray,
    unstretched_lengths_m: np.ndarray,
    arm: Arm,
    pull_only: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Elastic cable tensions T = (E A / u) (L - u), zero where slack; and dT/dL (N/m)."""
    rate = arm.cable_axial_rigidity_N / unstretched_lengths_m
    stretch = cable_lengths_m - unstretched_lengths_m
    taut = stretch > 0.0 if pull_only else np.ones_like(stretch, dtype=bool)
    return np.where(taut, rate * stretch, 0.0), np.where(taut, rate, 0.0)


def spring_tensions_N(*, spring_lengths_m: np.ndarray, arm: Arm) -> np.ndarray:
    """Axial spring forces T_a = k_a (L_s - (d_A + d_B)) - preload, positive in tension."""
    return (
        arm.spring_stiffness_N_per_m * (spring_lengths_m - arm.joint_pitch_m) - arm.spring_preload_N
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
) -> StaticsTerms:
    """Q(q) and K(q) with elastic cables (``unstretched_lengths_m``) or with given tensions.

    With given ``cable_tensions`` (N, 3m) the cables are held at those tensions and their
    stiffness is E A / L_c(q), as eq. (20) takes it; with unstretched lengths u the tensions
    follow from the stretch and the stiffness is E A / u for taut cables, 0 for slack ones.
    """
    q = arm.check_angles(q_rad).reshape(-1, arm.num_angles)
    if (unstretched_lengths_m is None) == (cable_tensions is None):
        raise TypeError("give exactly one of unstretched_lengths_m and cable_tensions")
    pose = forward_kinematics(q_rad=q, arm=arm)
    spans = joint_spans(q_rad=q, radius_m=radius_m, arm=arm, second_derivatives=True)
    kin = assemble_cable_kinematics(*spans[:3], arm=arm)
    if unstretched_lengths_m is not None:
        u = np.broadcast_to(unstretched_lengths_m, kin.cable_lengths_m.shape)
        tensions, rate = cable_tensions_N(
            cable_lengths_m=kin.cable_lengths_m,
            unstretched_lengths_m=u,
            arm=arm,
            pull_only=pull_only,
        )
        full_rate, stretch = arm.cable_axial_rigidity_N / u, kin.cable_lengths_m - u
    else:
        tensions = np.broadcast_to(
            np.asarray(cable_tensions, dtype=float), kin.cable_lengths_m.shape
        )
        rate = full_rate = arm.cable_axial_rigidity_N / kin.cable_lengths_m
        stretch = np.full_like(rate, np.nan)
    springs = spring_tensions_N(spring_lengths_m=kin.spring_lengths_m, arm=arm)
    load_force, load_stiffness, load_work = load_terms(pose=pose, arm=arm, loads=loads)
    spring_extension = kin.spring_lengths_m - arm.joint_pitch_m
    energy = (
        (0.5 * arm.spring_stiffness_N_per_m * spring_extension - arm.spring_preload_N)
        * spring_extension
    ).sum(axis=1) - load_work
    if unstretched_lengths_m is None:
        energy = np.full_like(energy, np.nan)
    else:
        energy = energy + 0.5 * (tensions * tensions / np.where(rate > 0.0, rate, 1.0)).sum(axis=1)
    J_Lc_T, J_Ls_T = np.swapaxes(kin.J_Lc, 1, 2), np.swapaxes(kin.J_Ls, 1, 2)
    Q = load_force - (J_Lc_T @ tensions[:, :, None] + J_Ls_T @ springs[:, :, None])[:, :, 0]
    K = (
        cable_and_spring_stiffness(cables=kin, cable_rate_N_per_m=rate, arm=arm)
        + tension_hessian(
            span_second_derivatives=spans[3:],
            cable_tensions_N=tensions,
            spring_tensions_N=springs,
            arm=arm,
        )
        + load_stiffness
    )
    return StaticsTerms(
        pose=pose,
        cables=kin,
        cable_tensions_N=tensions,
        spring_tensions_N=springs,
        generalized_force_N_m=Q,
        stiffness_N_m_per_rad=K,
        load_generalized_force_N_m=load_force,
        potential_energy_J=energy,
        cable_rate_N_per_m=full_rate,
        cable_stretch_m=stretch,
    )


def cable_and_spring_stiffness(
    *, cables: CableKinematics, cable_rate_N_per_m: np.ndarray, arm: Arm
) -> np.ndarray:
    """The two terms of eq. (20), J_Lc^T K_c J_Lc + J_Ls^T K_s J_Ls (N, 4m, 4m) [N m/rad]:
    every cable of axial rate K_c (N, 3m) [N/m] and every spring (eq. 22, K_s = k_a I)
    along its length, at the pose of ``cables``."""
    J_Lc_T, J_Ls_T = np.swapaxes(cables.J_Lc, 1, 2), np.swapaxes(cables.J_Ls, 1, 2)
    return (J_Lc_T * cable_rate_N_per_m[:, None, :]) @ cables.J_Lc + (
        arm.spring_stiffness_N_per_m * (J_Ls_T @ cables.J_Ls)
    )


def load_terms(
    *, pose: ChainPose, arm: Arm, loads: Loads
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Generalized force of gravity and the end wrench (N, 4m), its stiffness -dQ/dq
    (N, 4m, 4m), and the work potential sum f . p of gravity and the end force (N,) [J]
    (the end torque has none)."""
    rows, centres = unit_centres_of_mass(pose=pose, arm=arm)
    weight = arm.unit_mass_kg * loads.gravity_m_per_s2
    forces = np.concatenate([np.broadcast_to(weight, (rows.size, 3)), loads.end_force_N[None]])
    points = np.concatenate([centres, pose.p_AE[:, None, :]], axis=1)
    torque = loads.end_torque_N_m if np.any(loads.end_torque_N_m) else None
    Q, K = external_load_terms(
        pose=pose,
        arm=arm,
        frame_rows=np.append(rows, arm.dh.a_m.size),
        points_A_m=points,
        forces_A_N=forces,
        end_torque_A_N_m=torque,
    )
    return Q, K, (points * forces).sum(axis=(1, 2))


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
) -> Equilibrium:
    """The equilibrium angles and tensions for given unstretched cable lengths and loads.

    A Newton method on Q(q) = 0 that predicts which cables go slack (``_newton_step``) and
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
    """
    u = np.asarray(unstretched_lengths_m, dtype=float).reshape(-1, arm.num_cables)
    check_in_range("unstretched_lengths_m", u, low=arm.box_length_m, unit="m", low_open=True)
    check_in_range("tolerance_N_m", tolerance_N_m, low=0.0, unit="N m", low_open=True)
    arm.unit.check_radius(radius_m)
    n = u.shape[0]
    if q_initial_rad is None:
        # One step of eq. (7) from the straight pose towards the equal-bend pose whose cable
        # lengths are u, closely enough for Newton to start from.
        step = joint_angles_from_cable_lengths(
            cable_lengths_m=u, radius_m=radius_m, arm=arm, max_iterations=1
        )
        q = np.clip(step.q_rad, -arm.joint_limit_rad, arm.joint_limit_rad)
    else:
        q = np.array(np.broadcast_to(arm.check_angles(q_initial_rad), (n, arm.num_angles)))

    def evaluate(angles: np.ndarray, lengths: np.ndarray) -> StaticsTerms:
        return statics_terms(
            q_rad=angles,
            radius_m=radius_m,
            arm=arm,
            loads=loads,
            unstretched_lengths_m=lengths,
            pull_only=pull_only,
        )

    conservative = not np.any(loads.end_torque_N_m)
    terms = evaluate(q, u)
    Q, K = terms.generalized_force_N_m.copy(), terms.stiffness_N_m_per_rad.copy()
    energy = terms.potential_energy_J.copy()
    tensions, springs = terms.cable_tensions_N.copy(), terms.spring_tensions_N.copy()
    J_Lc, rate = terms.cables.J_Lc.copy(), terms.cable_rate_N_per_m.copy()
    stretch, p_AE = terms.cable_stretch_m.copy(), terms.pose.p_AE.copy()
    fraction = np.ones(n)  # of the Newton step, halved on every refused trial
    iterations = np.zeros(n, dtype=int)
    for _ in range(max_iterations):
        residual = np.abs(Q).max(axis=1)
        active = np.flatnonzero((residual >= tolerance_N_m) & (fraction > 1e-10))
        if active.size == 0:
            break
        step = _newton_step(
            K=K[active],
            Q=Q[active],
            J_Lc=J_Lc[active],
            rate=rate[active],
            stretch=stretch[active],
            pull_only=pull_only,
            prefer_plain=fraction[active] < 0.5,
        )
        step *= fraction[active][:, None]
        trial = evaluate(q[active] + step, u[active])
        trial_Q = trial.generalized_force_N_m
        trial_residual = np.abs(trial_Q).max(axis=1)
        # Far from the solution the energy must fall by a fair share of what the step
        # promises (Armijo); close to it, where energy differences drown in round-off, or
        # with a torque that has no potential, the residual must fall.
        promised = np.maximum(np.einsum("ni,ni->n", Q[active], step), 0.0)
        by_energy = trial.potential_energy_J <= energy[active] - 1e-4 * promised
        by_residual = trial_residual < residual[active]
        # "Close": the energy the step promises is near round-off of the energy itself.
        close = promised < 1e-9 * (np.abs(energy[active]) + 1e-3)
        better = np.where(close | (not conservative), by_residual, by_energy)
        taken = active[better]
        q[taken] += step[better]
        Q[taken], K[taken] = trial_Q[better], trial.stiffness_N_m_per_rad[better]
        energy[taken] = trial.potential_energy_J[better]
        tensions[taken], springs[taken] = (
            trial.cable_tensions_N[better],
            trial.spring_tensions_N[better],
        )
        J_Lc[taken], rate[taken] = trial.cables.J_Lc[better], trial.cable_rate_N_per_m[better]
        stretch[taken], p_AE[taken] = trial.cable_stretch_m[better], trial.pose.p_AE[better]
        fraction[active] = np.where(better, 1.0, 0.5 * fraction[active])
        iterations[active] += 1
    residual = np.abs(Q).max(axis=1)
    K_symmetric = 0.5 * (K + np.swapaxes(K, 1, 2))
    return Equilibrium(
        q_rad=q,
        cable_tensions_N=tensions,
        spring_tensions_N=springs,
        p_AE_m=p_AE,
        residual_N_m=residual,
        iterations=iterations,
        converged=residual < tolerance_N_m,
        stable=np.linalg.eigvalsh(K_symmetric)[:, 0] > 0.0,
        slack=(stretch <= 0.0) if pull_only else np.zeros_like(tensions, dtype=bool),
        within_limits=np.all(np.abs(q) <= arm.joint_limit_rad, axis=1),
        over_tension_limit=np.abs(tensions) > arm.cable_tension_limit_N,
    )


# The largest change of any angle in one Newton step [rad]; longer steps are shortened.
_MAX_STEP_RAD = 0.2


def _newton_step(
    *,
    K: np.ndarray,
    Q: np.ndarray,
    J_Lc: np.ndarray,
    rate: np.ndarray,
    stretch: np.ndarray,
    pull_only: bool,
    prefer_plain: np.ndarray,
) -> np.ndarray:
    """A Newton step for Q(q + dq) = 0 that predicts which cables go slack or taut.

    Linearising each cable's stretch, T_c(dq) = rate_c max(stretch_c + J_c dq, 0), the step
    solves Q - K_rest dq - J_Lc^T (T(dq) - T) = 0 with the set of taut cables updated until
    it no longer changes (a semi-smooth Newton step), so that a load that slackens cables
    is taken in one step instead of many refused ones. The symmetric part of the matrix is
    inverted with the absolute values of its eigenvalues (floored at 1e-6 of the largest),
    so that a saddle never turns the step uphill; near a stable equilibrium this is the
    plain Newton step K^-1 Q.
    """
    taut = stretch > 0.0 if pull_only else np.ones_like(stretch, dtype=bool)
    plain = _saddle_free_solve(K, Q)  # with the cables that are taut now: always downhill
    if not pull_only:
        return _shorten(plain)
    J_T = np.swapaxes(J_Lc, 1, 2)
    K_rest = K - (J_T * (rate * taut)[:, None, :]) @ J_Lc
    Q_rest = Q + (J_T @ (rate * taut * stretch)[:, :, None])[:, :, 0]
    step = plain
    for _ in range(2 * stretch.shape[1]):
        predicted = stretch + (J_Lc @ step[:, :, None])[:, :, 0] > 0.0
        if np.array_equal(predicted, taut):
            break
        taut = predicted
        matrix = K_rest + (J_T * (rate * taut)[:, None, :]) @ J_Lc
        rhs = Q_rest - (J_T @ (rate * taut * stretch)[:, :, None])[:, :, 0]
        step = _saddle_free_solve(matrix, rhs)
    # The predicted set can make the step point uphill in energy; then, or where the
    # caller asks for it after refused steps, fall back to the plain step.
    uphill = np.einsum("ni,ni->n", Q, step) <= 0.0
    return _shorten(np.where((uphill | prefer_plain)[:, None], plain, step))


def _shorten(step: np.ndarray) -> np.ndarray:
    """The step, scaled down so that no angle changes by more than _MAX_STEP_RAD."""
    longest = np.abs(step).max(axis=1, keepdims=True)
    return step * np.minimum(1.0, _MAX_STEP_RAD / np.maximum(longest, 1e-300))


def _saddle_free_solve(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """|sym(matrix)|^-1 rhs, with eigenvalue magnitudes floored at 1e-6 of the largest.

    When every matrix of the batch is positive definite (the usual case near a stable
    equilibrium) this is a Cholesky solve; otherwise an eigendecomposition.
    """
    symmetric = 0.5 * (matrix + np.swapaxes(matrix, 1, 2))
    try:
        np.linalg.cholesky(symmetric)
    except np.linalg.LinAlgError:
        pass
    else:
        return np.linalg.solve(symmetric, rhs[:, :, None])[:, :, 0]
    eigenvalues, vectors = np.linalg.eigh(symmetric)
    magnitude = np.abs(eigenvalues)
    floor = 1e-6 * magnitude.max(axis=1, keepdims=True)
    coefficients = (np.swapaxes(vectors, 1, 2) @ rhs[:, :, None])[:, :, 0] / np.maximum(
        magnitude, floor
    )
    return (vectors @ coefficients[:, :, None])[:, :, 0]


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
