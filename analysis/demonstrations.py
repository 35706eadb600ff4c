"""Section V.C: passing apertures and grasping by expansion.

**Aperture passing.** The end follows a straight path of targets in the arm's X-Z plane
and passes rings on the way (the paper: 70 mm and 40 mm; its arm was set to 55 mm and
35 mm). Once the end has passed a ring, the arm's body runs through it, so from there on
the radius may be at most the ring's radius less the clearance. At every path sample the
planner takes the stiffest held pose (``stiffness_design.stiffest_within_radius``: eq.
(20) along Z, gravity only) under the tightest cap so far. A ring narrower than the
arm's smallest radius plus the clearance is impassable: the path stops before it.

**Grasp by expansion.** The end bends into a cup and the distal unit widens until its
three corner blocks press the cup's inner wall hard enough for friction to carry the cup:
mu N >= m g, N the sum of the three blocks' radial forces. The paper's "inner diameter
32 mm" is read, as everywhere in the paper, as the corner-block radius (conventions note:
the paper quotes radii and calls them diameters): the unit widens to r = 32 mm. Its screw
torque comes from the foundation's screw model (``ScrewMechanism.statics``), which shares
the rod torque equally among the 2m units; with only the distal unit pressing, the
motor's torque is that divided by 2m, and both are reported.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from analysis.output import StudyOutput, save_png, write_csv
from vdscsm_drake.arm import Arm
from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.params import Params
from vdscsm_drake.progress import Progress
from vdscsm_drake.screw_mechanism import ScrewMechanism
from vdscsm_drake.statics import STANDARD_GRAVITY_M_PER_S2, Loads
from vdscsm_drake.stiffness_design import stiffest_within_radius
from vdscsm_drake.unit_conversions import G_TO_KG, M_TO_MM

# The demonstration's path and rings (arm frame, m): end targets from PATH_START to
# PATH_END; each ring is passed where the end's X reaches the ring's X.
PATH_START_M = np.array([0.600, 0.0, -0.03])
PATH_END_M = np.array([0.645, 0.0, -0.03])
PATH_SAMPLES = 10
RING_X_M = (0.615, 0.630)
PAPER_RING_RADII_M = (0.070, 0.040)
DEFAULT_CLEARANCE_M = 0.005
Z_AXIS = np.array([0.0, 0.0, 1.0])
# Grasp defaults: friction of aluminium blocks on a plastic cup (assumed), the cup.
DEFAULT_FRICTION = 0.3
PAPER_CUP_RADIUS_M = 0.032
PAPER_CUP_HEIGHT_M = 0.100


@dataclass(frozen=True)
class RingChoice:
    ring_radius_m: float
    radius_cap_m: float  # ring radius less the clearance
    passable: bool  # the cap is at least the arm's smallest radius
    reached: bool  # the path got to the ring with a held pose
    radius_m: float  # chosen at the ring (NaN unless reached)
    stiffness_z_N_per_m: float


@dataclass(frozen=True)
class AperturePlan:
    rings: list[RingChoice]
    path_x_m: np.ndarray  # (S,) end X along the path samples
    radius_m: np.ndarray  # (S,) chosen radius at each sample (NaN where not reached)
    stiffness_z_N_per_m: np.ndarray  # (S,)
    q_rad: np.ndarray  # (S, 4m) the held poses (NaN where not reached)
    complete: bool  # every ring passable and every sample held


def plan_apertures(
    *,
    params: Params,
    ring_radii_m: tuple[float, ...],
    clearance_m: float = DEFAULT_CLEARANCE_M,
    progress: Progress | None = None,
) -> AperturePlan:
    """The radius schedule through the rings (placed at ``RING_X_M`` in order);
    ``progress`` gets the path samples planned out of ``PATH_SAMPLES``."""
    arm = Arm.from_params(params)
    check_in_range("clearance_m", clearance_m, low=0.0, unit="m")
    if not 1 <= len(ring_radii_m) <= len(RING_X_M):
        raise InputError(f"ring_radii_m has {len(ring_radii_m)} rings: give 1 to {len(RING_X_M)}")
    check_in_range("ring_radii_m", np.asarray(ring_radii_m), low=0.0, unit="m", low_open=True)
    loads = Loads.with_hanging_mass(mass_kg=0.0)
    caps = [radius - clearance_m for radius in ring_radii_m]
    passable = [bool(cap >= arm.unit.radius_min_m) for cap in caps]
    path = np.linspace(PATH_START_M, PATH_END_M, PATH_SAMPLES)
    radius = np.full(PATH_SAMPLES, np.nan)
    stiffness = np.full(PATH_SAMPLES, np.nan)
    poses = np.full((PATH_SAMPLES, arm.num_angles), np.nan)
    complete = all(passable)
    for index, target in enumerate(path):
        passed = [k for k, x in enumerate(RING_X_M[: len(caps)]) if target[0] >= x]
        if any(not passable[k] for k in passed):
            break  # the arm cannot go on through an impassable ring
        cap = min([arm.unit.radius_max_m] + [caps[k] for k in passed])
        design = stiffest_within_radius(
            arm=arm, p_AE_target_m=target, loads=loads, direction=Z_AXIS, radius_max_m=cap
        )
        if not design.success:
            complete = False
            break
        radius[index], stiffness[index] = design.radius_m, design.stiffness_N_per_m
        poses[index] = design.q_rad
        if progress is not None:
            progress(index + 1, PATH_SAMPLES)
    rings = []
    for k, (ring, cap) in enumerate(zip(ring_radii_m, caps, strict=True)):
        at = int(np.argmax(path[:, 0] >= RING_X_M[k]))
        rings.append(
            RingChoice(
                ring_radius_m=ring,
                radius_cap_m=cap,
                passable=passable[k],
                reached=bool(np.isfinite(radius[at])),
                radius_m=float(radius[at]),
                stiffness_z_N_per_m=float(stiffness[at]),
            )
        )
    return AperturePlan(
        rings=rings,
        path_x_m=path[:, 0],
        radius_m=radius,
        stiffness_z_N_per_m=stiffness,
        q_rad=poses,
        complete=bool(complete and np.all(np.isfinite(radius))),
    )


@dataclass(frozen=True)
class Grasp:
    cup_radius_m: float
    cup_mass_kg: float
    friction: float
    radial_force_N: float  # sum over the distal unit's three blocks
    motor_torque_equal_share_N_m: float  # the foundation's screw model: every unit alike
    motor_torque_distal_only_N_m: float  # only the distal unit presses
    motor_current_A: float  # for the distal-only torque, plus the no-load current
    reachable: bool  # the cup's radius lies in the operating range
    near_toggle: bool  # the screw is near its toggle there: little torque, little motion


def grasp_by_expansion(
    *, params: Params, cup_radius_m: float, cup_mass_kg: float, friction: float = DEFAULT_FRICTION
) -> Grasp:
    """The radial force and screw effort to hold a cup of ``cup_mass_kg`` by widening."""
    check_in_range("cup_mass_kg", cup_mass_kg, low=0.0, unit="kg")
    check_in_range("cup_radius_m", cup_radius_m, low=0.0, unit="m", low_open=True)
    check_in_range("friction", friction, low=0.0, low_open=True)
    screw = ScrewMechanism.from_params(params)
    unit = screw.unit
    reachable = unit.radius_min_m <= cup_radius_m <= unit.radius_max_m
    force = cup_mass_kg * STANDARD_GRAVITY_M_PER_S2 / friction
    if not reachable:
        nan = float("nan")
        return Grasp(
            cup_radius_m=cup_radius_m,
            cup_mass_kg=cup_mass_kg,
            friction=friction,
            radial_force_N=force,
            motor_torque_equal_share_N_m=nan,
            motor_torque_distal_only_N_m=nan,
            motor_current_A=nan,
            reachable=False,
            near_toggle=False,
        )
    per_newton_metre = screw.statics(motor_torque_N_m=1.0, h_m=unit.h_m(radius_m=cup_radius_m))
    equal_share = force / float(per_newton_metre.radial_force_per_unit_N)
    distal_only = equal_share / screw.num_units
    motor = params.screw.motor
    current = distal_only / motor.torque_constant_N_m_per_A + motor.no_load_current_A
    return Grasp(
        cup_radius_m=cup_radius_m,
        cup_mass_kg=cup_mass_kg,
        friction=friction,
        radial_force_N=force,
        motor_torque_equal_share_N_m=equal_share,
        motor_torque_distal_only_N_m=distal_only,
        motor_current_A=current,
        reachable=True,
        near_toggle=bool(per_newton_metre.near_toggle),
    )


def write_apertures(*, params: Params, out_dir: Path) -> StudyOutput:
    """Aperture passing (Fig. 20): rings of 70 and 40 mm, 5 mm clearance."""
    plan = plan_apertures(params=params, ring_radii_m=PAPER_RING_RADII_M)
    stem = "apertures_radius_schedule"
    csv_path = write_csv(
        out_dir / f"{stem}.csv",
        header=["end_x_mm", "radius_mm", "stiffness_z_N_per_m"],
        rows=[
            [x * M_TO_MM, r * M_TO_MM, k]
            for x, r, k in zip(plan.path_x_m, plan.radius_m, plan.stiffness_z_N_per_m, strict=True)
        ],
    )
    figure = Figure(figsize=(8, 6))
    top, bottom = figure.subplots(2, 1, sharex=True)
    # The cap on the radius steps down where a ring narrower than the caps so far is
    # passed: drawn as a step, exactly there. The chosen radius and stiffness are drawn per
    # stretch of equal cap, not across a step: the schedule has no sample between the last
    # sample before such a ring and the first past it, and a line would show a gradual
    # change that the cap does not allow.
    r_max = params.unit.radius_max_m
    cap_x, cap = [plan.path_x_m[0]], [r_max]
    for x, ring in zip(RING_X_M, plan.rings, strict=False):
        if ring.radius_cap_m < cap[-1]:
            cap_x += [x, x]
            cap += [cap[-1], ring.radius_cap_m]
    cap_x.append(plan.path_x_m[-1])
    cap.append(cap[-1])
    top.plot(
        np.array(cap_x) * M_TO_MM,
        np.array(cap) * M_TO_MM,
        color="0.6",
        lw=5,
        alpha=0.4,
        label="cap: ring radius - clearance, at most r_max",
    )
    steps = np.array(cap_x[1:-1:2])
    stretch = (plan.path_x_m[:, None] >= steps[None, :]).sum(axis=1)
    for k in np.unique(stretch):
        here = stretch == k
        top.plot(
            plan.path_x_m[here] * M_TO_MM,
            plan.radius_m[here] * M_TO_MM,
            "o-",
            color="tab:blue",
            label="chosen radius" if k == stretch[0] else None,
        )
        bottom.plot(
            plan.path_x_m[here] * M_TO_MM, plan.stiffness_z_N_per_m[here], "s-", color="tab:blue"
        )
    for x, ring in zip(RING_X_M, plan.rings, strict=False):
        for ax in (top, bottom):
            ax.axvline(x * M_TO_MM, color="k", ls="--", lw=0.8)
        top.annotate(
            f" ring {ring.ring_radius_m * M_TO_MM:.0f} mm",
            xy=(x * M_TO_MM, 0.5),
            xycoords=("data", "axes fraction"),
        )
    top.set_ylabel("arm radius r [mm]")
    top.legend(fontsize=8, loc="lower left")
    bottom.set_ylabel("eq. (20) stiffness along Z [N/m]")
    bottom.set_xlabel("end X along the path [mm]")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    figure.suptitle("Aperture passing: the stiffest radius each ring allows (clearance 5 mm)")
    png_path = save_png(figure, out_dir / f"{stem}.png")
    chosen = ", ".join(
        f"{ring.ring_radius_m * M_TO_MM:.0f} mm ring -> r = {ring.radius_m * M_TO_MM:.1f} mm"
        f" ({ring.stiffness_z_N_per_m:.0f} N/m)"
        for ring in plan.rings
    )
    return StudyOutput(
        key="apertures",
        title="Aperture passing (Section V.C, Fig. 20)",
        csv_path=csv_path,
        png_path=png_path,
        summary=f"{chosen} (the paper set 55 and 35 mm).",
    )


def write_grasp(*, params: Params, out_dir: Path) -> StudyOutput:
    """Grasp by expansion (Fig. 21): the radial force and screw effort against cup mass."""
    masses = np.linspace(0.0, 0.5, 11)
    grasps = [
        grasp_by_expansion(params=params, cup_radius_m=PAPER_CUP_RADIUS_M, cup_mass_kg=m)
        for m in masses
    ]
    stem = "grasp_by_expansion"
    csv_path = write_csv(
        out_dir / f"{stem}.csv",
        header=[
            "cup_mass_g",
            "radial_force_N",
            "motor_torque_equal_share_mN_m",
            "motor_torque_distal_only_mN_m",
            "motor_current_mA",
        ],
        rows=[
            [
                g.cup_mass_kg / G_TO_KG,
                g.radial_force_N,
                g.motor_torque_equal_share_N_m * 1e3,
                g.motor_torque_distal_only_N_m * 1e3,
                g.motor_current_A * 1e3,
            ]
            for g in grasps
        ],
    )
    # Two quantities in two units: one panel each, each axis labelled with its unit.
    figure = Figure(figsize=(7, 5.5), layout="constrained")
    force_axes, current_axes = figure.subplots(2, 1, sharex=True)
    force_axes.plot(masses / G_TO_KG, [g.radial_force_N for g in grasps], "o-")
    force_axes.set_ylabel("radial force, distal unit [N]")
    current_axes.plot(
        masses / G_TO_KG, [g.motor_current_A * 1e3 for g in grasps], "s-", color="tab:orange"
    )
    current_axes.set_ylabel("screw motor current [mA]")
    current_axes.set_xlabel("cup mass [g]")
    for ax in (force_axes, current_axes):
        ax.grid(True, alpha=0.3)
    figure.suptitle(
        f"Grasp by expansion: cup radius {PAPER_CUP_RADIUS_M * M_TO_MM:.0f} mm, friction"
        f" {DEFAULT_FRICTION:g}"
    )
    png_path = save_png(figure, out_dir / f"{stem}.png")
    typical = grasp_by_expansion(params=params, cup_radius_m=PAPER_CUP_RADIUS_M, cup_mass_kg=0.1)
    return StudyOutput(
        key="grasp",
        title="Grasp by expansion (Section V.C, Fig. 21)",
        csv_path=csv_path,
        png_path=png_path,
        summary=(
            f"A 100 g cup at r = {PAPER_CUP_RADIUS_M * M_TO_MM:.0f} mm, friction"
            f" {DEFAULT_FRICTION:g}: {typical.radial_force_N:.2f} N radial force, screw motor"
            f" torque {typical.motor_torque_distal_only_N_m * 1e3:.3f} mN m with only the"
            f" distal unit pressing ({typical.motor_torque_equal_share_N_m * 1e3:.3f} mN m in"
            f" the equal-share model), {typical.motor_current_A * 1e3:.1f} mA."
        ),
    )
