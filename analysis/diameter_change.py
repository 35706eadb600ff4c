"""Changing the diameter under load: the screw takes r from 30 to 60 mm while the
controller holds the horizontal arm with 200 g hung at the end.

The run settles at the start radius, then commands the end radius; the screw moves at
its radius loop's rate (within the screw motor's rated speed) and the controller keeps
re-computing the pay-outs for the measured radius. The run lasts the change at the screw
motor's rated speed plus ``SETTLE_AFTER_S``. Recorded: radius, end position, cable
tensions and motor currents over time.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from analysis.load_tests import CONTROLLED_SETTLE_S, case_params
from analysis.output import StudyOutput, save_png, write_csv
from systems.simulation import Log, StationSimulation
from vdscsm_drake.arm import Arm
from vdscsm_drake.params import Params
from vdscsm_drake.screw_mechanism import ScrewMechanism
from vdscsm_drake.unit_conversions import A_TO_MA, KG_TO_G, M_TO_MM

START_RADIUS_M, END_RADIUS_M, MASS_KG = 0.030, 0.060, 0.2
# Simulated time after the change at the screw motor's rated speed, to settle [s].
SETTLE_AFTER_S = 3.0


@dataclass(frozen=True)
class DiameterChange:
    log: Log
    command_time_s: float  # when the end radius was commanded
    reached_time_s: float  # when the radius came within 0.1 mm of it (NaN if never)


def run_diameter_change(*, params: Params) -> DiameterChange:
    """Settle at ``START_RADIUS_M`` with ``MASS_KG``, then command ``END_RADIUS_M``."""
    simulation = StationSimulation(case_params(params, radius_m=START_RADIUS_M, mass_kg=MASS_KG))
    simulation.settle(timeout_s=CONTROLLED_SETTLE_S)
    command_time = simulation.time_s
    simulation.command(radius_m=END_RADIUS_M)
    screw = ScrewMechanism.from_params(params)
    turns = screw.turns_from_closed(radius_m=END_RADIUS_M) - screw.turns_from_closed(
        radius_m=START_RADIUS_M
    )
    rod_turns_per_s = (
        params.screw.motor.rated_speed_rad_per_s / screw.motor_gear_ratio / (2 * np.pi)
    )
    simulation.advance(duration_s=float(turns / rod_turns_per_s) + SETTLE_AFTER_S)
    log = simulation.log()
    near = (log.time_s >= command_time) & (abs(log.radius_m - END_RADIUS_M) < 1e-4)
    return DiameterChange(
        log=log,
        command_time_s=command_time,
        reached_time_s=float(log.time_s[near][0]) if near.any() else float("nan"),
    )


def write_diameter_change(*, params: Params, out_dir: Path) -> StudyOutput:
    """The diameter change under load: CSV and PNG time series."""
    run = run_diameter_change(params=params)
    log, arm = run.log, Arm.from_params(params)
    stem = "diameter_change_under_load"
    header = (
        ["time_s", "radius_command_mm", "radius_mm", "end_x_mm", "end_y_mm", "end_z_mm"]
        + [f"tension_{i + 1}_N" for i in range(arm.num_cables)]
        + [f"current_{i + 1}_mA" for i in range(arm.num_cables)]
        + ["screw_current_mA"]
    )
    rows = [
        [
            t,
            (START_RADIUS_M if t < run.command_time_s else END_RADIUS_M) * M_TO_MM,
            log.radius_m[k] * M_TO_MM,
            *(log.end_position_m[k] * M_TO_MM),
            *log.cable_tensions_N[k],
            *(log.motor_currents_A[k] * A_TO_MA),
        ]
        for k, t in enumerate(log.time_s)
    ]
    csv_path = write_csv(out_dir / f"{stem}.csv", header=header, rows=rows)
    figure = Figure(figsize=(10, 8))
    axes = figure.subplots(3, 1, sharex=True)
    axes[0].plot(log.time_s, log.radius_m * M_TO_MM)
    axes[0].set_ylabel("radius r [mm]")
    axes[1].plot(log.time_s, log.end_position_m[:, 2] * M_TO_MM)
    axes[1].set_ylabel("end z [mm]")
    for i in range(arm.num_cables):
        axes[2].plot(
            log.time_s, log.cable_tensions_N[:, i], label=f"cable {i // 3 + 1}.{i % 3 + 1}"
        )
    axes[2].set_ylabel("tension [N]")
    axes[2].set_xlabel("time [s]")
    axes[2].legend(ncol=3, fontsize=8)
    for ax in axes:
        ax.axvline(run.command_time_s, color="k", lw=0.8, ls="--")
        ax.grid(True, alpha=0.3)
    figure.suptitle(
        f"Diameter change under load: r {START_RADIUS_M * M_TO_MM:.0f} -> "
        f"{END_RADIUS_M * M_TO_MM:.0f} mm with {MASS_KG * KG_TO_G:.0f} g (command at dashed line)"
    )
    png_path = save_png(figure, out_dir / f"{stem}.png")
    before = log.time_s <= run.command_time_s
    return StudyOutput(
        key="diameter_change",
        title="Diameter change under load (30 -> 60 mm, 200 g)",
        csv_path=csv_path,
        png_path=png_path,
        summary=(
            (
                f"The radius reached {END_RADIUS_M * M_TO_MM:.0f} mm"
                f" {run.reached_time_s - run.command_time_s:.2f} s after the command."
                if np.isfinite(run.reached_time_s)
                else f"The radius did NOT reach {END_RADIUS_M * M_TO_MM:.0f} mm."
            )
            + " End z"
            f" {log.end_position_m[before][-1, 2] * M_TO_MM:.1f} ->"
            f" {log.end_position_m[-1, 2] * M_TO_MM:.1f} mm,"
            f" largest tension {log.cable_tensions_N[before][-1].max():.1f} ->"
            f" {log.cable_tensions_N[-1].max():.1f} N."
        ),
    )
