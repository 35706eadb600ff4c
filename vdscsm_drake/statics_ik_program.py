"""The statics IK problem (``Problem``: the target, the radius, the loads and the tension
bounds) as constraints with analytic gradients, its verification by the model (``check``),
and SNOPT's program, the fallback of ``statics_ik``.

The constraints carry their analytic gradients (``reach_and_balance``): d(p_AE)/dq is the
translational part of the geometric Jacobian (eq. 11), dQ/dq at fixed tensions is minus
the stiffness of eq. (19) without the cables' own elasticity, and dQ/dT = -J_Lc^T.
``with_gradient`` feeds such a constraint to MathematicalProgram.

SNOPT (``snopt``): the same problem as a MathematicalProgram, solved from Whitney's pose
with the tensions that best hold it (``statics.holding_tensions``) and, if that start
fails, from Whitney's poses of seeded random starts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import MathematicalProgram, SnoptSolver, Solve

from vdscsm_drake.arm import Arm
from vdscsm_drake.compiled import kernel
from vdscsm_drake.ik import whitney_ik
from vdscsm_drake.kinematics import forward_kinematics, geometric_jacobian
from vdscsm_drake.progress import Progress
from vdscsm_drake.statics import Loads, holding_tensions, statics_terms
from vdscsm_drake.unit_conversions import M_TO_MM

# What a solution must meet, by the model.
POSITION_TOLERANCE_M = 1e-4
EQUILIBRIUM_TOLERANCE_N_M = 1e-6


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
    value, jacobian = reach_and_balance_kernel(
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
def reach_and_balance_kernel(p_AE, target, Q, K, J_Lc, cable_rate, J_p):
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


@dataclass(frozen=True)
class Problem:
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
class Checks:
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


def check(problem: Problem, q: np.ndarray, tensions: np.ndarray) -> Checks:
    """Position error by forward kinematics, equilibrium residual by ``statics_terms``,
    tension bounds and joint limits (1e-9 round-off allowed)."""
    arm = problem.arm
    position = forward_kinematics(q_rad=q, arm=arm).p_AE[0] - problem.target_m
    residual = statics_terms(
        q_rad=q, radius_m=problem.radius_m, arm=arm, loads=problem.loads, cable_tensions=tensions
    ).generalized_force_N_m[0]
    return Checks(
        position_m=float(np.linalg.norm(position)),
        unbalanced_N_m=float(np.abs(residual).max()),
        bounded=bool(
            np.all(tensions >= problem.tension_min_N - 1e-9)
            and np.all(tensions <= problem.tension_max_N + 1e-9)
        ),
        within=bool(np.all(np.abs(q) <= arm.joint_limit_rad + 1e-9)),
    )


def snopt(
    problem: Problem, *, restarts: int, seed: int, progress: Progress | None
) -> tuple[np.ndarray, np.ndarray, Checks, str, str, bool]:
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
        checks = check(problem, q_sol, T_sol)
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
