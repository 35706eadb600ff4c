"""Fig. 6, Section II.C: what friction in the cable holes does to a load-unload cycle.

The cycle: with the paper's lightest load (200 g) hung at the end, the spools bend the arm
from straight to the paper's bent pose theta = pi/18 (every pitch angle theta, the pay-outs
of ``cables.spool_payouts_m`` at the pre-tension) and back. Going out, each cable slides the
way its spool moves (s = +1 for one reeled in, -1 paid out); coming back, the other way.
Statics gives the two branches at every pay-out on the way (``forward_statics`` with
``cable_sliding`` s and -s, ``hole_friction``): the arm stays anywhere in the band between
them while friction holds it. The study reports the band's width along the cycle (the
gap between the branches' end points; its largest in the summary) and, at the bent pose,
the share of each cable's spool tension that reaches its anchor, for mu = 0.05-0.3.

``simulated_gap_m`` runs the same cycle on the Drake plant (``add_arm_physics``, the
drives following the pay-outs, friction regularised on the spools' speed) and measures the
gap between the passes at the cycle's middle: the check that plant and statics agree.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from analysis.output import StudyOutput, save_png, write_csv
from systems.arm_physics import add_arm_physics
from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import spool_payouts_m, unstretched_lengths_from_payout_m
from vdscsm_drake.forward_statics import forward_statics
from vdscsm_drake.hole_friction import span_tension_shares
from vdscsm_drake.params import Params
from vdscsm_drake.statics import Loads
from vdscsm_drake.unit_conversions import M_TO_MM

FRICTION_COEFFICIENTS = (0.05, 0.1, 0.2, 0.3)
CYCLE_BEND_RAD = np.pi / 18  # the paper's bent pose (Section IV)
CYCLE_LOAD_KG = 0.2  # the paper's lightest load (Section V)


@dataclass(frozen=True)
class FrictionCycle:
    """Both statics branches of the load-unload cycle at one mu."""

    friction_coefficient: float
    fraction: np.ndarray  # (S,) 0 straight .. 1 bent: pay-outs p0 + fraction (p1 - p0)
    loading_end_m: np.ndarray  # (S, 3) p_AE on the way out
    unloading_end_m: np.ndarray  # (S, 3) p_AE on the way back
    anchor_share_loading: np.ndarray  # (3m,) anchor / spool tension at the bent pose, out
    anchor_share_unloading: np.ndarray  # (3m,) the same, coming back

    @property
    def gap_m(self) -> np.ndarray:
        """|p_AE out - p_AE back| at every pay-out of the cycle (S,) [m]."""
        return np.linalg.norm(self.loading_end_m - self.unloading_end_m, axis=1)


def cycle_payouts_m(*, params: Params) -> tuple[np.ndarray, np.ndarray]:
    """The pay-outs (3m,) of the straight and of the bent pose of the cycle, at
    ``unit.radius_m`` and ``station.pretension_N`` [m]."""
    arm = Arm.from_params(params)
    bends = np.zeros(2 * arm.num_segments)
    bent = bends.copy()
    bent[0::2] = CYCLE_BEND_RAD
    return tuple(
        spool_payouts_m(
            segment_bends_rad=b,
            radius_m=params.unit.radius_m,
            pretension_N=params.station.pretension_N,
            arm=arm,
        )
        for b in (bends, bent)
    )


def with_friction(params: Params, friction_coefficient: float) -> Params:
    """``params`` with cables.hole_friction_coefficient = mu and the cycle's load hung."""
    return replace(
        params,
        cables=replace(params.cables, hole_friction_coefficient=friction_coefficient),
        station=replace(params.station, payload_kg=CYCLE_LOAD_KG),
    )


def friction_cycle(*, params: Params, samples: int = 11) -> FrictionCycle:
    """Both branches of the cycle at ``samples`` pay-outs, from statics."""
    arm = Arm.from_params(params)
    straight, bent = cycle_payouts_m(params=params)
    outward = -np.sign(bent - straight)  # reeled in: +1
    fraction = np.linspace(0.0, 1.0, samples)
    u = unstretched_lengths_from_payout_m(
        payout_m=straight + fraction[:, None] * (bent - straight), arm=arm
    )
    loads = Loads.with_hanging_mass(mass_kg=params.station.payload_kg)
    branches = []
    for sliding in (outward, -outward):
        equilibrium = forward_statics(
            arm=arm,
            radius_m=params.unit.radius_m,
            unstretched_lengths_m=u,
            loads=loads,
            cable_sliding=sliding,
        )
        if not equilibrium.converged.all():
            raise RuntimeError(
                f"the cycle's statics did not converge at mu = {arm.hole_friction_coefficient:g}"
            )
        share = span_tension_shares(
            arm=arm,
            q_rad=equilibrium.q_rad[-1],
            radius_m=params.unit.radius_m,
            cable_sliding=sliding,
        )
        anchors = np.array([column[column > 0.0][-1] for column in share.T])
        branches.append((equilibrium.p_AE_m, anchors))
    (out_end, out_share), (back_end, back_share) = branches
    return FrictionCycle(
        friction_coefficient=arm.hole_friction_coefficient,
        fraction=fraction,
        loading_end_m=out_end,
        unloading_end_m=back_end,
        anchor_share_loading=out_share,
        anchor_share_unloading=back_share,
    )


def simulated_gap_m(*, params: Params, half_cycle_s: float = 40.0) -> np.ndarray:
    """p_AE on the way out less p_AE on the way back at the cycle's middle, (3,) [m], from
    the Drake plant: the drives follow the pay-outs from straight to bent in
    ``half_cycle_s`` (after 2 s at rest), hold for 2 s and return as slowly. The gap holds
    a viscous part from the joint damping, which shrinks with the speed; run it at mu = 0
    as well and subtract to leave friction's part."""
    straight, bent = cycle_payouts_m(params=params)
    settle_s, hold_s = 2.0, 2.0
    times = np.cumsum([0.0, settle_s, half_cycle_s, hold_s, half_cycle_s])
    pay_outs = PiecewisePolynomial.FirstOrderHold(
        times, np.stack([straight, straight, bent, bent, straight], axis=1)
    )
    builder = DiagramBuilder()
    physics = add_arm_physics(builder, params=params)
    source = builder.AddSystem(TrajectorySource(pay_outs))
    screw_still = builder.AddSystem(ConstantVectorSource([0.0]))
    physics.connect_commands(
        builder,
        payout_targets=source.get_output_port(),
        screw_motor_speed=screw_still.get_output_port(),
    )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    end_context = physics.end_position.get_system().GetMyContextFromRoot(context)
    ends = []
    for middle in (times[1] + 0.5 * half_cycle_s, times[3] + 0.5 * half_cycle_s):
        simulator.AdvanceTo(middle)
        ends.append(physics.end_position.Eval(end_context).copy())
    return ends[0] - ends[1]


def write_friction_hysteresis(*, params: Params, out_dir: Path) -> StudyOutput:
    """The cycle's two branches and each cable's tension at its anchor, mu = 0.05-0.3."""
    cycles = [friction_cycle(params=with_friction(params, mu)) for mu in FRICTION_COEFFICIENTS]
    rows = [
        (
            cycle.friction_coefficient,
            f,
            *(out * M_TO_MM),
            *(back * M_TO_MM),
            gap * M_TO_MM,
        )
        for cycle in cycles
        for f, out, back, gap in zip(
            cycle.fraction, cycle.loading_end_m, cycle.unloading_end_m, cycle.gap_m, strict=True
        )
    ]
    csv_path = write_csv(
        out_dir / "friction_hysteresis.csv",
        header=[
            "mu",
            "cycle_fraction",
            "out_x_mm",
            "out_y_mm",
            "out_z_mm",
            "back_x_mm",
            "back_y_mm",
            "back_z_mm",
            "gap_mm",
        ],
        rows=rows,
    )
    figure = Figure(figsize=(10.0, 3.8))
    loop_axes, share_axes = figure.subplots(1, 2)
    cables = np.arange(1, len(cycles[0].anchor_share_loading) + 1)
    for k, cycle in enumerate(cycles):
        color = f"C{k}"
        label = f"mu = {cycle.friction_coefficient:g}"
        percent = 100.0 * cycle.fraction
        loop_axes.plot(percent, cycle.gap_m * M_TO_MM, "o-", color=color, label=label)
        offset = 0.8 * (k - 0.5 * (len(cycles) - 1)) / len(cycles)
        share_axes.bar(cables + offset, cycle.anchor_share_loading, 0.8 / len(cycles), color=color)
        share_axes.plot(cables + offset, cycle.anchor_share_unloading, "v", color=color)
    loop_axes.set_xlabel("pay-outs, straight (0 %) to bent (100 %)")
    loop_axes.set_ylabel("band: |end out - end back| [mm]")
    loop_axes.legend(fontsize=7)
    share_axes.set_xlabel("cable (1-3: segment 1, 4-6: segment 2)")
    share_axes.set_ylabel("anchor / spool tension at the bent pose")
    share_axes.set_title("bars: on the way out, v: on the way back", fontsize=8)
    share_axes.axhline(1.0, color="0.5", linewidth=0.8)
    for axes in (loop_axes, share_axes):
        axes.grid(True, alpha=0.3)
    figure.suptitle(
        "Fig. 6: cable-hole friction, a load-unload cycle to theta = pi/18 with 200 g",
        fontsize=10,
    )
    png_path = save_png(figure, out_dir / "friction_hysteresis.png")
    widths = ", ".join(
        f"{cycle.gap_m.max() * M_TO_MM:.2f} mm at mu = {cycle.friction_coefficient:g}"
        for cycle in cycles
    )
    losses = ", ".join(
        f"{100 * (1 - np.minimum(c.anchor_share_loading, c.anchor_share_unloading).min()):.0f} %"
        f" at mu = {c.friction_coefficient:g}"
        for c in cycles
    )
    return StudyOutput(
        key="friction_hysteresis",
        title="Cable-hole friction: hysteresis of a load-unload cycle and tension loss",
        csv_path=csv_path,
        png_path=png_path,
        summary=(
            "Bending the arm with 200 g from straight to theta = pi/18 and back by its"
            " pay-outs, the end's position out and back differs by up to " + widths + ";"
            " the tension that reaches an anchor is down by up to " + losses + " of its"
            " spool's (the paper neglects friction in its statics, mu = 0, the default)."
        ),
    )
