"""Statics and stiffness benchmarks of the statics/stiffness issue (m = 2 targets; m = 6 too).

- eq. (20) directional stiffness along X, Y, Z, batched over N = 10^4 configurations;
- forward statics, one problem per call and a batch of problems per call, on random
  problems: spool pay-outs uniform in [-0.5, 0] mm (taut to pre-tensioned), a hanging mass
  uniform in [0, 0.5] kg, the radius uniform over its range; with the convergence rate.
"""

from __future__ import annotations

import numpy as np

from benchmarks.timing import figure, latency_us, throughput_per_s
from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import unstretched_lengths_from_payout_m
from vdscsm_drake.forward_statics import forward_statics
from vdscsm_drake.params import load_params
from vdscsm_drake.statics import Loads
from vdscsm_drake.stiffness import directional_stiffness_eq20


def run(*, quick: bool) -> list[dict]:
    results = []
    for segments, statics_target_ms in ((2, 0.2), (6, 1.0)):
        arm = Arm.from_params(load_params(overrides=[f"chain: {{num_segments: {segments}}}"]))
        results += _stiffness_figures(arm, quick=quick, target=segments == 2)
        results += _statics_figures(arm, quick=quick, target_ms=statics_target_ms)
    return results


def _stiffness_figures(arm: Arm, *, quick: bool, target: bool) -> list[dict]:
    batch, repeats = (200, 2) if quick else (10_000, 7)
    rng = np.random.default_rng(2)
    q = rng.uniform(-arm.joint_limit_rad, arm.joint_limit_rad, (batch, arm.num_angles))
    radius = rng.uniform(arm.unit.radius_min_m, arm.unit.radius_max_m, batch)
    stats = throughput_per_s(
        lambda: directional_stiffness_eq20(q_rad=q, radius_m=radius, arm=arm),
        items=batch,
        repeats=repeats,
    )
    return [
        figure(
            f"eq. (20) directional stiffness batched, m={arm.num_segments}, N={batch}",
            "configurations/s",
            stats,
            target=">= 1e5 /s (m = 2)" if target else None,
            met=stats["median"] >= 1e5 if target and not quick else None,
        )
    ]


def _problems(arm: Arm, count: int, seed: int) -> list[tuple[float, np.ndarray, Loads]]:
    rng = np.random.default_rng(seed)
    problems = []
    for _ in range(count):
        payout = rng.uniform(-5e-4, 0.0, arm.num_cables)
        u = unstretched_lengths_from_payout_m(payout_m=payout, arm=arm)
        radius = float(rng.uniform(arm.unit.radius_min_m, arm.unit.radius_max_m))
        problems.append((radius, u, Loads.with_hanging_mass(mass_kg=float(rng.uniform(0.0, 0.5)))))
    return problems


def _statics_figures(arm: Arm, *, quick: bool, target_ms: float) -> list[dict]:
    count = 5 if quick else 100
    problems = _problems(arm, count, seed=3)
    outcomes = []
    pending = iter(problems * 3)

    def solve_one() -> None:
        radius, u, loads = next(pending)
        outcomes.append(
            forward_statics(arm=arm, radius_m=radius, unstretched_lengths_m=u, loads=loads)
        )

    single = latency_us(solve_one, calls=count, warmup=2)
    converged = float(np.mean([o.converged[0] for o in outcomes[-count:]]))
    iterations = float(np.median([o.iterations[0] for o in outcomes[-count:]]))
    # A batch: one radius and one load for all, the pay-outs differ.
    radius, _, loads = problems[0]
    payouts = np.stack([u for _, u, _ in problems])
    batch_result = {}

    def solve_batch() -> None:
        batch_result["eq"] = forward_statics(
            arm=arm, radius_m=radius, unstretched_lengths_m=payouts, loads=loads
        )

    batched = throughput_per_s(solve_batch, items=count, repeats=2 if quick else 5)
    m = arm.num_segments
    return [
        figure(
            f"forward statics one problem per call, m={m}",
            "us",
            single,
            target=f"median < {target_ms:g} ms",
            met=single["median"] < 1e3 * target_ms if not quick else None,
            success_rate=converged,
            median_iterations=iterations,
        ),
        figure(
            f"forward statics batched, m={m}, {count} problems per call",
            "problems/s",
            batched,
            success_rate=float(batch_result["eq"].converged.mean()),
        ),
    ]
