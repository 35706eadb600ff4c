"""Scripted experiments on the prototype (``vdscsm lab``): the station's diagram on the
hardware build, stepped through ``lab.steps``.

Each step sets its commands (radius, segment bends) and payload, then runs for its
duration at real time while the hardware interface logs every frame and every control
cycle. On the prototype a payload change is the operator's: the run prints what to hang.
In a dry run (``!SimulatedDrivers``) the simulated drivers are given the cable tensions
that hold the commanded pose with that payload (``vdscsm_drake.statics.holding_tensions``
with the pre-tension as the floor), so their currents answer the load as the prototype's
would; their encoders see only their motors, so the estimated pose is the commanded one.

A run stops at the first latched fault. The station's logged outputs are written to
``station.csv`` and a summary to ``summary.json`` (atomically) in the log folder.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from systems.hardware import HardwareInterface
from systems.simulation import Log, Snapshot, StationSimulation
from vdscsm_drake.arm import Arm
from vdscsm_drake.atomic import write_text_atomic
from vdscsm_drake.cables import equal_bend_matrix
from vdscsm_drake.params import LabStep, Params, lab_steps
from vdscsm_drake.statics import Loads, holding_tensions
from vdscsm_drake.units import KG_TO_G, M_TO_MM

Report = Callable[[str], None]


@dataclass(frozen=True)
class StepResult:
    """The station's outputs at the end of a step."""

    index: int
    payload_kg: float
    final: Snapshot


@dataclass(frozen=True)
class LabRun:
    steps: list[StepResult]
    log: Log
    fault: str | None  # the latched fault's reason, None when the run finished


def run_lab(params: Params, *, interface: HardwareInterface, report: Report) -> LabRun:
    """Arms ``interface`` and runs the steps; stops at a fault (the interface has then held
    and reset the drivers). Closing the interface is the caller's."""
    arm = Arm.from_params(params)
    steps = lab_steps(params)
    simulation = StationSimulation(params, hardware=interface)
    targets = np.zeros(2 * arm.num_segments)
    radius, payload = params.unit.radius_m, params.station.payload_kg
    interface.arm()
    results: list[StepResult] = []
    for index, step in enumerate(steps):
        targets = np.array(step.segment_targets_rad) if step.segment_targets_rad else targets
        radius = step.radius_m[0] if step.radius_m else radius
        payload = step.payload_kg[0] if step.payload_kg else payload
        report(_describe(index, len(steps), step, radius_m=radius, payload_kg=payload))
        simulation.command(segment_targets_rad=targets, radius_m=radius)
        if step.payload_kg:
            _hang(
                interface,
                arm=arm,
                targets=targets,
                radius_m=radius,
                payload_kg=payload,
                report=report,
            )
        simulation.advance(duration_s=step.duration_s)
        results.append(StepResult(index=index, payload_kg=payload, final=simulation.snapshot()))
        if interface.fault is not None:
            break
    return LabRun(
        steps=results,
        log=simulation.log(),
        fault=None if interface.fault is None else interface.fault.reason,
    )


def _describe(index: int, count: int, step: LabStep, *, radius_m: float, payload_kg: float) -> str:
    return (
        f"step {index + 1}/{count}: radius {radius_m * M_TO_MM:.1f} mm,"
        f" payload {payload_kg * KG_TO_G:.0f} g, {step.duration_s:g} s"
    )


def _hang(
    interface: HardwareInterface,
    *,
    arm: Arm,
    targets: np.ndarray,
    radius_m: float,
    payload_kg: float,
    report: Report,
) -> None:
    simulator = interface.simulator
    if simulator is None:
        report(f"operator: hang {payload_kg * KG_TO_G:.0f} g at the end now")
        return
    holding = holding_tensions(
        arm=arm,
        q_rad=equal_bend_matrix(arm=arm) @ targets,
        radius_m=radius_m,
        loads=Loads.with_hanging_mass(mass_kg=payload_kg),
        tension_min_N=interface.params.station.pretension_N,
    )
    simulator.set_load_tensions([*holding.cable_tensions_N, 0.0])


def write_lab_results(run: LabRun, *, folder: Path) -> None:
    """``station.csv`` (the station's outputs, SI) and ``summary.json``, atomically."""
    log = run.log
    n = log.joint_state.shape[1] // 2
    cables = log.cable_tensions_N.shape[1]
    header = (
        ["time_s", "radius_m"]
        + [f"q{i + 1}_rad" for i in range(n)]
        + [f"tension_{i + 1}_N" for i in range(cables)]
        + [f"payout_{i + 1}_m" for i in range(cables)]
        + [f"current_{i + 1}_A" for i in range(cables)]
        + ["screw_current_A", "end_x_m", "end_y_m", "end_z_m"]
    )
    table = np.column_stack(
        [
            log.time_s,
            log.radius_m,
            log.joint_state[:, :n],
            log.cable_tensions_N,
            log.spool_payouts_m,
            log.motor_currents_A,
            log.end_position_m,
        ]
    )
    rows = [",".join(header)] + [",".join(f"{v:.7g}" for v in row) for row in table]
    write_text_atomic(folder / "station.csv", "\n".join(rows) + "\n")
    write_text_atomic(folder / "summary.json", json.dumps(lab_summary(run), indent=2) + "\n")


def lab_summary(run: LabRun) -> dict:
    """The steps' final states (SI, unit-suffixed keys) and the fault."""
    return {
        "fault": run.fault,
        "steps": [
            {
                "step": result.index + 1,
                "time_s": result.final.time_s,
                "payload_kg": result.payload_kg,
                "radius_m": result.final.radius_m,
                "largest_tension_N": float(result.final.cable_tensions_N.max()),
                "largest_cable_current_A": float(result.final.motor_currents_A[:-1].max()),
                "end_position_m": result.final.end_position_m.tolist(),
            }
            for result in run.steps
        ],
    }
