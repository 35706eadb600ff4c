"""The simulated arm of a station (``add_arm_physics``): the MultibodyPlant of the
universal-joint chain, its cables and springs (``CableActuation``), the cable drives
(``CableDrives``) and the screw (``VariableDiameterScrew``), wired together, with the
commands left open. ``systems.station`` puts the controller in front of it; the digital
twin (``systems.digital_twin``) puts simulated RMDS drivers in front of it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiagramBuilder,
    LeafSystem,
    OutputPort,
)
from pydrake.systems.primitives import MatrixGain, Multiplexer

from systems.cable_actuation import CableActuation
from systems.cable_drives import CableDrives
from systems.variable_diameter_screw import VariableDiameterScrew
from vdscsm_drake.cable_drive_model import CableDriveModel
from vdscsm_drake.cables import spool_payouts_m
from vdscsm_drake.errors import InputError
from vdscsm_drake.params import Params
from vdscsm_drake.plant import ArmPlant, add_arm_plant, stable_time_step_s
from vdscsm_drake.screw_mechanism import ScrewMechanism

# The plant step may use this fraction of the longest stable step at most (the linear
# analysis holds near the straight pose; poses and tensions move it).
_STABILITY_MARGIN = 0.8
# Motor speed below which the screw motor counts as stopped [rad/s] (0.01 rpm: what is left
# of the radius loop's command at its target is round-off).
_SCREW_TURNING_RAD_PER_S = 1e-3


@dataclass(frozen=True)
class ArmPhysics:
    """The simulated arm of a station: the plant, its cables and springs, the cable drives
    and the screw, wired together; its commands come from ``connect_commands``."""

    arm_plant: ArmPlant
    screw: VariableDiameterScrew
    drives: CableDrives
    cables: CableActuation
    screw_current: LeafSystem
    joint_state: OutputPort  # [q; v] in model order (8m)
    motor_currents: OutputPort  # the cable drives' (3m), then the screw motor's (1) [A]
    end_position: OutputPort  # p_WE [m]

    # The radius each root context's units were set for last (with the context itself, so
    # that an id is never taken for another context's).
    _followed: dict[int, tuple[Context, float]] = field(default_factory=dict, compare=False)

    def follow_radius(self, *, root_context: Context) -> None:
        """Sets the units' inertia in ``root_context`` (the root context of the diagram
        this arm is in) for the screw's radius now (``ArmPlant.set_unit_radius``), when it
        moved since the last call with this context. The simulations call it every control
        period (``StationSimulation``, the digital twin): a Drake system cannot change
        another one's parameters, and the plant's inertias are parameters, so a diagram
        run by a Simulator of one's own keeps the inertia it has unless this is called."""
        screw_context = self.screw.GetMyContextFromRoot(root_context)
        radius = float(self.screw.radius.Eval(screw_context)[0])
        last = self._followed.get(id(root_context))
        if last is not None and last[0] is root_context and last[1] == radius:
            return
        plant_context = self.arm_plant.plant.GetMyMutableContextFromRoot(root_context)
        self.arm_plant.set_unit_radius(plant_context, radius_m=radius)
        self._followed[id(root_context)] = (root_context, radius)

    def connect_commands(
        self,
        builder: DiagramBuilder,
        *,
        payout_targets: OutputPort | str,
        screw_motor_speed: OutputPort | str,
    ) -> None:
        """Connects the pay-out targets (3m) [m] and the screw motor's speed (1) [rad/s]:
        output ports, or the names of the diagram's inputs to export them as."""
        for source, inputs in (
            (payout_targets, [self.drives.payout_targets]),
            (
                screw_motor_speed,
                [self.screw.motor_speed_command, self.screw_current.motor_speed],
            ),
        ):
            for k, port in enumerate(inputs):
                if not isinstance(source, str):
                    builder.Connect(source, port)
                elif k == 0:
                    builder.ExportInput(port, source)
                else:
                    builder.ConnectInput(source, port)


def add_arm_physics(builder: DiagramBuilder, *, params: Params) -> ArmPhysics:
    """Adds the simulated arm (straight, at rest, at ``unit.radius_m``, the drives holding
    the pre-tension) to ``builder``; checks the plant step (``stable_time_step_s``)."""
    station = params.station
    radius0 = params.unit.radius_m
    arm_plant = add_arm_plant(builder, params=params, time_step_s=station.plant_time_step_s)
    arm, plant = arm_plant.arm, arm_plant.plant
    _check_time_step(arm_plant, params)
    P = arm_plant.model_to_plant
    to_model = builder.AddNamedSystem("to_model_order", MatrixGain(np.kron(np.eye(2), P.T)))
    mechanism = ScrewMechanism.from_params(params)
    screw = builder.AddNamedSystem(
        "screw",
        VariableDiameterScrew(
            screw=mechanism,
            initial_radius_m=radius0,
            period_s=station.control_period_s,
        ),
    )
    initial_payouts = spool_payouts_m(
        segment_bends_rad=np.zeros(2 * arm.num_segments),
        radius_m=radius0,
        pretension_N=station.pretension_N,
        arm=arm,
    )
    drives = builder.AddNamedSystem(
        "drives",
        CableDrives(
            model=CableDriveModel.from_params(params),
            initial_payouts_m=initial_payouts,
            period_s=station.control_period_s,
        ),
    )
    cables = builder.AddNamedSystem(
        "cables",
        CableActuation(
            arm=arm,
            damping_N_s_per_m=station.cable_damping_N_s_per_m,
            friction_speed_m_per_s=station.cable_friction_speed_m_per_s,
        ),
    )
    currents = builder.AddNamedSystem("currents", Multiplexer([arm.num_cables, 1]))
    screw_current = builder.AddNamedSystem(
        "screw_current",
        _ScrewCurrent(
            no_load_current_A=params.screw.motor.no_load_current_A,
            stall_current_A=station.drive_current_limit_A,
            rod_angle_max_rad=float(mechanism.rod_angle_max_rad),
        ),
    )
    end = builder.AddNamedSystem("end_position", _EndPosition(arm_plant=arm_plant))

    state = plant.get_state_output_port()
    builder.Connect(state, to_model.get_input_port())
    builder.Connect(state, cables.plant_state)
    builder.Connect(screw.radius, cables.radius)
    builder.Connect(drives.spool_payouts, cables.spool_payouts)
    builder.Connect(drives.reel_in_speeds, cables.reel_in_speeds)
    builder.Connect(cables.tensions, drives.tensions)
    builder.Connect(cables.generalized_force, plant.get_applied_generalized_force_input_port())
    builder.Connect(drives.motor_currents, currents.get_input_port(0))
    builder.Connect(screw.rod_angle, screw_current.rod_angle)
    builder.Connect(screw_current.get_output_port(), currents.get_input_port(1))
    builder.Connect(plant.get_body_poses_output_port(), end.get_input_port())
    return ArmPhysics(
        arm_plant=arm_plant,
        screw=screw,
        drives=drives,
        cables=cables,
        screw_current=screw_current,
        joint_state=to_model.get_output_port(),
        motor_currents=currents.get_output_port(),
        end_position=end.get_output_port(),
    )


def _check_time_step(arm_plant: ArmPlant, params: Params) -> None:
    step = params.station.plant_time_step_s
    stable = stable_time_step_s(arm_plant=arm_plant, params=params)
    if step > _STABILITY_MARGIN * stable:
        raise InputError(
            f"station.plant_time_step_s = {step:g} s is too long for this arm: its cable-held"
            f" modes are stable up to {stable:.3g} s (at unit.radius_max_m, with"
            " station.joint_damping_N_m_s_per_rad ="
            f" {params.station.joint_damping_N_m_s_per_rad:g}); use at most"
            f" {_STABILITY_MARGIN * stable:.3g} s or more joint damping"
        )


class _ScrewCurrent(LeafSystem):
    """The screw motor's current [A]: its no-load current while it turns (the model has no
    load on the screw), its driver's current limit while it is commanded to turn against
    one of the mechanism's hard stops (the stalled motor; rod angle 0 is the closed end,
    ``rod_angle_max_rad`` the open one, and a positive speed opens), else zero."""

    def __init__(
        self, *, no_load_current_A: float, stall_current_A: float, rod_angle_max_rad: float
    ) -> None:
        super().__init__()
        self._current, self._stall = no_load_current_A, stall_current_A
        self._rod_angle_max = rod_angle_max_rad
        self.motor_speed = self.DeclareVectorInputPort("motor_speed", 1)
        self.rod_angle = self.DeclareVectorInputPort("rod_angle", 1)
        self.DeclareVectorOutputPort("current", 1, self._Calc)

    def _Calc(self, context: Context, output: BasicVector) -> None:
        speed = self.motor_speed.Eval(context)[0]
        if not abs(speed) > _SCREW_TURNING_RAD_PER_S:
            output.SetAtIndex(0, 0.0)
            return
        rod = self.rod_angle.Eval(context)[0]
        stalled = (speed > 0.0 and rod >= self._rod_angle_max) or (speed < 0.0 and rod <= 0.0)
        output.SetAtIndex(0, float(np.sign(speed)) * (self._stall if stalled else self._current))


class _EndPosition(LeafSystem):
    """The end point p_WE from the plant's body poses: the origin of the payload, which is
    welded to the end frame (what the model's eq. (8)-(10) gives, checked in the tests)."""

    def __init__(self, *, arm_plant: ArmPlant) -> None:
        super().__init__()
        self._body_index = int(arm_plant.payload.index())
        self._body_poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self.DeclareVectorOutputPort("end_position", 3, self._Calc)

    def _Calc(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._body_poses.Eval(context)[self._body_index].translation())
