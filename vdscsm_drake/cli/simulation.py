"""``vdscsm simulate | loadtest``: the Drake station on the command line."""

from __future__ import annotations

import argparse
import signal
import sys

import numpy as np

from vdscsm_drake.cli.common import ProgressLine, emit, fixed, output_file, radius_m
from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.params import MAX_DURATION_S, MAX_END_MASS_KG, Params
from vdscsm_drake.unit_conversions import A_TO_MA, G_TO_KG, KG_TO_G, M_TO_MM


def register(commands: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    sub = commands.add_parser(
        "simulate",
        parents=[common],
        help="simulate the station on the scenario (simulation.*) and print where it ends",
    )
    sub.add_argument(
        "--duration", type=float, help="simulated time [s] (default: simulation.duration_s)"
    )
    sub.add_argument(
        "--meshcat",
        action="store_true",
        help="draw it live in Meshcat on localhost at real time (prints the URL)",
    )
    sub.add_argument(
        "--keep-open",
        action="store_true",
        help="with --meshcat: keep the viewer open after the run until Ctrl-C (without it:"
        " until Enter when standard input is a terminal, else it closes at once)",
    )
    sub.add_argument("--html", type=output_file, help="save a self-contained Meshcat replay here")
    sub.add_argument("--csv", type=output_file, help="save the logged outputs here (SI units)")
    sub.set_defaults(run=run_simulate)

    sub = commands.add_parser(
        "loadtest",
        parents=[common],
        help="hang a mass at the end, hold it horizontal, settle, and measure the eq. (23)"
        " stiffness",
    )
    sub.add_argument("--radius-mm", type=float, required=True, help="corner-block radius r [mm]")
    sub.add_argument("--mass-g", type=float, required=True, help="mass hung at the end [g]")
    sub.set_defaults(run=run_loadtest)


def run_simulate(args: argparse.Namespace, params: Params) -> int:
    from systems.simulation import run_scenario
    from systems.visualization import localhost_meshcat

    if args.duration is not None:
        check_in_range(
            "--duration", args.duration, low=0.0, high=MAX_DURATION_S, unit="s", low_open=True
        )
    if args.keep_open and not args.meshcat:
        raise InputError("--keep-open needs --meshcat (it keeps the live viewer open)")
    meshcat = localhost_meshcat() if args.meshcat else None
    if meshcat is not None:
        print(f"Meshcat: {meshcat.web_url()}", file=sys.stderr, flush=True)
    with ProgressLine("simulating", unit="s", decimals=2) as progress:
        run = run_scenario(
            params,
            duration_s=args.duration,
            meshcat=meshcat,
            html_path=args.html,
            realtime=args.meshcat,
            progress=progress,
        )
    if args.csv is not None:
        run.log.write_csv(args.csv)
    final = run.final
    data = {
        "duration_s": final.time_s,
        "real_time_factor": run.real_time_factor,
        "final": {
            "q_rad": final.q_rad.tolist(),
            "radius_m": final.radius_m,
            "end_position_m": final.end_position_m.tolist(),
            "cable_tensions_N": final.cable_tensions_N.tolist(),
            "motor_currents_A": final.motor_currents_A.tolist(),
        },
        "html": None if args.html is None else str(args.html),
        "csv": None if args.csv is None else str(args.csv),
    }
    lines = [
        f"simulated {final.time_s:.2f} s in {run.wall_time_s:.2f} s (real-time factor"
        f" {run.real_time_factor:.1f})",
        f"end position [mm]: {fixed(final.end_position_m * M_TO_MM, 2)} at r ="
        f" {final.radius_m * M_TO_MM:.2f} mm",
        f"joint angles [deg]: {fixed(np.degrees(final.q_rad), 3)}",
        f"cable tensions [N]: {fixed(final.cable_tensions_N, 2)}",
        f"motor currents [mA] (cables, then screw): {fixed(final.motor_currents_A * A_TO_MA, 1)}",
    ]
    lines += [f"wrote {path}" for path in (args.html, args.csv) if path is not None]
    emit(args, data, lines)
    if args.keep_open:
        sys.stdout.flush()
        print(
            f"Meshcat stays open at {meshcat.web_url()}; press Ctrl-C to quit",
            file=sys.stderr,
            flush=True,
        )
        while True:  # Ctrl-C (or SIGTERM, ...) ends it with 130 (143, ...), as any command
            signal.pause()
    if meshcat is not None and sys.stdin.isatty():
        input("The replay is in Meshcat; press Enter to quit. ")
    return 0


def run_loadtest(args: argparse.Namespace, params: Params) -> int:
    from analysis.load_tests import LOAD_TEST_CASES, PAPER_PEAK_CURRENTS_A, run_load_case
    from vdscsm_drake.arm import Arm

    arm = Arm.from_params(params)
    radius = radius_m(args.radius_mm, arm=arm, default_m=params.unit.radius_m)
    check_in_range("--mass-g", args.mass_g, low=0.0, high=MAX_END_MASS_KG * KG_TO_G, unit="g")
    with ProgressLine("settling (simulated time, at most)", unit="s", decimals=1) as progress:
        case = run_load_case(
            params=params, radius_m=radius, mass_kg=args.mass_g * G_TO_KG, progress=progress
        )
    state = case.state
    settled_current = float(state.motor_currents_A[:-1].max())
    # The paper's peak current where this is its lightest or heaviest case.
    paper = dict(zip((LOAD_TEST_CASES[0], LOAD_TEST_CASES[-1]), PAPER_PEAK_CURRENTS_A, strict=True))
    paper_peak = paper.get((round(radius, 6), round(case.mass_kg, 6)))
    end_error = state.end_position_m - case.end_target_m
    data = {
        "radius_m": radius,
        "mass_kg": case.mass_kg,
        "settled": case.settled,
        "settle_time_s": state.time_s,
        "q_rad": state.q_rad.tolist(),
        "end_target_m": case.end_target_m.tolist(),
        "end_position_m": state.end_position_m.tolist(),
        "end_error_m": float(np.linalg.norm(end_error)),
        "cable_tensions_N": state.cable_tensions_N.tolist(),
        "motor_currents_A": state.motor_currents_A.tolist(),
        "settled_cable_motor_current_A": settled_current,
        "peak_cable_motor_current_A": case.peak_current_A,
        "paper_peak_cable_motor_current_A": paper_peak,
        "simulated_stiffness_z_N_per_m": case.simulated_stiffness_z_N_per_m,
        "model_stiffness_z_N_per_m": case.eq19_stiffness_z_N_per_m,
        "eq20_stiffness_z_N_per_m": case.eq20_stiffness_z_N_per_m,
    }
    error = 100 * (case.simulated_stiffness_z_N_per_m / case.eq19_stiffness_z_N_per_m - 1)
    lines = [
        f"r = {radius * M_TO_MM:.1f} mm, {args.mass_g:g} g hung at the end: "
        + (f"settled after {state.time_s:.1f} s" if case.settled else "DID NOT SETTLE"),
        f"end held at [mm]: {fixed(state.end_position_m * M_TO_MM, 3)} (target"
        f" {fixed(case.end_target_m * M_TO_MM, 1)}, off by"
        f" {data['end_error_m'] * M_TO_MM:.3f} mm)",
        f"cable tensions [N]: {fixed(state.cable_tensions_N, 2)}",
        f"motor currents [mA] (cables, then screw): {fixed(state.motor_currents_A * A_TO_MA, 1)};"
        f" largest cable current settled {settled_current * A_TO_MA:.0f} mA, peak during the run"
        f" {case.peak_current_A * A_TO_MA:.0f} mA"
        + ("" if paper_peak is None else f" (the paper's peak: {paper_peak * A_TO_MA:.0f} mA)"),
        f"end stiffness along Z: simulated K_p (eq. 23, dF/dz held) "
        f"{case.simulated_stiffness_z_N_per_m:.2f} N/m; model eq. (19)"
        f" {case.eq19_stiffness_z_N_per_m:.2f} N/m ({error:+.2f} %); eq. (20)"
        f" {case.eq20_stiffness_z_N_per_m:.2f} N/m",
    ]
    emit(args, data, lines)
    return 0 if case.settled else 1
