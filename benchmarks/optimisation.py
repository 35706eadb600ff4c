"""MathematicalProgram IK benchmarks (the optimisation issue), m = 2.

- IK on the plant (``drake_ik``) for 200 random reachable targets: forward kinematics of
  random angles inside the joint limits;
- statics-constrained IK (``statics_ik``, 200 g hung at the end, r = 45 mm) for 200
  targets that can be held: end points of stable equilibria of random spool pay-outs in
  [-4, 0] mm (a random reachable point is mostly not holdable: 3m tensions for 4m angles).

Latency per target with the success rate; success is the model's verdict. ``solvers`` is
the share of the targets each solver answered (the statics IK: Newton's method, SNOPT as
the fallback).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from benchmarks.timing import figure, latency_us
from vdscsm_drake.arm import Arm
from vdscsm_drake.drake_ik import drake_ik
from vdscsm_drake.kinematics import forward_kinematics
from vdscsm_drake.params import load_params
from vdscsm_drake.plant import add_arm_plant
from vdscsm_drake.statics import Loads
from vdscsm_drake.statics_ik import holdable_targets, statics_ik

RADIUS_M = 0.045
LOAD = Loads.with_hanging_mass(mass_kg=0.2)


def run(*, quick: bool) -> list[dict]:
    count = 5 if quick else 200
    params = load_params()
    arm = Arm.from_params(params)
    arm_plant = add_arm_plant(DiagramBuilder(), params=params, time_step_s=0.005)
    rng = np.random.default_rng(7)
    q = rng.uniform(-arm.joint_limit_rad, arm.joint_limit_rad, (count, arm.num_angles))
    reachable = forward_kinematics(q_rad=q, arm=arm).p_AE
    held = holdable_targets(arm=arm, radius_m=RADIUS_M, loads=LOAD, rng=rng, count=count)
    results = []
    for name, solve, targets, target_ms in (
        (
            "MathematicalProgram IK on the plant",
            lambda t: drake_ik(arm_plant=arm_plant, p_AE_target_m=t),
            reachable,
            10.0,
        ),
        (
            "statics-constrained IK, 200 g",
            lambda t: statics_ik(arm=arm, p_AE_target_m=t, radius_m=RADIUS_M, loads=LOAD),
            held,
            5.0,
        ),
    ):
        stats, answers = _timed(solve, targets)
        success = float(np.mean([answer.success for answer in answers]))
        solvers = [answer.solver for answer in answers]
        median_ms = stats["median"] / 1e3
        results.append(
            figure(
                f"{name}, m=2, {count} targets",
                "us",
                stats,
                target=f"median < {target_ms:g} ms, success >= 99 %",
                met=None if quick else bool(median_ms < target_ms and success >= 0.99),
                success_rate=success,
                solvers={name: solvers.count(name) / len(solvers) for name in sorted(set(solvers))},
            )
        )
    return results


def _timed(solve, targets: np.ndarray) -> tuple[dict, list]:
    """Latency of each target's solve, and each answer."""
    answers: list = []
    remaining = iter(targets)

    def call() -> None:
        answers.append(solve(next(remaining)))

    return latency_us(call, calls=len(targets), warmup=0), answers
