"""What ``vdscsm calibrate`` fits to: a lab run's log folder, read and checked, and the
settled end of every step (``settled_windows``).

A run of ``vdscsm lab`` leaves in its folder ``params.yaml`` (the host's parameters of the
run), ``state.csv`` (one row per control cycle: every driver's position and current, the
host's pay-outs and radius), ``summary.json`` (the steps: when each ended and the payload
hung in it) and, in dry runs or beside a motion-capture system, ``mocap.csv``. Statics
describes the arm only where it is at rest, so the fit takes the last ``window_s`` of every
completed step, where the scenario has let it settle, and averages each signal there.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from systems.motion_capture_replay import MotionCaptureSamples, read_motion_capture
from vdscsm_drake.errors import InputError
from vdscsm_drake.params import Params, load_params
from vdscsm_drake.unit_conversions import A_TO_MA

# A cable whose pay-out moved by less than this between two windows kept its sliding
# direction (friction held it where it stopped) [m].
_MOVED_M = 5e-5


@dataclass(frozen=True)
class LabLog:
    """A lab run's log, SI, rows per control cycle; NaN where a driver had not reported."""

    run_id: str
    time_s: np.ndarray  # (K,)
    payouts_m: np.ndarray  # (K, 3m) the host's pay-outs from the encoders
    currents_A: np.ndarray  # (K, 3m) the cable drivers' reported currents
    radius_m: np.ndarray  # (K,) the host's radius from the screw's encoder
    step_ends_s: np.ndarray  # (S,) end of every completed step
    step_payloads_kg: np.ndarray  # (S,)
    mocap: MotionCaptureSamples | None


@dataclass(frozen=True)
class Window:
    """The settled end of one step: means over ``samples`` control cycles."""

    step: int  # 1-based
    start_s: float
    end_s: float
    samples: int
    payload_kg: float
    radius_m: float
    payouts_m: np.ndarray  # (3m,) the host's
    currents_A: np.ndarray  # (3m,)
    p_AE_m: np.ndarray  # (3,) mean motion capture in the window; NaN without
    sliding: np.ndarray  # (3m,) s of every cable: the way it moved last (+1 reeled in)


def run_params(*, folder: Path, assignments: list[str] | None = None) -> Params:
    """The host's parameters of the run in ``folder`` (its ``params.yaml``), with the
    ``--set`` assignments on top."""
    if not folder.is_dir():
        raise InputError(f"log folder {folder}: not a folder")
    return load_params(
        scenario_file=_existing(folder / "params.yaml"), assignments=assignments or []
    )


def read_lab_log(*, folder: Path, params: Params, mocap: Path | None = None) -> LabLog:
    """Reads and checks a log folder (module docstring) of a run with ``params``;
    ``mocap`` replaces the folder's ``mocap.csv`` (without either, no motion capture).
    InputError naming the file and the problem for a missing, empty, truncated or corrupt
    file. An empty pay-out or current cell (a driver that had not reported yet) is missing
    (NaN), not an error."""
    if not folder.is_dir():
        raise InputError(f"log folder {folder}: not a folder")
    cables = 3 * params.chain.num_segments
    path = folder / "state.csv"
    rows = _csv_rows(path)
    header = rows[0]
    names = (
        ["time_s", "radius_m"]
        + [f"cable{k + 1}_payout_m" for k in range(cables)]
        + [f"cable{k + 1}_current_mA" for k in range(cables)]
    )
    missing = [name for name in names if name not in header]
    if missing:
        raise InputError(
            f"{path}: no column {missing[0]}: not the state log of a"
            f" {params.chain.num_segments}-segment arm (params.yaml)"
        )
    index = [header.index(name) for name in names]
    values = []
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise InputError(
                f"{path}: line {line} has {len(row)} fields, the header {len(header)} (a"
                " truncated or corrupt log)"
            )
        values.append(
            [_number(row[i], path=path, line=line, column=k) for k, i in enumerate(index)]
        )
    data = np.array(values).reshape(-1, len(names))
    if len(data) < 2:
        raise InputError(f"{path}: no control cycles logged")
    if not np.all(np.diff(data[:, 0]) > 0):
        raise InputError(f"{path}: time_s does not increase")
    low, high = params.unit.radius_min_m, params.unit.radius_max_m
    outside = np.flatnonzero((data[:, 1] < low) | (data[:, 1] > high))
    if len(outside):
        raise InputError(
            f"{path}: line {outside[0] + 2}: radius_m = {data[outside[0], 1]:g} outside the"
            f" operating range [{low:g}, {high:g}] m of params.yaml"
        )
    ends, payloads = _completed_steps(folder / "summary.json")
    mocap_path = mocap if mocap is not None else folder / "mocap.csv"
    samples = None
    if mocap is not None or mocap_path.exists():
        samples = read_motion_capture(path=mocap_path, name="motion capture")
    return LabLog(
        run_id=_run_id(folder / "run.json"),
        time_s=data[:, 0],
        radius_m=data[:, 1],
        payouts_m=data[:, 2 : 2 + cables],
        currents_A=data[:, 2 + cables :] / A_TO_MA,
        step_ends_s=ends,
        step_payloads_kg=payloads,
        mocap=samples,
    )


def _number(text: str, *, path: Path, line: int, column: int) -> float:
    """A finite number; an empty pay-out or current cell (columns 2 on) is NaN."""
    if text == "" and column >= 2:
        return float("nan")
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not np.isfinite(value):
        raise InputError(f"{path}: line {line} is not numbers ({text!r})")
    return value


def settled_windows(*, log: LabLog, window_s: float) -> list[Window]:
    """The last ``window_s`` of every completed step that the state log covers with two
    control cycles or more, every driver reporting."""
    windows: list[Window] = []
    sliding = np.zeros(log.payouts_m.shape[1])
    last_payouts = log.payouts_m[0]
    for step, (end, payload) in enumerate(
        zip(log.step_ends_s, log.step_payloads_kg, strict=True), start=1
    ):
        chosen = (log.time_s > end - window_s) & (log.time_s <= end + 1e-9)
        reported = np.isfinite(log.payouts_m[chosen]).any(axis=0).all() and (
            np.isfinite(log.currents_A[chosen]).any(axis=0).all()
        )
        if chosen.sum() < 2 or not reported:
            continue
        payouts = np.nanmean(log.payouts_m[chosen], axis=0)
        moved = np.abs(payouts - last_payouts) > _MOVED_M
        sliding = np.where(moved, -np.sign(payouts - last_payouts), sliding)
        last_payouts = payouts
        p_AE = np.full(3, np.nan)
        if log.mocap is not None:
            seen = (log.mocap.time_s > end - window_s) & (log.mocap.time_s <= end + 1e-9)
            if seen.any():
                p_AE = log.mocap.p_AE_m[seen].mean(axis=0)
        windows.append(
            Window(
                step=step,
                start_s=float(end - window_s),
                end_s=float(end),
                samples=int(chosen.sum()),
                payload_kg=float(payload),
                radius_m=float(log.radius_m[chosen].mean()),
                payouts_m=payouts,
                currents_A=np.nanmean(log.currents_A[chosen], axis=0),
                p_AE_m=p_AE,
                sliding=sliding.copy(),
            )
        )
    return windows


def _existing(path: Path) -> Path:
    if not path.is_file():
        raise InputError(f"{path}: missing (the log folder of a `vdscsm lab` run has it)")
    return path


def _csv_rows(path: Path) -> list[list[str]]:
    try:
        text = _existing(path).read_text(encoding="utf-8")
        rows = [row for row in csv.reader(text.splitlines()) if row]
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise InputError(f"{path}: cannot read it ({error})") from None
    if not rows:
        raise InputError(f"{path}: empty")
    return rows


def _completed_steps(path: Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        summary = json.loads(_existing(path).read_text(encoding="utf-8"))
        steps = [s for s in summary["steps"] if s["completed"]]
        ends = np.array([float(s["time_s"]) for s in steps])
        payloads = np.array([float(s["payload_kg"]) for s in steps])
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as error:
        raise InputError(f"{path}: not a lab run's summary ({error!r})") from None
    if not len(ends):
        raise InputError(f"{path}: no completed step to calibrate from")
    if not (np.all(np.isfinite(ends)) and np.all(np.isfinite(payloads)) and payloads.min() >= 0):
        raise InputError(f"{path}: a step's time_s or payload_kg is not a finite time or mass")
    return ends, payloads


def _run_id(path: Path) -> str:
    """The run's id from ``run.json`` ('' without one)."""
    if not path.exists():
        return ""
    try:
        run = json.loads(path.read_text(encoding="utf-8"))
        return str(run["run_id"])
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as error:
        raise InputError(f"{path}: not a lab run's run.json ({error!r})") from None
