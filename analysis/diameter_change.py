"""Changing the diameter under load: the screw takes r from 30 to 60 mm while the
end-position controller holds the end on the horizontal axis with 200 g hung at it.

The run settles at the start radius, then commands the end radius; the screw moves at
its radius loop's rate (within the screw motor's rated speed) and the controller keeps
re-computing the held pose and its pay-outs for the measured radius (and the plant's
inertia follows it). The run lasts the change at the screw motor's rated speed plus
``SETTLE_AFTER_S``. Recorded: radius, end position, cable tensions and motor currents
over time, and the largest end error after the command.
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
from vdscsm_drake.end_hold import horizontal_end_target_m
from vdscsm_drake.params import Params
from vdscsm_drake.screw_mechanism import ScrewMechanism
from vdscsm_drake.unit_conversions import A_TO_MA, KG_TO_G, M_TO_MM

START_RADIUS_M, END_RADIUS_M, MASS_KG = 0.030, 0.060, 0.2
# Simulated time after the change at the screw motor's rated speed, to settle [s].
SETTLE_AFTER_S = 3.0


@dataclass(frozen=True)
class DiameterChange:
    log: Log
    end_target_m: np.ndarray  # (3,) where the controller holds the end
    command_time_s: float  # when the end radius was commanded
    reached_time_s: float  # when the radius came within 0.1 mm of it (NaN if never)

    @property
    def largest_end_error_m(self) -> float:
        """max |p_AE - target| from the command on [m]."""
        after = self.log.time_s >= self.command_time_s
        error = self.log.end_position_m[after] - self.end_target_m
        return float(np.linalg.norm(error, axis=1).max())


def run_diameter_change(*, params: Params) -> DiameterChange:
    """Settle at ``START_RADIUS_M`` with ``MASS_KG``, then command ``END_RADIUS_M``."""
    simulation = StationSimulation(case_params(params, radius_m=START_RADIUS_M, mass_kg=MASS_KG))
    simulation.settle(timeout_s=CONTROLLED_SETTLE_S)
    command_time = simulation.time_s
    simulation.command(radius_m=END_RADIUS_M)
    travel = ScrewMechanism.from_params(params).travel_time_s(
        from_radius_m=START_RADIUS_M,
        to_radius_m=END_RADIUS_M,
        motor_speed_rad_per_s=params.screw.motor.rated_speed_rad_per_s,
    )
    simulation.advance(duration_s=travel + SETTLE_AFTER_S)
    log = simulation.log()
    near = (log.time_s >= command_time) & (abs(log.radius_m - END_RADIUS_M) < 1e-4)
    return DiameterChange(
        log=log,
        end_target_m=horizontal_end_target_m(arm=Arm.from_params(params)),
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
    axes[1].plot(log.time_s, log.end_position_m[:, 2] * M_TO_MM, label="end z")
    axes[1].axhline(run.end_target_m[2] * M_TO_MM, color="k", lw=0.8, ls=":", label="target")
    axes[1].set_ylabel("end z [mm]")
    axes[1].legend(fontsize=8)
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
        f"{END_RADIUS_M * M_TO_MM:.0f} mm with {MASS_KG * KG_TO_G:.0f} g, the end held"
        " horizontal (command at the dashed line)"
    )
    png_path = save_png(figure, out_dir / f"{stem}.png")
    before = log.time_s <= run.command_time_s
    return StudyOutput(
        key="diameter_change",
        title="Diameter change under load (30 -> 60 mm, 200 g, the end held horizontal)",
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
            f" {log.end_position_m[before][-1, 2] * M_TO_MM:.2f} ->"
            f" {log.end_position_m[-1, 2] * M_TO_MM:.2f} mm (held at"
            f" {run.end_target_m[2] * M_TO_MM:.0f}; largest end error after the command"
            f" {run.largest_end_error_m * M_TO_MM:.2f} mm),"
            f" largest tension {log.cable_tensions_N[before][-1].max():.1f} ->"
            f" {log.cable_tensions_N[-1].max():.1f} N."
        ),
    )
