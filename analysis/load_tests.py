"""Section V.B in simulation, with the end-position controller (``station.control_target``
"end_position"): the load test and the eq. (23) stiffness measurement.

The end is held on the horizontal axis (z = 0, the height of the straight pose's end
point, ``end_hold.horizontal_end_target_m``): "the driving force of cable was adjusted to
maintain the manipulator in a horizontal position". The controller's feedforward is the
loaded equilibrium of statics IK for the estimated payload, and its integral removes what
is left of the end error.

Load test (``run_load_test``): the paper's sequence in one run. 200 g hangs at 32 mm
and the arm settles; then the screw opens to 46 mm and 500 g hangs, and it settles; then
58 mm and 1000 g. Each phase records its settled state and its peak cable-motor current.

Stiffness (``run_load_case``): a mass hung at one radius, the end held horizontal until
it settles. Then it measures the end stiffness as eq. (23) does, K_p = dF / dz: the
controller holds the spools where they are (``StationSimulation.hold``), the hung mass
changes by +-``delta_mass_kg`` and the arm settles each time; K_p = 2 delta_m g / (z(-delta)
- z(+delta)), a central difference at the loaded state (one-sided below
``delta_mass_kg``). The model's stiffness at the same state is eq. (19) of the held arm
(``stiffness.directional_stiffness_held``: taut cables at E A / u, the Hessian terms of the
settled tensions, the springs and gravity) and, for comparison, the paper's eq. (20).
The held drives are position loops of finite stiffness, so the simulated K_p includes
their compliance (about 1 % of the cables').

The paper's own protocol (Fig. 18) is a secant: no load, then 200 g. ``paper_protocol``
measures that too; the cables that go slack under the load make it differ from dF/dz.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from analysis.output import StudyOutput, save_png, write_csv
from systems.simulation import Log, Snapshot, StationSimulation
from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import unstretched_lengths_from_payout_m
from vdscsm_drake.end_hold import horizontal_end_target_m
from vdscsm_drake.forward_statics import Equilibrium, forward_statics
from vdscsm_drake.params import Params
from vdscsm_drake.progress import Progress
from vdscsm_drake.screw_mechanism import ScrewMechanism
from vdscsm_drake.statics import STANDARD_GRAVITY_M_PER_S2, Loads
from vdscsm_drake.stiffness import directional_stiffness_eq20, directional_stiffness_held
from vdscsm_drake.unit_conversions import A_TO_MA, KG_TO_G, M_TO_MM

# The paper's cases (Section V.B), in its order: (radius [m], hung mass [kg]).
LOAD_TEST_CASES = ((0.032, 0.2), (0.046, 0.5), (0.058, 1.0))
PAPER_PEAK_CURRENTS_A = (0.109, 0.175)  # lightest and heaviest case
PAPER_END_RISE_M = 0.005  # "the end of manipulator moves upward by 5 mm"
STIFFNESS_RADII_M = (0.030, 0.040, 0.050)
STIFFNESS_MASS_KG = 0.2
# Simulated time allowed for settling [s]: with the controller, and held.
CONTROLLED_SETTLE_S = 12.0
HELD_SETTLE_S = 4.0


def case_params(params: Params, *, radius_m: float, mass_kg: float) -> Params:
    """``params`` with the case's radius and hung mass, the end held horizontal."""
    return dataclasses.replace(
        params,
        unit=dataclasses.replace(params.unit, radius_m=radius_m),
        station=dataclasses.replace(
            params.station, payload_kg=mass_kg, control_target="end_position"
        ),
        simulation=dataclasses.replace(params.simulation, end_target_m=[]),
    )


@dataclass(frozen=True)
class LoadPhase:
    """One phase of the load test: a radius and a mass, settled."""

    radius_m: float
    mass_kg: float
    start_s: float  # when the phase's radius and mass were set
    settled: bool
    state: Snapshot  # settled (or at the timeout)
    peak_current_A: float  # the largest cable-motor current during the phase


@dataclass(frozen=True)
class LoadTest:
    """The paper's load-test sequence with the end held horizontal."""

    end_target_m: np.ndarray  # (3,)
    phases: list[LoadPhase]
    log: Log


def run_load_test(*, params: Params, progress: Progress | None = None) -> LoadTest:
    """``LOAD_TEST_CASES`` in order in one run, each settled (within the screw's travel
    at its rated speed plus ``CONTROLLED_SETTLE_S``). The run starts at the first case
    (the arm settles there from straight and unloaded, which the paper's protocol leaves
    out), so the first phase's peak current is its settled one. ``progress`` gets the
    simulated time against the longest the run may take."""
    first_radius, first_mass = LOAD_TEST_CASES[0]
    simulation = StationSimulation(case_params(params, radius_m=first_radius, mass_kg=first_mass))
    screw = ScrewMechanism.from_params(params)
    radii = [first_radius] + [radius for radius, _ in LOAD_TEST_CASES]
    timeouts = [
        CONTROLLED_SETTLE_S
        + screw.travel_time_s(
            from_radius_m=start,
            to_radius_m=end,
            motor_speed_rad_per_s=params.screw.motor.rated_speed_rad_per_s,
        )
        for start, end in itertools.pairwise(radii)
    ]
    horizon = CONTROLLED_SETTLE_S + sum(timeouts)
    simulation.settle(
        timeout_s=CONTROLLED_SETTLE_S,
        progress=None if progress is None else lambda time_s, _end: progress(time_s, horizon),
    )
    phases = []
    for index, (radius, mass) in enumerate(LOAD_TEST_CASES):
        start = simulation.time_s
        simulation.set_payload_mass(mass_kg=mass)
        simulation.command(radius_m=radius)
        before = CONTROLLED_SETTLE_S + sum(timeouts[:index])
        settled = simulation.settle(
            timeout_s=timeouts[index],
            progress=None
            if progress is None
            else lambda time_s, _end, start=start, before=before: progress(
                before + time_s - start, horizon
            ),
        )
        log = simulation.log()
        during = log.time_s >= start - 1e-9
        phases.append(
            LoadPhase(
                radius_m=radius,
                mass_kg=mass,
                start_s=start,
                settled=bool(settled),
                state=simulation.snapshot(),
                peak_current_A=float(log.motor_currents_A[during, :-1].max()),
            )
        )
    if progress is not None:
        progress(horizon, horizon)
    return LoadTest(
        end_target_m=horizontal_end_target_m(arm=Arm.from_params(params)),
        phases=phases,
        log=simulation.log(),
    )


@dataclass(frozen=True)
class LoadCase:
    """One settled load case and its stiffness."""

    radius_m: float
    mass_kg: float
    settled: bool  # the controlled arm and every held measurement settled
    log: Log  # from the start until the controlled arm settled
    state: Snapshot  # settled, loaded, controlled
    end_target_m: np.ndarray  # (3,) where the controller held the end
    peak_current_A: float  # the largest cable-motor current until the arm settled
    simulated_stiffness_z_N_per_m: float  # eq. (23), dF/dz of the held arm
    eq19_stiffness_z_N_per_m: float  # eq. (19) of the held arm at the settled state
    eq20_stiffness_z_N_per_m: float
    statics: Equilibrium  # forward statics from the settled spools, for comparison


def run_load_case(
    *,
    params: Params,
    radius_m: float,
    mass_kg: float,
    delta_mass_kg: float = 0.02,
    progress: Progress | None = None,
) -> LoadCase:
    """Hangs ``mass_kg`` at ``radius_m``, holds the end horizontal until it settles, and
    measures K_p.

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
        end_target_m=horizontal_end_target_m(arm=arm),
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
    """Section V.B load test: 200 g at 32 mm, 500 g at 46 mm, 1000 g at 58 mm, in one run,
    the end held on the horizontal axis; each phase's rows time from its start."""
    test = run_load_test(params=params)
    log, arm = test.log, Arm.from_params(params)
    stem = "load_test"
    rows = []
    starts = [phase.start_s for phase in test.phases] + [np.inf]
    for phase, end in zip(test.phases, starts[1:], strict=True):
        for k in np.flatnonzero((log.time_s >= phase.start_s - 1e-9) & (log.time_s < end - 1e-9)):
            rows.append(
                [
                    phase.radius_m * M_TO_MM,
                    phase.mass_kg * KG_TO_G,
                    log.time_s[k] - phase.start_s,
                    log.time_s[k],
                    log.radius_m[k] * M_TO_MM,
                    *(log.end_position_m[k] * M_TO_MM),
                    *log.cable_tensions_N[k],
                    *(log.motor_currents_A[k] * A_TO_MA),
                ]
            )
    header = (
        ["radius_mm", "mass_g", "time_s", "run_time_s", "radius_measured_mm"]
        + ["end_x_mm", "end_y_mm", "end_z_mm"]
        + [f"tension_{i + 1}_N" for i in range(arm.num_cables)]
        + [f"current_{i + 1}_mA" for i in range(arm.num_cables)]
        + ["screw_current_mA"]
    )
    csv_path = write_csv(out_dir / f"{stem}.csv", header=header, rows=rows)
    figure = Figure(figsize=(11, 8.5))
    axes = figure.subplots(4, 1, sharex=True)
    target_z = test.end_target_m[2] * M_TO_MM
    axes[0].plot(log.time_s, log.end_position_m[:, 2] * M_TO_MM, label="end z")
    axes[0].axhline(target_z, color="k", lw=0.8, ls=":", label="target (horizontal)")
    axes[1].plot(log.time_s, log.radius_m * M_TO_MM)
    axes[2].plot(log.time_s, log.cable_tensions_N.max(axis=1))
    axes[3].plot(log.time_s, log.motor_currents_A[:, :-1].max(axis=1) * A_TO_MA)
    for index, phase in enumerate(test.phases):
        for ax in axes:
            ax.axvline(phase.start_s, color="0.5", lw=0.8, ls="--")
        axes[0].annotate(  # staggered: the first phase starts settled, just before the next
            f"{phase.radius_m * M_TO_MM:.0f} mm, {phase.mass_kg * KG_TO_G:.0f} g",
            (phase.start_s, target_z),
            xytext=(4, -12 - 11 * index),
            textcoords="offset points",
            fontsize=8,
        )
    axes[0].set_ylabel("end z [mm]")
    axes[1].set_ylabel("radius r [mm]")
    axes[2].set_ylabel("largest cable\ntension [N]")
    axes[3].set_ylabel("largest motor\ncurrent [mA]")
    axes[3].set_xlabel("time [s]")
    axes[0].legend(loc="lower right", fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    figure.suptitle(
        "Load test (Section V.B): the end held on the horizontal axis (z = 0) while the"
        " radius and the hung mass step (phases at dashed lines)"
    )
    png_path = save_png(figure, out_dir / f"{stem}.png")
    return StudyOutput(
        key="load_test",
        title="Load test (Section V.B): the end held horizontal as radius and load step",
        csv_path=csv_path,
        png_path=png_path,
        summary=load_test_summary(test),
    )


def load_test_summary(test: LoadTest) -> str:
    """The end positions, the settled and peak currents and their ratios, with the
    paper's values beside them."""
    described = "; ".join(
        f"{p.radius_m * M_TO_MM:.0f} mm, {p.mass_kg * KG_TO_G:.0f} g: end"
        f" {np.round(p.state.end_position_m * M_TO_MM, 2).tolist()} mm (target"
        f" {np.round(test.end_target_m * M_TO_MM, 2).tolist()}), current settled"
        f" {p.state.motor_currents_A[:-1].max() * A_TO_MA:.0f} mA, peak"
        f" {p.peak_current_A * A_TO_MA:.0f} mA" + ("" if p.settled else ", NOT SETTLED")
        for p in test.phases
    )
    light, heavy = test.phases[0], test.phases[-1]
    settled_ratio = (
        heavy.state.motor_currents_A[:-1].max() / light.state.motor_currents_A[:-1].max()
    )
    peak_ratio = heavy.peak_current_A / light.peak_current_A
    paper_light, paper_heavy = (a * A_TO_MA for a in PAPER_PEAK_CURRENTS_A)
    rise = (heavy.state.end_position_m[2] - light.state.end_position_m[2]) * M_TO_MM
    return (
        f"{described}. Peak current {light.peak_current_A * A_TO_MA:.0f} ->"
        f" {heavy.peak_current_A * A_TO_MA:.0f} mA (paper {paper_light:.0f} ->"
        f" {paper_heavy:.0f} mA); heaviest/lightest: peak {peak_ratio:.2f}, settled"
        f" {settled_ratio:.2f} (paper, peak: {paper_heavy / paper_light:.2f}). End rise from"
        f" the first to the last phase {rise:+.2f} mm (paper: +{PAPER_END_RISE_M * M_TO_MM:.0f}"
        " mm; here the controller holds z = 0)."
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
    ax.set_title("eq. (23) in simulation: 200 g hung at the end held horizontal, then held")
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
