"""The segment loop's step response across the radius range, with its gains fixed and
scheduled on r (``systems.controller.gain_schedule``): the paper's open problem ("changes
in diameter alter the inertia and dynamic characteristics ... modifying its control
parameters").

At each radius the arm holds ``station.payload_kg`` straight until it settles; then the
first segment's phi steps by ``STEP_RAD`` (5 deg). The 2 % settling time is the time
after the step from which the segment's measured bend (the mean of its two joints') stays
within 2 % of the step.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from analysis.output import StudyOutput, save_png, write_csv
from systems.simulation import StationSimulation
from vdscsm_drake.params import Params
from vdscsm_drake.unit_conversions import KG_TO_G, M_TO_MM

STEP_RAD = np.radians(5.0)
STEP_RADII_M = (0.030, 0.045, 0.060)
SCHEDULES = ("fixed", "stiffness")
# Simulated time to settle before the step, and to record after it [s].
_BEFORE_S, _AFTER_S = 8.0, 6.0
_BAND = 0.02


@dataclass(frozen=True)
class StepResponse:
    """The first segment's bend after a ``STEP_RAD`` step of its phi target."""

    radius_m: float
    schedule: str
    time_s: np.ndarray  # from the step
    bend_rad: np.ndarray  # the segment's measured phi (mean of its two joints)
    settling_time_s: float  # 2 %; inf if it never stays inside

    @property
    def overshoot(self) -> float:
        """The largest bend over the step, less one [-]."""
        return float(self.bend_rad.max() / STEP_RAD - 1.0)


def step_response(*, params: Params, radius_m: float, schedule: str) -> StepResponse:
    """The step response at ``radius_m`` with the gains ``schedule`` (module docstring)."""
    station = dataclasses.replace(
        params.station, control_target="segment_bends", segment_gain_schedule=schedule
    )
    params = dataclasses.replace(
        params, unit=dataclasses.replace(params.unit, radius_m=radius_m), station=station
    )
    simulation = StationSimulation(params)
    simulation.settle(timeout_s=_BEFORE_S)
    start = simulation.time_s
    targets = np.zeros(2 * params.chain.num_segments)
    targets[0] = STEP_RAD
    simulation.command(segment_targets_rad=targets, radius_m=radius_m)
    simulation.advance(duration_s=_AFTER_S)
    log = simulation.log()
    after = log.time_s >= start - 1e-9
    q = log.joint_state[after]
    bend = 0.5 * (q[:, 0] + q[:, 2])  # phi of joints 1 and 2
    time_s = log.time_s[after] - start
    outside = np.flatnonzero(np.abs(bend - STEP_RAD) > _BAND * STEP_RAD)
    if not len(outside):
        settling = 0.0
    elif outside[-1] == len(bend) - 1:
        settling = np.inf
    else:
        settling = float(time_s[outside[-1] + 1])
    return StepResponse(radius_m, schedule, time_s, bend, settling)


def settling_spread(*, responses: list[StepResponse]) -> float:
    """The slowest settling time over the fastest [-] (inf if one settles at once or
    never)."""
    times = [response.settling_time_s for response in responses]
    return max(times) / min(times) if min(times) > 0.0 else math.inf


def write_gain_schedule(*, params: Params, out_dir: Path) -> StudyOutput:
    """The step responses at ``STEP_RADII_M`` with fixed and with scheduled gains."""
    responses = {
        schedule: [
            step_response(params=params, radius_m=r, schedule=schedule) for r in STEP_RADII_M
        ]
        for schedule in SCHEDULES
    }
    stem = "segment_step_response"
    rows = [
        [response.schedule, response.radius_m * M_TO_MM, t, np.degrees(bend)]
        for schedule in SCHEDULES
        for response in responses[schedule]
        for t, bend in zip(response.time_s, response.bend_rad, strict=True)
    ]
    csv_path = write_csv(
        out_dir / f"{stem}.csv",
        header=["schedule", "radius_mm", "time_s", "segment_1_phi_deg"],
        rows=rows,
    )
    figure = Figure(figsize=(11, 4.5))
    axes = figure.subplots(1, 2, sharey=True)
    for ax, schedule in zip(axes, SCHEDULES, strict=True):
        for response in responses[schedule]:
            ax.plot(
                response.time_s,
                np.degrees(response.bend_rad),
                label=f"r = {response.radius_m * M_TO_MM:.0f} mm: settles in"
                f" {response.settling_time_s:.2f} s",
            )
        for bound in (1 - _BAND, 1 + _BAND):
            ax.axhline(np.degrees(STEP_RAD) * bound, color="k", lw=0.6, ls=":")
        ax.set_title(
            f"gains {schedule}: spread x{settling_spread(responses=responses[schedule]):.2f}"
        )
        ax.set_xlabel("time after the step [s]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("segment 1 bend phi [deg]")
    figure.suptitle(
        "A 5 deg step of segment 1 at three radii, the segment gains fixed and scheduled"
    )
    png_path = save_png(figure, out_dir / f"{stem}.png")
    described = "; ".join(
        f"{schedule}: "
        + ", ".join(
            f"{r.radius_m * M_TO_MM:.0f} mm {r.settling_time_s:.2f} s (overshoot"
            f" {100 * r.overshoot:.0f} %)"
            for r in responses[schedule]
        )
        + f", spread x{settling_spread(responses=responses[schedule]):.2f}"
        for schedule in SCHEDULES
    )
    return StudyOutput(
        key="gain_schedule",
        title="Segment step response across the radius range: fixed and scheduled gains",
        csv_path=csv_path,
        png_path=png_path,
        summary=(
            f"2 % settling time of a 5 deg step of segment 1 with"
            f" {params.station.payload_kg * KG_TO_G:.0f} g hung: {described}."
        ),
    )
