"""``vdscsm apertures | grasp``: the demonstrations of Section V.C on the command line."""

from __future__ import annotations

import argparse
import sys

from vdscsm_drake.cli.common import ProgressLine, emit, floats
from vdscsm_drake.errors import check_in_range
from vdscsm_drake.params import MAX_END_MASS_KG, Params
from vdscsm_drake.unit_conversions import A_TO_MA, G_TO_KG, KG_TO_G, M_TO_MM

# The defaults of the options live in analysis.demonstrations, which imports matplotlib and
# scipy (1.5 s): each command adds its options only when it runs (Parser.add_arguments_later).


def register(commands: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    sub = commands.add_parser(
        "apertures",
        parents=[common],
        help="the radius for each ring along a path: the stiffest that passes (Fig. 20)",
    )
    sub.add_arguments_later(_aperture_options)
    sub.set_defaults(run=run_apertures)

    sub = commands.add_parser(
        "grasp", parents=[common], help="radial force and screw effort to hold a cup by widening"
    )
    sub.add_arguments_later(_grasp_options)
    sub.set_defaults(run=run_grasp)


def _aperture_options(sub: argparse.ArgumentParser) -> None:
    from analysis.demonstrations import DEFAULT_CLEARANCE_M

    sub.add_argument(
        "--rings-mm", default="70,40", help="ring radii in path order [mm] (default 70,40)"
    )
    sub.add_argument(
        "--clearance-mm",
        type=float,
        default=DEFAULT_CLEARANCE_M * M_TO_MM,
        help="ring radius less arm radius [mm] (default %(default)g)",
    )


def _grasp_options(sub: argparse.ArgumentParser) -> None:
    from analysis.demonstrations import DEFAULT_FRICTION, PAPER_CUP_RADIUS_M

    sub.add_argument(
        "--cup-inner-radius-mm",
        type=float,
        default=PAPER_CUP_RADIUS_M * M_TO_MM,
        help="the cup's inner radius, the corner-block radius r the distal unit widens to"
        " [mm] (default %(default)g: the paper's cup, whose 'inner diameter 32 mm' is read"
        " as a radius, as the paper quotes radii)",
    )
    sub.add_argument("--cup-mass-g", type=float, required=True, help="the cup's mass [g]")
    sub.add_argument(
        "--friction",
        type=float,
        default=DEFAULT_FRICTION,
        help="block-on-cup friction coefficient (default %(default)g)",
    )


def run_apertures(args: argparse.Namespace, params: Params) -> int:
    from analysis.demonstrations import RING_X_M, plan_apertures

    rings = floats(args.rings_mm, name="--rings-mm") / M_TO_MM
    check_in_range("--rings-mm", rings * M_TO_MM, low=0.0, unit="mm", low_open=True)
    if rings.size > len(RING_X_M):
        check_in_range("--rings-mm (count)", rings.size, high=len(RING_X_M))
    check_in_range("--clearance-mm", args.clearance_mm, low=0.0, unit="mm")
    with ProgressLine("planning, path samples") as progress:
        plan = plan_apertures(
            params=params,
            ring_radii_m=tuple(rings),
            clearance_m=args.clearance_mm / M_TO_MM,
            progress=progress,
        )
    data = {
        "clearance_m": args.clearance_mm / M_TO_MM,
        "complete": plan.complete,
        "rings": [
            {
                "ring_radius_m": ring.ring_radius_m,
                "passable": ring.passable,
                "reached": ring.reached,
                "radius_m": ring.radius_m if ring.reached else None,
                "stiffness_z_N_per_m": ring.stiffness_z_N_per_m if ring.reached else None,
            }
            for ring in plan.rings
        ],
    }
    lines = [
        f"ring {ring.ring_radius_m * M_TO_MM:.0f} mm: "
        + (
            f"r = {ring.radius_m * M_TO_MM:.2f} mm, stiffness along Z"
            f" {ring.stiffness_z_N_per_m:.0f} N/m"
            if ring.reached
            else "not reached (the path stopped before it)"
            if ring.passable
            else f"IMPASSABLE (needs r <= {ring.radius_cap_m * M_TO_MM:.1f} mm, the arm's"
            f" smallest is {params.unit.radius_min_m * M_TO_MM:.1f} mm)"
        )
        for ring in plan.rings
    ]
    emit(args, data, lines)
    return 0 if plan.complete else 1


def run_grasp(args: argparse.Namespace, params: Params) -> int:
    from analysis.demonstrations import PAPER_CUP_RADIUS_M, grasp_by_expansion
    from vdscsm_drake.arm import Arm
    from vdscsm_drake.cli.common import radius_m

    arm = Arm.from_params(params)
    radius = radius_m(
        args.cup_inner_radius_mm,
        arm=arm,
        default_m=PAPER_CUP_RADIUS_M,
        name="--cup-inner-radius-mm",
    )
    check_in_range(
        "--cup-mass-g", args.cup_mass_g, low=0.0, high=MAX_END_MASS_KG * KG_TO_G, unit="g"
    )
    check_in_range("--friction", args.friction, low=0.0, low_open=True)
    grasp = grasp_by_expansion(
        params=params,
        cup_radius_m=radius,
        cup_mass_kg=args.cup_mass_g * G_TO_KG,
        friction=args.friction,
    )
    data = {
        "cup_radius_m": grasp.cup_radius_m,
        "cup_mass_kg": grasp.cup_mass_kg,
        "friction": grasp.friction,
        "radial_force_N": grasp.radial_force_N,
        "screw_motor_torque_N_m": grasp.motor_torque_distal_only_N_m,
        "screw_motor_torque_equal_share_N_m": grasp.motor_torque_equal_share_N_m,
        "screw_motor_current_A": grasp.motor_current_A,
        "near_toggle": grasp.near_toggle,
    }
    limit_A = params.station.drive_current_limit_A
    if grasp.motor_current_A > limit_A:
        print(
            f"vdscsm: warning: the screw motor would need {grasp.motor_current_A * A_TO_MA:.0f}"
            f" mA, above the drives' current limit of {limit_A * A_TO_MA:.0f} mA"
            " (station.drive_current_limit_A): its drive cannot hold this cup",
            file=sys.stderr,
        )
    emit(
        args,
        data,
        [
            f"cup at r = {radius * M_TO_MM:.1f} mm, {args.cup_mass_g:g} g, friction"
            f" {args.friction:g}: radial force {grasp.radial_force_N:.3f} N over the distal"
            " unit's three blocks",
            f"screw motor torque {grasp.motor_torque_distal_only_N_m * 1e3:.4f} mN m (only the"
            f" distal unit pressing; {grasp.motor_torque_equal_share_N_m * 1e3:.4f} mN m if every"
            f" unit pressed alike), current {grasp.motor_current_A * A_TO_MA:.1f} mA",
        ],
    )
    return 0
