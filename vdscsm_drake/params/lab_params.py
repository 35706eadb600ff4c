"""A scripted experiment on the prototype (``vdscsm lab``).

Note: no ``from __future__ import annotations`` here (Drake's YAML loader reads the field
types).
"""

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from vdscsm_drake.errors import InputError
from vdscsm_drake.params.domains import (
    MAX_DURATION_S,
    MAX_END_MASS_KG,
    EndTarget,
    Range,
    Rule,
    SegmentBends,
    domain,
    positive,
)
from vdscsm_drake.params.hardware_params import SimulatedDrivers
from vdscsm_drake.params.model_params import operating_range

if TYPE_CHECKING:
    from vdscsm_drake.params.root import Params


@dataclass
class LabStep:
    """One step of a lab run: new commands (or the homing), then a recorded wait."""

    # Home the arm (``systems.homing``): the screw to its closed stop and back to
    # unit.radius_m, then every cable to station.pretension_N, and the encoders zeroed
    # there. Only the first step homes, and it commands nothing else; its wait follows.
    home: bool = False
    # How long the step lasts [s].
    duration_s: float = field(
        default=5.0, metadata=domain(Range(low=0.0, high=MAX_DURATION_S, unit="s", low_open=True))
    )
    # Radius to drive the screw to [m]; empty: unchanged.
    radius_m: list[float] = field(
        default_factory=list, metadata=domain(operating_range(at_most_one=True))
    )
    # Segment bends [phi_1, psi_1, ..., phi_m, psi_m] [rad], within the joint limit; empty:
    # unchanged (the run starts straight).
    segment_targets_rad: list[float] = field(default_factory=list, metadata=domain(SegmentBends()))
    # End target [x, y, z] in the arm frame [m] for station.control_target "end_position";
    # empty: unchanged (the run starts at the horizontal hold,
    # ``end_hold.horizontal_end_target_m``, or at simulation.end_target_m).
    end_target_m: list[float] = field(default_factory=list, metadata=domain(EndTarget()))
    # Mass hung at the end from this step on [kg]; empty: unchanged. On the prototype the
    # run tells the operator to hang it; in a dry run the simulated drivers then hold the
    # tensions that hold the commanded pose with it (statics).
    payload_kg: list[float] = field(
        default_factory=list,
        metadata=domain(Range(low=0.0, high=MAX_END_MASS_KG, unit="kg", at_most_one=True)),
    )


def _home_first(name: str, steps: object, params: "Params") -> None:
    """Only the first step homes, a homing step commands nothing else, there is a
    pre-tension to tension the cables to, and a stop and slack to find (the prototype, or
    the twin)."""
    for index, step in enumerate(steps):  # type: ignore[attr-defined]
        if not step.home:
            continue
        if not params.station.pretension_N > 0.0:
            raise InputError(
                f"{name}[{index}].home tensions every cable to station.pretension_N ="
                f" {params.station.pretension_N:g} N: it needs one > 0"
            )
        tolerance = params.lab.homing.tension_tolerance_N
        if not tolerance < 0.5 * params.station.pretension_N:
            raise InputError(
                f"lab.homing.tension_tolerance_N = {tolerance:g} N: homing needs it below half"
                f" station.pretension_N ({0.5 * params.station.pretension_N:g} N), or a slack"
                " cable would pass for a taut one"
            )
        bus = params.hardware.bus
        if isinstance(bus, SimulatedDrivers) and bus.physics != "plant":
            raise InputError(
                f"{name}[{index}].home needs the prototype or the twin (hardware.bus"
                " physics: plant): the quasi-static drivers have no stop or slack to find"
            )
        if index:
            raise InputError(
                f"{name}[{index}].home: only the first step can home (the arm is homed"
                " before it moves)"
            )
        given = [
            key
            for key in ("radius_m", "segment_targets_rad", "end_target_m", "payload_kg")
            if getattr(step, key)
        ]
        if given:
            raise InputError(
                f"{name}[0] homes and sets {', '.join(given)}: a homing step commands"
                " nothing else (give them in the next step)"
            )


@dataclass
class HomingParams:
    """The homing of a lab step ``home`` (``systems.homing``)."""

    # Fastest a cable's pay-out moves while it is reeled in to the pre-tension [m/s].
    # Assumed: 5 mm/s, 4 s for 20 mm of slack.
    cable_speed_m_per_s: float = field(
        default=0.005,
        metadata=domain(
            Range(
                low=0.0,
                high=lambda p: p.hardware.cable_speed_limit_m_per_s,
                unit="m/s",
                low_open=True,
                hint="up to hardware.cable_speed_limit_m_per_s",
            )
        ),
    )
    # The cables have settled when, over the last settle_s, every one's mean tension (from
    # its current) is within this of station.pretension_N [N], below half of it. Assumed:
    # 0.3 N, about two mA of a cable motor's current at the data sheet's torque constant.
    tension_tolerance_N: float = field(default=0.3, metadata=domain(positive("N")))
    # The window the settled tensions and pay-outs are averaged over [s]. Assumed: 0.5 s.
    settle_s: float = field(
        default=0.5, metadata=domain(Range(low=0.0, high=10.0, unit="s", low_open=True))
    )
    # The screw motor's current that marks the closed stop (with the rod not turning)
    # [A]; its driver caps the current at station.drive_current_limit_A. Assumed: 1 A.
    screw_stop_current_A: float = field(
        default=1.0,
        metadata=domain(
            Range(
                low=lambda p: p.screw.motor.no_load_current_A,
                high=lambda p: p.station.drive_current_limit_A,
                unit="A",
                low_open=True,
                high_open=True,
                hint="above screw.motor.no_load_current_A, below station.drive_current_limit_A",
            )
        ),
    )
    # The longest the homing may take; beyond it is a fault [s]. Assumed: 120 s (the
    # screw's whole range takes 40 s each way at the defaults).
    timeout_s: float = field(
        default=120.0, metadata=domain(Range(low=0.0, high=MAX_DURATION_S, unit="s", low_open=True))
    )


@dataclass
class LabParams:
    """A scripted experiment on the prototype."""

    # The steps in order; empty: the paper's load test (Section V.B): 200 g at 32 mm, then
    # the screw opens to 46 mm with 500 g, then to 58 mm with 1000 g, 42 s in all.
    steps: list[LabStep] = field(default_factory=list, metadata=domain(Rule(_home_first)))
    # How a step ``home`` homes.
    homing: HomingParams = field(default_factory=HomingParams)


def lab_steps(params: "Params") -> list[LabStep]:
    """``lab.steps``, or the paper's load test when it is empty (each step long enough
    for the screw to reach its radius and the arm to settle)."""
    if params.lab.steps:
        return list(params.lab.steps)
    return [
        LabStep(duration_s=10.0, radius_m=[0.032], payload_kg=[0.2]),
        LabStep(duration_s=14.0, radius_m=[0.046], payload_kg=[0.5]),
        LabStep(duration_s=18.0, radius_m=[0.058], payload_kg=[1.0]),
    ]
