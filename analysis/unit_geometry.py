"""Figs. 4(b) and 5: the radius of the variable-diameter unit against h and l (eq. 1)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from analysis.output import StudyOutput, save_png, write_csv
from vdscsm_drake.params import Params
from vdscsm_drake.screw_mechanism import ScrewMechanism
from vdscsm_drake.unit_conversions import M_TO_MM
from vdscsm_drake.variable_diameter_unit import radius_from_h


@dataclass(frozen=True)
class RadiusSurface:
    """r(h, l) of eq. (1) for several rod lengths (Fig. 4(b))."""

    rod_lengths_m: np.ndarray  # (L,)
    h_m: np.ndarray  # (L, H), each row from 0 to 2 l
    radius_m: np.ndarray  # (L, H)
    disk_radius_m: float


def radius_surface(
    *, disk_radius_m: float, rod_lengths_m: np.ndarray, samples: int = 101
) -> RadiusSurface:
    """eq. (1) over 0 <= h <= 2 l for each rod length l.

    Samples are spaced evenly in the rod angle (h = 2 l sin(angle)), so that the steep end
    near h = 2 l is resolved as well as the flat one near h = 0.
    """
    lengths = np.asarray(rod_lengths_m, dtype=float)
    h = np.sin(np.linspace(0.0, 0.5 * np.pi, samples))[None, :] * 2.0 * lengths[:, None]
    h[:, -1] = 2.0 * lengths  # exactly 2 l, without round-off past it
    radius = np.stack(
        [
            radius_from_h(h_m=row, rod_length_m=length, disk_radius_m=disk_radius_m)
            for row, length in zip(h, lengths, strict=True)
        ]
    )
    return RadiusSurface(rod_lengths_m=lengths, h_m=h, radius_m=radius, disk_radius_m=disk_radius_m)


def write_fig04b(*, params: Params, out_dir: Path) -> StudyOutput:
    """Fig. 4(b): r against h for l from 30 to 70 mm with the prototype's disk radius b."""
    data = radius_surface(
        disk_radius_m=params.unit.disk_radius_m,
        rod_lengths_m=np.array([0.03, 0.04, 0.05, 0.06, 0.07]),
    )
    csv_path = write_csv(
        out_dir / "fig04b_radius_vs_h_and_l.csv",
        header=["rod_length_mm", "h_mm", "radius_mm"],
        rows=(
            (length * M_TO_MM, h * M_TO_MM, r * M_TO_MM)
            for length, hs, rs in zip(data.rod_lengths_m, data.h_m, data.radius_m, strict=True)
            for h, r in zip(hs, rs, strict=True)
        ),
    )
    figure = Figure(figsize=(6.0, 4.0))
    axes = figure.subplots()
    for length, hs, rs in zip(data.rod_lengths_m, data.h_m, data.radius_m, strict=True):
        prototype = np.isclose(length, params.unit.rod_length_m)
        axes.plot(
            hs * M_TO_MM,
            rs * M_TO_MM,
            linewidth=2.5 if prototype else 1.2,
            label=f"l = {length * M_TO_MM:.0f} mm" + (" (prototype)" if prototype else ""),
        )
    axes.set_xlabel("distance between the disks h [mm]")
    axes.set_ylabel("radius r [mm]")
    axes.set_title(f"Fig. 4(b): eq. (1), b = {data.disk_radius_m * M_TO_MM:.0f} mm")
    axes.grid(True, alpha=0.3)
    axes.legend(loc="upper right", fontsize=8)
    png_path = save_png(figure, out_dir / "fig04b_radius_vs_h_and_l.png")
    open_radius = data.radius_m[:, 0]
    return StudyOutput(
        key="fig04b",
        title="Fig. 4(b): radius against h and l (eq. 1)",
        csv_path=csv_path,
        png_path=png_path,
        summary=(
            "r falls from b + l at h = 0 to b at h = 2 l; longer rods give larger radii "
            f"(open radius {open_radius[0] * M_TO_MM:.0f} to {open_radius[-1] * M_TO_MM:.0f} mm)."
        ),
    )


@dataclass(frozen=True)
class UnitStage:
    """One transformation stage of the unit (Fig. 5)."""

    name: str
    h_m: float
    radius_m: float
    rod_turns_from_closed: float


def unit_stages(*, params: Params) -> list[UnitStage]:
    """The closed end, the middle and the open end of the operating radius range.

    The paper's Fig. 5 shows three measured stages whose values are not in its text; these
    three stages span the same range (r = 29.6 mm to 60 mm for the prototype).
    """
    screw = ScrewMechanism.from_params(params)
    unit = screw.unit
    radii = [unit.radius_min_m, 0.5 * (unit.radius_min_m + unit.radius_max_m), unit.radius_max_m]
    names = ["first (closed)", "second (middle)", "third (open)"]
    return [
        UnitStage(
            name=name,
            h_m=float(unit.h_m(radius_m=r)),
            radius_m=r,
            rod_turns_from_closed=float(screw.turns_from_closed(radius_m=r)),
        )
        for name, r in zip(names, radii, strict=True)
    ]


def write_fig05(*, params: Params, out_dir: Path) -> StudyOutput:
    """Fig. 5: the three stages, as eq. (1) values and as cross-section sketches."""
    stages = unit_stages(params=params)
    csv_path = write_csv(
        out_dir / "fig05_unit_stages.csv",
        header=["stage", "h_mm", "radius_mm", "outer_diameter_mm", "rod_turns_from_closed"],
        rows=(
            (
                s.name,
                s.h_m * M_TO_MM,
                s.radius_m * M_TO_MM,
                2 * s.radius_m * M_TO_MM,
                s.rod_turns_from_closed,
            )
            for s in stages
        ),
    )
    b = params.unit.disk_radius_m
    figure = Figure(figsize=(11.0, 3.8), layout="constrained")
    curve, *sketches = figure.subplots(
        1, 1 + len(stages), gridspec_kw={"width_ratios": [2, 1, 1, 1]}
    )
    for axes in sketches[1:]:  # one axial scale for the sketches, labelled once
        axes.sharey(sketches[0])
        axes.tick_params(labelleft=False)
    surface = radius_surface(disk_radius_m=b, rod_lengths_m=np.array([params.unit.rod_length_m]))
    curve.plot(surface.h_m[0] * M_TO_MM, surface.radius_m[0] * M_TO_MM, color="0.4")
    curve.axvspan(
        stages[-1].h_m * M_TO_MM,
        stages[0].h_m * M_TO_MM,
        color="tab:green",
        alpha=0.1,
        label="operating range",
    )
    for stage in stages:
        curve.plot(stage.h_m * M_TO_MM, stage.radius_m * M_TO_MM, "o", label=stage.name)
    curve.set_xlabel("h [mm]")
    curve.set_ylabel("radius r [mm]")
    curve.set_title("Fig. 5: stages of the unit (eq. 1)")
    curve.grid(True, alpha=0.3)
    curve.legend(fontsize=8, loc="lower left")
    for axes, stage in zip(sketches, stages, strict=True):
        _sketch_unit(axes, h_m=stage.h_m, radius_m=stage.radius_m, disk_radius_m=b)
        radius_mm, h_mm = stage.radius_m * M_TO_MM, stage.h_m * M_TO_MM
        axes.set_title(f"{stage.name}\nr = {radius_mm:.1f} mm\nh = {h_mm:.1f} mm", fontsize=8)
    sketches[0].set_ylabel("axial [mm]", fontsize=8)
    png_path = save_png(figure, out_dir / "fig05_unit_stages.png")
    return StudyOutput(
        key="fig05",
        title="Fig. 5: the three transformation stages of the unit",
        csv_path=csv_path,
        png_path=png_path,
        summary=", ".join(
            f"{s.name}: h = {s.h_m * M_TO_MM:.1f} mm, r = {s.radius_m * M_TO_MM:.1f} mm"
            for s in stages
        )
        + ".",
    )


def _sketch_unit(axes, *, h_m: float, radius_m: float, disk_radius_m: float) -> None:
    """Half cross-sections of the unit: disks at +-h/2, rods from the disk rims to a block."""
    for side in (-1.0, 1.0):
        block = (side * radius_m * M_TO_MM, 0.0)
        for disk_z in (-0.5 * h_m, 0.5 * h_m):
            rim = (side * disk_radius_m * M_TO_MM, disk_z * M_TO_MM)
            axes.plot([rim[0], block[0]], [rim[1], block[1]], color="tab:blue")
        axes.plot(*block, "s", color="tab:red")
    for disk_z in (-0.5 * h_m, 0.5 * h_m):
        axes.plot(
            [-disk_radius_m * M_TO_MM, disk_radius_m * M_TO_MM],
            [disk_z * M_TO_MM] * 2,
            color="k",
            linewidth=3,
        )
    axes.set_xlim(-65, 65)
    axes.set_ylim(-52, 52)
    axes.set_aspect("equal")
    axes.set_xlabel("radial [mm]", fontsize=8)
    axes.set_xticks([-50, 0, 50])
    axes.tick_params(labelsize=7)
