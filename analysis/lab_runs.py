"""Scripted experiments on the prototype (``vdscsm lab``): the station's diagram on the
prototype build, stepped through ``lab.steps``.

Each step sets its commands (radius, segment bends or end target) and payload, then runs
for its duration at real time while the hardware interface logs every frame and every
control cycle. A first step ``home`` homes the arm first (``systems.homing``: its cycles
are logged from time 0, and the steps' times go on from its end). On the prototype a
payload change is the operator's: the run prints what to hang.
With simulated drivers (``!SimulatedDrivers``, a dry run) the payload is hung on the
digital twin's plant (physics "plant"; with ``mocap``, its end point is sampled as a
motion-capture system would), or (physics "quasi-static") every step gives the drivers
the cable tensions of the arm's equilibrium (``vdscsm_drake.forward_statics``) with the
step's pay-outs (those the controller commands for its bends or its end target and
radius) and payload: what the drives of the prototype would hold, as the simulated
station's settled load test does. The host's estimates (``StaticsEstimates``) see that
equilibrium, sag included; its sagged end point is in the step's result.

A run stops within a tenth of a second of the first latched fault; the step it stopped
in is marked not completed. The station's logged outputs are written to ``station.csv``
and a summary to ``summary.json`` (atomically) in the log folder.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from systems.digital_twin import MotionCapture
from systems.hardware import HardwareInterface
from systems.homing import Homing, HomingResult, Report
from systems.simulation import Log, Snapshot, StationSimulation
from vdscsm_drake.arm import Arm
from vdscsm_drake.atomic import write_text_atomic
from vdscsm_drake.cables import spool_payouts_m, unstretched_lengths_from_payout_m
from vdscsm_drake.end_hold import hold_end, horizontal_end_target_m
from vdscsm_drake.forward_statics import Equilibrium, forward_statics
from vdscsm_drake.params import LabStep, Params, lab_steps
from vdscsm_drake.statics import Loads
from vdscsm_drake.unit_conversions import KG_TO_G, M_TO_MM

# The run checks for a latched fault this often [s].
_FAULT_CHECK_S = 0.1


@dataclass(frozen=True)
class StepResult:
    """The station's outputs at the end of a step (or where a fault stopped it)."""

    index: int
    payload_kg: float
    completed: bool
    final: Snapshot
    # Dry runs: the arm's equilibrium that the simulated drivers' loads come from.
    equilibrium: Equilibrium | None


@dataclass(frozen=True)
class LabRun:
    steps: list[StepResult]
    log: Log
    fault: str | None  # the latched fault's reason, None when the run finished
    homing: HomingResult | None  # what a first step ``home`` found, None without one


def run_lab(
    params: Params,
    *,
    interface: HardwareInterface,
    report: Report,
    mocap: MotionCapture | None = None,
) -> LabRun:
    """Arms ``interface``, runs the steps and disarms it (holds and resets the drivers),
    at the end and on an error; stops at a fault (the interface has then held and reset
    the drivers). Closing the interface (and ``mocap``), which stops the drivers on a stop
    signal too, is the caller's."""
    arm = Arm.from_params(params)
    steps = lab_steps(params)
    simulation = StationSimulation(params, interface=interface)
    twin = None if interface.simulator is None else interface.simulator.arm
    if twin is not None and mocap is not None:
        twin.record_motion_capture(mocap)  # its times are the station's
    targets = np.zeros(2 * arm.num_segments)
    end_target = np.array(params.simulation.end_target_m or horizontal_end_target_m(arm=arm))
    end_mode = params.station.control_target == "end_position"
    radius, payload = params.unit.radius_m, params.station.payload_kg
    homing = Homing(params=params) if steps[0].home else None
    homed = None
    interface.enable_motion()
    results: list[StepResult] = []
    try:
        for index, step in enumerate(steps):
            targets = np.array(step.segment_targets_rad) if step.segment_targets_rad else targets
            end_target = np.array(step.end_target_m) if step.end_target_m else end_target
            radius = step.radius_m[0] if step.radius_m else radius
            payload = step.payload_kg[0] if step.payload_kg else payload
            report(_describe(index, len(steps), step, radius_m=radius, payload_kg=payload))
            if step.home:
                homed = homing.run(interface=interface, report=report)
                if homed.homed:
                    simulation.resume_at(time_s=homed.duration_s)
            simulation.set_expected_payload(mass_kg=payload)
            simulation.command(
                segment_targets_rad=targets,
                end_target_m=end_target if end_mode else None,
                radius_m=radius,
            )
            equilibrium = None
            if twin is not None:
                twin.set_payload_mass(mass_kg=payload)
            elif interface.simulator is not None:
                loads = Loads.with_hanging_mass(mass_kg=payload)
                if end_mode:
                    payouts = hold_end(
                        arm=arm,
                        p_AE_target_m=end_target,
                        radius_m=radius,
                        loads=loads,
                        tension_min_N=params.station.pretension_N,
                    ).payouts_m
                else:
                    payouts = spool_payouts_m(
                        segment_bends_rad=targets,
                        radius_m=radius,
                        pretension_N=params.station.pretension_N,
                        arm=arm,
                    )
                equilibrium = _load_simulated_drivers(
                    interface, arm=arm, payouts_m=payouts, radius_m=radius, loads=loads
                )
            elif step.payload_kg:
                report(f"operator: hang {payload * KG_TO_G:.0f} g at the end now")
            end = simulation.time_s + step.duration_s
            while simulation.time_s < end - 1e-9 and interface.fault is None:
                simulation.advance(duration_s=min(_FAULT_CHECK_S, end - simulation.time_s))
            completed = interface.fault is None
            results.append(
                StepResult(
                    index=index,
                    payload_kg=payload,
                    completed=completed,
                    final=simulation.snapshot(),
                    equilibrium=equilibrium,
                )
            )
            if not completed:
                break
    except Exception:
        # An error ends the run disarmed (a stop signal is the caller's: its close stops
        # the drivers and says what else arrived meanwhile).
        interface.disable_motion()
        raise
    # Stop the drivers before anything slow: an armed host must keep cycling.
    interface.disable_motion()
    return LabRun(
        steps=results,
        log=simulation.log(),
        fault=None if interface.fault is None else interface.fault.reason,
        homing=homed,
    )


def _describe(index: int, count: int, step: LabStep, *, radius_m: float, payload_kg: float) -> str:
    if step.home:
        return f"step {index + 1}/{count}: home, then {step.duration_s:g} s"
    bends = f", bends {step.segment_targets_rad} rad" if step.segment_targets_rad else ""
    if step.end_target_m:
        bends += f", end target {[round(x * M_TO_MM, 1) for x in step.end_target_m]} mm"
    return (
        f"step {index + 1}/{count}: radius {radius_m * M_TO_MM:.1f} mm,"
        f" payload {payload_kg * KG_TO_G:.0f} g{bends}, {step.duration_s:g} s"
    )


def _load_simulated_drivers(
    interface: HardwareInterface,
    *,
    arm: Arm,
    payouts_m: np.ndarray,
    radius_m: float,
    loads: Loads,
) -> Equilibrium:
    """Gives the simulated drivers the tensions of the arm's equilibrium under ``loads`` at
    the pay-outs the controller commands for the step (``payouts_m``) and ``radius_m``."""
    equilibrium = forward_statics(
        arm=arm,
        radius_m=radius_m,
        unstretched_lengths_m=unstretched_lengths_from_payout_m(payout_m=payouts_m, arm=arm),
        loads=loads,
    )
    interface.simulator.set_load_tensions([*equilibrium.cable_tensions_N[0], 0.0])
    return equilibrium


def write_lab_results(run: LabRun, *, folder: Path, run_id: str) -> None:
    """``station.csv`` (the station's outputs, SI) and ``summary.json``, atomically, both
    naming the run."""
    run.log.write_csv(folder / "station.csv", run_id=run_id)
    summary = {"run_id": run_id, **lab_summary(run)}
    write_text_atomic(folder / "summary.json", json.dumps(summary, indent=2) + "\n")


def lab_summary(run: LabRun) -> dict:
    """The steps' final states (SI, unit-suffixed keys), the fault, and whether the run
    homed (``homed``; without a homing step the pay-outs and the radius count from the
    start-up pose, and a homing that failed says why in ``homing``) with what the homing
    found. Tensions are the estimates from the currents, the end
    position that of the estimated (encoder) pose; dry runs add the equilibrium the
    simulated drivers were loaded from."""
    homed = run.homing is not None and run.homing.homed
    return {
        "fault": run.fault,
        "homed": homed,
        "homing": None if run.homing is None else run.homing.summary(),
        "steps": [_step_summary(result) for result in run.steps],
    }


def _step_summary(result: StepResult) -> dict:
    summary = {
        "step": result.index + 1,
        "completed": result.completed,
        "time_s": result.final.time_s,
        "payload_kg": result.payload_kg,
        "radius_m": result.final.radius_m,
        "largest_tension_N": float(result.final.cable_tensions_N.max()),
        "largest_cable_current_A": float(result.final.motor_currents_A[:-1].max()),
        "end_position_m": result.final.end_position_m.tolist(),
    }
    if result.equilibrium is not None:
        summary["dry_run_equilibrium"] = {
            "converged": bool(result.equilibrium.converged[0]),
            "end_position_m": result.equilibrium.p_AE_m[0].tolist(),
            "cable_tensions_N": result.equilibrium.cable_tensions_N[0].tolist(),
        }
    return summary
