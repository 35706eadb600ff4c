"""Statics-constrained inverse kinematics (eq. 8-10 and 18): Newton's method on the KKT
conditions, with SNOPT (MathematicalProgram) as the fallback.

Decision variables: the joint angles q (4m) and the cable tensions T (3m); the radius is
fixed. Constraints: the end point at the target (eq. 8-10), the equilibrium of eq. (18)
with gravity, the springs and the end load,

    Q(q, T) = Q_loads(q) - J_Lc(q)^T T - J_Ls(q)^T T_s(q) = 0    (4m equations),

the tension bounds T_min <= T <= T_max (the drives' continuous limit by default: motor,
gearhead and spool, ``drive.cable_tension_limit_N``) and the joint limits. The cables only
pull (T_min >= 0), and each cable acts on every joint it crosses, so the two joints of a
segment are not independent: the 4m equations in 3m tensions restrict the poses that can
be held. Objective: the least sum of squared tensions, sum (T / T_max)^2.

The constraints carry their analytic gradients (``reach_and_balance``): d(p_AE)/dq is the
translational part of the geometric Jacobian (eq. 11), dQ/dq at fixed tensions is minus
the stiffness of eq. (19) without the cables' own elasticity, and dQ/dT = -J_Lc^T.

Newton's method (``solver="auto"``, the default), in two steps:

1. Vertices. 3 + 4m equations in 4m angles leave three tensions free when the other
   3m - 3 cables sit at T_min, and the least-tension answer is often such a vertex (129
   of the benchmark's 200; the other 71 have one more cable taut). For every choice of
   the three cables that carry the load, the equations are a square system in (q, the
   three tensions); Newton's method solves all C(3m, 3) of them at once (one batched
   model evaluation per iteration) from the straight pose, whose singular axial
   direction makes the first step regularised least squares. The vertices that converge
   with tensions in bounds and angles inside the limits are the starts of step 2, the
   least tension first.
2. KKT. Newton's method on the KKT conditions of the problem with the cables at a bound
   held there (an active-set SQP). The Hessian of the Lagrangian is the objective's plus
   forward differences in q of J^T lambda (the constraints are linear in T), from one
   batched evaluation at q and q + h e_j; the constraint Jacobian is exact. A step changes
   no angle by more than 0.2 rad and no tension by more than T_max / 10; a free tension
   that would cross a bound stops at it and is held; once converged, a held cable whose
   multiplier shows that releasing it lowers the tension is released, and the iteration
   goes on.

An answer is accepted when the step and the constraint residual are at round-off, every
held cable's multiplier has the sign of a minimum, the reduced Hessian is positive
definite (a strict local minimum), the angles lie strictly inside the joint limits (Newton
does not hold a joint at its limit) and the model's checks below pass. A warm start
(``q_initial_rad`` with ``cable_tensions_initial_N``, e.g. the last answer for a nearby
target) starts step 2 there and skips step 1 unless that fails.

SNOPT, when no Newton answer is accepted (a target that cannot be held; an answer with a
joint at its limit, or a cable at T_max that step 2 does not run into from a vertex) or
with ``solver="SNOPT"``: the same problem as a MathematicalProgram, solved from Whitney's
pose with the tensions that best hold it (``statics.holding_tensions``) and, if that
start fails, from Whitney's poses of seeded random starts.

The problem is not convex: other arm shapes reach the same target held by other cables,
each a local minimum. SNOPT returns the one its path from Whitney's pose falls into,
Newton the least-tension vertex reached from the straight pose, refined. On the
benchmark's 200 targets Newton returned SNOPT's answer on 134 and a lower-tension one on
the other 66 (there SNOPT pretensions all six cables: a sum of squares about 20 times
Newton's), never a higher one.

Every result is verified with the model: end position error, equilibrium residual and
tension bounds. A target the arm cannot hold is reported infeasible with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from itertools import combinations
from typing import Literal

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import MathematicalProgram, SnoptSolver, Solve

from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import unstretched_lengths_from_payout_m
from vdscsm_drake.compiled import kernel
from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.ik import whitney_ik
from vdscsm_drake.kinematics import forward_kinematics, geometric_jacobian
from vdscsm_drake.progress import Progress
from vdscsm_drake.statics import (
    Loads,
    forward_statics,
    holding_tensions,
    statics_terms,
    tension_upper_bound_N,
)
from vdscsm_drake.unit_conversions import M_TO_MM

# What a solution must meet, by the model.
POSITION_TOLERANCE_M = 1e-4
EQUILIBRIUM_TOLERANCE_N_M = 1e-6

Solver = Literal["auto", "SNOPT"]

# Newton's method.
_CARRYING_CABLES = 3  # free tensions at a vertex: 3 + 4m equations, 4m angles
_VERTEX_ITERATIONS = 10
# Vertices given up before they converge, to save evaluations: after _STALLED_AFTER
# evaluations one still _STALLED_RESIDUAL from converged, after _SLACK_AFTER one with a
# carrying tension below T_min - _SLACK_MARGIN T_max. On the benchmark's 200 targets every
# vertex that converges inside the bounds is below 1e-4 after 7 evaluations and above
# T_min - 2 N after 5.
_STALLED_AFTER = 7
_STALLED_RESIDUAL = 1e-2  # [mm, N m]
_SLACK_AFTER = 5
_SLACK_MARGIN = 0.1
_KKT_ITERATIONS = 20
_CONVERGED_RESIDUAL = 1e-9  # |p_AE - target| [mm] and |Q| [N m]
_CONVERGED_STEP = 1e-10  # [rad], and [N] relative to T_max
_MULTIPLIER_TOLERANCE = 1e-12  # a held cable's multiplier of the wrong sign [1/N]
_MAX_STEP_RAD = 0.2  # largest angle change of one Newton step
_MAX_STEP_TENSION = 0.1  # largest tension change of one KKT step, per N of T_max
_HESSIAN_STEP_RAD = 1e-6  # forward differences of J^T lambda
_REGULARISATION = 1e-12  # of the first vertex step, relative to trace(J^T J)


@dataclass(frozen=True)
class StaticsIkResult:
    """A held pose for one target, verified with the model."""

    q_rad: np.ndarray  # (4m,)
    cable_tensions_N: np.ndarray  # (3m,)
    success: bool  # every check below passed
    reason: str  # what was found, or why the target cannot be held
    solver: str  # "newton", or the MathematicalProgram's solver ("SNOPT")
    solver_status: str  # "converged" for Newton, else the SolutionResult
    position_residual_m: float  # ||p_AE(q) - target||
    equilibrium_residual_N_m: float  # max |Q(q, T)|
    tensions_within_bounds: bool
    within_limits: bool
    newton_iterations: int  # batched model evaluations of Newton's method, 0 if not run


def statics_ik(
    *,
    arm: Arm,
    p_AE_target_m: np.ndarray,
    radius_m: float,
    loads: Loads,
    tension_min_N: float = 0.0,
    tension_max_N: float | None = None,
    restarts: int = 3,
    seed: int = 0,
    progress: Progress | None = None,
    q_initial_rad: np.ndarray | None = None,
    cable_tensions_initial_N: np.ndarray | None = None,
    solver: Solver = "auto",
) -> StaticsIkResult:
    """The least-tension pose that puts the end at ``p_AE_target_m`` (3,) [m] and holds
    it under ``loads`` with tensions in [tension_min_N, tension_max_N] [N].

    Args:
        restarts, seed: SNOPT's seeded random starts after Whitney's if that one fails.
        progress: gets the starts tried out of 1 + ``restarts`` (an accepted Newton answer
            counts as the first).
        q_initial_rad, cable_tensions_initial_N: a warm start for Newton's method, (4m,)
            [rad] and (3m,) [N], both or neither: e.g. the answer for a nearby target.
        solver: "auto" (Newton's method, SNOPT if no Newton answer is accepted) or
            "SNOPT" (SNOPT alone).
    """
    target = np.asarray(p_AE_target_m, dtype=float)
    if target.shape != (3,):
        raise InputError(f"p_AE_target_m has shape {target.shape}: expected (3,)")
    check_in_range("p_AE_target_m", target, unit="m")
    arm.unit.check_radius(radius_m)
    upper = tension_upper_bound_N(arm=arm, tension_min_N=tension_min_N, tension_max_N=tension_max_N)
    start = _warm_start(arm, q_initial_rad, cable_tensions_initial_N)
    if solver not in ("auto", "SNOPT"):
        raise InputError(f"solver is {solver!r}: expected 'auto' or 'SNOPT'")
    if np.linalg.norm(target) > arm.arm_length_m:
        return _infeasible(
            arm,
            f"the target is {np.linalg.norm(target) * 1e3:.1f} mm from the first joint,"
            f" beyond the arm's reach of {arm.arm_length_m * 1e3:.1f} mm",
        )
    problem = _Problem(
        arm=arm,
        target_m=target,
        radius_m=radius_m,
        loads=loads,
        tension_min_N=tension_min_N,
        tension_max_N=upper,
    )
    iterations = 0
    if solver == "auto":
        answer, iterations = _newton(problem, start)
        if answer is not None:
            if progress is not None:
                progress(1, 1 + restarts)
            q, tensions, checks = answer
            return _result(problem, q, tensions, checks, "newton", "converged", True, iterations)
    q, tensions, checks, name, status, reached = _snopt(
        problem, restarts=restarts, seed=seed, progress=progress
    )
    return _result(problem, q, tensions, checks, name, status, reached, iterations)


def reach_and_balance(
    *,
    q_rad: np.ndarray,
    cable_tensions_N: np.ndarray,
    radius_m: float,
    arm: Arm,
    loads: Loads,
    target_m: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The constraint [p_AE(q) - target (mm); Q(q, T) (N m)] (3 + 4m,) and its Jacobian
    with respect to [q; T], (3 + 4m, 4m + 3m), from one model evaluation; for N
    configurations, q (N, 4m) and T (N, 3m), (N, 3 + 4m) and (N, 3 + 4m, 7m).

    The end point is in mm so that the solvers see position and torque errors on like
    scales. dQ/dq at fixed tensions is minus the stiffness of ``statics_terms`` without the
    cables' own elasticity J_Lc^T diag(E A / L) J_Lc (the tensions are variables here, not
    set by the stretch); dQ/dT = -J_Lc^T.
    """
    q = arm.check_angles(q_rad)
    single = q.ndim == 1
    terms = statics_terms(
        q_rad=q.reshape(-1, arm.num_angles),
        radius_m=radius_m,
        arm=arm,
        loads=loads,
        cable_tensions=cable_tensions_N,
    )
    value, jacobian = _reach_and_balance_kernel(
        terms.pose.p_AE,
        np.asarray(target_m, dtype=float),
        terms.generalized_force_N_m,
        terms.stiffness_N_m_per_rad,
        terms.cables.J_Lc,
        terms.cable_rate_N_per_m,
        geometric_jacobian(pose=terms.pose, arm=arm)[:, 3:, :],
    )
    return (value[0], jacobian[0]) if single else (value, jacobian)


@kernel
def _reach_and_balance_kernel(p_AE, target, Q, K, J_Lc, cable_rate, J_p):
    """``reach_and_balance`` from the model's terms at N configurations: the end point
    p_AE (N, 3) [m], Q (N, 4m), K (N, 4m, 4m), J_Lc (N, 3m, 4m), the cables' rates E A / L
    (N, 3m) and the translational geometric Jacobian J_p (N, 3, 4m)."""
    count, cables, n = J_Lc.shape
    value = np.empty((count, 3 + n))
    jacobian = np.zeros((count, 3 + n, n + cables))
    for k in range(count):
        value[k, :3] = (p_AE[k] - target) * M_TO_MM
        value[k, 3:] = Q[k]
        jacobian[k, :3, :n] = J_p[k] * M_TO_MM
        elastic = (J_Lc[k].T * cable_rate[k]) @ J_Lc[k]
        jacobian[k, 3:, :n] = elastic - K[k]
        jacobian[k, 3:, n:] = -J_Lc[k].T
    return value, jacobian


def with_gradient(*, x: np.ndarray, value: np.ndarray, jacobian: np.ndarray) -> np.ndarray:
    """``value`` as floats, or, for AutoDiffXd ``x``, with the derivatives jacobian dx:
    how a constraint written with numpy and an analytic Jacobian feeds MathematicalProgram."""
    if x.dtype != object:
        return value
    return InitializeAutoDiff(value, jacobian @ ExtractGradient(x))[:, 0]


def holdable_targets(
    *, arm: Arm, radius_m: float, loads: Loads, rng: np.random.Generator, count: int
) -> np.ndarray:
    """``count`` targets the arm can hold (count, 3) [m]: end points of stable equilibria
    within the joint limits of random spool pay-outs in [-4, 0] mm (for tests and
    benchmarks: a random reachable point is mostly not holdable, 3m tensions for 4m
    angles)."""
    targets = []
    while len(targets) < count:
        payout = rng.uniform(-4e-3, 0.0, arm.num_cables)
        u = unstretched_lengths_from_payout_m(payout_m=payout, arm=arm)
        eq = forward_statics(arm=arm, radius_m=radius_m, unstretched_lengths_m=u, loads=loads)
        if eq.converged[0] and eq.stable[0] and eq.within_limits[0]:
            targets.append(eq.p_AE_m[0])
    return np.array(targets)


@dataclass(frozen=True)
class _Problem:
    """One statics IK problem: the target, the radius, the loads and the tension bounds."""

    arm: Arm
    target_m: np.ndarray
    radius_m: float
    loads: Loads
    tension_min_N: float
    tension_max_N: float

    def evaluate(self, q_rad: np.ndarray, tensions_N: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``reach_and_balance`` at q (4m,) with tensions (3m,), or at N configurations
        (N, 4m) with (N, 3m)."""
        return reach_and_balance(
            q_rad=q_rad,
            cable_tensions_N=tensions_N,
            radius_m=self.radius_m,
            arm=self.arm,
            loads=self.loads,
            target_m=self.target_m,
        )

    def objective(self, tensions_N: np.ndarray) -> np.ndarray:
        """sum (T / T_max)^2 over the last axis."""
        return np.sum((tensions_N / self.tension_max_N) ** 2, axis=-1)

    def objective_gradient(self, tensions_N: np.ndarray) -> np.ndarray:
        """d/d[q; T] of the objective, (4m + 3m,): zero in q, 2 T / T_max^2 in T."""
        scale = 2.0 / self.tension_max_N**2
        return np.concatenate([np.zeros(self.arm.num_angles), scale * tensions_N])


@dataclass(frozen=True)
class _Checks:
    """The model's checks of an answer."""

    position_m: float  # ||p_AE(q) - target||
    unbalanced_N_m: float  # max |Q(q, T)|
    bounded: bool  # tensions within their bounds
    within: bool  # angles within the joint limits

    @property
    def passed(self) -> bool:
        """Position within POSITION_TOLERANCE_M, equilibrium within
        EQUILIBRIUM_TOLERANCE_N_M, tensions and angles within their bounds."""
        return (
            self.position_m < POSITION_TOLERANCE_M
            and self.unbalanced_N_m < EQUILIBRIUM_TOLERANCE_N_M
            and self.bounded
            and self.within
        )


def _check(problem: _Problem, q: np.ndarray, tensions: np.ndarray) -> _Checks:
    """Position error by forward kinematics, equilibrium residual by ``statics_terms``,
    tension bounds and joint limits (1e-9 round-off allowed)."""
    arm = problem.arm
    position = forward_kinematics(q_rad=q, arm=arm).p_AE[0] - problem.target_m
    residual = statics_terms(
        q_rad=q, radius_m=problem.radius_m, arm=arm, loads=problem.loads, cable_tensions=tensions
    ).generalized_force_N_m[0]
    return _Checks(
        position_m=float(np.linalg.norm(position)),
        unbalanced_N_m=float(np.abs(residual).max()),
        bounded=bool(
            np.all(tensions >= problem.tension_min_N - 1e-9)
            and np.all(tensions <= problem.tension_max_N + 1e-9)
        ),
        within=bool(np.all(np.abs(q) <= arm.joint_limit_rad + 1e-9)),
    )


def _warm_start(
    arm: Arm, q_initial_rad: np.ndarray | None, cable_tensions_initial_N: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray] | None:
    """The checked warm start (q, T), or None without one."""
    if q_initial_rad is None and cable_tensions_initial_N is None:
        return None
    if q_initial_rad is None or cable_tensions_initial_N is None:
        raise InputError(
            "give q_initial_rad and cable_tensions_initial_N together (a warm start is a"
            " pose with its tensions), or neither"
        )
    q = arm.check_angles(q_initial_rad, name="q_initial_rad")
    if q.shape != (arm.num_angles,):
        raise InputError(f"q_initial_rad has shape {q.shape}: expected ({arm.num_angles},)")
    check_in_range("q_initial_rad", q, unit="rad")
    tensions = np.asarray(cable_tensions_initial_N, dtype=float)
    if tensions.shape != (arm.num_cables,):
        raise InputError(
            f"cable_tensions_initial_N has shape {tensions.shape}: expected ({arm.num_cables},)"
        )
    check_in_range("cable_tensions_initial_N", tensions, unit="N")
    return q.copy(), tensions.copy()


def _newton(
    problem: _Problem, start: tuple[np.ndarray, np.ndarray] | None
) -> tuple[tuple[np.ndarray, np.ndarray, _Checks] | None, int]:
    """Newton's accepted answer (q, T, checks) or None, and the batched model evaluations
    it took: from the warm start, then from the vertices, least tension first."""
    iterations = 0
    if start is not None:
        answer, iterations = _kkt_newton(problem, *start)
        if answer is not None:
            return answer, iterations
    starts, used = _vertices(problem)
    iterations += used
    for q, tensions in starts:
        answer, used = _kkt_newton(problem, q, tensions)
        iterations += used
        if answer is not None:
            return answer, iterations
    return None, iterations


def _vertices(problem: _Problem) -> tuple[list[tuple[np.ndarray, np.ndarray]], int]:
    """Held poses at the target with three cables carrying the load and the others at
    T_min (step 1 of the module docstring), least tension first, and the batched
    evaluations taken."""
    arm = problem.arm
    n = arm.num_angles
    carrying = _carrying_sets(arm.num_cables)
    rows = np.arange(len(carrying))[:, None]
    q = np.zeros((len(carrying), n))
    tensions = np.full((len(carrying), arm.num_cables), problem.tension_min_N)
    slack = problem.tension_min_N - _SLACK_MARGIN * problem.tension_max_N
    found_q, found_tensions = [], []
    for iteration in range(_VERTEX_ITERATIONS):
        value, jacobian = problem.evaluate(q, tensions)
        residual = np.abs(value).max(axis=1)
        done = residual < _CONVERGED_RESIDUAL
        if done.any():
            found_q.append(q[done])
            found_tensions.append(tensions[done])
        moving = np.isfinite(residual) & ~done
        if iteration + 1 >= _STALLED_AFTER:
            moving &= residual <= _STALLED_RESIDUAL
        if iteration + 1 >= _SLACK_AFTER:
            moving &= tensions[rows, carrying].min(axis=1) >= slack
        if not moving.all():
            q, tensions = q[moving], tensions[moving]
            value, jacobian = value[moving], jacobian[moving]
            carrying, rows = carrying[moving], rows[: len(q)]
        if not len(q):
            break
        _vertex_steps_kernel(
            q, tensions, value, jacobian, carrying, iteration == 0, _MAX_STEP_RAD, _REGULARISATION
        )
    if not found_q:
        return [], iteration + 1
    q, tensions = np.concatenate(found_q), np.concatenate(found_tensions)
    inside = (
        np.all(tensions >= problem.tension_min_N, axis=1)
        & np.all(tensions <= problem.tension_max_N, axis=1)
        & np.all(np.abs(q) < arm.joint_limit_rad, axis=1)
    )
    order = np.flatnonzero(inside)[np.argsort(problem.objective(tensions[inside]))]
    return [(q[k], tensions[k]) for k in order], iteration + 1


@cache
def _carrying_sets(num_cables: int) -> np.ndarray:
    """Every choice of the three cables that carry the load, (C(3m, 3), 3)."""
    return np.array(list(combinations(range(num_cables), _CARRYING_CABLES)))


@kernel
def _vertex_steps_kernel(
    q, tensions, value, jacobian, carrying, regularise, max_step_rad, regularisation
):
    """One Newton step of each vertex's square system, in place: the unknowns are the
    angles q (N, 4m) and the tensions of the cables ``carrying`` (N, 3) of ``tensions``
    (N, 3m); ``value`` (N, 3 + 4m) and ``jacobian`` (N, 3 + 4m, 7m) are
    ``reach_and_balance`` there. The step is -A^-1 v, or regularised least squares
    -(A^T A + eps I)^-1 A^T v (eps = ``regularisation`` trace(A^T A)) when ``regularise``
    or A is singular (the straight pose cannot move the end along the arm axis), scaled so
    that no angle changes by more than ``max_step_rad``."""
    count, n = q.shape
    size = n + carrying.shape[1]
    square = np.empty((size, size))
    for k in range(count):
        square[:, :n] = jacobian[k, :, :n]
        for j in range(carrying.shape[1]):
            square[:, n + j] = jacobian[k, :, n + carrying[k, j]]
        solved = False
        if not regularise:
            try:
                step = -np.linalg.solve(square, value[k])
                solved = True
            except Exception:
                solved = False
        if not solved:
            normal = square.T @ square
            normal += regularisation * np.trace(normal) * np.eye(size)
            step = -np.linalg.solve(normal, square.T @ value[k])
        scale = min(1.0, max_step_rad / max(np.abs(step[:n]).max(), 1e-300))
        q[k] += scale * step[:n]
        for j in range(carrying.shape[1]):
            tensions[k, carrying[k, j]] += scale * step[n + j]


def _kkt_newton(
    problem: _Problem, q_start: np.ndarray, tensions_start: np.ndarray
) -> tuple[tuple[np.ndarray, np.ndarray, _Checks] | None, int]:
    """Step 2 of the module docstring from (q_start, tensions_start): the accepted answer
    (q, T, checks) or None, and the batched evaluations taken."""
    arm = problem.arm
    n, c = arm.num_angles, arm.num_cables
    low, high = problem.tension_min_N, problem.tension_max_N
    q, tensions = q_start.astype(float), np.clip(tensions_start, low, high)
    at_low, at_high = tensions <= low, tensions >= high
    probes = np.vstack([np.zeros(n), _HESSIAN_STEP_RAD * np.eye(n)])
    multipliers = None
    for iteration in range(_KKT_ITERATIONS):
        held = np.concatenate([np.zeros(n, dtype=bool), at_low | at_high])
        # With 3m - 3 cables held the constraints fix every free variable: the step needs
        # no curvature, and there is no null space to check.
        curved = int(held.sum()) < c - _CARRYING_CABLES
        configurations = q + probes if curved else q[None]
        values, jacobians = problem.evaluate(
            configurations, np.broadcast_to(tensions, (len(configurations), c))
        )
        value, jacobian = values[0], jacobians[0]
        gradient = problem.objective_gradient(tensions)
        if multipliers is None:
            multipliers = -np.linalg.lstsq(jacobian[:, ~held].T, gradient[~held], rcond=None)[0]
        hessian = _lagrangian_hessian(problem, jacobians, multipliers)
        try:
            step, new_multipliers = _kkt_step(hessian, jacobian, gradient, value, held)
        except np.linalg.LinAlgError:
            return None, iteration + 1
        scaled = np.concatenate([step[:n], step[n:] / high])
        if np.abs(scaled).max() < _CONVERGED_STEP and np.abs(value).max() < _CONVERGED_RESIDUAL:
            # d(Lagrangian)/dT of each cable: >= 0 held at T_min, <= 0 held at T_max.
            bound = (gradient + jacobian.T @ new_multipliers)[n:]
            wrong = np.where(at_low, bound, np.where(at_high, -bound, np.inf))
            if wrong.min() >= -_MULTIPLIER_TOLERANCE:
                return _accepted(problem, q, tensions, hessian, jacobian, held), iteration + 1
            release = int(np.argmin(wrong))
            at_low[release] = at_high[release] = False
            multipliers = new_multipliers
            continue
        fraction, blocking = _step_fraction(step, tensions, at_low | at_high, low, high, n)
        q = q + fraction * step[:n]
        tensions = tensions + fraction * step[n:]
        multipliers = multipliers + fraction * (new_multipliers - multipliers)
        if blocking is not None:
            at_low[blocking] = step[n + blocking] < 0.0
            at_high[blocking] = not at_low[blocking]
            tensions[blocking] = low if at_low[blocking] else high
    return None, _KKT_ITERATIONS


def _lagrangian_hessian(
    problem: _Problem, jacobians: np.ndarray, multipliers: np.ndarray
) -> np.ndarray:
    """Hessian of f + lambda . c in [q; T] (7m, 7m): the objective's 2 / T_max^2 on the
    tensions, plus d/dq_j (J^T lambda) by forward differences from ``jacobians`` at q and
    q + h e_j (1 + 4m, 3 + 4m, 7m), if given beyond the first; c is linear in T, so its
    T-T block is zero."""
    n, c = problem.arm.num_angles, problem.arm.num_cables
    hessian = np.zeros((n + c, n + c))
    hessian[n:, n:] = 2.0 / problem.tension_max_N**2 * np.eye(c)
    if len(jacobians) > 1:
        rows = np.einsum("jki,k->ji", jacobians[1:] - jacobians[0], multipliers)
        rows /= _HESSIAN_STEP_RAD
        hessian[:n, :] += rows
        hessian[n:, :n] = rows[:, n:].T
        hessian[:n, :n] = 0.5 * (rows[:, :n] + rows[:, :n].T)
    return hessian


def _kkt_step(
    hessian: np.ndarray,
    jacobian: np.ndarray,
    gradient: np.ndarray,
    value: np.ndarray,
    held: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The Newton step d and the new multipliers lambda of the equality-constrained QP
    min g.d + d.H d / 2 subject to c + J d = 0 and d = 0 on the held variables."""
    size, rows, fixed = hessian.shape[0], jacobian.shape[0], int(held.sum())
    kkt = np.zeros((size + rows + fixed, size + rows + fixed))
    kkt[:size, :size] = hessian
    kkt[:size, size : size + rows] = jacobian.T
    kkt[size : size + rows, :size] = jacobian
    selector = np.eye(size)[held]
    kkt[:size, size + rows :] = selector.T
    kkt[size + rows :, :size] = selector
    solution = np.linalg.solve(kkt, np.concatenate([-gradient, -value, np.zeros(fixed)]))
    return solution[:size], solution[size : size + rows]


def _step_fraction(
    step: np.ndarray, tensions: np.ndarray, held: np.ndarray, low: float, high: float, n: int
) -> tuple[float, int | None]:
    """The fraction of ``step`` to take: at most ``_MAX_STEP_RAD`` in any angle and
    ``_MAX_STEP_TENSION`` T_max in any tension, and no free tension past a bound; the cable
    whose bound stops the step, if one does."""
    dT = step[n:]
    largest = max(
        float(np.abs(step[:n]).max()) / _MAX_STEP_RAD,
        float(np.abs(dT).max()) / (_MAX_STEP_TENSION * high),
    )
    fraction = min(1.0, 1.0 / max(largest, 1e-300))
    with np.errstate(divide="ignore", invalid="ignore"):
        to_bound = np.where(dT < 0.0, low - tensions, high - tensions) / dT
    to_bound[dT == 0.0] = np.inf
    to_bound[held] = np.inf
    blocking = int(np.argmin(to_bound))
    if to_bound[blocking] < fraction:
        return max(float(to_bound[blocking]), 0.0), blocking
    return fraction, None


def _accepted(
    problem: _Problem,
    q: np.ndarray,
    tensions: np.ndarray,
    hessian: np.ndarray,
    jacobian: np.ndarray,
    held: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, _Checks] | None:
    """(q, T, checks) if the KKT point is a strict local minimum (the Hessian of the
    Lagrangian positive definite on the null space of the constraints and the held
    tensions) strictly inside the joint limits that passes the model's checks."""
    checks = _check(problem, q, tensions)
    if not checks.passed or np.abs(q).max() >= problem.arm.joint_limit_rad:
        return None
    active = np.vstack([jacobian, np.eye(hessian.shape[0])[held]])
    _, singular, vt = np.linalg.svd(active)
    rank = int(np.sum(singular > 1e-12 * singular[0]))
    basis = vt[rank:].T
    if basis.shape[1] and np.linalg.eigvalsh(basis.T @ hessian @ basis).min() <= 0.0:
        return None
    return q, tensions, checks


def _snopt(
    problem: _Problem, *, restarts: int, seed: int, progress: Progress | None
) -> tuple[np.ndarray, np.ndarray, _Checks, str, str, bool]:
    """The MathematicalProgram solved by SNOPT from Whitney's pose, then from Whitney's
    poses of seeded random starts, each with the tensions that best hold it; the first
    verified solution is kept, else the closest point. Returns q, T, the checks, the
    solver's name and status, and whether Whitney IK reached the target at all."""
    arm, target = problem.arm, problem.target_m
    n, c = arm.num_angles, arm.num_cables
    upper = problem.tension_max_N
    program = MathematicalProgram()
    q = program.NewContinuousVariables(n, "q")
    T = program.NewContinuousVariables(c, "T")
    program.AddBoundingBoxConstraint(-arm.joint_limit_rad, arm.joint_limit_rad, q)
    program.AddBoundingBoxConstraint(problem.tension_min_N, upper, T)

    def constraint(x: np.ndarray) -> np.ndarray:
        values = ExtractValue(x)[:, 0] if x.dtype == object else x
        value, jacobian = problem.evaluate(values[:n], values[n:])
        return with_gradient(x=x, value=value, jacobian=jacobian)

    program.AddConstraint(constraint, np.zeros(3 + n), np.zeros(3 + n), np.concatenate([q, T]))
    program.AddQuadraticCost(2.0 * np.eye(c) / upper**2, np.zeros(c), T)  # sum (T / T_max)^2
    program.SetSolverOption(SnoptSolver().solver_id(), "Major feasibility tolerance", 1e-10)

    rng = np.random.default_rng(seed)
    best, reached = None, False
    for attempt in range(1 + restarts):
        first = None if attempt == 0 else rng.uniform(-arm.joint_limit_rad, arm.joint_limit_rad, n)
        whitney = whitney_ik(arm=arm, p_AE_target_m=target, q_initial_rad=first)
        reached |= bool(whitney.success[0])
        q0 = whitney.q_rad[0]
        T0 = holding_tensions(
            arm=arm,
            q_rad=q0,
            radius_m=problem.radius_m,
            loads=problem.loads,
            tension_min_N=problem.tension_min_N,
            tension_max_N=upper,
        ).cable_tensions_N
        result = Solve(program, np.concatenate([q0, T0]))
        q_sol, T_sol = result.GetSolution(q), result.GetSolution(T)
        checks = _check(problem, q_sol, T_sol)
        score = checks.position_m * M_TO_MM + checks.unbalanced_N_m
        if best is None or checks.passed or score < best[0]:
            best = (score, result, q_sol, T_sol, checks)
        if progress is not None:
            progress(attempt + 1, 1 + restarts)
        if checks.passed:
            break
    _, result, q_sol, T_sol, checks = best
    name, status = result.get_solver_id().name(), result.get_solution_result().name
    return q_sol, T_sol, checks, name, status, reached


def _result(
    problem: _Problem,
    q: np.ndarray,
    T: np.ndarray,
    checks: _Checks,
    solver: str,
    status: str,
    reached: bool,
    iterations: int,
) -> StaticsIkResult:
    """The result with the reason: held, not reached by Whitney IK, or not held."""
    if checks.passed:
        reason = f"held with tensions up to {T.max():.2f} N"
    elif not reached:
        reason = "no pose inside the joint limits reaches the target (Whitney IK found none)"
    else:
        reason = (
            f"the arm cannot hold the target under the load with tensions in"
            f" [{problem.tension_min_N:g}, {problem.tension_max_N:.4g}] N: the best point"
            f" leaves {checks.unbalanced_N_m:.3g} N m unbalanced and"
            f" {checks.position_m * 1e3:.3g} mm of error"
        )
    return StaticsIkResult(
        q_rad=q,
        cable_tensions_N=T,
        success=checks.passed,
        reason=reason,
        solver=solver,
        solver_status=status,
        position_residual_m=checks.position_m,
        equilibrium_residual_N_m=checks.unbalanced_N_m,
        tensions_within_bounds=checks.bounded,
        within_limits=checks.within,
        newton_iterations=iterations,
    )


def _infeasible(arm: Arm, reason: str) -> StaticsIkResult:
    return StaticsIkResult(
        q_rad=np.zeros(arm.num_angles),
        cable_tensions_N=np.zeros(arm.num_cables),
        success=False,
        reason=reason,
        solver="none",
        solver_status="not solved",
        position_residual_m=float("nan"),
        equilibrium_residual_N_m=float("nan"),
        tensions_within_bounds=False,
        within_limits=False,
        newton_iterations=0,
    )
