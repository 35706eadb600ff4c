"""``vdscsm reproduce``: every reproduced figure, as CSV + PNG, and report.md."""

from __future__ import annotations

import argparse
from pathlib import Path

from vdscsm_drake.cli.common import emit
from vdscsm_drake.params import Params


def register(commands: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    sub = commands.add_parser(
        "reproduce",
        parents=[common],
        help="write CSV + PNG of every reproduced figure and report.md",
    )
    sub.add_argument(
        "--out", type=Path, default=Path("reproduce"), help="output folder (default: ./reproduce)"
    )
    sub.set_defaults(run=run)


def run(args: argparse.Namespace, params: Params) -> int:
    from analysis.reproduce import reproduce  # analysis sits above the model layer

    outputs = reproduce(params=params, out_dir=args.out)
    data = {
        "out_dir": str(args.out),
        "report": str(args.out / "report.md"),
        "figures": [
            {"key": o.key, "csv": str(o.csv_path), "png": str(o.png_path)} for o in outputs
        ],
    }
    emit(args, data, [f"wrote {len(outputs)} figures and {args.out / 'report.md'}"])
    return 0
