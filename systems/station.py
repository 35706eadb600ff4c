"""``build_station``: the arm, its drives and its controller as one Drake diagram.

Modelled on ``MakeHardwareStation`` of RussTedrake/manipulation: one factory, the same
exported ports whether the station simulates the arm (``prototype=False``) or drives the
prototype over CAN (``prototype=True``: ``systems.hardware.ArmHardware`` in place of the
plant, drives and screw, and ``systems.encoder_estimates.EncoderEstimates`` for what the
prototype cannot measure). A controller or test written against these ports runs on either.

Exported ports (SI, model order: q = [phi_1, psi_1, phi_2, psi_2, ...]). The names are
neutral: the last column says where each value comes from on the prototype build (on the
simulated build every output is the simulation's own value):

=========================  =====  ==========================================  ==========
port                       size   meaning                                     hardware
=========================  =====  ==========================================  ==========
``segment_targets``  (in)  2m     bend of each segment [phi_s, psi_s] [rad]
``radius_target``    (in)  1      corner-block radius to drive the screw to
                                  [m]
``joint_state``            8m     [q; v] [rad, rad/s]                         estimated
``radius_measured``        1      corner-block radius [m]                     encoder
``cable_tensions``         3m     [N]                                         estimated
``spool_payouts_measured`` 3m     cable released from each spool [m]          encoders
``motor_currents``         3m+1   the cable motors' coil currents, then the   drivers
                                  screw motor's [A]
``end_position``           3      the end point in the arm frame [m]          estimated
=========================  =====  ==========================================  ==========

The estimates come from the encoders and currents (``EncoderEstimates``; the sag of the
springs under a load is invisible to the encoders). The prototype build
(``prototype=True``) opens the bus of ``params.hardware.bus`` (or uses the ``interface``
given), runs the start-up and keeps motion disabled until
``station.interface.enable_motion()``. Run it under a Simulator at real-time rate 1, and
close it (``station.interface.close()``) on every exit path.

Rates: the plant steps every ``station.plant_time_step_s``, and the cables and springs
are evaluated once per plant step, together in one compiled call; the controller, the
drives and the screw run every ``station.control_period_s`` (the CAN loop). The plant step
is checked against ``stable_time_step_s`` when the station is built.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform
from pydrake.systems.framework import (
    BasicVector,
    Context,
    Diagram,
    DiagramBuilder,
    LeafSystem,
    OutputPort,
)
from pydrake.systems.primitives import MatrixGain, Multiplexer

from systems.cable_actuation import CableActuation
from systems.cable_drives import CableDrives
from systems.controller import ArmController
from systems.encoder_estimates import EncoderEstimates
from systems.hardware import ArmHardware, HardwareInterface, open_hardware
from systems.variable_diameter_screw import VariableDiameterScrew
from vdscsm_drake.cable_drive_model import CableDriveModel
from vdscsm_drake.errors import InputError
from vdscsm_drake.params import Params
from vdscsm_drake.plant import ArmPlant, add_arm_plant, stable_time_step_s
from vdscsm_drake.screw_mechanism import ScrewMechanism

INPUT_PORTS = ("segment_targets", "radius_target")
OUTPUT_PORTS = (
    "joint_state",
    "radius_measured",
    "cable_tensions",
    "spool_payouts_measured",
    "motor_currents",
    "end_position",
)
# The plant step may use this fraction of the longest stable step at most (the linear
# analysis holds near the straight pose; poses and tensions move it).
_STABILITY_MARGIN = 0.8
# Motor speed below which the screw motor counts as stopped [rad/s] (0.01 rpm: what is left
# of the radius loop's command at its target is round-off).
_SCREW_TURNING_RAD_PER_S = 1e-3


@dataclass(frozen=True)
class Station:
    """The diagram and handles on its parts (for experiments and tests)."""

    diagram: Diagram
    arm_plant: ArmPlant | None  # None on the prototype build
    controller: ArmController
    interface: HardwareInterface | None = None  # the prototype's CAN interface, or None
    arm_hardware: ArmHardware | None = None  # the system that talks to it, or None

    def plant_context(self, root: Context) -> Context:
        """The plant's context inside a context of the station's diagram."""
        return self.arm_plant.plant.GetMyMutableContextFromRoot(root)

    def controller_context(self, root: Context) -> Context:
        """The controller's context inside a context of the station's diagram."""
        return self.controller.GetMyMutableContextFromRoot(root)


def build_station(
    params: Params,
    *,
    meshcat: Meshcat | None = None,
    prototype: bool = False,
    interface: HardwareInterface | None = None,
) -> Station:
    """The station for ``params``; with ``meshcat``, drawn there as it runs.

    ``prototype``: the prototype over CAN instead of the simulated arm, through
    ``interface`` (connected, from ``systems.hardware.open_hardware``) or, when None, one
    opened here for ``params.hardware``.
    """
    if interface is not None and not prototype:
        raise ValueError("build_station: an interface is only used with prototype=True")
    builder = DiagramBuilder()
    controller = builder.AddNamedSystem(
        "controller",
        ArmController(
            params=params,
            period_s=params.station.control_period_s,
            initial_radius_m=params.unit.radius_m,
        ),
    )
    if prototype:
        if meshcat is not None:
            raise ValueError("build_station: meshcat draws the simulated arm (prototype=False)")
        if interface is not None:
            return _hardware_station(builder, controller, params, interface)
        opened = open_hardware(params)
        try:
            return _hardware_station(builder, controller, params, opened)
        except BaseException:
            opened.close()  # hold and reset the drivers it started
            raise
    station = params.station
    radius0 = params.unit.radius_m
    arm_plant = add_arm_plant(builder, params=params, time_step_s=station.plant_time_step_s)
    arm, plant = arm_plant.arm, arm_plant.plant
    _check_time_step(arm_plant, params)
    P = arm_plant.model_to_plant
    to_model = builder.AddNamedSystem("to_model_order", MatrixGain(np.kron(np.eye(2), P.T)))
    screw = builder.AddNamedSystem(
        "screw",
        VariableDiameterScrew(
            screw=ScrewMechanism.from_params(params),
            initial_radius_m=radius0,
            period_s=station.control_period_s,
        ),
    )
    initial_payouts = controller.payouts_m_for(np.zeros(2 * arm.num_segments), radius_m=radius0)
    drives = builder.AddNamedSystem(
        "drives",
        CableDrives(
            model=CableDriveModel.from_params(params),
            initial_payouts_m=initial_payouts,
            period_s=station.control_period_s,
        ),
    )
    cables = builder.AddNamedSystem(
        "cables", CableActuation(arm=arm, damping_N_s_per_m=station.cable_damping_N_s_per_m)
    )
    currents = builder.AddNamedSystem("currents", Multiplexer([arm.num_cables, 1]))
    screw_current = builder.AddNamedSystem(
        "screw_current", _ScrewCurrent(no_load_current_A=params.screw.motor.no_load_current_A)
    )
    end = builder.AddNamedSystem("end_position", _EndPosition(arm_plant=arm_plant))

    state = plant.get_state_output_port()
    builder.Connect(state, to_model.get_input_port())
    builder.Connect(state, cables.plant_state)
    builder.Connect(screw.radius, cables.radius)
    builder.Connect(drives.spool_payouts, cables.spool_payouts)
    builder.Connect(cables.tensions, drives.tensions)
    builder.Connect(cables.generalized_force, plant.get_applied_generalized_force_input_port())
    builder.Connect(controller.payout_targets, drives.payout_targets)
    builder.Connect(controller.screw_motor_speed, screw.motor_speed_command)
    builder.Connect(to_model.get_output_port(), controller.joint_state)
    builder.Connect(screw.radius, controller.radius)
    builder.Connect(controller.screw_motor_speed, screw_current.get_input_port())
    builder.Connect(drives.motor_currents, currents.get_input_port(0))
    builder.Connect(screw_current.get_output_port(), currents.get_input_port(1))
    builder.Connect(plant.get_body_poses_output_port(), end.get_input_port())

    if meshcat is not None:
        from systems.visualization import add_visualization

        add_visualization(
            builder, arm_plant=arm_plant, params=params, meshcat=meshcat, radius=screw.radius
        )
    diagram = _export(
        builder,
        controller,
        joint_state=to_model.get_output_port(),
        radius_measured=screw.radius,
        cable_tensions=cables.tensions,
        spool_payouts_measured=drives.spool_payouts,
        motor_currents=currents.get_output_port(),
        end_position=end.get_output_port(),
    )
    return Station(diagram=diagram, arm_plant=arm_plant, controller=controller)


def _hardware_station(
    builder: DiagramBuilder, controller: ArmController, params: Params, interface: HardwareInterface
) -> Station:
    """The controller on the prototype: ``ArmHardware`` and ``EncoderEstimates``."""
    period = params.station.control_period_s
    hardware = builder.AddNamedSystem(
        "arm_hardware", ArmHardware(interface=interface, period_s=period)
    )
    estimates = builder.AddNamedSystem(
        "estimates", EncoderEstimates(params=params, period_s=period)
    )
    builder.Connect(controller.payout_targets, hardware.payout_targets)
    builder.Connect(controller.screw_motor_speed, hardware.screw_motor_speed)
    builder.Connect(hardware.spool_payouts, estimates.spool_payouts)
    builder.Connect(hardware.motor_currents, estimates.motor_currents)
    builder.Connect(hardware.radius, estimates.radius)
    builder.Connect(estimates.joint_state, controller.joint_state)
    builder.Connect(hardware.radius, controller.radius)
    diagram = _export(
        builder,
        controller,
        joint_state=estimates.joint_state,
        radius_measured=hardware.radius,
        cable_tensions=estimates.cable_tensions,
        spool_payouts_measured=hardware.spool_payouts,
        motor_currents=hardware.motor_currents,
        end_position=estimates.end_position,
    )
    return Station(
        diagram=diagram,
        arm_plant=None,
        controller=controller,
        interface=interface,
        arm_hardware=hardware,
    )


def _export(builder: DiagramBuilder, controller: ArmController, **outputs: OutputPort) -> Diagram:
    """Exports the controller's inputs and ``outputs`` under the station's port names."""
    builder.ExportInput(controller.segment_targets, "segment_targets")
    builder.ExportInput(controller.radius_target, "radius_target")
    assert tuple(outputs) == OUTPUT_PORTS
    for name, port in outputs.items():
        builder.ExportOutput(port, name)
    diagram = builder.Build()
    diagram.set_name("vdscsm_station")
    return diagram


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
    """The screw motor's current: its no-load current while it turns (the model has no load
    on the screw), else zero [A]."""

    def __init__(self, *, no_load_current_A: float) -> None:
        super().__init__()
        self._current = no_load_current_A
        self._motor_speed = self.DeclareVectorInputPort("motor_speed", 1)
        self.DeclareVectorOutputPort("current", 1, self._Calc)

    def _Calc(self, context: Context, output: BasicVector) -> None:
        speed = self._motor_speed.Eval(context)[0]
        turning = abs(speed) > _SCREW_TURNING_RAD_PER_S
        output.SetAtIndex(0, float(np.sign(speed)) * self._current if turning else 0.0)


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
