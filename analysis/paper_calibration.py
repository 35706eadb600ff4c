"""The paper, calibrated: what the paper's reported numbers pin down, fitted, and nothing
more; the experiments re-run with it, side by side with the paper.

What the paper reports, and what each number pins:

- the load test's peak currents (Section V.B), 109 mA at 32 mm with 200 g and 175 mA at
  58 mm with 1000 g, the end held horizontal. They are taken as the largest settled
  holding current of each case (statics: the least-tension pose that holds the end at
  z = 0, ``end_hold.hold_end``, which the simulated load test settles to; the paper's arm
  was held still).
  - Their level pins the current per newton of cable tension, r_s / (N eta k_t), as a
    whole, and it is 3.2-4.2 times below what the model draws with the named motor's
    constants (the DCX22S 24 V winding, k_t = 18.4 mNm/A; N = 62; eta = 74 %) and a 6 mm
    spool. The paper does not give the spool: 1.65 mm would do it, but the simulated
    station's drives, tuned at a 6 mm spool, then do not hold the load test (their
    currents reach the 1.5 A cap and the arm does not settle), and nothing in the paper
    pins their tuning. So the calibrated set carries the factor as an effective torque constant,
    67 mNm/A: a lumped current-per-newton factor, not a property of the motor. In the
    simulated station it scales the current readings (and the tension at the drivers'
    current cap, which these experiments do not reach) and nothing in the statics or the
    motion. Behind drivers that report whole mA (the twin, the prototype) one mA is then
    0.51 N of tension instead of 0.14 N: the host's tension estimates, and with them the
    homing's 0.3 N tolerance, are 3.6 times coarser, and ``hardware.current_fault_A``
    stands for 3.6 times the tension.
  - Their ratio, 1.61, is not fitted. In this model it depends on the assumed parameters
    only near the buckling edge of the 32 mm case (``ratio_matches``): the spring rate or
    the unit mass that give 1.61 leave the arm unable to hold 200 g horizontal at 30 mm,
    which Fig. 18(a) does. The ratio and Fig. 18 contradict each other here, so the
    assumed values stay and the ratio is reported as a discrepancy.
- the 5 mm rise of the end as the load grows: nothing. The simulated controller holds the
  end at z = 0 (the paper held it horizontal by adjusting the cables by hand): the rise is
  that adjustment's, not a property of the arm.
- the 55 mm and 35 mm radii chosen for the 70 mm and 40 mm rings (Fig. 20): nothing. They
  are choices inside the screw's range with clearance to the rings
  (``analysis.demonstrations``), whatever the unknown parameters.
- Fig. 19's stiffness values: in the figure only, not in the text; nothing is fitted to
  them. Its statement that eq. (20) and the eq. (23) measurement agree is re-checked:
  eq. (20) against the held arm's eq. (19), which is what an eq. (23) measurement sees
  (``stiffness.directional_stiffness_held``).

``fit_paper`` does the fit; ``write_paper_calibration`` (``vdscsm reproduce``) writes the
table, the experiments re-run (in statics), a figure and the calibrated scenario, which
ships as ``examples/paper-calibrated.yaml``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from scipy.optimize import brentq

from analysis.calibration import parameter_value, with_parameter
from analysis.load_tests import LOAD_TEST_CASES, PAPER_PEAK_CURRENTS_A, STIFFNESS_RADII_M
from analysis.output import StudyOutput, save_png, write_csv
from vdscsm_drake.arm import Arm
from vdscsm_drake.atomic import write_text_atomic
from vdscsm_drake.cable_drive_model import CableDriveModel
from vdscsm_drake.cables import unstretched_lengths_from_payout_m
from vdscsm_drake.end_hold import hold_end, horizontal_end_target_m
from vdscsm_drake.params import Params
from vdscsm_drake.statics import Loads
from vdscsm_drake.stiffness import directional_stiffness_eq20, directional_stiffness_held
from vdscsm_drake.unit_conversions import A_TO_MA, KG_TO_G, M_TO_MM

TORQUE_CONSTANT = "cable_motor.torque_constant_N_m_per_A"
# The cases of the paper's currents: the first and last of the load test.
CURRENT_CASES = (LOAD_TEST_CASES[0], LOAD_TEST_CASES[-1])
# (radius [m], mass [kg]) -> the paper's peak current there [A].
PAPER_CURRENTS_A = dict(zip(CURRENT_CASES, PAPER_PEAK_CURRENTS_A, strict=True))
PAPER_RATIO = PAPER_PEAK_CURRENTS_A[1] / PAPER_PEAK_CURRENTS_A[0]
STIFFNESS_MASS_KG = 0.2  # Fig. 18: 200 g hung at each radius
# The assumed parameters that could move the currents' ratio, and the range (times the
# assumed value) searched for one that gives the paper's.
RATIO_PARAMETERS = {"springs.axial_stiffness_N_per_m": (0.5, 1.0), "unit.mass_kg": (1.0, 2.0)}
_RATIO_SCAN = 25
SCENARIO_NAME = "paper-calibrated.yaml"


@dataclass(frozen=True)
class HeldCase:
    """One case held horizontal in statics, or why it cannot be."""

    radius_m: float
    mass_kg: float
    held: bool
    reason: str  # why not, when not held
    largest_current_A: float  # of the cable motors, holding still (NaN: not held)
    stiffness_eq20_z_N_per_m: float  # eq. (20) at the held pose, along Z
    stiffness_held_z_N_per_m: float  # eq. (19) of the held arm, along Z (what eq. (23) sees)


@dataclass(frozen=True)
class RatioMatch:
    """A value of one assumed parameter that gives the paper's current ratio."""

    name: str
    value: float  # NaN: none in the searched range
    holds_fig18a: bool  # whether the arm then holds 200 g horizontal at 30 mm


@dataclass(frozen=True)
class PaperFit:
    """The calibrated parameters and what they reproduce."""

    params: Params  # the assumed parameters with the calibrated value
    torque_constant_N_m_per_A: float
    assumed_torque_constant_N_m_per_A: float
    currents_A: np.ndarray  # (2,) at ``CURRENT_CASES``, calibrated
    ratio_matches: list[RatioMatch]


def held_case(params: Params, *, radius_m: float, mass_kg: float) -> HeldCase:
    """The end held at z = 0 with ``mass_kg`` hung at ``radius_m`` (``hold_end``): the
    largest holding current and the stiffness there."""
    arm = Arm.from_params(params)
    loads = Loads.with_hanging_mass(mass_kg=mass_kg)
    held = hold_end(
        arm=arm,
        p_AE_target_m=horizontal_end_target_m(arm=arm),
        radius_m=radius_m,
        loads=loads,
        tension_min_N=params.station.pretension_N,
    )
    if not held.held:
        return HeldCase(radius_m, mass_kg, False, held.reason, np.nan, np.nan, np.nan)
    eq20 = directional_stiffness_eq20(q_rad=held.q_rad, radius_m=radius_m, arm=arm)[0]
    stiffness = directional_stiffness_held(
        arm=arm,
        q_rad=held.q_rad,
        radius_m=radius_m,
        unstretched_lengths_m=unstretched_lengths_from_payout_m(payout_m=held.payouts_m, arm=arm),
        loads=loads,
    )
    current = CableDriveModel.from_params(params).holding_current_A(held.cable_tensions_N.max())
    return HeldCase(
        radius_m, mass_kg, True, "", float(current), float(eq20[2]), float(stiffness[2])
    )


def paper_currents_A(params: Params) -> np.ndarray:
    """The largest holding current at the cases of the paper's currents (2,) [A]; NaN
    where a case cannot be held."""
    return np.array(
        [held_case(params, radius_m=r, mass_kg=m).largest_current_A for r, m in CURRENT_CASES]
    )


def ratio_matches(params: Params) -> list[RatioMatch]:
    """For each of ``RATIO_PARAMETERS``, the value in its range nearest to the assumed one
    (scanned, then Brent's method on the log ratio) that gives the paper's current ratio,
    and whether the arm then still holds 200 g horizontal at 30 mm (Fig. 18(a))."""
    matches = []
    for name, (low, high) in RATIO_PARAMETERS.items():
        assumed = parameter_value(params, name)

        def mismatch(value: float, name: str = name) -> float:
            light, heavy = paper_currents_A(with_parameter(params, name, value))
            return float(np.log(heavy / light) - np.log(PAPER_RATIO))

        values = assumed * np.geomspace(low, high, _RATIO_SCAN)
        errors = [mismatch(v) for v in values]
        crossings = [
            brentq(mismatch, values[k], values[k + 1], xtol=1e-9 * assumed)
            for k in range(len(values) - 1)
            if np.isfinite(errors[k] * errors[k + 1]) and errors[k] * errors[k + 1] <= 0.0
        ]
        value = min(crossings, key=lambda v: abs(np.log(v / assumed)), default=np.nan)
        holds = (
            bool(crossings)
            and held_case(
                with_parameter(params, name, value),
                radius_m=STIFFNESS_RADII_M[0],
                mass_kg=STIFFNESS_MASS_KG,
            ).held
        )
        matches.append(RatioMatch(name=name, value=float(value), holds_fig18a=holds))
    return matches


def fit_paper(params: Params) -> PaperFit:
    """The torque constant that gives the paper's level of current: the holding current
    is proportional to 1 / k_t, scaled by the geometric mean of the two cases' scales
    (109 mA and 175 mA over the model's)."""
    assumed = parameter_value(params, TORQUE_CONSTANT)
    scale = float(np.exp(np.mean(np.log(PAPER_PEAK_CURRENTS_A / paper_currents_A(params)))))
    fitted = with_parameter(params, TORQUE_CONSTANT, assumed / scale)
    return PaperFit(
        params=fitted,
        torque_constant_N_m_per_A=assumed / scale,
        assumed_torque_constant_N_m_per_A=assumed,
        currents_A=paper_currents_A(fitted),
        ratio_matches=ratio_matches(params),
    )


def scenario_text(fit: PaperFit) -> str:
    """The calibrated values as a scenario YAML (overrides of the defaults) that every
    command accepts, with a header saying what pinned them."""
    return "\n".join(
        [
            "# The paper, calibrated (vdscsm reproduce: paper_calibration,",
            "# analysis/paper_calibration.py): what the paper's numbers pin, and nothing more.",
            "# The load test's peak currents, 109 mA (32 mm, 200 g) and 175 mA (58 mm, 1000 g),",
            "# the end held horizontal, pin the current per newton of cable tension,",
            "# r_s / (N eta k_t), as a whole. It is carried here as an effective torque",
            "# constant, a lumped factor and not the motor's (the DCX22S 24 V winding has",
            "# 18.4 mNm/A; a 1.65 mm spool would also do, but the station's drives are tuned",
            "# at 6 mm): "
            f"{fit.assumed_torque_constant_N_m_per_A * 1e3:.3g} mNm/A assumed ->"
            f" {fit.torque_constant_N_m_per_A * 1e3:.4g} mNm/A.",
            "# Their ratio, the 5 mm rise, the apertures and Fig. 19 pin nothing: every other",
            "# parameter keeps its assumed value (docs/calibration.md, The paper, calibrated).",
            "cable_motor:",
            f"  torque_constant_N_m_per_A: {fit.torque_constant_N_m_per_A:.6g}",
            "",
        ]
    )


def write_paper_calibration(*, params: Params, out_dir: Path) -> StudyOutput:
    """The fit, the table of what pinned what, and the load test and Fig. 18's cases in
    statics with the assumed and the calibrated parameters; the calibrated scenario."""
    fit = fit_paper(params)
    write_text_atomic(out_dir / SCENARIO_NAME, scenario_text(fit))
    sets = (("assumed", params), ("calibrated", fit.params))
    cases = {"load test": LOAD_TEST_CASES}
    cases["Fig. 18 stiffness"] = tuple((r, STIFFNESS_MASS_KG) for r in STIFFNESS_RADII_M)
    results = {
        (experiment, label): [held_case(p, radius_m=r, mass_kg=m) for r, m in pairs]
        for experiment, pairs in cases.items()
        for label, p in sets
    }
    rows = []
    for experiment in cases:
        for assumed, calibrated in zip(
            results[experiment, "assumed"], results[experiment, "calibrated"], strict=True
        ):
            key = (assumed.radius_m, assumed.mass_kg)
            rows.append(
                [
                    experiment,
                    assumed.radius_m * M_TO_MM,
                    assumed.mass_kg * KG_TO_G,
                    PAPER_CURRENTS_A[key] * A_TO_MA if key in PAPER_CURRENTS_A else "",
                    *(
                        value
                        for case in (assumed, calibrated)
                        for value in (
                            case.largest_current_A * A_TO_MA,
                            case.stiffness_eq20_z_N_per_m,
                            case.stiffness_held_z_N_per_m,
                        )
                    ),
                ]
            )
    csv_path = write_csv(
        out_dir / "paper_calibration.csv",
        header=[
            "experiment",
            "radius_mm",
            "mass_g",
            "paper_current_mA",
            *(
                f"{label}_{quantity}"
                for label in ("assumed", "calibrated")
                for quantity in ("current_mA", "eq20_z_N_per_m", "held_z_N_per_m")
            ),
        ],
        rows=rows,
    )
    png_path = _plot(results, out_dir / "paper_calibration.png")
    return StudyOutput(
        key="paper_calibration",
        title="The paper, calibrated: what its numbers pin, and the experiments re-run",
        csv_path=csv_path,
        png_path=png_path,
        summary=_summary(fit, results),
    )


def _plot(results: dict, path: Path) -> Path:
    figure = Figure(figsize=(10.0, 3.8))
    currents, stiffness = figure.subplots(1, 2)
    load = results["load test", "assumed"]
    bars = {
        "paper": [PAPER_CURRENTS_A.get((c.radius_m, c.mass_kg), np.nan) * A_TO_MA for c in load],
        **{
            label: [c.largest_current_A * A_TO_MA for c in results["load test", label]]
            for label in ("assumed", "calibrated")
        },
    }
    x = np.arange(len(load))
    for k, (label, values) in enumerate(bars.items()):
        currents.bar(x + 0.27 * (k - 1), values, 0.27, label=label, color=f"C{k}")
    currents.set_xticks(
        x, [f"{c.radius_m * M_TO_MM:.0f} mm, {c.mass_kg * KG_TO_G:.0f} g" for c in load]
    )
    currents.set_ylabel("largest cable-motor current, held still [mA]")
    currents.set_title("load test, the end held horizontal", fontsize=9)
    currents.legend(fontsize=8)
    radii = np.array(STIFFNESS_RADII_M) * M_TO_MM
    for k, label in enumerate(("assumed", "calibrated")):
        cases = results["Fig. 18 stiffness", label]
        style = {"color": f"C{k + 1}", "alpha": 1.0 - 0.4 * k}
        stiffness.plot(
            radii,
            [c.stiffness_held_z_N_per_m for c in cases],
            "o-",
            label=f"{label}: held, eq. (19)",
            **style,
        )
        stiffness.plot(
            radii,
            [c.stiffness_eq20_z_N_per_m for c in cases],
            "s--",
            label=f"{label}: eq. (20)",
            **style,
        )
    first = results["Fig. 18 stiffness", "assumed"][0].stiffness_held_z_N_per_m
    stiffness.plot(radii, first * (radii / radii[0]) ** 2, ":", color="0.4", label="r^2 law")
    stiffness.set_xlabel("radius [mm]")
    stiffness.set_ylabel("end stiffness along Z, 200 g hung [N/m]")
    stiffness.set_title("Fig. 18's cases (the torque constant does not change them)", fontsize=9)
    stiffness.legend(fontsize=7)
    for axes in (currents, stiffness):
        axes.grid(True, alpha=0.3)
    figure.suptitle("The paper, calibrated: the current per newton from the 109 / 175 mA")
    return save_png(figure, path)


def _summary(fit: PaperFit, results: dict) -> str:
    ratio_text = "; ".join(
        f"`{m.name}` {m.value:.4g}" + ("" if m.holds_fig18a else " (then 200 g at 30 mm buckles)")
        if np.isfinite(m.value)
        else f"no `{m.name}` in its range"
        for m in fit.ratio_matches
    )
    lines = [
        "| parameter | assumed | paper-calibrated | what fixed it |",
        "|---|---|---|---|",
        f"| `{TORQUE_CONSTANT}` | {fit.assumed_torque_constant_N_m_per_A:.4g} |"
        f" {fit.torque_constant_N_m_per_A:.4g} | the currents' level: the current per newton"
        " of tension, r_s / (N eta k_t), which the paper pins as a whole (an effective value,"
        " a lumped factor, not the motor's) |",
        f"| every other parameter | assumed | unchanged | nothing: the currents' ratio"
        f" {PAPER_RATIO:.2f} is met only by {ratio_text} |",
        "",
        "| experiment | paper | assumed | paper-calibrated |",
        "|---|---|---|---|",
    ]
    assumed, calibrated = (results["load test", label] for label in ("assumed", "calibrated"))
    for a, c in zip(assumed, calibrated, strict=True):
        stated = PAPER_CURRENTS_A.get((a.radius_m, a.mass_kg))
        lines.append(
            f"| load test, {a.radius_m * M_TO_MM:.0f} mm with {a.mass_kg * KG_TO_G:.0f} g:"
            f" largest current | {'-' if stated is None else f'{stated * A_TO_MA:.0f} mA'} |"
            f" {a.largest_current_A * A_TO_MA:.0f} mA | {c.largest_current_A * A_TO_MA:.0f} mA |"
        )
    ratios = [
        cases[-1].largest_current_A / cases[0].largest_current_A for cases in (assumed, calibrated)
    ]
    lines.append(
        f"| heaviest / lightest current | {PAPER_RATIO:.2f} | {ratios[0]:.2f} | {ratios[1]:.2f} |"
    )
    lines.append("| end rise, 200 g to 1000 g | +5 mm | 0 (held at z = 0) | 0 (held at z = 0) |")
    stiff = {label: results["Fig. 18 stiffness", label] for label in ("assumed", "calibrated")}
    r0, r1 = STIFFNESS_RADII_M[0] * M_TO_MM, STIFFNESS_RADII_M[-1] * M_TO_MM
    rises = [s[-1].stiffness_held_z_N_per_m / s[0].stiffness_held_z_N_per_m for s in stiff.values()]
    lines.append(
        f"| held stiffness {r1:.0f} / {r0:.0f} mm (what eq. (23) sees) | r^2 law:"
        f" {(r1 / r0) ** 2:.2f} | {rises[0]:.2f} | {rises[1]:.2f} |"
    )
    gaps = [
        ", ".join(f"{c.stiffness_eq20_z_N_per_m / c.stiffness_held_z_N_per_m:.2f}" for c in s)
        for s in stiff.values()
    ]
    radii = ", ".join(f"{r * M_TO_MM:.0f}" for r in STIFFNESS_RADII_M)
    lines += [
        f"| eq. (20) / held stiffness at {radii} mm | agree (Fig. 19) | {gaps[0]} | {gaps[1]} |",
        "",
        "The experiments in statics: the settled states, which the simulated load test and"
        " stiffness measurement match. The 5 mm rise (the paper held the end by hand, the"
        " controller holds z = 0), the 55 / 35 mm apertures (choices inside the range) and"
        " Fig. 19 (its values are not in the text) pin nothing. With this run's"
        f" {fit.assumed_torque_constant_N_m_per_A * 1e3:.3g} mNm/A and"
        f" {fit.params.cables.spool_radius_m * M_TO_MM:.3g} mm spool the modelled tensions"
        " draw the assumed column's currents.",
    ]
    return "\n".join(lines)
