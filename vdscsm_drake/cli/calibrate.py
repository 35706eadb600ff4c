"""``vdscsm calibrate LOGDIR``: the parameters the paper does not give, fitted to a lab
run's log (``analysis.calibration``; docs/calibration.md).

The prior is the run's ``params.yaml`` (``--scenario`` instead, if given; ``--set`` on top
of either). Writes the calibrated scenario (``--out``, default LOGDIR/calibrated.yaml) and
its residual plot beside it (.png). Exit 1 when the log identifies no parameter; 2 for a
bad, truncated or empty log.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vdscsm_drake.cli.common import emit, output_file
from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.params import Params
from vdscsm_drake.unit_conversions import A_TO_MA, M_TO_MM


def register(commands: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    sub = commands.add_parser(
        "calibrate",
        parents=[common],
        help="fit the unknown parameters to a `vdscsm lab` run's log folder",
    )
    sub.add_argument("logdir", type=Path, help="the log folder of a `vdscsm lab --log` run")
    sub.add_argument(
        "--mocap", type=Path, help="motion-capture CSV of the run (default: LOGDIR/mocap.csv)"
    )
    sub.add_argument(
        "--fit",
        help="comma-separated parameters to fit (default: the spool radius, spring rate, E A,"
        " pre-tension, unit mass and torque constant; the names and the others:"
        " docs/calibration.md)",
    )
    sub.add_argument(
        "--out",
        type=output_file,
        help="calibrated scenario YAML (default: LOGDIR/calibrated.yaml); its plot beside it",
    )
    sub.add_argument(
        "--window-s",
        type=float,
        default=0.5,
        help="the settled end of every step that is fitted [s] (default: 0.5)",
    )
    sub.add_argument(
        "--current-noise-mA",
        type=float,
        default=5.0,
        help="noise of the drivers' currents [mA] (default: 5)",
    )
    sub.add_argument(
        "--mocap-noise-mm",
        type=float,
        default=0.2,
        help="noise of the motion capture [mm] (default: 0.2)",
    )
    sub.set_defaults(run=run)


def _progress(text: str) -> None:
    """A fit's progress on standard error: every model evaluation redrawn in place on a
    terminal, else one line per round of the fit (the lines that end in "done")."""
    final = text.endswith("done")
    if sys.stderr.isatty():
        sys.stderr.write(f"\r{text}\x1b[K" + ("\n" if final else ""))
    elif final:
        sys.stderr.write(f"{text}\n")
    sys.stderr.flush()


def run(args: argparse.Namespace, params: Params) -> int:
    from analysis.calibration import DEFAULT_FIT, calibrate
    from analysis.calibration_data import read_lab_log, run_params, settled_windows
    from analysis.calibration_report import (
        calibration_data,
        calibration_lines,
        plot_residuals,
        write_calibrated_scenario,
    )

    check_in_range("--window-s", args.window_s, low=0.0, high=60.0, unit="s", low_open=True)
    check_in_range("--current-noise-mA", args.current_noise_mA, low=0.0, unit="mA", low_open=True)
    check_in_range("--mocap-noise-mm", args.mocap_noise_mm, low=0.0, unit="mm", low_open=True)
    out = args.out
    if out is None:
        try:
            out = output_file(str(args.logdir / "calibrated.yaml"))
        except argparse.ArgumentTypeError as error:
            raise InputError(f"LOGDIR/calibrated.yaml: {error}") from None
    prior = params if args.scenario else run_params(folder=args.logdir, assignments=args.set)
    log = read_lab_log(folder=args.logdir, params=prior, mocap=args.mocap)
    windows = settled_windows(log=log, window_s=args.window_s)
    fit = list(DEFAULT_FIT)
    if args.fit is not None:
        fit = [name.strip() for name in args.fit.split(",") if name.strip()]
        if not fit:
            raise InputError(f"--fit {args.fit!r}: name at least one parameter")
    calibration = calibrate(
        prior=prior,
        windows=windows,
        fit=fit,
        current_noise_A=args.current_noise_mA / A_TO_MA,
        mocap_noise_m=args.mocap_noise_mm / M_TO_MM,
        progress=_progress,
    )
    data = calibration_data(calibration)
    lines = calibration_lines(calibration)
    if not calibration.identified:
        emit(args, data, [*lines, "the log identifies none of these parameters: nothing written"])
        return 1
    write_calibrated_scenario(calibration, path=out, source=f"{args.logdir} (run {log.run_id})")
    plot = plot_residuals(calibration, path=out.with_suffix(".png"))
    data |= {"scenario": str(out), "plot": str(plot)}
    emit(args, data, [*lines, f"wrote {out} (use it with --scenario) and {plot}"])
    return 0
