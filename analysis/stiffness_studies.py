"""Section IV: end stiffness against radius and joint angle (Figs. 12-15), the scaling law.

All studies use the paper's set-up: m = 3 segments, the pose "joint angle theta" (every
pitch theta, every yaw 0, a planar bend in X-Z; ``stiffness.planar_bend``), eq. (20) for
the stiffness along X, Y and Z of the arm frame. Because the straight pose is singular
along X, "theta ~ 0" is theta = 1e-3 rad, as the paper also takes an approximate value.

Wherever stiffness is reported, eq. (19) is reported next to it. Its Hessian terms need
tensions in equilibrium; the paper's bends under gravity are not equilibria (each
segment's cables act equally on its two joints, gravity does not), so the study takes
the paper's own setting, no gravity and no load, where the cables hold the bend against
the springs exactly (``holding_tensions``). The columns record whether they do, the
residual, whether eq. (19) is stable, and ``dropped_term_ratio``, the largest relative
change of joint stiffness that eq. (20) neglects (``stiffness.StiffnessReport``). Under
gravity, at real equilibria, the load test and the eq. (23) simulation of the Drake-plant
issue report it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from analysis.output import StudyOutput, save_png, write_csv
from vdscsm_drake.arm import Arm
from vdscsm_drake.kinematics import forward_kinematics
from vdscsm_drake.params import Params
from vdscsm_drake.statics import Loads
from vdscsm_drake.stiffness import directional_stiffness_eq20, planar_bend, stiffness_report
from vdscsm_drake.unit_conversions import M_TO_MM

STUDY_SEGMENTS = 3
THETA_NEAR_ZERO_RAD = 1e-3
AXES = ("x", "y", "z")


def study_arm(params: Params) -> Arm:
    """The prototype's units with the study's m = 3 segments."""
    chain = dataclasses.replace(params.chain, num_segments=STUDY_SEGMENTS)
    return Arm.from_params(dataclasses.replace(params, chain=chain))


@dataclass(frozen=True)
class StiffnessSweep:
    """Directional end stiffness along one sweep of radius or joint angle."""

    radius_m: np.ndarray  # (S,)
    theta_rad: np.ndarray  # (S,)
    eq20_N_per_m: np.ndarray  # (S, 3) along X, Y, Z
    eq19_N_per_m: np.ndarray  # (S, 3)
    dropped_term_ratio: np.ndarray  # (S,)
    tensions_hold_pose: np.ndarray  # (S,) bool
    holding_residual_N_m: np.ndarray  # (S,)
    eq19_stable: np.ndarray  # (S,) bool


def stiffness_sweep(*, arm: Arm, radius_m: np.ndarray, theta_rad: np.ndarray) -> StiffnessSweep:
    """eq. (20) batched over the sweep, eq. (19) at every sample (broadcast radius, theta)."""
    radius, theta = np.broadcast_arrays(np.asarray(radius_m, float), np.asarray(theta_rad, float))
    q = np.stack([planar_bend(arm=arm, theta_rad=t) for t in theta])
    eq20 = directional_stiffness_eq20(q_rad=q, radius_m=radius, arm=arm)
    no_load = Loads(gravity_m_per_s2=np.zeros(3))
    reports = [
        stiffness_report(arm=arm, q_rad=qi, radius_m=float(ri), loads=no_load)
        for qi, ri in zip(q, radius, strict=True)
    ]
    return StiffnessSweep(
        radius_m=radius,
        theta_rad=theta,
        eq20_N_per_m=eq20,
        eq19_N_per_m=np.stack([r.directional_eq19_N_per_m for r in reports]),
        dropped_term_ratio=np.array([r.dropped_term_ratio for r in reports]),
        tensions_hold_pose=np.array([r.tensions_hold_pose for r in reports]),
        holding_residual_N_m=np.array([r.holding_residual_N_m for r in reports]),
        eq19_stable=np.array([r.eq19_stable for r in reports]),
    )


def _write_sweep(
    *,
    key: str,
    stem: str,
    title: str,
    sweep: StiffnessSweep,
    arm: Arm,
    out_dir: Path,
    against: str,
    summary: str,
) -> StudyOutput:
    header = ["radius_mm", "theta_deg"]
    header += [f"k_{a}_eq20_N_per_m" for a in AXES] + [f"k_{a}_eq19_N_per_m" for a in AXES]
    header += ["dropped_term_ratio", "eq19_tensions_hold_pose", "eq19_holding_residual_N_m"]
    header += ["eq19_stable"]
    rows = (
        (r * M_TO_MM, np.degrees(t), *k20, *k19, d, held, res, stable)
        for r, t, k20, k19, d, held, res, stable in zip(
            sweep.radius_m,
            sweep.theta_rad,
            sweep.eq20_N_per_m,
            sweep.eq19_N_per_m,
            sweep.dropped_term_ratio,
            sweep.tensions_hold_pose,
            sweep.holding_residual_N_m,
            sweep.eq19_stable,
            strict=True,
        )
    )
    csv_path = write_csv(out_dir / f"{stem}.csv", header=header, rows=rows)
    figure = Figure(figsize=(10.0, 3.8), layout="constrained")
    pose_axes, stiffness_axes = figure.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.4]})
    _draw_pose(pose_axes, arm=arm, theta_rad=float(sweep.theta_rad[-1]))
    x = sweep.radius_m * M_TO_MM if against == "radius" else np.degrees(sweep.theta_rad)
    curves = {
        f"{a.upper()} eq. ({eq})": values[:, axis]
        for axis, a in enumerate(AXES)
        for eq, values in ((20, sweep.eq20_N_per_m), (19, sweep.eq19_N_per_m))
    }
    groups = coincident_groups(curves=curves)
    on_another = {name for group in groups for name in group}
    for index, (name, values) in enumerate(curves.items()):
        axis, eq20 = index // 2, index % 2 == 0
        finite = np.isfinite(values)
        # A curve within COINCIDENT_RTOL of another would hide under it: it gets markers,
        # spaced so that the markers of the curves on one line interleave.
        marker = (
            {}
            if name not in on_another
            else {
                "marker": "o" if eq20 else "x",
                "fillstyle": "none",
                "markersize": 5,
                "markevery": (index % 6, 6),
            }
        )
        stiffness_axes.semilogy(
            x[finite],
            values[finite],
            color=AXIS_COLOURS[axis],
            linestyle="-" if eq20 else "--",
            label=f"{AXES[axis].upper()}, " + ("eq. (20)" if eq20 else "eq. (19), no gravity"),
            **marker,
        )
    stiffness_axes.set_xlabel("radius r [mm]" if against == "radius" else "joint angle theta [deg]")
    stiffness_axes.set_ylabel("end stiffness [N/m]")
    stiffness_axes.grid(True, which="both", alpha=0.3)
    stiffness_axes.legend(fontsize=7)
    caption_coincidences(axes=stiffness_axes, groups=groups)
    figure.suptitle(title, fontsize=10)
    png_path = save_png(figure, out_dir / f"{stem}.png")
    return StudyOutput(key=key, title=title, csv_path=csv_path, png_path=png_path, summary=summary)


def _draw_pose(axes, *, arm: Arm, theta_rad: float) -> None:
    """The bent chain in the arm's X-Z plane, joint centres and end."""
    pose = forward_kinematics(q_rad=planar_bend(arm=arm, theta_rad=theta_rad), arm=arm)
    points = np.vstack([pose.p_AJ[0], pose.p_AE[0]]) * M_TO_MM
    axes.plot(points[:, 0], points[:, 2], "-o", color="0.3", markersize=3)
    axes.plot([-arm.d_a_m * M_TO_MM, 0.0], [0.0, 0.0], color="0.6", linewidth=6)  # box exit
    # Equal scales by widening the data limits, not by shrinking the panel: a straight
    # arm then stays a line across a panel of full height with readable Z ticks.
    axes.set_aspect("equal", adjustable="datalim")
    axes.set_xlabel("X [mm]")
    axes.set_ylabel("Z [mm]")
    axes.set_title(f"pose: theta = {np.degrees(theta_rad):.2f} deg at every pitch", fontsize=8)
    axes.grid(True, alpha=0.3)


# Curves closer than this (relative, everywhere) are drawn one on the other: the figures
# give them markers and name them under the plot.
COINCIDENT_RTOL = 0.01


# The colours of the arm frame's X, Y and Z in every figure.
AXIS_COLOURS = ("tab:red", "tab:green", "tab:blue")


def coincident_groups(*, curves: dict[str, np.ndarray]) -> list[list[str]]:
    """The names of the curves that lie within ``COINCIDENT_RTOL`` of another, grouped
    (in the order given); curves that lie on no other are left out."""
    names = list(curves)
    group_of = {name: {name} for name in names}
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            u, v = np.asarray(curves[a], float), np.asarray(curves[b], float)
            both = np.isfinite(u) & np.isfinite(v)
            if both.any() and np.all(
                np.abs(u[both] - v[both]) <= COINCIDENT_RTOL * np.abs(v[both])
            ):
                merged = group_of[a] | group_of[b]
                for name in merged:
                    group_of[name] = merged
    groups = []
    for name in names:
        group = [n for n in names if n in group_of[name]]
        if len(group) > 1 and group not in groups:
            groups.append(group)
    return groups


def caption_coincidences(*, axes, groups: list[list[str]]) -> None:
    """Under ``axes``, one line per group of ``coincident_groups``: which curves lie on one
    another (and carry markers); nothing when no curve does."""
    if not groups:
        return
    lines = [" = ".join(group) for group in groups]
    caption = f"Within {COINCIDENT_RTOL:.0%} of each other (open markers show each curve):\n"
    axes.text(0.0, -0.2, caption + "\n".join(lines), transform=axes.transAxes, va="top", fontsize=7)


def _growth_text(sweep: StiffnessSweep) -> str:
    growth = sweep.eq20_N_per_m[-1] / sweep.eq20_N_per_m[0]
    return ", ".join(f"{a.upper()} x{g:.2f}" for a, g in zip(AXES, growth, strict=True))


def _radius_sweep(params: Params, theta_rad: float) -> tuple[Arm, StiffnessSweep]:
    arm = study_arm(params)
    radii = np.linspace(arm.unit.radius_min_m, arm.unit.radius_max_m, 32)
    return arm, stiffness_sweep(arm=arm, radius_m=radii, theta_rad=np.full(radii.size, theta_rad))


def write_fig12(*, params: Params, out_dir: Path) -> StudyOutput:
    """Fig. 12: theta ~ 0, r from 29.6 to 60 mm."""
    arm, sweep = _radius_sweep(params, THETA_NEAR_ZERO_RAD)
    ratio = (arm.unit.radius_max_m / arm.unit.radius_min_m) ** 2
    return _write_sweep(
        key="fig12",
        stem="fig12_stiffness_vs_radius_straight",
        title="Fig. 12: end stiffness against radius, theta ~ 0 (m = 3)",
        sweep=sweep,
        arm=arm,
        out_dir=out_dir,
        against="radius",
        summary=(
            f"From r = {arm.unit.radius_min_m * M_TO_MM:.1f}"
            f" to {arm.unit.radius_max_m * M_TO_MM:.0f} mm:"
            f" {_growth_text(sweep)} (the paper: about 400 % for Y and Z; (r_max/r_min)^2 ="
            f" {ratio:.2f}). X is {np.min(sweep.eq20_N_per_m[:, 0] / sweep.eq20_N_per_m[:, 1]):.2g}"
            " times stiffer than Y or more (the straight pose is singular along X)."
            f" Largest dropped-term ratio of eq. (19): {sweep.dropped_term_ratio.max():.3g}."
        ),
    )


def write_fig13(*, params: Params, out_dir: Path) -> StudyOutput:
    """Fig. 13: theta = pi/18, r from 29.6 to 60 mm."""
    arm, sweep = _radius_sweep(params, np.pi / 18)
    return _write_sweep(
        key="fig13",
        stem="fig13_stiffness_vs_radius_bent",
        title="Fig. 13: end stiffness against radius, theta = pi/18 (m = 3)",
        sweep=sweep,
        arm=arm,
        out_dir=out_dir,
        against="radius",
        summary=(
            f"{_growth_text(sweep)} over the radius range (the paper: about 400 % in all"
            " directions). Largest dropped-term ratio of eq. (19):"
            f" {sweep.dropped_term_ratio.max():.3g}."
        ),
    )


def _angle_sweep_output(
    params: Params, out_dir: Path, *, radius_m: float, figure_number: int
) -> StudyOutput:
    arm = study_arm(params)
    theta = np.linspace(np.pi / 36, np.pi / 12, 25)
    sweep = stiffness_sweep(arm=arm, radius_m=np.full(theta.size, radius_m), theta_rad=theta)
    change = ", ".join(
        f"{a.upper()} {first:.0f} -> {last:.0f} N/m"
        for a, first, last in zip(AXES, sweep.eq20_N_per_m[0], sweep.eq20_N_per_m[-1], strict=True)
    )
    return _write_sweep(
        key=f"fig{figure_number}",
        stem=f"fig{figure_number}_stiffness_vs_angle_r{radius_m * M_TO_MM:.0f}mm",
        title=(
            f"Fig. {figure_number}: end stiffness against joint angle,"
            f" r = {radius_m * M_TO_MM:.0f} mm (m = 3)"
        ),
        sweep=sweep,
        arm=arm,
        out_dir=out_dir,
        against="angle",
        summary=(
            f"theta from 5 to 15 deg: {change}. Largest dropped-term ratio of eq. (19):"
            f" {sweep.dropped_term_ratio.max():.3g}."
        ),
    )


def write_fig14(*, params: Params, out_dir: Path) -> StudyOutput:
    """Fig. 14: theta from pi/36 to pi/12 at r = 30 mm."""
    return _angle_sweep_output(params, out_dir, radius_m=0.030, figure_number=14)


def write_fig15(*, params: Params, out_dir: Path) -> StudyOutput:
    """Fig. 15: theta from pi/36 to pi/12 at r = 45 mm."""
    return _angle_sweep_output(params, out_dir, radius_m=0.045, figure_number=15)


@dataclass(frozen=True)
class ScalingLaw:
    """Log-log slopes of eq. (20) stiffness against r and against the hole radius r_c."""

    theta_rad: np.ndarray  # (T,)
    slope_vs_radius: np.ndarray  # (T, 3) along X, Y, Z
    slope_vs_hole_radius: np.ndarray  # (T, 3)
    growth: np.ndarray  # (T, 3) stiffness at r_max over stiffness at r_min
    hole_inset_m: float


def scaling_law(*, params: Params, hole_inset_m: float = 0.010) -> tuple[ScalingLaw, ScalingLaw]:
    """The slopes for the configured hole inset and for holes ``hole_inset_m`` inside r.

    With the holes at the corner-block radius (the default inset 0) the two slopes are
    equal; an inset separates them and shows that the law is in r_c.
    """
    laws = []
    for inset in (params.unit.hole_inset_m, hole_inset_m):
        unit = dataclasses.replace(params.unit, hole_inset_m=inset)
        arm = study_arm(dataclasses.replace(params, unit=unit))
        radii = np.linspace(arm.unit.radius_min_m, arm.unit.radius_max_m, 32)
        thetas = np.array([THETA_NEAR_ZERO_RAD, np.pi / 36, np.pi / 18, np.pi / 12])
        by_radius, by_hole, growth = [], [], []
        for theta in thetas:
            q = np.tile(planar_bend(arm=arm, theta_rad=theta), (radii.size, 1))
            stiffness = directional_stiffness_eq20(q_rad=q, radius_m=radii, arm=arm)
            by_radius.append(
                [np.polyfit(np.log(radii), np.log(stiffness[:, a]), 1)[0] for a in range(3)]
            )
            by_hole.append(
                [np.polyfit(np.log(radii - inset), np.log(stiffness[:, a]), 1)[0] for a in range(3)]
            )
            growth.append(stiffness[-1] / stiffness[0])
        laws.append(
            ScalingLaw(thetas, np.array(by_radius), np.array(by_hole), np.array(growth), inset)
        )
    return laws[0], laws[1]


def write_scaling_law(*, params: Params, out_dir: Path) -> StudyOutput:
    """The scaling law next to the paper's claim (stiffness ratio ~ diameter ratio squared)."""
    laws = scaling_law(params=params)
    header = ["hole_inset_mm", "theta_deg"]
    header += [f"slope_vs_radius_{a}" for a in AXES] + [f"slope_vs_hole_radius_{a}" for a in AXES]
    header += [f"growth_{a}" for a in AXES]
    rows = [
        (law.hole_inset_m * M_TO_MM, np.degrees(t), *sr, *sh, *g)
        for law in laws
        for t, sr, sh, g in zip(
            law.theta_rad, law.slope_vs_radius, law.slope_vs_hole_radius, law.growth, strict=True
        )
    ]
    csv_path = write_csv(out_dir / "scaling_law.csv", header=header, rows=rows)
    figure = Figure(figsize=(9.0, 3.6), layout="constrained")
    for axes, law in zip(figure.subplots(1, 2), laws, strict=True):
        curves = {
            f"{AXES[axis].upper()} vs {against}": slopes[:, axis]
            for axis in range(3)
            for against, slopes in (("r", law.slope_vs_radius), ("r_c", law.slope_vs_hole_radius))
        }
        groups = coincident_groups(curves=curves)
        on_another = {name for group in groups for name in group}
        for index, (name, slopes) in enumerate(curves.items()):
            axis, against_r = index // 2, index % 2 == 0
            # Curves on one another get nested open markers, largest first, so each shows.
            hidden = {"fillstyle": "none", "markersize": 12 - 1.4 * index}
            axes.plot(
                np.degrees(law.theta_rad),
                slopes,
                "-o" if against_r else ":s",
                color=AXIS_COLOURS[axis],
                label=name,
                **(hidden if name in on_another else {}),
            )
        axes.axhline(2.0, color="k", linewidth=0.8)
        axes.set_xlabel("joint angle theta [deg]")
        axes.set_ylabel("log-log slope of stiffness")
        axes.set_title(f"hole inset {law.hole_inset_m * M_TO_MM:.0f} mm", fontsize=9)
        axes.grid(True, alpha=0.3)
        caption_coincidences(axes=axes, groups=groups)
    figure.axes[0].legend(fontsize=7)
    figure.suptitle(
        "Scaling law: stiffness ~ r_c^slope (the paper: ratio ~ square of the diameter ratio)",
        fontsize=10,
    )
    png_path = save_png(figure, out_dir / "scaling_law.png")
    base, inset = laws
    claim = (params.unit.radius_max_m / params.unit.radius_min_m) ** 2
    return StudyOutput(
        key="scaling_law",
        title="Scaling law: stiffness against radius and hole radius",
        csv_path=csv_path,
        png_path=png_path,
        summary=(
            f"Slopes against r at theta ~ 0: {np.round(base.slope_vs_radius[0], 2).tolist()},"
            f" at pi/18: {np.round(base.slope_vs_radius[2], 2).tolist()}, at pi/12:"
            f" {np.round(base.slope_vs_radius[3], 2).tolist()} (X, Y, Z). The paper's claim, a"
            f" stiffness ratio of about the squared diameter ratio ({claim:.2f} over the range),"
            f" holds near the straight pose; in stronger bends X and Z fall below 2. With the"
            f" holes {inset.hole_inset_m * M_TO_MM:.0f} mm inside r, the slope against r_c stays"
            f" {np.round(inset.slope_vs_hole_radius[0], 2).tolist()} while the slope against r"
            f" rises to {np.round(inset.slope_vs_radius[0], 2).tolist()}: the law is in r_c."
        ),
    )
