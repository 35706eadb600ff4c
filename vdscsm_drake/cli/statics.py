"""``vdscsm stiffness | statics``: the statics and stiffness models on the command line."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from typing import TYPE_CHECKING

import numpy as np

from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import straight_cable_lengths_m, unstretched_lengths_from_payout_m
from vdscsm_drake.cli.common import angles_rad, emit, fixed, floats, mm, radius_m
from vdscsm_drake.errors import check_in_range
from vdscsm_drake.params import (
    MAX_END_FORCE_N,
    MAX_END_MASS_KG,
    MAX_END_TORQUE_N_M,
    MAX_GRAVITY_M_PER_S2,
    MAX_SEGMENTS,
    Params,
    validate_params,
)
from vdscsm_drake.unit_conversions import G_TO_KG, KG_TO_G, M_TO_MM

if TYPE_CHECKING:
    from vdscsm_drake.statics import Loads

# The statics and stiffness models import scipy (0.5 s): each command imports them when it
# runs, and adds its options then (Parser.add_arguments_later), since one of their help
# texts quotes standard gravity from vdscsm_drake.statics.

# The components of an end motion (twist), in the order of K_r's rows and columns.
_TWIST_NAMES = ("w_x", "w_y", "w_z", "v_x", "v_y", "v_z")


def register(commands: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    sub = commands.add_parser(
        "stiffness",
        parents=[common],
        help="end stiffness along X, Y, Z by eq. (20) and eq. (19) at a planar bend",
    )
    sub.add_arguments_later(_stiffness_options)
    sub.set_defaults(run=run_stiffness)

    sub = commands.add_parser(
        "statics",
        parents=[common],
        help="forward statics from spool pay-outs, or the tensions that hold a pose",
    )
    sub.add_arguments_later(_statics_options)
    sub.set_defaults(run=run_statics)


def _load_options(sub: argparse.ArgumentParser) -> None:
    from vdscsm_drake.statics import STANDARD_GRAVITY_M_PER_S2

    sub.add_argument(
        "--load-g", type=float, default=0.0, help="mass hung at the end [g] (default 0)"
    )
    sub.add_argument("--force-N", help="extra end force X,Y,Z in the arm frame [N]")
    sub.add_argument("--torque-N-m", help="end torque X,Y,Z in the arm frame [N m]")
    sub.add_argument(
        "--gravity-m-per-s2",
        help=f"gravity X,Y,Z in the arm frame [m/s^2] (default: 0,0,-{STANDARD_GRAVITY_M_PER_S2}"
        " for statics; none for stiffness, as in the paper's study)",
    )
    sub.add_argument(
        "--radius-mm", type=float, help="corner-block radius r [mm] (default: unit.radius_m)"
    )
    sub.add_argument(
        "--segments", type=int, help="number of segments m (default: chain.num_segments)"
    )


def _stiffness_options(sub: argparse.ArgumentParser) -> None:
    _load_options(sub)
    sub.add_argument(
        "--theta-deg", type=float, default=0.0, help="every pitch angle [deg] (default 0)"
    )
    sub.add_argument(
        "--full", action="store_true", help="report eq. (19) (with the Hessian terms) as the result"
    )


def _statics_options(sub: argparse.ArgumentParser) -> None:
    _load_options(sub)
    which = sub.add_mutually_exclusive_group(required=True)
    which.add_argument(
        "--payout-mm",
        help="3m spool pay-outs [mm], released cable positive, 0 = just taut when straight",
    )
    which.add_argument(
        "--hold-q-deg", help="4m joint angles [deg]: the tensions that hold this pose"
    )
    sub.add_argument(
        "--bilateral",
        action="store_true",
        help="let cables push (rods), to see which would have to",
    )


def _loads(args: argparse.Namespace, *, default_gravity: np.ndarray) -> Loads:
    from vdscsm_drake.statics import Loads

    check_in_range("--load-g", args.load_g, low=0.0, high=MAX_END_MASS_KG * KG_TO_G, unit="g")
    gravity = (
        default_gravity
        if args.gravity_m_per_s2 is None
        else floats(args.gravity_m_per_s2, name="--gravity-m-per-s2", count=3)
    )
    limit = MAX_GRAVITY_M_PER_S2
    check_in_range("--gravity-m-per-s2", gravity, low=-limit, high=limit, unit="m/s^2")
    hanging = Loads.with_hanging_mass(mass_kg=args.load_g * G_TO_KG, gravity_m_per_s2=gravity)
    extra = np.zeros(3) if args.force_N is None else floats(args.force_N, name="--force-N", count=3)
    torque = (
        np.zeros(3)
        if args.torque_N_m is None
        else floats(args.torque_N_m, name="--torque-N-m", count=3)
    )
    check_in_range("--force-N", extra, low=-MAX_END_FORCE_N, high=MAX_END_FORCE_N, unit="N")
    limit = MAX_END_TORQUE_N_M
    check_in_range("--torque-N-m", torque, low=-limit, high=limit, unit="N m")
    return Loads(
        gravity_m_per_s2=gravity, end_force_N=hanging.end_force_N + extra, end_torque_N_m=torque
    )


def _loads_json(loads: Loads) -> dict:
    return {
        "gravity_m_per_s2": loads.gravity_m_per_s2.tolist(),
        "end_force_N": loads.end_force_N.tolist(),
        "end_torque_N_m": loads.end_torque_N_m.tolist(),
    }


def _xyz(values: np.ndarray) -> dict:
    """Stiffness along X, Y, Z; a rigid direction (inf) as the largest float, "very large",
    since JSON has no infinity (``rigid_directions`` names them)."""
    return {
        axis: sys.float_info.max if np.isinf(value) else float(value)
        for axis, value in zip("xyz", values, strict=True)
    }


def _with_segments(args: argparse.Namespace, params: Params) -> Params:
    """The parameters with --segments applied (and validated again)."""
    if args.segments is None:
        return params
    check_in_range("--segments", args.segments, low=1, high=MAX_SEGMENTS)
    chain = dataclasses.replace(params.chain, num_segments=args.segments)
    params = dataclasses.replace(params, chain=chain)
    validate_params(params)
    return params


def run_stiffness(args: argparse.Namespace, params: Params) -> int:
    from vdscsm_drake.stiffness import planar_bend, stiffness_report

    params = _with_segments(args, params)
    arm = Arm.from_params(params)
    limit_deg = math.degrees(arm.joint_limit_rad)
    check_in_range(
        "--theta-deg",
        args.theta_deg,
        low=-limit_deg,
        high=limit_deg,
        unit="deg",
        hint="chain.joint_limit_rad",
    )
    radius = radius_m(args.radius_mm, arm=arm, default_m=params.unit.radius_m)
    # The paper's stiffness study has no gravity: its bends are then held exactly.
    loads = _loads(args, default_gravity=np.zeros(3))
    q = planar_bend(arm=arm, theta_rad=math.radians(args.theta_deg))
    report = stiffness_report(arm=arm, q_rad=q, radius_m=radius, loads=loads)
    chosen = report.directional_eq19_N_per_m if args.full else report.directional_eq20_N_per_m
    K_r = report.end_stiffness_eq19 if args.full else report.end_stiffness_eq20
    data = {
        "equation": "19" if args.full else "20",
        "segments": arm.num_segments,
        "radius_m": radius,
        "theta_rad": math.radians(args.theta_deg),
        "directional_stiffness_N_per_m": _xyz(chosen),
        "directional_stiffness_eq20_N_per_m": _xyz(report.directional_eq20_N_per_m),
        "directional_stiffness_eq19_N_per_m": _xyz(report.directional_eq19_N_per_m),
        "rigid_directions": [axis for axis, k in zip("xyz", chosen, strict=True) if np.isinf(k)],
        "end_stiffness_6x6": K_r.tolist(),
        "dropped_term_ratio": report.dropped_term_ratio,
        "eq19_stable": report.eq19_stable,
        "cable_tensions_N": report.cable_tensions_N.tolist(),
        "tensions_hold_pose": report.tensions_hold_pose,
        "holding_residual_N_m": report.holding_residual_N_m,
        "loads": _loads_json(loads),
    }
    label = "eq. (19), with the Hessian terms" if args.full else "eq. (20)"
    held = (
        "hold the pose"
        if report.tensions_hold_pose
        else f"best hold the pose, leaving {report.holding_residual_N_m:.3g} N m unbalanced"
    )
    stability = "" if report.eq19_stable else "; eq. (19) is NOT positive definite: unstable"
    # K_r is the pseudo-inverse of the compliance: 0 on what the end cannot do at all.
    fixed_motions = [
        name
        for name, row in zip(_TWIST_NAMES, K_r, strict=True)
        if np.abs(row).max() <= 1e-9 * np.abs(K_r).max()
    ]
    emit(
        args,
        data,
        [
            f"m = {arm.num_segments}, r = {radius * M_TO_MM:.1f} mm,"
            f" every pitch {args.theta_deg:g} deg",
            f"directional end stiffness, {label}: "
            + ", ".join(
                f"{a.upper()} {_stiffness_text(k)}" for a, k in zip("xyz", chosen, strict=True)
            ),
            f"eq. (19) against eq. (20): the dropped terms change the joint stiffness by up to"
            f" {100 * report.dropped_term_ratio:.1f} % (with the tensions that {held}:"
            f" {fixed(report.cable_tensions_N, 1)} N){stability}",
            "end stiffness K_r, the end wrench [torque; force] per end motion [rotation w;"
            " translation v], rows and columns in the order w_x, w_y, w_z, v_x, v_y, v_z"
            " (blocks: N m/rad, N m/m; N/rad, N/m):",
            *(f"  {fixed(row, 4)}" for row in K_r),
            *(
                [
                    f"the end cannot move in {', '.join(fixed_motions)} at this pose: the model"
                    " has no compliance there (rigid), and K_r, the pseudo-inverse of the"
                    " compliance, is 0 in those rows and columns (left out, not zero stiffness)"
                ]
                if fixed_motions
                else []
            ),
        ],
    )
    return 0


def _stiffness_text(value: float) -> str:
    if np.isinf(value):
        return "rigid (the end cannot move along it at this pose)"
    return f"{value:.4g} N/m" if value > 0 else f"unstable ({value:.4g} N/m)"


def run_statics(args: argparse.Namespace, params: Params) -> int:
    from vdscsm_drake.forward_statics import forward_statics
    from vdscsm_drake.statics import (
        Loads,
        angle_name,
        cable_name,
        holding_tensions,
    )

    arm = Arm.from_params(_with_segments(args, params))
    radius = radius_m(args.radius_mm, arm=arm, default_m=params.unit.radius_m)
    loads = _loads(args, default_gravity=Loads().gravity_m_per_s2)
    if args.hold_q_deg is not None:
        q = angles_rad(args.hold_q_deg, arm=arm, name="--hold-q-deg")
        holding = holding_tensions(arm=arm, q_rad=q, radius_m=radius, loads=loads)
        data = {
            "radius_m": radius,
            "q_rad": q.tolist(),
            "cable_tensions_N": holding.cable_tensions_N.tolist(),
            "spring_tensions_N": holding.spring_tensions_N.tolist(),
            "residual_N_m": holding.residual_N_m.tolist(),
            "feasible": holding.feasible,
            "message": holding.message,
            "tension_bounds_N": [0.0, arm.cable_tension_limit_N],
            "loads": _loads_json(loads),
        }
        emit(
            args,
            data,
            [
                f"tensions {fixed(holding.cable_tensions_N, 2)} N"
                f" (bounds 0 to {arm.cable_tension_limit_N:.1f} N)",
                holding.message,
            ],
        )
        return 0 if holding.feasible else 1
    payout_mm = floats(args.payout_mm, name="--payout-mm", count=arm.num_cables)
    shortest_path_mm = (straight_cable_lengths_m(arm=arm).min() - arm.box_length_m) * M_TO_MM
    check_in_range(
        "--payout-mm",
        payout_mm,
        low=-shortest_path_mm,
        unit="mm",
        low_open=True,
        hint="a cable cannot be reeled in by more than its length outside the box",
    )
    u = unstretched_lengths_from_payout_m(payout_m=payout_mm / M_TO_MM, arm=arm)
    eq = forward_statics(
        arm=arm, radius_m=radius, unstretched_lengths_m=u, loads=loads, pull_only=not args.bilateral
    )
    converged = bool(eq.converged[0])
    data = {
        "radius_m": radius,
        "payout_m": (payout_mm / M_TO_MM).tolist(),
        "q_rad": eq.q_rad[0].tolist(),
        "cable_tensions_N": eq.cable_tensions_N[0].tolist(),
        "spring_tensions_N": eq.spring_tensions_N[0].tolist(),
        "end_position_m": eq.p_AE_m[0].tolist(),
        "slack": eq.slack[0].tolist(),
        "residual_N_m": float(eq.residual_N_m[0]),
        "iterations": int(eq.iterations[0]),
        "converged": converged,
        "stable": bool(eq.stable[0]),
        "within_joint_limits": bool(eq.within_limits[0]),
        "over_tension_limit": eq.over_tension_limit[0].tolist(),
        "tension_limit_N": arm.cable_tension_limit_N,
        "loads": _loads_json(loads),
    }
    outside = np.flatnonzero(np.abs(eq.q_rad[0]) > arm.joint_limit_rad)
    notes = []
    if not data["within_joint_limits"]:
        notes.append("outside the joint limits: " + ", ".join(angle_name(i) for i in outside))
    if not data["stable"]:
        notes.append("NOT a stable equilibrium")
    if eq.over_tension_limit[0].any():
        notes.append(
            f"cables above the drives' continuous limit of {arm.cable_tension_limit_N:.1f} N: "
            + ", ".join(cable_name(i) for i in np.flatnonzero(eq.over_tension_limit[0]))
        )
    verdict = "equilibrium" if converged else "NOT converged: these angles are not an equilibrium"
    emit(
        args,
        data,
        [
            f"{verdict} after {data['iterations']} iterations,"
            f" residual {data['residual_N_m']:.2e} N m",
            f"q = {fixed(np.degrees(eq.q_rad[0]), 3)} deg",
            f"cable tensions {fixed(eq.cable_tensions_N[0], 2)} N"
            + (
                ", slack: " + ", ".join(cable_name(i) for i in np.flatnonzero(eq.slack[0]))
                if eq.slack[0].any()
                else ""
            ),
            f"end position {mm(eq.p_AE_m[0])} mm",
            *notes,
        ],
    )
    return 0 if converged else 1
