"""``vdscsm calibrate`` (the calibration issue): the fit of the default 6 parameters to the
log of a dry run of the identification experiment (examples/identification.yaml, 60 s at
100 Hz, the digital twin hiding an arm 10-20 % off the defaults), target under 30 s on one
core. Side by side: the same fit with scipy's forward-difference Jacobian ("2-point",
re-solving every window's equilibrium per column) in place of the implicit
differentiation. The log is made once, untimed; each timed run reads it, picks its
windows and fits.
"""

from __future__ import annotations

import contextlib
import io
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from analysis.calibration import DEFAULT_FIT, calibrate
from analysis.calibration_data import read_lab_log, run_params, settled_windows
from benchmarks.timing import figure
from vdscsm_drake.cli import main

ROOT = Path(__file__).resolve().parents[1]
TRUTH = (
    "hardware.bus=!SimulatedDrivers {current_noise_A: 0.005, mocap_noise_m: 0.0002, true_arm:"
    ' ["cables: {spool_radius_m: 0.0066}", "springs: {axial_stiffness_N_per_m: 4200}",'
    ' "unit: {mass_kg: 0.138}", "cable_motor: {torque_constant_N_m_per_A: 0.0165}"]}'
)


def run(*, quick: bool) -> list[dict]:
    repeats = 1 if quick else 5
    with tempfile.TemporaryDirectory() as folder:
        log_dir = Path(folder) / "id"
        lab = ["lab", "--dry-run", "--scenario", str(ROOT / "examples" / "identification.yaml")]
        if quick:  # the first three steps
            lab += ["--set", "lab.steps=" + _first_steps(3)]
        # The dry run's own report stays out of the benchmark's table (shown if it fails).
        output = io.StringIO()
        with contextlib.redirect_stdout(output), contextlib.redirect_stderr(output):
            code = main([*lab, "--log", str(log_dir), "--set", TRUTH])
        if code != 0:
            raise RuntimeError(
                f"the identification dry run failed (exit {code}):\n{output.getvalue()}"
            )
        log_seconds = _log_seconds(log_dir)
        times = {
            jacobian: [_one_fit(log_dir, jacobian) for _ in range(repeats)]
            for jacobian in ("implicit", "2-point")
        }
    medians = {jacobian: float(np.median(t)) for jacobian, t in times.items()}
    return [
        figure(
            f"calibrate 6 parameters, {log_seconds:.0f} s log at 100 Hz, {jacobian} Jacobian",
            "s",
            {
                "median": medians[jacobian],
                "min": float(np.min(t)),
                "max": float(np.max(t)),
                "runs": repeats,
            },
            target="< 30 s" if jacobian == "implicit" else None,
            met=None if jacobian != "implicit" or quick else medians[jacobian] < 30.0,
            **(
                {"ratio_time": medians["implicit"] / medians["2-point"]}
                if jacobian == "implicit"
                else {}
            ),
        )
        for jacobian, t in times.items()
    ]


def _one_fit(log_dir: Path, jacobian: str) -> float:
    started = time.perf_counter()
    prior = run_params(folder=log_dir)
    windows = settled_windows(log=read_lab_log(folder=log_dir, params=prior), window_s=0.5)
    calibrate(
        prior=prior,
        windows=windows,
        fit=list(DEFAULT_FIT),
        current_noise_A=0.005,
        mocap_noise_m=0.0002,
        jacobian=jacobian,
    )
    return time.perf_counter() - started


def _log_seconds(log_dir: Path) -> float:
    lines = (log_dir / "state.csv").read_text().splitlines()
    return (len(lines) - 1) / 100.0


def _first_steps(count: int) -> str:
    steps = yaml.safe_load((ROOT / "examples" / "identification.yaml").read_text())["lab"]["steps"]
    return yaml.safe_dump(steps[:count], default_flow_style=True).strip()
