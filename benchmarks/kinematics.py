"""Kinematics benchmarks of the foundation issue (m = 2 targets; m = 6 reported too).

- forward kinematics + geometric Jacobian + J_Lc: batched throughput at N = 10^4, and the
  latency of one single-configuration call (its target of 5 us holds at the developers'
  calibration of 77 us and is judged scaled by this machine's);
- Whitney IK: latency per single target, batched throughput, and the success rate on
  reachable targets (forward kinematics of random angles inside the limits).
"""

from __future__ import annotations

import numpy as np

from benchmarks.timing import calibration_us, figure, latency_us, throughput_per_s
from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import cable_kinematics
from vdscsm_drake.ik import whitney_ik
from vdscsm_drake.kinematics import forward_kinematics, geometric_jacobian
from vdscsm_drake.params import load_params

# The single call's target holds on the developers' machine, whose calibration workload
# (``timing.calibration_us``) took this long; other machines are judged scaled to it.
REFERENCE_CALIBRATION_US = 77.0
SINGLE_CALL_TARGET_US = 5.0


def _fk_jacobian_cables(q: np.ndarray, arm: Arm, radius_m: float) -> None:
    pose = forward_kinematics(q_rad=q, arm=arm)
    geometric_jacobian(pose=pose, arm=arm)
    cable_kinematics(q_rad=q, radius_m=radius_m, arm=arm)


def run(*, quick: bool) -> list[dict]:
    results = []
    calibration = calibration_us()
    for segments in (2, 6):
        arm = Arm.from_params(load_params(overrides=[f"chain: {{num_segments: {segments}}}"]))
        results += _kinematics_figures(
            arm, quick=quick, targets_apply=segments == 2, calibration=calibration
        )
        results += _ik_figures(arm, quick=quick, targets_apply=segments == 2)
    return results


def _kinematics_figures(
    arm: Arm, *, quick: bool, targets_apply: bool, calibration: float
) -> list[dict]:
    m = arm.num_segments
    batch, calls, repeats = (200, 50, 2) if quick else (10_000, 3000, 7)
    rng = np.random.default_rng(0)
    q = rng.uniform(-arm.joint_limit_rad, arm.joint_limit_rad, (batch, arm.num_angles))
    radius = 0.04
    judged = targets_apply and not quick
    batched = throughput_per_s(
        lambda: _fk_jacobian_cables(q, arm, radius), items=batch, repeats=repeats
    )
    single = latency_us(lambda: _fk_jacobian_cables(q[0], arm, radius), calls=calls)
    fk_only = latency_us(lambda: forward_kinematics(q_rad=q[0], arm=arm), calls=calls)
    return [
        figure(
            f"fk+jacobian+J_Lc batched, m={m}, N={batch}",
            "configurations/s",
            batched,
            target=">= 5e5 /s (m = 2, N = 1e4)" if targets_apply else None,
            met=batched["median"] >= 5e5 if judged else None,
        ),
        figure(
            f"fk+jacobian+J_Lc single call, m={m}",
            "us",
            single,
            target=f"< {SINGLE_CALL_TARGET_US:g} us at a calibration of"
            f" {REFERENCE_CALIBRATION_US:g} us (m = 2)"
            if targets_apply
            else None,
            met=single["median"] * REFERENCE_CALIBRATION_US / calibration < SINGLE_CALL_TARGET_US
            if judged
            else None,
            median_at_reference_calibration_us=single["median"]
            * REFERENCE_CALIBRATION_US
            / calibration,
        ),
        figure(f"fk single call, m={m}", "us", fk_only),
    ]


def _ik_figures(arm: Arm, *, quick: bool, targets_apply: bool) -> list[dict]:
    m = arm.num_segments
    singles, batch, repeats = (10, 200, 2) if quick else (300, 10_000, 7)
    rng = np.random.default_rng(1)
    limit = arm.joint_limit_rad
    goals = forward_kinematics(
        q_rad=rng.uniform(-limit, limit, (batch, arm.num_angles)), arm=arm
    ).p_AE
    judged = targets_apply and not quick

    single_goals = iter(np.tile(goals[:singles], (100, 1)))
    single_successes: list[bool] = []

    def solve_one() -> None:
        result = whitney_ik(arm=arm, p_AE_target_m=next(single_goals))
        single_successes.append(bool(result.success[0]))

    single = latency_us(solve_one, calls=singles, warmup=5)
    outcome = {}

    def solve_batch() -> None:
        outcome["result"] = whitney_ik(arm=arm, p_AE_target_m=goals)

    batched = throughput_per_s(solve_batch, items=batch, repeats=repeats)
    batch_success = float(outcome["result"].success.mean())
    return [
        figure(
            f"Whitney IK single target, m={m}",
            "us",
            single,
            target="median < 50 us (m = 2)" if targets_apply else None,
            met=single["median"] < 50 if judged else None,
            success_rate=float(np.mean(single_successes)),
        ),
        figure(
            f"Whitney IK batched, m={m}, N={batch}",
            "targets/s",
            batched,
            target=">= 2e5 /s (20 x robotics-toolbox ik_LM, see peers) with 100 % success (m = 2)"
            if targets_apply
            else None,
            met=(batched["median"] >= 2e5 and batch_success == 1.0) if judged else None,
            success_rate=batch_success,
        ),
    ]
