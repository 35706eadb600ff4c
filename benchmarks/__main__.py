"""``python -m benchmarks run [--quick] [--out FILE.json] [--only NAME ...]``.

Runs on one core (the process is pinned to the first CPU it may use, BLAS to one thread),
with ``vdscsm_drake.memory.keep_freed_memory()`` applied as the vdscsm command does;
prints a table and saves JSON with the machine, the versions and every figure.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import sys
import time
from pathlib import Path

from benchmarks import (
    calibration,
    can_loop,
    control,
    kinematics,
    optimisation,
    peers,
    statics,
    station,
    twin,
)
from benchmarks.timing import calibration_us, machine
from vdscsm_drake.atomic import write_text_atomic
from vdscsm_drake.memory import keep_freed_memory

SUITES = {
    "calibration": calibration.run,
    "can": can_loop.run,
    "control": control.run,
    "kinematics": kinematics.run,
    "statics": statics.run,
    "station": station.run,
    "twin": twin.run,
    "optimisation": optimisation.run,
    "peers": peers.run,
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="run the benchmarks")
    run.add_argument("--quick", action="store_true", help="tiny sizes, to check that the code runs")
    run.add_argument(
        "--out", type=Path, default=Path("benchmarks/results/latest.json"), help="JSON output"
    )
    run.add_argument("--only", nargs="+", choices=sorted(SUITES), help="run only these suites")
    args = parser.parse_args(argv)

    malloc_tuned = keep_freed_memory()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    report = {
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "quick": args.quick,
        "machine": {**machine(), "malloc_keeps_freed_memory": malloc_tuned},
        "suites": {},
    }
    # The VM's speed can change within a run: the calibration again after every suite.
    report["calibration_us_after_suite"] = {}
    for name in args.only or sorted(SUITES):
        print(f"running {name} ...", file=sys.stderr, flush=True)
        report["suites"][name] = SUITES[name](quick=args.quick)
        report["calibration_us_after_suite"][name] = calibration_us()
    write_text_atomic(args.out, json.dumps(report, indent=2) + "\n")
    print(format_table(report))
    after = ", ".join(f"{k} {v:.1f}" for k, v in report["calibration_us_after_suite"].items())
    print(
        f"calibration: {report['machine']['calibration_us']:.1f} us for 100 small numpy"
        f" operations at the start; after each suite: {after} (divide by it to compare runs)"
    )
    print(f"saved {args.out}", file=sys.stderr)
    return 0


def format_table(report: dict) -> str:
    rows = [("figure", "median", "spread", "unit", "target", "met", "project / peer")]
    for figures in report["suites"].values():
        for f in figures:
            if f["median"] is None:  # a peer that is not installed or disagrees
                rows.append((f["name"], "-", "-", f["unit"], f["target"] or "", "", ""))
                continue
            spread = (
                f"{f['p10']:.3g}-{f['p90']:.3g}" if "p10" in f else f"{f['min']:.3g}-{f['max']:.3g}"
            )
            met = {True: "yes", False: "NO", None: ""}[f["target_met"]]
            extra = f" (success {100 * f['success_rate']:.1f} %)" if "success_rate" in f else ""
            ratios = [
                f"{label} {f[key]:.3g}"
                for key, label in (
                    ("ratio_batched", "batched"),
                    ("ratio_single", "single"),
                    ("ratio_time", "time"),
                )
                if key in f
            ]
            rows.append(
                (
                    f["name"] + extra,
                    f"{f['median']:.4g}",
                    spread,
                    f["unit"],
                    f["target"] or "",
                    met,
                    ", ".join(ratios),
                )
            )
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    return "\n".join(
        "  ".join(cell.ljust(width) for cell, width in zip(row, widths, strict=True))
        for row in rows
    )


if __name__ == "__main__":
    sys.exit(main())
