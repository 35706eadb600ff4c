"""The simulated station's parameters and one simulated run (``vdscsm simulate``).

Note: no ``from __future__ import annotations`` here (Drake's YAML loader reads the field
types).
"""

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from vdscsm_drake.errors import InputError
from vdscsm_drake.params.domains import (
    MAX_DURATION_S,
    MAX_END_MASS_KG,
    EndTarget,
    OneOf,
    Range,
    Rule,
    SegmentBends,
    domain,
    non_negative,
    positive,
)
from vdscsm_drake.params.model_params import operating_range

if TYPE_CHECKING:
    from vdscsm_drake.params.root import Params


def _whole_plant_steps(name: str, period_s: object, params: "Params") -> None:
    """The controller and the drives act on plant steps."""
    step_s = params.station.plant_time_step_s
    steps = period_s / step_s  # type: ignore[operator]
    if not math.isfinite(steps) or abs(steps - round(steps)) > 1e-9 * steps:
        raise InputError(
            f"{name} = {period_s:g} s is not a whole multiple of station.plant_time_step_s ="
            f" {step_s:g} s: the controller and the drives act on plant steps"
        )


@dataclass
class StationParams:
    """The simulated station: the Drake plant, the drives and the controller."""

    # Time step of the discrete MultibodyPlant [s]. Cables and springs are explicit forces
    # (Drake integrates the joint damping implicitly), so the step must keep the cable-held
    # modes stable: ``build_station`` checks it (docs/performance.md). 5 ms: transients
    # within 2 % of a 1 ms run.
    plant_time_step_s: float = field(
        default=0.005, metadata=domain(Range(low=0.0, high=0.01, unit="s", low_open=True))
    )
    # Period of the controller and the drives, the CAN loop [s], a whole multiple of the
    # plant time step. 10 ms (100 Hz), the drivers' recommended command interval.
    control_period_s: float = field(
        default=0.01,
        metadata=domain(
            Range(
                low=lambda p: p.station.plant_time_step_s,
                high=0.05,
                unit="s",
                hint="from the plant time step up to 50 ms",
            ),
            Rule(_whole_plant_steps),
        ),
    )
    # Viscous damping of every universal-joint angle [N m s/rad]. Assumed: 1.0, so that
    # the prototype settles under its heaviest load test within about a second.
    joint_damping_N_m_s_per_rad: float = field(
        default=1.0, metadata=domain(non_negative("N m s/rad"))
    )
    # Viscous damping of a cable along its length [N s/m]. Assumed: 0.
    cable_damping_N_s_per_m: float = field(default=0.0, metadata=domain(non_negative("N s/m")))
    # v_s: spool speed over which a cable's hole friction builds up, s = tanh(v / v_s)
    # (``vdscsm_drake.hole_friction``; only with cables.hole_friction_coefficient > 0)
    # [m/s]. Assumed: 0.01 mm/s, well below the pay-out rates of slow moves (0.1 mm/s).
    cable_friction_speed_m_per_s: float = field(default=1e-5, metadata=domain(positive("m/s")))
    # What the simulated station's controller reads its joint state from: "plant", the
    # simulation's true state; "encoders", the prototype's estimates (``EncoderEstimates``:
    # blind to the springs' sag) of the drives' measurements, through the host's path as
    # on the prototype and the digital twin (``PrototypeHostPath``: the pay-out ramp and
    # the feedback of the previous cycle).
    controller_feedback: str = field(default="plant", metadata=domain(OneOf(("plant", "encoders"))))
    # What the controller holds: "segment_bends", each segment's mean bend (input
    # ``segment_targets``, a PI loop through the cable model); "end_position", the end
    # point (input ``end_target``: the loaded equilibrium of statics-constrained IK as
    # feedforward and an integral of the end error as feedback, ``vdscsm_drake.end_hold``).
    control_target: str = field(
        default="segment_bends", metadata=domain(OneOf(("segment_bends", "end_position")))
    )
    # Tension the controller keeps in every cable on top of what holds the pose [N]; in
    # the end-position mode, the least tension of every cable of the held pose.
    # Assumed: 5 N, enough to keep every cable taut in the straight pose.
    pretension_N: float = field(default=5.0, metadata=domain(non_negative("N")))
    # Integral gain of the end-position loop: target correction per end error [1/s].
    # Assumed: 2 /s: its time constant, 0.5 s, is slower than the arm settles (0.2-0.5 s)
    # and as slow as the payload estimate (payload_filter_time_constant_s).
    end_ki_per_s: float = field(default=2.0, metadata=domain(non_negative("1/s")))
    # Time constant of the payload estimate's low-pass filter [s]. Assumed: 0.5 s. The
    # estimate feeds the end-position mode's feedforward, which moves the arm, whose
    # motion moves the currents: at 32 mm with 200 g a 0.2 s filter oscillates by 20 mm.
    payload_filter_time_constant_s: float = field(default=0.5, metadata=domain(positive("s")))
    # Proportional gain of the segment-angle loop at segment_gain_radius_m [-]. Assumed.
    segment_kp: float = field(default=0.5, metadata=domain(non_negative()))
    # Integral gain of the segment-angle loop at segment_gain_radius_m [1/s]. Assumed.
    segment_ki_per_s: float = field(default=4.0, metadata=domain(non_negative("1/s")))
    # How the segment loop's gains follow the radius r: "stiffness", both scaled by
    # sqrt(k(r) / k(r_g)), k the least stiffness of the straight held arm (eq. 19: its
    # spring-held bending mode, which grows with r_c^2), so that the loop's bandwidth
    # follows that mode's natural frequency; "fixed", the gains as given at every radius.
    segment_gain_schedule: str = field(
        default="stiffness", metadata=domain(OneOf(("stiffness", "fixed")))
    )
    # r_g: the radius at which segment_kp and segment_ki_per_s hold as given [m].
    # Assumed: 45 mm, the middle of the range (the gains were tuned at 40-46 mm).
    segment_gain_radius_m: float = field(default=0.045, metadata=domain(operating_range()))
    # Stiffness and damping of the drives' position loops, at the spool [N m/rad] and
    # [N m s/rad]. Assumed: stiff against a cable (E A / u r_s^2 = 1.0-1.5 N m/rad).
    drive_stiffness_N_m_per_rad: float = field(default=100.0, metadata=domain(positive("N m/rad")))
    drive_damping_N_m_s_per_rad: float = field(
        default=2.0, metadata=domain(non_negative("N m s/rad"))
    )
    # Current limit of the drives [A]. Assumed: 1.5 A, above the DCX22S's 0.869 A rated
    # current for peaks, below its 6.51 A stall current.
    drive_current_limit_A: float = field(default=1.5, metadata=domain(positive("A")))
    # Gain of the radius loop: rod speed per rod-angle error [1/s]. Assumed.
    radius_gain_per_s: float = field(default=5.0, metadata=domain(positive("1/s")))
    # Mass hung at the end by default [kg]. Assumed: 0.2 kg (the paper's lightest).
    payload_kg: float = field(
        default=0.2, metadata=domain(Range(low=0.0, high=MAX_END_MASS_KG, unit="kg"))
    )


@dataclass
class SimulationParams:
    """One simulated run (``vdscsm simulate``)."""

    # Simulated time [s].
    duration_s: float = field(
        default=2.0, metadata=domain(Range(low=0.0, high=MAX_DURATION_S, unit="s", low_open=True))
    )
    # Segment bend targets [phi_1, psi_1, ..., phi_m, psi_m] [rad], each within the joint
    # limit; empty for the straight (horizontal) arm.
    segment_targets_rad: list[float] = field(default_factory=list, metadata=domain(SegmentBends()))
    # End target [x, y, z] in the arm frame [m] for station.control_target
    # "end_position"; empty for the horizontal hold (``end_hold.horizontal_end_target_m``).
    end_target_m: list[float] = field(default_factory=list, metadata=domain(EndTarget()))
    # Radius the screw is driven to [m]; empty for unit.radius_m.
    radius_target_m: list[float] = field(
        default_factory=list, metadata=domain(operating_range(at_most_one=True))
    )
