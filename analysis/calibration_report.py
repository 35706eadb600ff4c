"""What ``vdscsm calibrate`` writes: the calibrated scenario YAML, the residual plot and
the report's data and lines."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from analysis.calibration import Calibration
from analysis.output import save_png
from vdscsm_drake.atomic import write_text_atomic
from vdscsm_drake.params import LabParams, dump_params
from vdscsm_drake.unit_conversions import A_TO_MA, M_TO_MM

# Correlations at least this large are listed in the text report.
_STRONG_CORRELATION = 0.5


def write_calibrated_scenario(calibration: Calibration, *, path: Path, source: str) -> Path:
    """The prior parameters with the identified values, as a scenario YAML that every
    command accepts (``--scenario``), atomically; a comment header says what was fitted,
    from what, and what was not identified. The experiment's ``lab`` steps are left out."""
    lines = [f"# vdscsm calibrate: fitted to {source}"]
    for e in calibration.estimates:
        if e.identified:
            lines.append(f"#   {e.name} = {e.value:.6g} +- {e.standard_error:.2g} {e.unit}")
        else:
            lines.append(f"#   {e.name}: not identified by this log (left at {e.prior:.6g})")
    params = replace(calibration.params, lab=LabParams())
    return write_text_atomic(path, "\n".join(lines) + "\n" + dump_params(params))


def plot_residuals(calibration: Calibration, *, path: Path) -> Path:
    """Every window's current residuals [mA] and end-point residuals [mm], before and
    after the fit, as PNG."""
    figure = Figure(figsize=(10.0, 4.0))
    current_axes, end_axes = figure.subplots(1, 2)
    steps = np.array([w.step for w in calibration.windows])
    cables = calibration.residuals_before.shape[1] - 3
    for residuals, style, label in (
        (calibration.residuals_before, "o", "prior"),
        (calibration.residuals_after, "x", "calibrated"),
    ):
        for k in range(cables):
            current_axes.plot(
                steps,
                residuals[:, k] * A_TO_MA,
                style,
                color=f"C{k}",
                label=f"cable {k + 1}" if label == "calibrated" else None,
            )
        distance = np.linalg.norm(residuals[:, cables:], axis=1) * M_TO_MM
        end_axes.plot(steps, distance, style + "-", label=label)
    current_axes.set_ylabel("current, model less measured [mA] (o prior, x calibrated)")
    end_axes.set_ylabel("end point, |model - motion capture| [mm]")
    for axes in (current_axes, end_axes):
        axes.set_xlabel("step (its settled end)")
        axes.xaxis.get_major_locator().set_params(integer=True)
        axes.axhline(0.0, color="0.5", linewidth=0.8)
        axes.grid(True, alpha=0.3)
        axes.legend(fontsize=7)
    figure.suptitle("vdscsm calibrate: residuals of every settled window", fontsize=10)
    return save_png(figure, path)


def calibration_data(calibration: Calibration) -> dict:
    """The report as JSON-ready data (SI)."""
    identified = [e.name for e in calibration.identified]
    return {
        "windows": [
            {"step": w.step, "start_s": w.start_s, "end_s": w.end_s, "samples": w.samples}
            for w in calibration.windows
        ],
        "model_evaluations": calibration.evaluations,
        "estimates": [
            {
                "name": e.name,
                "unit": e.unit,
                "prior": e.prior,
                "value": e.value if e.identified else None,
                "standard_error": e.standard_error if e.identified else None,
                "identified": e.identified,
            }
            for e in calibration.estimates
        ],
        "correlations": {"names": identified, "matrix": calibration.correlations.tolist()},
        "jacobian_rank": calibration.rank,
        "jacobian_columns": len(calibration.estimates),
        "condition_number": calibration.condition_number,
        "residual_rms_before": _rms(calibration.residuals_before),
        "residual_rms_after": _rms(calibration.residuals_after),
    }


def calibration_lines(calibration: Calibration) -> list[str]:
    """The report as text: one line per parameter, the Jacobian's rank and condition, the
    strong correlations and the residuals before and after."""
    lines = [
        f"{len(calibration.windows)} settled windows, {len(calibration.estimates)} parameters,"
        f" {calibration.evaluations} model evaluations",
        f"{'parameter':<42} {'prior':>11} {'estimate':>11} {'std. error':>11}",
    ]
    for e in calibration.estimates:
        name = f"{e.name} [{e.unit}]"
        if e.identified:
            lines.append(f"{name:<42} {e.prior:>11.5g} {e.value:>11.5g} {e.standard_error:>11.2g}")
        else:
            lines.append(f"{name:<42} {e.prior:>11.5g}   not identified by this log")
    lines.append(
        f"Jacobian: rank {calibration.rank} of {len(calibration.estimates)}, condition number"
        f" {calibration.condition_number:.3g}"
    )
    names = [e.name for e in calibration.identified]
    strong = [
        f"{names[a]} ~ {names[b]} {calibration.correlations[a, b]:+.2f}"
        for a in range(len(names))
        for b in range(a + 1, len(names))
        if abs(calibration.correlations[a, b]) >= _STRONG_CORRELATION
    ]
    lines.append("correlations: " + ("; ".join(strong) if strong else "none above 0.5"))
    before, after = _rms(calibration.residuals_before), _rms(calibration.residuals_after)
    end = ""
    if before["end_point_m"] is not None:
        end = (
            f", end point {before['end_point_m'] * M_TO_MM:.3g} ->"
            f" {after['end_point_m'] * M_TO_MM:.3g} mm"
        )
    lines.append(
        f"residual rms, prior -> calibrated: currents {before['currents_A'] * A_TO_MA:.3g} ->"
        f" {after['currents_A'] * A_TO_MA:.3g} mA{end}"
    )
    return lines


def _rms(residuals: np.ndarray) -> dict:
    cables = residuals.shape[1] - 3
    ends = residuals[:, cables:]
    seen = ends[np.all(np.isfinite(ends), axis=1)]
    return {
        "currents_A": float(np.sqrt(np.mean(residuals[:, :cables] ** 2))),
        "end_point_m": float(np.sqrt(np.mean(np.sum(seen**2, axis=1)))) if len(seen) else None,
    }
