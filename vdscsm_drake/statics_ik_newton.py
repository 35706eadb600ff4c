"""Newton's method of statics IK (``solver="auto"`` of ``statics_ik``), in two steps:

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
does not hold a joint at its limit) and the model's checks (``statics_ik_program.check``)
pass. A warm start starts step 2 there and skips step 1 unless that fails.
"""

from __future__ import annotations

from functools import cache
from itertools import combinations

import numpy as np

from vdscsm_drake.compiled import kernel
from vdscsm_drake.statics_ik_program import Checks, Problem, check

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


def newton(
    problem: Problem, start: tuple[np.ndarray, np.ndarray] | None
) -> tuple[tuple[np.ndarray, np.ndarray, Checks] | None, int]:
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


def _vertices(problem: Problem) -> tuple[list[tuple[np.ndarray, np.ndarray]], int]:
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
    problem: Problem, q_start: np.ndarray, tensions_start: np.ndarray
) -> tuple[tuple[np.ndarray, np.ndarray, Checks] | None, int]:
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
    problem: Problem, jacobians: np.ndarray, multipliers: np.ndarray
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
    problem: Problem,
    q: np.ndarray,
    tensions: np.ndarray,
    hessian: np.ndarray,
    jacobian: np.ndarray,
    held: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, Checks] | None:
    """(q, T, checks) if the KKT point is a strict local minimum (the Hessian of the
    Lagrangian positive definite on the null space of the constraints and the held
    tensions) strictly inside the joint limits that passes the model's checks."""
    checks = check(problem, q, tensions)
    if not checks.passed or np.abs(q).max() >= problem.arm.joint_limit_rad:
        return None
    active = np.vstack([jacobian, np.eye(hessian.shape[0])[held]])
    _, singular, vt = np.linalg.svd(active)
    rank = int(np.sum(singular > 1e-12 * singular[0]))
    basis = vt[rank:].T
    if basis.shape[1] and np.linalg.eigvalsh(basis.T @ hessian @ basis).min() <= 0.0:
        return None
    return q, tensions, checks
