"""A scripted experiment on the prototype (``vdscsm lab``).

Note: no ``from __future__ import annotations`` here (Drake's YAML loader reads the field
types).
"""

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from vdscsm_drake.params.domains import (
    MAX_DURATION_S,
    MAX_END_MASS_KG,
    EndTarget,
    Range,
    SegmentBends,
    domain,
)
from vdscsm_drake.params.model_params import operating_range

if TYPE_CHECKING:
    from vdscsm_drake.params.root import Params


@dataclass
class LabStep:
    """One step of a lab run: new commands, then a recorded wait."""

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


@dataclass
class LabParams:
    """A scripted experiment on the prototype."""

    # The steps in order; empty: the paper's load test (Section V.B): 200 g at 32 mm, then
    # the screw opens to 46 mm with 500 g, then to 58 mm with 1000 g, 42 s in all.
    steps: list[LabStep] = field(default_factory=list)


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
