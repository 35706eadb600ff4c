"""Section V.B in simulation: the load test and the eq. (23) stiffness measurement.

A load case hangs a mass at the end of the horizontal arm at one radius and lets the
controller hold it (segment bends at zero) until it settles. Then it measures the end
stiffness as eq. (23) does, K_p = dF / dz: the controller holds the spools where they are
(``StationSimulation.hold``), the hung mass changes by +-``delta_mass_kg`` and the arm
settles each time; K_p = 2 delta_m g / (z(-delta) - z(+delta)), a central difference at
the loaded state (one-sided below ``delta_mass_kg``). The model's stiffness at the same
state is eq. (19) of the held arm (``stiffness.directional_stiffness_held``: taut cables
at E A / u, the Hessian terms of the settled tensions, the springs and gravity) and, for
comparison, the paper's eq. (20).
The held drives are position loops of finite stiffness, so the simulated K_p includes
their compliance (about 1 % of the cables').

The paper's own protocol (Fig. 18) is a secant: no load, then 200 g. ``paper_protocol``
measures that too; the cables that go slack under the load make it differ from dF/dz.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from matplotlib.figure import Figure

from analysis.output import StudyOutput, save_png, write_csv
from systems.simulation import Log, Snapshot, StationSimulation
from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import unstretched_lengths_from_payout_m
from vdscsm_drake.forward_statics import Equilibrium, forward_statics
from vdscsm_drake.params import Params
from vdscsm_drake.progress import Progress
from vdscsm_drake.statics import STANDARD_GRAVITY_M_PER_S2, Loads
from vdscsm_drake.stiffness import directional_stiffness_eq20, directional_stiffness_held
from vdscsm_drake.unit_conversions import A_TO_MA, KG_TO_G, M_TO_MM

# The paper's cases (Section V.B): (radius [m], hung mass [kg]).
LOAD_TEST_CASES = ((0.032, 0.2), (0.046, 0.5), (0.058, 1.0))
PAPER_PEAK_CURRENTS_A = (0.109, 0.175)  # lightest and heaviest case
STIFFNESS_RADII_M = (0.030, 0.040, 0.050)
STIFFNESS_MASS_KG = 0.2
# Simulated time allowed for settling [s]: with the controller, and held.
CONTROLLED_SETTLE_S = 12.0
HELD_SETTLE_S = 4.0


@dataclass(frozen=True)
class LoadCase:
    """One settled load case and its stiffness."""

    radius_m: float
    mass_kg: float
    settled: bool  # the controlled arm and every held measurement settled
    log: Log  # from the start until the controlled arm settled
    state: Snapshot  # settled, loaded, controlled
    peak_current_A: float  # the largest cable-motor current until the arm settled
    simulated_stiffness_z_N_per_m: float  # eq. (23), dF/dz of the held arm
    eq19_stiffness_z_N_per_m: float  # eq. (19) of the held arm at the settled state
    eq20_stiffness_z_N_per_m: float
    statics: Equilibrium  # forward statics from the settled spools, for comparison


def case_params(params: Params, *, radius_m: float, mass_kg: float) -> Params:
    """``params`` with the case's radius and hung mass."""
    return dataclasses.replace(
        params,
        unit=dataclasses.replace(params.unit, radius_m=radius_m),
        station=dataclasses.replace(params.station, payload_kg=mass_kg),
    )


def run_load_case(
    *,
    params: Params,
    radius_m: float,
    mass_kg: float,
    delta_mass_kg: float = 0.02,
    progress: Progress | None = None,
) -> LoadCase:
    """Hangs ``mass_kg`` at the horizontal arm at ``radius_m``, settles, measures K_p.

    ``progress`` gets the simulated time against the longest the three settles may take
    (each that settles early skips the rest of its timeout).
    """
    params = case_params(params, radius_m=radius_m, mass_kg=mass_kg)
    arm = Arm.from_params(params)
    simulation = StationSimulation(params)
    # Central about mass_kg, one-sided where mass_kg < delta_mass_kg (no negative mass).
    masses = (mass_kg + delta_mass_kg, max(mass_kg - delta_mass_kg, 0.0))
    horizon = CONTROLLED_SETTLE_S + len(masses) * HELD_SETTLE_S

    def phase(before_s: float) -> Progress | None:
        """The progress of a settle that starts ``before_s`` into the horizon."""
        if progress is None:
            return None
        started = simulation.time_s
        return lambda time_s, _end_s: progress(before_s + time_s - started, horizon)

    settled = simulation.settle(timeout_s=CONTROLLED_SETTLE_S, progress=phase(0.0))
    state = simulation.snapshot()
    log = simulation.log()
    simulation.hold(holding=True)
    heights = []
    for index, mass in enumerate(masses):
        simulation.set_payload_mass(mass_kg=mass)
        settled &= simulation.settle(
            timeout_s=HELD_SETTLE_S, progress=phase(CONTROLLED_SETTLE_S + index * HELD_SETTLE_S)
        )
        heights.append(simulation.snapshot().end_position_m[2])
    if progress is not None:
        progress(horizon, horizon)
    simulated = (masses[0] - masses[1]) * STANDARD_GRAVITY_M_PER_S2 / (heights[1] - heights[0])
    loads = Loads.with_hanging_mass(mass_kg=mass_kg)
    unstretched = unstretched_lengths_from_payout_m(payout_m=state.spool_payouts_m, arm=arm)
    held = directional_stiffness_held(
        arm=arm,
        q_rad=state.q_rad,
        radius_m=radius_m,
        unstretched_lengths_m=unstretched,
        loads=loads,
    )
    eq20 = directional_stiffness_eq20(q_rad=state.q_rad, radius_m=radius_m, arm=arm)[0]
    statics = forward_statics(
        arm=arm,
        radius_m=radius_m,
        unstretched_lengths_m=unstretched,
        loads=loads,
    )
    return LoadCase(
        radius_m=radius_m,
        mass_kg=mass_kg,
        settled=bool(settled),
        log=log,
        state=state,
        peak_current_A=float(log.motor_currents_A[:, :-1].max()),
        simulated_stiffness_z_N_per_m=float(simulated),
        eq19_stiffness_z_N_per_m=float(held[2]),
        eq20_stiffness_z_N_per_m=float(eq20[2]),
        statics=statics,
    )


def paper_protocol(*, params: Params, radius_m: float, mass_kg: float) -> float:
    """The paper's eq. (23) protocol: settle unloaded, hold, hang ``mass_kg``, settle;
    K_p = m g / (z(0) - z(m)) [N/m], a secant."""
    simulation = StationSimulation(case_params(params, radius_m=radius_m, mass_kg=0.0))
    simulation.settle(timeout_s=CONTROLLED_SETTLE_S)
    unloaded = simulation.snapshot().end_position_m[2]
    simulation.hold(holding=True)
    simulation.set_payload_mass(mass_kg=mass_kg)
    simulation.settle(timeout_s=HELD_SETTLE_S)
    loaded = simulation.snapshot().end_position_m[2]
    return float(mass_kg * STANDARD_GRAVITY_M_PER_S2 / (unloaded - loaded))


def write_load_test(*, params: Params, out_dir: Path) -> StudyOutput:
    """Section V.B load test: r = 32, 46, 58 mm with 200, 500, 1000 g, held horizontal."""
    cases = [run_load_case(params=params, radius_m=r, mass_kg=m) for r, m in LOAD_TEST_CASES]
    stem = "load_test"
    rows = []
    for case in cases:
        log = case.log
        for k, t in enumerate(log.time_s):
            rows.append(
                [
                    case.radius_m * M_TO_MM,
                    case.mass_kg * KG_TO_G,
                    t,
                    log.end_position_m[k, 2] * M_TO_MM,
                    *log.cable_tensions_N[k],
                    *(log.motor_currents_A[k] * A_TO_MA),
                ]
            )
    arm = Arm.from_params(params)
    header = (
        ["radius_mm", "mass_g", "time_s", "end_z_mm"]
        + [f"tension_{i + 1}_N" for i in range(arm.num_cables)]
        + [f"current_{i + 1}_mA" for i in range(arm.num_cables)]
        + ["screw_current_mA"]
    )
    csv_path = write_csv(out_dir / f"{stem}.csv", header=header, rows=rows)
    figure = Figure(figsize=(11, 7.5))
    axes = figure.subplots(3, 1, sharex=True)
    for case in cases:
        label = f"r = {case.radius_m * M_TO_MM:.0f} mm, {case.mass_kg * KG_TO_G:.0f} g"
        axes[0].plot(case.log.time_s, case.log.end_position_m[:, 2] * M_TO_MM, label=label)
        axes[1].plot(case.log.time_s, case.log.cable_tensions_N.max(axis=1), label=label)
        axes[2].plot(
            case.log.time_s, case.log.motor_currents_A[:, :-1].max(axis=1) * A_TO_MA, label=label
        )
    axes[0].set_ylabel("end z [mm]")
    axes[1].set_ylabel("largest cable tension [N]")
    axes[2].set_ylabel("largest motor current [mA]")
    axes[2].set_xlabel("time [s]")
    axes[0].legend()
    for ax in axes:
        ax.grid(True, alpha=0.3)
    figure.suptitle("Load test (Section V.B): the controller holds the arm horizontal")
    png_path = save_png(figure, out_dir / f"{stem}.png")
    light, heavy = cases[0], cases[-1]
    ratio = heavy.state.motor_currents_A[:-1].max() / light.state.motor_currents_A[:-1].max()
    peak_ratio = heavy.peak_current_A / light.peak_current_A
    paper_ratio = PAPER_PEAK_CURRENTS_A[1] / PAPER_PEAK_CURRENTS_A[0]
    described = "; ".join(
        f"r = {c.radius_m * M_TO_MM:.0f} mm, {c.mass_kg * KG_TO_G:.0f} g: end z"
        f" {c.state.end_position_m[2] * M_TO_MM:.1f} mm, largest tension"
        f" {c.state.cable_tensions_N.max():.1f} N, current"
        f" {c.state.motor_currents_A[:-1].max() * A_TO_MA:.0f} mA"
        f" (peak {c.peak_current_A * A_TO_MA:.0f})" + ("" if c.settled else ", NOT SETTLED")
        for c in cases
    )
    return StudyOutput(
        key="load_test",
        title="Load test (Section V.B): radius and load together",
        csv_path=csv_path,
        png_path=png_path,
        summary=(
            f"{described}. Current ratio heaviest/lightest: settled {ratio:.2f}, peak"
            f" {peak_ratio:.2f} (the paper's peak currents 109 -> 175 mA: {paper_ratio:.2f})."
        ),
    )


def write_stiffness_measurement(*, params: Params, out_dir: Path) -> StudyOutput:
    """eq. (23) in simulation at r = 30, 40, 50 mm with 200 g (Figs. 18-19)."""
    cases = [
        run_load_case(params=params, radius_m=r, mass_kg=STIFFNESS_MASS_KG)
        for r in STIFFNESS_RADII_M
    ]
    secants = [
        paper_protocol(params=params, radius_m=r, mass_kg=STIFFNESS_MASS_KG)
        for r in STIFFNESS_RADII_M
    ]
    stem = "eq23_stiffness_measurement"
    header = [
        "radius_mm",
        "simulated_Kp_N_per_m",
        "eq19_held_N_per_m",
        "eq20_N_per_m",
        "error_vs_eq19_percent",
        "error_vs_eq20_percent",
        "paper_protocol_secant_N_per_m",
        "settled",
    ]
    rows = [
        [
            c.radius_m * M_TO_MM,
            c.simulated_stiffness_z_N_per_m,
            c.eq19_stiffness_z_N_per_m,
            c.eq20_stiffness_z_N_per_m,
            100 * (c.simulated_stiffness_z_N_per_m / c.eq19_stiffness_z_N_per_m - 1),
            100 * (c.simulated_stiffness_z_N_per_m / c.eq20_stiffness_z_N_per_m - 1),
            secant,
            c.settled,
        ]
        for c, secant in zip(cases, secants, strict=True)
    ]
    csv_path = write_csv(out_dir / f"{stem}.csv", header=header, rows=rows)
    figure = Figure(figsize=(7, 4.5))
    ax = figure.subplots()
    radii = [c.radius_m * M_TO_MM for c in cases]
    ax.plot(
        radii,
        [c.simulated_stiffness_z_N_per_m for c in cases],
        "o-",
        label="simulated K_p, dF/dz (eq. 23)",
    )
    ax.plot(radii, [c.eq19_stiffness_z_N_per_m for c in cases], "s--", label="eq. (19), held arm")
    ax.plot(radii, [c.eq20_stiffness_z_N_per_m for c in cases], "^:", label="eq. (20)")
    ax.plot(radii, secants, "x-.", label="simulated, paper protocol (0 -> 200 g)")
    ax.set_xlabel("radius r [mm]")
    ax.set_ylabel("end stiffness along Z [N/m]")
    ax.set_title("eq. (23) in simulation, 200 g hung at the end")
    ax.grid(True, alpha=0.3)
    ax.legend()
    png_path = save_png(figure, out_dir / f"{stem}.png")
    worst = max(abs(row[4]) for row in rows)
    return StudyOutput(
        key="stiffness_measurement",
        title="eq. (23) stiffness measurement in simulation (Figs. 18-19)",
        csv_path=csv_path,
        png_path=png_path,
        summary=(
            "Simulated K_p = dF/dz of the held arm at 200 g: "
            + ", ".join(
                f"{r:.0f} mm {row[1]:.1f} N/m (eq. 19 {row[2]:.1f}, eq. 20 {row[3]:.1f})"
                for r, row in zip(radii, rows, strict=True)
            )
            + f"; largest difference from eq. (19) {worst:.2f} %. The paper's protocol"
            f" (secant 0 -> 200 g): {', '.join(f'{s:.1f}' for s in secants)} N/m."
        ),
    )
