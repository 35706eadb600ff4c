"""The model-based control step and the station with it (issue 14).

Control step: what the host computes every control period in the end-position mode, the
estimate (``StaticsEstimates``: forward statics of the pay-outs, the payload fit, the
filter) and the controller's update (``ArmController``: the integral of the end error,
the tracking Newton step or the periodic warm fresh solve, the pay-outs), timed period by
period on the measurements of a simulated run replayed into the two systems. The run is
the diameter change under load (200 g, the end held horizontal while the screw opens from
30 mm), so that the radius, the pose and the active cables change; targets: median
< 1 ms, p99 < 3 ms for m = 2; m = 6 is reported (its run opens from 50 to 60 mm with
100 g, which its springs hold).

Station: the real-time factor of the simulated station with the end-position controller
holding 200 g at 32 mm (2 s from the straight start), next to the segment-bend mode's on
the same run.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.timing import figure
from systems.controller import ArmController
from systems.simulation import StationSimulation
from systems.statics_estimates import StaticsEstimates
from vdscsm_drake.arm import Arm
from vdscsm_drake.end_hold import horizontal_end_target_m
from vdscsm_drake.params import Params, load_params

_CASES = (  # (segments, start radius [m], end radius [m], payload [kg], target)
    (2, 0.030, 0.060, 0.2, "median < 1000, p99 < 3000"),
    (6, 0.050, 0.060, 0.1, None),
)
SIMULATED_S = 2.0


def run(*, quick: bool) -> list[dict]:
    results = []
    for segments, start, end, payload, target in _CASES:
        params = load_params(
            overrides=[
                f"chain: {{num_segments: {segments}}}",
                f"unit: {{radius_m: {start}}}",
                f"station: {{control_target: end_position, payload_kg: {payload}}}",
                f"simulation: {{radius_target_m: [{end}]}}",
            ]
        )
        samples = _control_step_us(params, duration_s=0.5 if quick else 6.0)
        stats = {
            "median": float(np.median(samples)),
            "p10": float(np.percentile(samples, 10)),
            "p90": float(np.percentile(samples, 90)),
            "p99": float(np.percentile(samples, 99)),
            "runs": len(samples),
        }
        met = None
        if target is not None and not quick:
            met = stats["median"] < 1000.0 and stats["p99"] < 3000.0
        results.append(
            figure(
                f"end-position control step (estimate + controller), m={segments},"
                f" r {start * 1e3:.0f} -> {end * 1e3:.0f} mm, {payload * 1e3:.0f} g",
                "us",
                stats,
                target=target,
                met=met,
            )
        )
    duration = 0.2 if quick else SIMULATED_S
    for mode in ("segment_bends", "end_position"):
        params = load_params(
            overrides=[f"station: {{control_target: {mode}}}", "unit: {radius_m: 0.032}"]
        )
        factors = []
        for _ in range(1 if quick else 5):
            simulation = StationSimulation(params)
            started = time.perf_counter()
            simulation.advance(duration_s=duration)
            factors.append(duration / (time.perf_counter() - started))
        results.append(
            figure(
                f"station real-time factor, {mode} mode, m=2, r=32 mm, 200 g, {duration:g} s",
                "x real time",
                {
                    "median": float(np.median(factors)),
                    "min": float(np.min(factors)),
                    "max": float(np.max(factors)),
                    "runs": len(factors),
                },
            )
        )
    return results


def _control_step_us(params: Params, *, duration_s: float) -> np.ndarray:
    """Per control period of a simulated run of ``params`` (module docstring), the time
    of the estimate and the controller's update on that period's measurements [us]."""
    simulation = StationSimulation(params)
    simulation.advance(duration_s=duration_s)
    log = simulation.log()
    period = params.station.control_period_s
    estimates = StaticsEstimates(params=params, period_s=period)
    controller = ArmController(params=params, period_s=period, initial_radius_m=log.radius_m[0])
    estimates_context = estimates.CreateDefaultContext()
    controller_context = controller.CreateDefaultContext()
    controller.end_target.FixValue(
        controller_context, horizontal_end_target_m(arm=Arm.from_params(params))
    )
    controller.radius_target.FixValue(controller_context, [params.simulation.radius_target_m[0]])
    controller_state = controller_context.get_mutable_state()
    samples = np.empty(len(log.time_s))
    for k in range(len(log.time_s)):
        # As the diagram does at a period: the controller's update reads the estimates of
        # the state before the period's updates, then the estimates update (the same
        # cached estimate).
        started = time.perf_counter_ns()
        estimates.spool_payouts.FixValue(estimates_context, log.spool_payouts_m[k])
        estimates.motor_currents.FixValue(estimates_context, log.motor_currents_A[k])
        estimates.radius.FixValue(estimates_context, [log.radius_m[k]])
        controller.radius.FixValue(controller_context, [log.radius_m[k]])
        controller.end_position.FixValue(
            controller_context, estimates.end_position.Eval(estimates_context)
        )
        controller.payload.FixValue(controller_context, estimates.payload.Eval(estimates_context))
        controller.estimate_converged.FixValue(
            controller_context, estimates.estimate_converged.Eval(estimates_context)
        )
        controller.CalcForcedUnrestrictedUpdate(controller_context, controller_state)
        estimates_context.SetDiscreteState(
            estimates.EvalUniquePeriodicDiscreteUpdate(estimates_context)
        )
        samples[k] = (time.perf_counter_ns() - started) / 1e3
    return samples
