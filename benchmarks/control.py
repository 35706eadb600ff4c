"""The model-based control step and the station with it (issue 14).

Control step: what the host computes every control period in the end-position mode, the
estimate (``StaticsEstimates``: forward statics of the pay-outs, the payload fit, the
filter) and the controller's update (``ArmController``: the integral of the end error,
the tracking Newton step or the periodic warm fresh solve, the pay-outs), timed period by
period on the measurements of a simulated run replayed into the two systems. The run is
the diameter change under load (200 g, the end held horizontal while the screw opens from
30 mm), so that the radius, the pose and the active cables change; targets: median
< 1 ms, p99 < 3 ms for m = 2. m = 6 is reported on a held pose that SNOPT finds (see
``_SIX_SEGMENT_TARGET_M``), its equilibrium's measurements with current noise replayed.
Each run checks that the controller held its target and the estimate converged.

Station: the real-time factor of the simulated station with the end-position controller
holding 200 g at 32 mm (2 s from the straight start), target RTF >= 30 (issue 12: the
model-based controller at 100 Hz, m = 2), next to the segment-bend mode's on the same run.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.timing import figure
from systems.controller import ArmController
from systems.simulation import StationSimulation
from systems.statics_estimates import StaticsEstimates
from vdscsm_drake.arm import Arm
from vdscsm_drake.cable_drive_model import CableDriveModel
from vdscsm_drake.end_hold import hold_end, horizontal_end_target_m
from vdscsm_drake.params import Params, load_params
from vdscsm_drake.statics import Loads
from vdscsm_drake.statics_ik import holdable_targets

SIMULATED_S = 2.0
# The station with the model-based controller at 100 Hz, m = 2 (issue 12) [x real time].
END_MODE_RTF_TARGET = 30.0
# m = 6: the prototype's springs hold no horizontal six-segment arm, and Newton's method
# finds no held pose for a new target from the straight pose; SNOPT holds the end point of
# the second stable equilibrium of random pay-outs of ``holdable_targets`` (seed 1) with
# 100 g at 60 mm and every cable at 1 N.
_SIX_SEGMENT_SEED, _SIX_SEGMENT_INDEX = 1, 1


def run(*, quick: bool) -> list[dict]:
    results = []
    periods = 50 if quick else 600
    cases = (
        (2, "r 30 -> 60 mm, 200 g, the end held horizontal", _diameter_change(periods)),
        (6, "r 60 mm, 100 g, an end point SNOPT holds", _six_segments(periods)),
    )
    for segments, label, (params, target, measurements, seed) in cases:
        samples = _control_step_us(params, target_m=target, measurements=measurements, seed=seed)
        stats = {
            "median": float(np.median(samples)),
            "p10": float(np.percentile(samples, 10)),
            "p90": float(np.percentile(samples, 90)),
            "p99": float(np.percentile(samples, 99)),
            "runs": len(samples),
        }
        target_text, met = None, None
        if segments == 2:
            target_text = "median < 1000, p99 < 3000"
            met = None if quick else stats["median"] < 1000.0 and stats["p99"] < 3000.0
        results.append(
            figure(
                f"end-position control step (estimate + controller), m={segments}, {label}",
                "us",
                stats,
                target=target_text,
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
        stats = {
            "median": float(np.median(factors)),
            "min": float(np.min(factors)),
            "max": float(np.max(factors)),
            "runs": len(factors),
        }
        # The model-based controller's target (issue 12); the segment mode's is the
        # station suite's, at its default radius.
        end_mode = mode == "end_position"
        results.append(
            figure(
                f"station real-time factor, {mode} mode, m=2, r=32 mm, 200 g, {duration:g} s",
                "x real time",
                stats,
                target=f">= {END_MODE_RTF_TARGET:g} (m = 2)" if end_mode else None,
                met=stats["median"] >= END_MODE_RTF_TARGET if end_mode and not quick else None,
            )
        )
    return results


def _diameter_change(periods: int):
    """m = 2: the measurements of a simulated diameter change under 200 g (30 -> 60 mm),
    the end held horizontal; no seed."""
    params = load_params(
        overrides=[
            "unit: {radius_m: 0.03}",
            "station: {control_target: end_position, payload_kg: 0.2}",
            "simulation: {radius_target_m: [0.06]}",
        ]
    )
    simulation = StationSimulation(params)
    simulation.advance(duration_s=periods * params.station.control_period_s)
    log = simulation.log()
    measurements = list(zip(log.spool_payouts_m, log.motor_currents_A, log.radius_m, strict=True))
    target = horizontal_end_target_m(arm=Arm.from_params(params))
    return params, target, measurements, None


def _six_segments(periods: int):
    """m = 6: SNOPT's held pose for that end point (``_SIX_SEGMENT_INDEX``) seeds the
    controller, and the measurements are its pay-outs and currents with 2 mA of noise."""
    params = load_params(
        overrides=[
            "chain: {num_segments: 6}",
            "unit: {radius_m: 0.06}",
            "station: {control_target: end_position, payload_kg: 0.1, pretension_N: 1.0}",
        ]
    )
    arm = Arm.from_params(params)
    loads = Loads.with_hanging_mass(mass_kg=0.1)
    target = holdable_targets(
        arm=arm,
        radius_m=0.06,
        loads=loads,
        rng=np.random.default_rng(_SIX_SEGMENT_SEED),
        count=_SIX_SEGMENT_INDEX + 1,
    )[_SIX_SEGMENT_INDEX]
    held = hold_end(arm=arm, p_AE_target_m=target, radius_m=0.06, loads=loads, tension_min_N=1.0)
    if not held.held:
        raise RuntimeError(f"the m = 6 benchmark's target is not held: {held.reason}")
    drive = CableDriveModel.from_params(params)
    currents = held.cable_tensions_N * drive.spool_radius_m / drive.torque_per_amp_N_m_per_A
    rng = np.random.default_rng(0)
    measurements = [
        (held.payouts_m, np.append(currents + rng.normal(0.0, 0.002, arm.num_cables), 0.0), 0.06)
        for _ in range(periods)
    ]
    return params, target, measurements, np.concatenate([held.q_rad, held.cable_tensions_N])


def _control_step_us(
    params: Params, *, target_m: np.ndarray, measurements: list, seed: np.ndarray | None
) -> np.ndarray:
    """Per control period, the time of the estimate and the controller's update on that
    period's measurements (pay-outs, currents, radius) [us]; ``seed``: the controller's
    held pose [q; T] to start from (its first period solves the target from there)."""
    period = params.station.control_period_s
    estimates = StaticsEstimates(params=params, period_s=period)
    controller = ArmController(params=params, period_s=period, initial_radius_m=measurements[0][2])
    estimates_context = estimates.CreateDefaultContext()
    controller_context = controller.CreateDefaultContext()
    controller.end_target.FixValue(controller_context, target_m)
    controller.radius_target.FixValue(controller_context, [measurements[-1][2]])
    if seed is not None:
        controller_context.SetDiscreteState(3, seed)  # the held pose's group
        stored = estimates_context.get_discrete_state(0).get_value().copy()
        stored[: params.chain.num_segments * 4] = seed[: params.chain.num_segments * 4]
        stored[-1] = params.station.payload_kg
        estimates_context.SetDiscreteState(0, stored)
    controller_state = controller_context.get_mutable_state()
    samples = np.empty(len(measurements))
    for k, (payouts, currents, radius) in enumerate(measurements):
        # As the diagram does at a period: the controller's update reads the estimates of
        # the state before the period's updates, then the estimates update (the same
        # cached estimate).
        started = time.perf_counter_ns()
        estimates.spool_payouts.FixValue(estimates_context, payouts)
        estimates.cable_currents.FixValue(estimates_context, currents[: len(payouts)])
        estimates.radius.FixValue(estimates_context, [radius])
        controller.radius.FixValue(controller_context, [radius])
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
    status = controller.end_target_status.Eval(controller_context)
    if not status.held_target_m or status.paused or status.refused_target_m:
        raise RuntimeError(f"the benchmark's controller did not hold its target: {status}")
    if not estimates.estimate_converged.Eval(estimates_context)[0]:
        raise RuntimeError("the benchmark's estimate did not converge")
    return samples
