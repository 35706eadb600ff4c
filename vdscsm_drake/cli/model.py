"""``vdscsm params | geometry | fk | cables | ik``: the foundation's model on the command line."""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict

import numpy as np

from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import cable_kinematics, joint_angles_from_cable_lengths
from vdscsm_drake.cli.common import ProgressLine, angles_rad, emit, fixed, floats, mm, radius_m
from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.ik import STATUS_BEYOND_REACH, whitney_ik
from vdscsm_drake.kinematics import forward_kinematics
from vdscsm_drake.params import Params, dump_params
from vdscsm_drake.screw_mechanism import ScrewMechanism
from vdscsm_drake.unit_conversions import M_TO_MM


def register(commands: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    """Adds the commands. params, geometry, fk and cables evaluate a configuration or two,
    so they run the model's kernels interpreted (``few_evaluations``:
    ``compiled.interpreted_kernels``); ik may run many evaluations and compiles them."""
    sub = commands.add_parser(
        "params", parents=[common], help="print the fully resolved parameters"
    )
    sub.set_defaults(run=run_params, few_evaluations=True)

    sub = commands.add_parser(
        "geometry", parents=[common], help="eq. (1) and the screw: h, r, dr/dh, turns from closed"
    )
    which = sub.add_mutually_exclusive_group(required=True)
    which.add_argument("--h-mm", type=float, help="distance between the two disks h [mm]")
    which.add_argument("--radius-mm", type=float, help="corner-block radius r [mm]")
    sub.set_defaults(run=run_geometry, few_evaluations=True)

    sub = commands.add_parser(
        "fk", parents=[common], help="forward kinematics of the chain (eq. 8-10)"
    )
    sub.add_argument(
        "--q-deg", required=True, help="4m joint angles phi_1,psi_1,phi_2,psi_2,... [deg]"
    )
    sub.set_defaults(run=run_fk, few_evaluations=True)

    sub = commands.add_parser(
        "cables",
        parents=[common],
        help="cable and spring lengths from angles, or angles from cable lengths",
    )
    which = sub.add_mutually_exclusive_group(required=True)
    which.add_argument(
        "--q-deg", help="4m joint angles [deg] -> 3m cable lengths, 6m spring lengths"
    )
    which.add_argument(
        "--lengths-mm", help="3m cable lengths [mm] -> joint angles (eq. 7, equal bend per segment)"
    )
    sub.add_argument(
        "--radius-mm", type=float, help="corner-block radius r [mm] (default: unit.radius_m)"
    )
    sub.add_argument(
        "--tolerance-mm",
        type=float,
        default=0.01,
        help="largest cable-length error accepted with --lengths-mm [mm] (default 0.01)",
    )
    sub.set_defaults(run=run_cables, few_evaluations=True)

    sub = commands.add_parser(
        "ik",
        parents=[common],
        help="inverse kinematics: Whitney (eq. 11-12) or MathematicalProgram on the Drake plant",
    )
    sub.add_argument(
        "--method",
        choices=("whitney", "drake", "statics"),
        default="whitney",
        help="whitney: damped eq. (12) from --q0-deg (default: the planar arc towards the"
        " target), then seeded random starts; drake: InverseKinematics (SNOPT) on the plant,"
        " from --q0-deg if given, else from the planar arc towards the target and, if SNOPT"
        " misses from there, from Whitney's solution; statics: the least-tension pose held in"
        " equilibrium under gravity and --load-g, from Whitney's solution, then seeded random"
        " starts (default whitney)",
    )
    sub.add_argument(
        "--load-g", type=float, default=0.0, help="with --method statics: mass hung at the end [g]"
    )
    sub.add_argument(
        "--stiffest-along",
        metavar="X,Y,Z",
        help="with --method statics: maximise the eq. (20) stiffness along this direction of"
        " the arm frame instead of the least tension, the radius free up to --radius-mm"
        " (default: up to unit.radius_max_m)",
    )
    sub.add_argument(
        "--equal-bend",
        action="store_true",
        help="with --method drake: both joints of each segment bend alike",
    )
    sub.add_argument("--target-mm", required=True, help="end position X,Y,Z in the arm frame [mm]")
    sub.add_argument(
        "--q0-deg",
        help="with --method whitney or drake: the first start, 4m angles [deg] (drake then"
        " tries no other; default: the planar arc towards the target)",
    )
    sub.add_argument(
        "--tolerance-mm",
        type=float,
        default=0.001,
        help="position tolerance [mm] (default 0.001; --method statics accepts 0.1 mm)",
    )
    sub.add_argument(
        "--radius-mm",
        type=float,
        help="radius for the reported cable lengths [mm] (default: unit.radius_m)",
    )
    sub.set_defaults(run=run_ik)


def run_params(args: argparse.Namespace, params: Params) -> int:
    if args.json:
        print(json.dumps(asdict(params), indent=2))
    else:
        print(dump_params(params), end="")
    return 0


def run_geometry(args: argparse.Namespace, params: Params) -> int:
    screw = ScrewMechanism.from_params(params)
    unit = screw.unit
    if args.h_mm is not None:
        check_in_range(
            "--h-mm",
            args.h_mm,
            low=unit.h_min_m * M_TO_MM,
            high=unit.h_max_m * M_TO_MM,
            unit="mm",
            hint="h at unit.radius_max_m to h at unit.radius_min_m",
            tolerance=1e-9,
        )
        h = args.h_mm / M_TO_MM
        radius = float(unit.radius_m(h_m=h))
    else:
        radius = radius_m(args.radius_mm, arm=Arm.from_params(params), default_m=0.0)
        h = float(unit.h_m(radius_m=radius))
    statics = screw.statics(motor_torque_N_m=params.screw.motor.rated_torque_N_m, h_m=h)
    data = {
        "h_m": h,
        "radius_m": radius,
        "outer_diameter_m": 2 * radius,
        "dradius_dh": float(unit.dradius_dh(h_m=h)),
        "rod_turns_from_closed": float(screw.rod_angle_rad(h_m=h)) / (2 * math.pi),
        "radius_range_m": [unit.radius_min_m, unit.radius_max_m],
        "h_range_m": [unit.h_min_m, unit.h_max_m],
        "axial_force_at_rated_torque_N": float(statics.axial_force_N),
        "radial_force_per_unit_at_rated_torque_N": float(statics.radial_force_per_unit_N),
        "near_toggle": bool(statics.near_toggle),
    }
    toggle = (
        " (near the toggle at h = 0: large force, little motion)" if data["near_toggle"] else ""
    )
    emit(
        args,
        data,
        [
            f"h = {h * M_TO_MM:.3f} mm, r = {radius * M_TO_MM:.3f} mm"
            f" (outer diameter {2 * radius * M_TO_MM:.3f} mm)",
            f"dr/dh = {data['dradius_dh'] + 0.0:.4f}",
            f"rod turns from the closed end: {data['rod_turns_from_closed']:.2f}",
            "at the screw motor's rated torque:"
            f" axial force {statics.axial_force_N:.1f} N,"
            f" radial force {statics.radial_force_per_unit_N:.1f} N per unit{toggle}",
        ],
    )
    return 0


def run_fk(args: argparse.Namespace, params: Params) -> int:
    arm = Arm.from_params(params)
    q = angles_rad(args.q_deg, arm=arm, name="--q-deg")
    pose = forward_kinematics(q_rad=q, arm=arm)
    p, R = pose.p_AE[0], pose.R_AE[0]
    data = {
        "q_rad": q.tolist(),
        "end_position_m": p.tolist(),
        "end_rotation": R.tolist(),
        "joint_centre_positions_m": pose.p_AJ[0].tolist(),
    }
    emit(
        args,
        data,
        [f"end position: {mm(p)} mm", "end rotation R_AE:", *(f"  {fixed(row, 6)}" for row in R)],
    )
    return 0


def run_cables(args: argparse.Namespace, params: Params) -> int:
    arm = Arm.from_params(params)
    radius = radius_m(args.radius_mm, arm=arm, default_m=params.unit.radius_m)
    if args.q_deg is not None:
        q = angles_rad(args.q_deg, arm=arm, name="--q-deg")
        kin = cable_kinematics(q_rad=q, radius_m=radius, arm=arm)
        data = {
            "radius_m": radius,
            "q_rad": q.tolist(),
            "cable_lengths_m": kin.cable_lengths_m[0].tolist(),
            "spring_lengths_m": kin.spring_lengths_m[0].tolist(),
            "cable_jacobian_m_per_rad": kin.J_Lc[0].tolist(),
        }
        emit(
            args,
            data,
            [
                f"radius {radius * M_TO_MM:.3f} mm",
                f"cable lengths (segment by segment): {mm(kin.cable_lengths_m[0])} mm",
                f"spring lengths (joint by joint): {mm(kin.spring_lengths_m[0])} mm",
            ],
        )
        return 0
    lengths_mm = floats(args.lengths_mm, name="--lengths-mm", count=arm.num_cables)
    box_mm = arm.box_length_m * M_TO_MM
    check_in_range(
        "--lengths-mm",
        lengths_mm,
        low=box_mm,
        unit="mm",
        low_open=True,
        hint="longer than the driving box",
    )
    check_in_range("--tolerance-mm", args.tolerance_mm, low=0.0, unit="mm", low_open=True)
    inverse = joint_angles_from_cable_lengths(
        cable_lengths_m=lengths_mm / M_TO_MM,
        radius_m=radius,
        arm=arm,
        tolerance_m=args.tolerance_mm / M_TO_MM,
    )
    data = {
        "radius_m": radius,
        "cable_lengths_m": (lengths_mm / M_TO_MM).tolist(),
        "q_rad": inverse.q_rad[0].tolist(),
        "converged": bool(inverse.converged[0]),
        "iterations": int(inverse.iterations[0]),
        "residual_m": float(inverse.residual_m[0]),
    }
    residual_mm = data["residual_m"] * M_TO_MM
    if data["converged"]:
        verdict = f"consistent: residual {residual_mm:.3g} mm"
    else:
        verdict = f"NOT consistent: the closest equal-bend pose misses by {residual_mm:.3g} mm"
    emit(
        args,
        data,
        [
            f"q = {fixed(np.degrees(inverse.q_rad[0]), 4)} deg"
            " (equal bend in the two joints of a segment)",
            f"{verdict} ({data['iterations']} iterations)",
        ],
    )
    return 0 if data["converged"] else 1


def run_ik(args: argparse.Namespace, params: Params) -> int:
    arm = Arm.from_params(params)
    target_mm = floats(args.target_mm, name="--target-mm", count=3)
    far_mm = 100.0 * arm.arm_length_m * M_TO_MM  # beyond reach already at 1x: exit 1
    check_in_range(
        "--target-mm",
        target_mm,
        low=-far_mm,
        high=far_mm,
        unit="mm",
        hint="100 times the arm's length",
    )
    target = target_mm / M_TO_MM
    q0 = None if args.q0_deg is None else angles_rad(args.q0_deg, arm=arm, name="--q0-deg")
    check_in_range("--tolerance-mm", args.tolerance_mm, low=0.0, unit="mm", low_open=True)
    radius = radius_m(args.radius_mm, arm=arm, default_m=params.unit.radius_m)
    tolerance = args.tolerance_mm / M_TO_MM
    if args.equal_bend and args.method != "drake":
        raise InputError("--equal-bend needs --method drake")
    if args.stiffest_along is not None and args.method != "statics":
        raise InputError("--stiffest-along needs --method statics")
    if args.load_g and args.method != "statics":
        raise InputError("--load-g needs --method statics (the other methods ignore loads)")
    if q0 is not None and args.method == "statics":
        raise InputError("--q0-deg is not used by --method statics (it starts from Whitney)")
    if args.method == "drake":
        q, success, data = _drake_ik(args, params, arm, target, q0, tolerance)
    elif args.method == "statics" and args.stiffest_along is not None:
        q, success, data = _stiffest_ik(args, arm, target)
        radius = data["radius_m"]
    elif args.method == "statics":
        q, success, data = _statics_ik(args, arm, target, radius)
    else:
        result = whitney_ik(arm=arm, p_AE_target_m=target, q_initial_rad=q0, tolerance_m=tolerance)
        q, success = result.q_rad[0], bool(result.success[0])
        data = {
            "status": str(result.status[0]),
            "iterations": int(result.iterations[0]),
            "residual_m": float(result.residual_m[0]),
            "solver": "whitney",
        }
    data = {
        "method": args.method,
        "target_m": target.tolist(),
        "q_rad": q.tolist(),
        "success": success,
        **data,
        "radius_m": radius,
        "cable_lengths_m": cable_kinematics(q_rad=q, radius_m=radius, arm=arm)
        .cable_lengths_m[0]
        .tolist(),
    }
    if success:
        verdict = "solved"
    elif data["status"] == STATUS_BEYOND_REACH:
        reach_mm = arm.arm_length_m * M_TO_MM
        verdict = f"unreachable: the target is beyond the arm's reach of {reach_mm:.1f} mm"
    elif args.method == "statics":
        verdict = f"infeasible: {data['reason']}"
    else:
        verdict = (
            "not reached: no start found a pose within the joint limits, so the target most"
            " likely lies outside the joint-limited workspace; the closest pose found is shown"
        )
    how = (
        f"{data['iterations']} iterations"
        if args.method == "whitney"
        else f"{data['solver']}, {data['solver_status']}"
    )
    emit(
        args,
        data,
        [
            f"{verdict} ({how}, residual {data['residual_m'] * M_TO_MM:.4g} mm)",
            f"q = {fixed(np.degrees(q), 4)} deg",
            f"cable lengths at r = {radius * M_TO_MM:.1f} mm:"
            f" {mm(np.array(data['cable_lengths_m']))} mm",
            *(
                [f"cable tensions [N]: {fixed(np.array(data['cable_tensions_N']), 3)}"]
                if "cable_tensions_N" in data
                else []
            ),
            *(
                [
                    f"eq. (20) stiffness of this pose along {args.stiffest_along}"
                    f" (normalised): {data['stiffness_N_per_m']:.4g} N/m at r ="
                    f" {radius * M_TO_MM:.2f} mm"
                ]
                if math.isfinite(data.get("stiffness_N_per_m", math.nan))
                else []
            ),
        ],
    )
    return 0 if success else 1


def _drake_ik(
    args: argparse.Namespace,
    params: Params,
    arm: Arm,
    target: np.ndarray,
    q0: np.ndarray | None,
    tolerance: float,
) -> tuple[np.ndarray, bool, dict]:
    """``ik --method drake``: InverseKinematics on the plant, re-verified by the model."""
    from pydrake.systems.framework import DiagramBuilder

    from vdscsm_drake.drake_ik import drake_ik
    from vdscsm_drake.plant import add_arm_plant

    arm_plant = add_arm_plant(
        DiagramBuilder(), params=params, time_step_s=params.station.plant_time_step_s
    )
    result = drake_ik(
        arm_plant=arm_plant,
        p_AE_target_m=target,
        equal_bend=args.equal_bend,
        q_initial_rad=q0,
        tolerance_m=tolerance,
    )
    data = {
        "status": _status(result.success, target=target, arm=arm, failed="not_converged"),
        "residual_m": result.residual_m,
        "solver": result.solver,
        "solver_status": result.solver_status,
        "equal_bend": args.equal_bend,
    }
    return result.q_rad, result.success, data


def _statics_ik(
    args: argparse.Namespace, arm: Arm, target: np.ndarray, radius: float
) -> tuple[np.ndarray, bool, dict]:
    """``ik --method statics``: the least-tension held pose, verified by the model."""
    from vdscsm_drake.statics import Loads
    from vdscsm_drake.statics_ik import statics_ik
    from vdscsm_drake.unit_conversions import G_TO_KG

    check_in_range("--load-g", args.load_g, low=0.0, unit="g")
    loads = Loads.with_hanging_mass(mass_kg=args.load_g * G_TO_KG)
    with ProgressLine("statics IK, starts tried") as progress:
        result = statics_ik(
            arm=arm, p_AE_target_m=target, radius_m=radius, loads=loads, progress=progress
        )
    data = {
        "status": _status(result.success, target=target, arm=arm, failed="infeasible"),
        "reason": result.reason,
        "residual_m": result.position_residual_m,
        "equilibrium_residual_N_m": result.equilibrium_residual_N_m,
        "cable_tensions_N": result.cable_tensions_N.tolist(),
        "load_kg": args.load_g * G_TO_KG,
        "solver": result.solver,
        "solver_status": result.solver_status,
    }
    return result.q_rad, result.success, data


def _stiffest_ik(
    args: argparse.Namespace, arm: Arm, target: np.ndarray
) -> tuple[np.ndarray, bool, dict]:
    """``ik --method statics --stiffest-along D``: the stiffest held pose, r free."""
    from vdscsm_drake.statics import Loads
    from vdscsm_drake.stiffness_design import stiffest_within_radius
    from vdscsm_drake.unit_conversions import G_TO_KG

    check_in_range("--load-g", args.load_g, low=0.0, unit="g")
    direction = floats(args.stiffest_along, name="--stiffest-along", count=3)
    cap = radius_m(args.radius_mm, arm=arm, default_m=arm.unit.radius_max_m)
    design = stiffest_within_radius(
        arm=arm,
        p_AE_target_m=target,
        loads=Loads.with_hanging_mass(mass_kg=args.load_g * G_TO_KG),
        direction=direction,
        radius_max_m=cap,
    )
    residual = float(
        np.linalg.norm(forward_kinematics(q_rad=design.q_rad, arm=arm).p_AE[0] - target)
    )
    data = {
        "status": "solved" if design.success else "infeasible",
        "reason": design.reason,
        "residual_m": residual,
        "radius_m": design.radius_m,
        "stiffness_N_per_m": design.stiffness_N_per_m,
        "cable_tensions_N": design.cable_tensions_N.tolist(),
        "load_kg": args.load_g * G_TO_KG,
        "solver": design.solver,
        "solver_status": design.solver_status,
    }
    return design.q_rad, design.success, data


def _status(success: bool, *, target: np.ndarray, arm: Arm, failed: str) -> str:
    """``solved``, ``beyond_reach`` (farther than the arm is long) or ``failed``."""
    if success:
        return "solved"
    return STATUS_BEYOND_REACH if np.linalg.norm(target) > arm.arm_length_m else failed
