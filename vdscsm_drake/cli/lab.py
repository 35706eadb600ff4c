"""``vdscsm lab | replay``: scripted runs on the prototype over CAN, and their frame logs.

``lab`` opens ``hardware.bus`` (``--dry-run``: simulated drivers with the digital twin
behind them, in lockstep unless ``--paced``), runs the start-up and the online check, and,
when armed (``--arm``; simulated drivers arm themselves), runs ``lab.steps``. The drivers
are held and reset on every way out: the end of the run, a latched fault or a hardware
error (exit 1), Ctrl-C (exit 130), SIGTERM (143), SIGHUP (129) or SIGQUIT (131); for
SIGKILL, the supervisor process (``systems.supervisor``). The log folder is checked and
locked before any frame is sent.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

from vdscsm_drake import interrupts
from vdscsm_drake.atomic import write_text_atomic
from vdscsm_drake.cli.common import ProgressLine, emit, output_file, output_folder, seed
from vdscsm_drake.errors import HardwareError, InputError
from vdscsm_drake.params import Params, SimulatedDrivers, dump_params, lab_steps
from vdscsm_drake.unit_conversions import A_TO_MA, KG_TO_G, M_TO_MM


def register(commands: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    sub = commands.add_parser(
        "lab",
        parents=[common],
        help="run lab.steps on the prototype over CAN (the load test by default)",
    )
    sub.add_argument(
        "--dry-run",
        action="store_true",
        help="simulated RMDS drivers on a virtual bus instead of a !CanDriver hardware.bus",
    )
    sub.add_argument(
        "--paced",
        action="store_true",
        help="simulated drivers on the wall clock, with the real-time deadline (default: lockstep)",
    )
    sub.add_argument(
        "--seed",
        type=seed,
        help="seed of the simulated drivers' sensor noise (default: hardware.bus.seed)",
    )
    sub.add_argument(
        "--arm", action="store_true", help="allow the prototype to move (not needed with --dry-run)"
    )
    sub.add_argument(
        "--log",
        type=output_folder,
        help="folder for params.yaml, frames.asc, state.csv, station.csv, summary.json",
    )
    sub.set_defaults(run=run_lab_command)

    sub = commands.add_parser(
        "replay", parents=[common], help="decode a CAN log into motor positions, currents, faults"
    )
    sub.add_argument("log", type=Path, help="a CAN log (.asc, .blf, ... any python-can reads)")
    sub.add_argument("--csv", type=output_file, help="save every decoded feedback frame here")
    sub.set_defaults(run=run_replay)


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def run_lab_command(args: argparse.Namespace, params: Params) -> int:
    from analysis.lab_runs import lab_summary, run_lab, write_lab_results
    from systems.digital_twin import MotionCapture
    from systems.hardware import open_hardware
    from systems.lab_logs import LogFolder

    if args.dry_run and not isinstance(params.hardware.bus, SimulatedDrivers):
        params.hardware.bus = SimulatedDrivers()
    drivers = params.hardware.bus
    simulated = isinstance(drivers, SimulatedDrivers)
    if (args.paced or args.seed is not None) and not simulated:
        raise InputError("--paced and --seed are for simulated drivers: add --dry-run")
    if args.paced:
        drivers.timing = "paced"
    if args.seed is not None:
        drivers.seed = args.seed
    # A lockstep run is a function of its parameters: so is its id (the same run twice).
    run_id = None
    if simulated and drivers.timing == "lockstep":
        run_id = hashlib.sha256(dump_params(params).encode()).hexdigest()[:12]
    log = interface = mocap = None
    try:
        log = None if args.log is None else LogFolder(args.log, run_id=run_id)
        if log is not None and log.superseded is not None:
            _say(f"the earlier run in {args.log} was moved to {log.superseded}")
        if log is not None:  # what `vdscsm calibrate` takes as the run's model
            header = f"# the host's parameters of vdscsm lab run {log.run_id}\n"
            write_text_atomic(log.path / "params.yaml", header + dump_params(params))
        interface = open_hardware(params, log=log)
        _say(f"{len(interface.host.addresses)} drivers online")
        if not (args.arm or isinstance(params.hardware.bus, SimulatedDrivers)):
            _say("disarmed: rerun with --arm to run the steps; the drivers are reset")
            return 0
        total = sum(step.duration_s for step in lab_steps(params))
        _say(f"armed: {len(lab_steps(params))} steps, {total:g} s")
        twin = None if interface.simulator is None else interface.simulator.arm
        if log is not None and twin is not None:
            mocap = MotionCapture(
                path=log.path / "mocap.csv",
                period_s=params.station.control_period_s,
                noise_m=drivers.mocap_noise_m,
                seed=drivers.seed,
                run_id=log.run_id,
            )
        run = run_lab(params, interface=interface, report=_say, mocap=mocap)
        if log is not None:
            write_lab_results(run, folder=log.path, run_id=log.run_id)
        summary = lab_summary(run)
        lines = [
            "step  payload [g]  radius at the end [mm]  largest tension [N]"
            "  largest cable current [mA]"
        ]
        lines += [
            f"{s['step']:>4}  {s['payload_kg'] * KG_TO_G:>11.0f}  {s['radius_m'] * M_TO_MM:>22.2f}"
            f"  {s['largest_tension_N']:>19.2f}  {s['largest_cable_current_A'] * A_TO_MA:>26.0f}"
            + ("" if s["completed"] else "  (stopped by the fault)")
            for s in summary["steps"]
        ]
        homing = summary["homing"]
        if summary["homed"]:
            lines.append(
                f"homed in {homing['duration_s']:.1f} s: the screw was at"
                f" {homing['start_radius_m'] * M_TO_MM:.1f} mm, the pay-out readings moved by"
                f" {[round(x * M_TO_MM, 2) for x in homing['payout_offsets_m']]} mm"
            )
        elif homing is not None:
            lines.append(f"not homed: {homing['reason']}")
        else:
            lines.append(
                "not homed: the pay-outs and the radius count from the start-up pose"
                " (a first lab step {home: true} homes the arm)"
            )
        if run.fault is not None:
            lines.append(f"fault: {run.fault}; the drivers were held and reset")
        emit(args, summary, lines)
        return 1 if run.fault is not None else 0
    except HardwareError as error:
        print(f"vdscsm: hardware: {error}", file=sys.stderr)
        return 1
    except BaseException as error:
        interrupt = interrupts.interrupt_behind(error)
        if interrupt is None:
            raise
        if interface is not None:
            _say("interrupted: holding and resetting the drivers")
        return interrupt.exit_code
    finally:
        if interface is not None:
            interface.close()  # stops the drivers (if not yet), deferring stop signals
            if interrupts.received:
                _say(f"{len(interrupts.received)} more stop signals while stopping: ignored")
        if mocap is not None:
            mocap.close()
        if log is not None:
            log.close()


def run_replay(args: argparse.Namespace, params: Params) -> int:
    from systems.lab_logs import replay

    with ProgressLine(f"reading {args.log.name}", unit="kB") as line:
        result = replay(args.log, progress=lambda done, total: line(done / 1e3, total / 1e3))
    if args.csv is not None:
        rows = ["time_s,group,number,current_mA,velocity_rpm,position_qc"] + [
            f"{r.time_s:.6f},{r.address.group},{r.address.number},{r.current_mA},"
            f"{r.velocity_rpm},{r.position_qc}"
            for r in result.feedback
        ]
        write_text_atomic(args.csv, "\n".join(rows) + "\n")
    drivers = {
        f"{g}:{n}": {
            "feedback_frames": d.feedback_frames,
            "first_position_qc": d.first_position_qc,
            "last_position_qc": d.last_position_qc,
            "peak_current_mA": d.peak_current_mA,
            "motion_commands": d.motion_commands,
            "holds": d.holds,
            "resets": d.resets,
            "errors": d.errors,
        }
        for (g, n), d in result.drivers.items()
    }
    data = {
        "duration_s": result.duration_s,
        "error_frames": result.error_frames,
        "undecodable_frames": result.undecodable_frames,
        "drivers": drivers,
    }
    lines = [
        f"{args.log}: {result.duration_s:.2f} s, {result.error_frames} CAN error frames,"
        f" {result.undecodable_frames} frames that are not RMDS frames",
        f"{'driver':>6} {'feedback':>8} {'first qc':>10} {'last qc':>10} {'peak mA':>7}"
        f" {'moves':>6} {'holds':>5} {'resets':>6}  errors",
    ]
    lines += [
        f"{key:>6} {d['feedback_frames']:>8} {_qc(d['first_position_qc']):>10}"
        f" {_qc(d['last_position_qc']):>10} {d['peak_current_mA']:>7} {d['motion_commands']:>6}"
        f" {d['holds']:>5} {d['resets']:>6}  {'; '.join(d['errors']) or '-'}"
        for key, d in drivers.items()
    ]
    emit(args, data, lines)
    return 0


def _qc(value: int | None) -> str:
    return "-" if value is None else str(value)
