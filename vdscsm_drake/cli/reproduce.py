"""``vdscsm reproduce``: every reproduced figure, as CSV + PNG, and report.md."""

from __future__ import annotations

import argparse

from vdscsm_drake.cli.common import emit, output_folder
from vdscsm_drake.errors import InputError
from vdscsm_drake.params import Params


def register(commands: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    sub = commands.add_parser(
        "reproduce",
        parents=[common],
        help="write CSV + PNG of every reproduced figure and report.md",
    )
    sub.add_argument(
        "--out",
        type=output_folder,
        default="reproduce",
        help="output folder (default: ./reproduce)",
    )
    sub.add_arguments_later(_only_option)  # the studies' names: analysis imports all (2 s)
    sub.set_defaults(run=run)


def _only_option(sub: argparse.ArgumentParser) -> None:
    sub.add_argument(
        "--only",
        nargs="+",
        metavar="STUDY",
        help="run only these studies: " + ", ".join(_study_keys()),
    )


def _study_keys() -> list[str]:
    from analysis.reproduce import study_keys  # the CLI is the application over all layers

    return study_keys()


def run(args: argparse.Namespace, params: Params) -> int:
    from analysis.reproduce import reproduce

    if args.only:
        unknown = sorted(set(args.only) - set(_study_keys()))
        if unknown:
            known = ", ".join(_study_keys())
            raise InputError(f"--only {unknown}: unknown studies; known: {known}")
    outputs = reproduce(params=params, out_dir=args.out, only=args.only)
    data = {
        "out_dir": str(args.out),
        "report": str(args.out / "report.md"),
        "figures": [
            {"key": o.key, "csv": str(o.csv_path), "png": str(o.png_path)} for o in outputs
        ],
    }
    emit(args, data, [f"wrote {len(outputs)} figures and {args.out / 'report.md'}"])
    return 0
