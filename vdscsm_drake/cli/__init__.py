"""The vdscsm command line.

Inputs and text output are in mm and deg (labelled); --json prints SI values under keys
that carry their unit (radius_m, q_rad). Bad input prints one line and exits 2; an IK
target that is not reached, or cable lengths that no pose produces, exit 1. Ctrl-C,
SIGTERM, SIGHUP and SIGQUIT end any command with one line and 128 + the signal number
(130 for Ctrl-C), after its ``finally`` blocks (a lab run's stop of the drivers) ran. A
reader that closes the output early (``vdscsm params --json | head -1``) ends it quietly
with 141, the status of a command that SIGPIPE ends.
"""

# The application layer: the only part of ``vdscsm_drake`` that imports ``systems`` and
# ``analysis`` (the package docstring of ``vdscsm_drake`` says why).
from __future__ import annotations

import argparse
import os
import select
import signal
import sys
from collections.abc import Sequence

from vdscsm_drake import __version__
from vdscsm_drake.cli import (
    calibrate,
    demonstrations,
    lab,
    model,
    reproduce,
    simulation,
    statics,
)
from vdscsm_drake.cli.common import Parser, common_options, join_negative_lists
from vdscsm_drake.compiled import interpreted_kernels
from vdscsm_drake.errors import InputError
from vdscsm_drake.interrupts import handled_signals, interrupt_behind
from vdscsm_drake.memory import keep_freed_memory
from vdscsm_drake.params import load_params

# Each module adds its commands with register(commands, common).
COMMAND_MODULES = (model, statics, simulation, demonstrations, lab, calibrate, reproduce)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``vdscsm`` console script; returns the exit code."""
    keep_freed_memory()
    args_list = join_negative_lists(list(sys.argv[1:] if argv is None else argv))
    try:
        with handled_signals():
            try:
                args = build_parser().parse_args(args_list)
                params = load_params(
                    scenario_file=args.scenario,
                    assignments=args.set,
                )
                if getattr(args, "few_evaluations", False):
                    with interpreted_kernels():
                        return args.run(args, params)
                return args.run(args, params)
            finally:
                sys.stdout.flush()  # a reader that went away shows here, not at exit
    except BrokenPipeError as error:
        if not _reader_of_stdout_gone():  # another pipe (a child process): a failure
            print(f"vdscsm: error: {error.strerror or error}", file=sys.stderr)
            return 1
        # Python ignores SIGPIPE, so a closed pipe is this error. End as a command that
        # SIGPIPE kills (128 + 13, what `set -o pipefail` shows), without a message: the
        # reader asked for no more. Standard output goes to /dev/null so that Python's
        # own flush at exit does not fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE
    except InputError as error:
        print(f"vdscsm: error: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # e.g. an output folder that cannot be written
        where = f"{error.filename}: " if error.filename else ""
        print(f"vdscsm: error: {where}{error.strerror or error}", file=sys.stderr)
        return 2
    except BaseException as error:
        interrupt = interrupt_behind(error)
        if interrupt is None:
            raise
        print(f"vdscsm: interrupted ({interrupt})", file=sys.stderr)
        return interrupt.exit_code


def _reader_of_stdout_gone() -> bool:
    """Standard output is a pipe whose reader has closed it (poll reports an error)."""
    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
        return any(event & (select.POLLERR | select.POLLHUP) for _, event in poller.poll(0))
    except (OSError, ValueError):  # no file descriptor (a replaced sys.stdout)
        return False


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="vdscsm", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--version", action="version", version=f"vdscsm {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    common = common_options()
    for module in COMMAND_MODULES:
        module.register(commands, common)
    return parser
