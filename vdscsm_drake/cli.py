"""The ``vdscsm`` command line.

Inputs and text output are in mm and deg (labelled); ``--json`` prints SI values under
keys that carry their unit (``radius_m``, ``q_rad``). Bad input prints one line and exits
2; a target or inverse that does not converge exits 1.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np

from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import cable_kinematics, joint_angles_from_cable_lengths
from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.ik import whitney_ik
from vdscsm_drake.kinematics import forward_kinematics
from vdscsm_drake.params import Params, dump_params, load_params, override_from_assignment
from vdscsm_drake.screw import ScrewMechanism

M_TO_MM = 1e3
# Options whose value is a comma-separated list that may start with a minus sign.
_LIST_OPTIONS = ("--q-deg", "--lengths-mm", "--target-mm", "--q0-deg")


class _UsageError(InputError):
    """A command-line usage error, reported argparse-style as ``<prog>: error: ...``."""

    def __init__(self, prog: str, message: str) -> None:
        super().__init__(message)
        self.prog = prog


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors print one line and exit 2 (no usage dump)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise _UsageError(self.prog, f"{message} (see {self.prog} --help)")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``vdscsm`` console script; returns the exit code."""
    args_list = _join_negative_lists(list(sys.argv[1:] if argv is None else argv))
    try:
        args = build_parser().parse_args(args_list)
        params = load_params(
            scenario_file=args.scenario,
            overrides=[override_from_assignment(item) for item in args.set],
        )
        return args.run(args, params)
    except InputError as error:
        prog = error.prog if isinstance(error, _UsageError) else "vdscsm"
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 2


def build_parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--scenario", type=Path, help="YAML file of parameters (see `vdscsm params`)"
    )
    common.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one parameter, e.g. --set chain.num_segments=3 (repeatable, SI units)",
    )
    common.add_argument(
        "--json", action="store_true", help="print machine-readable JSON in SI units"
    )

    parser = _Parser(
        prog="vdscsm", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sub = commands.add_parser(
        "params", parents=[common], help="print the fully resolved parameters"
    )
    sub.set_defaults(run=_run_params)

    sub = commands.add_parser(
        "geometry", parents=[common], help="eq. (1) and the screw: h, r, dr/dh, turns from closed"
    )
    which = sub.add_mutually_exclusive_group(required=True)
    which.add_argument("--h-mm", type=float, help="distance between the two disks h [mm]")
    which.add_argument("--radius-mm", type=float, help="corner-block radius r [mm]")
    sub.set_defaults(run=_run_geometry)

    sub = commands.add_parser(
        "fk", parents=[common], help="forward kinematics of the chain (eq. 8-10)"
    )
    sub.add_argument(
        "--q-deg", required=True, help="4m joint angles phi_1,psi_1,phi_2,psi_2,... [deg]"
    )
    sub.set_defaults(run=_run_fk)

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
    sub.set_defaults(run=_run_cables)

    sub = commands.add_parser("ik", parents=[common], help="Whitney inverse kinematics (eq. 11-12)")
    sub.add_argument("--target-mm", required=True, help="end position X,Y,Z in the arm frame [mm]")
    sub.add_argument("--q0-deg", help="first start, 4m angles [deg] (default: straight)")
    sub.add_argument(
        "--tolerance-mm", type=float, default=0.001, help="position tolerance [mm] (default 0.001)"
    )
    sub.add_argument("--radius-mm", type=float, help="radius for the reported cable lengths [mm]")
    sub.set_defaults(run=_run_ik)

    sub = commands.add_parser(
        "reproduce",
        parents=[common],
        help="write CSV + PNG of every reproduced figure and report.md",
    )
    sub.add_argument(
        "--out", type=Path, default=Path("reproduce"), help="output folder (default: ./reproduce)"
    )
    sub.set_defaults(run=_run_reproduce)
    return parser


def _run_params(args: argparse.Namespace, params: Params) -> int:
    if args.json:
        print(json.dumps(asdict(params), indent=2))
    else:
        print(dump_params(params), end="")
    return 0


def _run_geometry(args: argparse.Namespace, params: Params) -> int:
    screw = ScrewMechanism.from_params(params)
    unit = screw.unit
    if args.h_mm is not None:
        h = args.h_mm / M_TO_MM
        radius = float(unit.radius_m(h_m=h))
    else:
        radius = args.radius_mm / M_TO_MM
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
    _emit(
        args,
        data,
        [
            f"h = {h * M_TO_MM:.3f} mm, r = {radius * M_TO_MM:.3f} mm"
            f" (outer diameter {2 * radius * M_TO_MM:.3f} mm)",
            f"dr/dh = {data['dradius_dh']:.4f}",
            f"rod turns from the closed end: {data['rod_turns_from_closed']:.2f}",
            "at the screw motor's rated torque:"
            f" axial force {statics.axial_force_N:.1f} N,"
            f" radial force {statics.radial_force_per_unit_N:.1f} N per unit{toggle}",
        ],
    )
    return 0


def _run_fk(args: argparse.Namespace, params: Params) -> int:
    arm = Arm.from_params(params)
    q = _angles_rad(args.q_deg, arm=arm, name="--q-deg")
    pose = forward_kinematics(q_rad=q, arm=arm)
    p, R = pose.p_AE[0], pose.R_AE[0]
    data = {
        "q_rad": q.tolist(),
        "end_position_m": p.tolist(),
        "end_rotation": R.tolist(),
        "joint_centre_positions_m": pose.p_AJ[0].tolist(),
    }
    _emit(
        args,
        data,
        [f"end position: {_mm(p)} mm", "end rotation R_AE:", *(f"  {_fixed(row, 6)}" for row in R)],
    )
    return 0


def _run_cables(args: argparse.Namespace, params: Params) -> int:
    arm = Arm.from_params(params)
    radius = params.unit.radius_m if args.radius_mm is None else args.radius_mm / M_TO_MM
    arm.unit.check_radius(radius, name="--radius-mm (as m)")
    if args.q_deg is not None:
        q = _angles_rad(args.q_deg, arm=arm, name="--q-deg")
        kin = cable_kinematics(q_rad=q, radius_m=radius, arm=arm)
        data = {
            "radius_m": radius,
            "q_rad": q.tolist(),
            "cable_lengths_m": kin.cable_lengths_m[0].tolist(),
            "spring_lengths_m": kin.spring_lengths_m[0].tolist(),
            "cable_jacobian_m_per_rad": kin.J_Lc[0].tolist(),
        }
        _emit(
            args,
            data,
            [
                f"radius {radius * M_TO_MM:.3f} mm",
                f"cable lengths (segment by segment): {_mm(kin.cable_lengths_m[0])} mm",
                f"spring lengths (joint by joint): {_mm(kin.spring_lengths_m[0])} mm",
            ],
        )
        return 0
    lengths = _floats(args.lengths_mm, name="--lengths-mm", count=arm.num_cables) / M_TO_MM
    check_in_range(
        "--lengths-mm (as m)",
        lengths,
        low=arm.box_length_m,
        unit="m",
        low_open=True,
        hint="longer than the box",
    )
    check_in_range("--tolerance-mm", args.tolerance_mm, low=0.0, unit="mm", low_open=True)
    inverse = joint_angles_from_cable_lengths(
        cable_lengths_m=lengths, radius_m=radius, arm=arm, tolerance_m=args.tolerance_mm / M_TO_MM
    )
    data = {
        "radius_m": radius,
        "cable_lengths_m": lengths.tolist(),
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
    _emit(
        args,
        data,
        [
            f"q = {_fixed(np.degrees(inverse.q_rad[0]), 4)} deg"
            " (equal bend in the two joints of a segment)",
            f"{verdict} ({data['iterations']} iterations)",
        ],
    )
    return 0 if data["converged"] else 1


def _run_ik(args: argparse.Namespace, params: Params) -> int:
    arm = Arm.from_params(params)
    target = _floats(args.target_mm, name="--target-mm", count=3) / M_TO_MM
    q0 = None if args.q0_deg is None else _angles_rad(args.q0_deg, arm=arm, name="--q0-deg")
    check_in_range("--tolerance-mm", args.tolerance_mm, low=0.0, unit="mm", low_open=True)
    radius = params.unit.radius_m if args.radius_mm is None else args.radius_mm / M_TO_MM
    arm.unit.check_radius(radius, name="--radius-mm (as m)")
    result = whitney_ik(
        arm=arm, p_AE_target_m=target, q_initial_rad=q0, tolerance_m=args.tolerance_mm / M_TO_MM
    )
    q = result.q_rad[0]
    success = bool(result.success[0])
    data = {
        "target_m": target.tolist(),
        "q_rad": q.tolist(),
        "success": success,
        "status": str(result.status[0]),
        "iterations": int(result.iterations[0]),
        "residual_m": float(result.residual_m[0]),
        "radius_m": radius,
        "cable_lengths_m": cable_kinematics(q_rad=q, radius_m=radius, arm=arm)
        .cable_lengths_m[0]
        .tolist(),
    }
    if success:
        verdict = "solved"
    elif data["status"] == "beyond_reach":
        reach_mm = arm.arm_length_m * M_TO_MM
        verdict = f"unreachable: the target is beyond the arm's reach of {reach_mm:.1f} mm"
    else:
        verdict = "unreachable: not reached within the joint limits (closest pose shown)"
    _emit(
        args,
        data,
        [
            f"{verdict} after {data['iterations']} iterations,"
            f" residual {data['residual_m'] * M_TO_MM:.4g} mm",
            f"q = {_fixed(np.degrees(q), 4)} deg",
            f"cable lengths at r = {radius * M_TO_MM:.1f} mm:"
            f" {_mm(np.array(data['cable_lengths_m']))} mm",
        ],
    )
    return 0 if success else 1


def _run_reproduce(args: argparse.Namespace, params: Params) -> int:
    from analysis.reproduce import reproduce

    outputs = reproduce(params=params, out_dir=args.out)
    data = {
        "out_dir": str(args.out),
        "report": str(args.out / "report.md"),
        "figures": [
            {"key": o.key, "csv": str(o.csv_path), "png": str(o.png_path)} for o in outputs
        ],
    }
    _emit(args, data, [f"wrote {len(outputs)} figures and {args.out / 'report.md'}"])
    return 0


def _emit(args: argparse.Namespace, data: dict, lines: list[str]) -> None:
    print(json.dumps(data, indent=2) if args.json else "\n".join(lines))


def _floats(text: str, *, name: str, count: int | None = None) -> np.ndarray:
    try:
        values = np.array([float(item) for item in text.split(",")], dtype=float)
    except ValueError:
        raise InputError(f"{name} = {text!r}: expected comma-separated numbers") from None
    if count is not None and values.size != count:
        raise InputError(f"{name} has {values.size} values: expected {count}")
    if not np.all(np.isfinite(values)):
        raise InputError(f"{name} = {text!r}: every value must be finite")
    return values


def _angles_rad(text: str, *, arm: Arm, name: str) -> np.ndarray:
    """4m comma-separated angles in degrees, checked against the joint limit, in radians."""
    q = np.radians(_floats(text, name=name, count=arm.num_angles))
    limit = arm.joint_limit_rad
    check_in_range(
        f"{name} (as rad)", q, low=-limit, high=limit, unit="rad", hint="chain.joint_limit_rad"
    )
    return q


def _join_negative_lists(argv: list[str]) -> list[str]:
    """Lets `--q-deg -5,0,...` through: argparse would take '-5,0,...' for an option."""
    joined: list[str] = []
    index = 0
    while index < len(argv):
        token = argv[index]
        if token in _LIST_OPTIONS and index + 1 < len(argv) and argv[index + 1].startswith("-"):
            joined.append(f"{token}={argv[index + 1]}")
            index += 2
        else:
            joined.append(token)
            index += 1
    return joined


def _mm(values: np.ndarray) -> str:
    return _fixed(np.asarray(values) * M_TO_MM, 3)


def _fixed(values: np.ndarray, decimals: int) -> str:
    return "[" + ", ".join(f"{v:.{decimals}f}" for v in np.asarray(values).ravel()) + "]"


if __name__ == "__main__":
    sys.exit(main())
