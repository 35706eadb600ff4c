"""``build_station``: the arm, its drives and its controller as one Drake diagram.

Modelled on ``MakeHardwareStation`` of RussTedrake/manipulation: one factory, the same
exported ports whether the station simulates the arm (``prototype=False``) or drives the
prototype over CAN (``prototype=True``: ``systems.hardware.ArmHardware`` in place of the
plant, drives and screw, and ``systems.statics_estimates.StaticsEstimates`` for what the
prototype cannot measure). A controller or test written against these ports runs on either.
``station.control_target`` chooses what the controller holds (``systems.controller``): the
segment bends (``segment_targets``) or the end point (``end_target``), on both builds.

Exported ports (SI, model order: q = [phi_1, psi_1, phi_2, psi_2, ...]). The names are
neutral: the last column says where each value comes from on the prototype build (on the
simulated build every output is the simulation's own value):

=========================  =====  ==========================================  ==========
port                       size   meaning                                     hardware
=========================  =====  ==========================================  ==========
``segment_targets``  (in)  2m     bend of each segment [phi_s, psi_s] [rad]
``end_target``       (in)  3      the end point to hold, arm frame [m]
``radius_target``    (in)  1      corner-block radius to drive the screw to
                                  [m]
``joint_state``            8m     [q; v] [rad, rad/s]                         estimated
``radius_measured``        1      corner-block radius [m]                     encoder
``cable_tensions``         3m     [N]                                         estimated
``spool_payouts_measured`` 3m     cable released from each spool [m]          encoders
``motor_currents``         3m+1   the cable motors' coil currents, then the   drivers
                                  screw motor's [A]
``end_position``           3      the end point in the arm frame [m]          estimated
``end_target_status``      -      ``controller.EndTargetStatus``: the held
                                  end target, a refused one and the reason
=========================  =====  ==========================================  ==========

Where the station has estimates (the prototype build always; the simulated build with
``station.controller_feedback`` "encoders" or in the end-position mode) it also exports
``payload_estimate`` (1) [kg] and the optional input ``end_position_measured`` (4) [x, y,
z [m], fresh 0/1] of an external measurement (on the prototype build with
``hardware.motion_capture_csv``, a replay of that file is connected to it instead,
``systems.motion_capture_replay``).

The estimates come from the encoders and currents (``StaticsEstimates``: the pose by
forward statics of the measured pay-outs under the estimated payload, so the sag of the
springs under a load is seen as far as the model holds; the payload from the cable motors'
currents).
On the simulated build in the end-position mode the controller reads the payload there
and, with feedback "plant", the end position from the plant. The prototype build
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
from pathlib import Path

from pydrake.geometry import Meshcat
from pydrake.systems.framework import (
    Context,
    Diagram,
    DiagramBuilder,
    OutputPort,
)
from pydrake.systems.primitives import Demultiplexer

from systems.arm_physics import ArmPhysics, add_arm_physics
from systems.controller import ArmController
from systems.hardware import ArmHardware, HardwareInterface, open_hardware
from systems.motion_capture_replay import MotionCaptureReplay, read_motion_capture
from systems.prototype_host_path import PrototypeHostPath
from systems.statics_estimates import StaticsEstimates
from vdscsm_drake.params import Params
from vdscsm_drake.plant import ArmPlant

INPUT_PORTS = ("segment_targets", "end_target", "radius_target")
OUTPUT_PORTS = (
    "joint_state",
    "radius_measured",
    "cable_tensions",
    "spool_payouts_measured",
    "motor_currents",
    "end_position",
)


@dataclass(frozen=True)
class Station:
    """The diagram and handles on its parts (for experiments and tests)."""

    diagram: Diagram
    arm_plant: ArmPlant | None  # None on the prototype build
    controller: ArmController
    interface: HardwareInterface | None = None  # the prototype's CAN interface, or None
    arm_hardware: ArmHardware | None = None  # the system that talks to it, or None
    # The estimates from the drives' measurements, where the station has them (the
    # prototype build, the "encoders" feedback, the end-position mode), or None.
    estimates: StaticsEstimates | None = None
    physics: ArmPhysics | None = None  # the simulated arm, None on the prototype build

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
    physics = add_arm_physics(builder, params=params)
    arm_plant, screw = physics.arm_plant, physics.screw
    payout_targets = controller.payout_targets
    station = params.station
    estimates = None
    if station.controller_feedback == "encoders":
        host = builder.AddNamedSystem(
            "prototype_host_path",
            PrototypeHostPath(
                initial_payouts_m=physics.drives.payouts(physics.drives.CreateDefaultContext()),
                initial_radius_m=params.unit.radius_m,
                cable_speed_limit_m_per_s=params.hardware.cable_speed_limit_m_per_s,
                period_s=station.control_period_s,
            ),
        )
        builder.Connect(controller.payout_targets, host.payout_targets)
        builder.Connect(physics.drives.spool_payouts, host.spool_payouts_in)
        builder.Connect(physics.drives.motor_currents, host.cable_currents_in)
        builder.Connect(screw.radius, host.radius_in)
        payout_targets = host.payout_references
        estimates = _add_estimates(
            builder,
            params,
            spool_payouts=host.spool_payouts,
            cable_currents=host.cable_currents,
            radius=host.radius,
        )
        builder.Connect(estimates.joint_state, controller.joint_state)
    else:
        builder.Connect(physics.joint_state, controller.joint_state)
        if station.control_target == "end_position":
            estimates = _add_estimates(
                builder,
                params,
                spool_payouts=physics.drives.spool_payouts,
                cable_currents=physics.drives.motor_currents,
                radius=screw.radius,
            )
    if estimates is not None:
        _connect_end_inputs(
            builder,
            controller,
            estimates,
            end_position=(physics.end_position if station.controller_feedback == "plant" else None),
        )
    physics.connect_commands(
        builder, payout_targets=payout_targets, screw_motor_speed=controller.screw_motor_speed
    )
    builder.Connect(screw.radius, controller.radius)

    if meshcat is not None:
        from systems.visualization import add_visualization

        add_visualization(
            builder, arm_plant=arm_plant, params=params, meshcat=meshcat, radius=screw.radius
        )
    diagram = _export(
        builder,
        controller,
        estimates,
        joint_state=physics.joint_state,
        radius_measured=screw.radius,
        cable_tensions=physics.cables.tensions,
        spool_payouts_measured=physics.drives.spool_payouts,
        motor_currents=physics.motor_currents,
        end_position=physics.end_position,
    )
    return Station(
        diagram=diagram,
        arm_plant=arm_plant,
        controller=controller,
        estimates=estimates,
        physics=physics,
    )


def _hardware_station(
    builder: DiagramBuilder, controller: ArmController, params: Params, interface: HardwareInterface
) -> Station:
    """The controller on the prototype: ``ArmHardware`` and ``StaticsEstimates``."""
    period = params.station.control_period_s
    hardware = builder.AddNamedSystem(
        "arm_hardware", ArmHardware(interface=interface, period_s=period)
    )
    # The cable motors' currents of the drivers' (3m + 1), for the estimates.
    currents = builder.AddNamedSystem(
        "measured_currents", Demultiplexer([hardware.spool_payouts.size(), 1])
    )
    builder.Connect(hardware.motor_currents, currents.get_input_port())
    estimates = _add_estimates(
        builder,
        params,
        spool_payouts=hardware.spool_payouts,
        cable_currents=currents.get_output_port(0),
        radius=hardware.radius,
    )
    builder.Connect(controller.payout_targets, hardware.payout_targets)
    builder.Connect(controller.screw_motor_speed, hardware.screw_motor_speed)
    builder.Connect(estimates.estimate_converged, hardware.estimate_converged)
    if params.hardware.motion_capture_csv:
        replay = builder.AddNamedSystem(
            "motion_capture",
            MotionCaptureReplay(
                samples=read_motion_capture(
                    path=Path(params.hardware.motion_capture_csv),
                    name="hardware.motion_capture_csv",
                ),
                max_age_s=params.hardware.motion_capture_max_age_s,
            ),
        )
        builder.Connect(replay.end_position_measured, estimates.end_position_measured)
    builder.Connect(estimates.joint_state, controller.joint_state)
    _connect_end_inputs(builder, controller, estimates, end_position=None)
    builder.Connect(hardware.radius, controller.radius)
    diagram = _export(
        builder,
        controller,
        estimates,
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
        estimates=estimates,
    )


def _add_estimates(
    builder: DiagramBuilder,
    params: Params,
    *,
    spool_payouts: OutputPort,
    cable_currents: OutputPort,
    radius: OutputPort,
) -> StaticsEstimates:
    """The estimates from the drives' measurements (``StaticsEstimates``)."""
    estimates = builder.AddNamedSystem(
        "estimates", StaticsEstimates(params=params, period_s=params.station.control_period_s)
    )
    builder.Connect(spool_payouts, estimates.spool_payouts)
    builder.Connect(cable_currents, estimates.cable_currents)
    builder.Connect(radius, estimates.radius)
    return estimates


def _connect_end_inputs(
    builder: DiagramBuilder,
    controller: ArmController,
    estimates: StaticsEstimates,
    *,
    end_position: OutputPort | None,
) -> None:
    """The end mode's inputs: the payload and the convergence of the estimates, and the end
    position from ``end_position`` (the plant's) or, when None, from the estimates."""
    builder.Connect(estimates.payload, controller.payload)
    builder.Connect(estimates.estimate_converged, controller.estimate_converged)
    builder.Connect(end_position or estimates.end_position, controller.end_position)


def _export(
    builder: DiagramBuilder,
    controller: ArmController,
    estimates: StaticsEstimates | None,
    **outputs: OutputPort,
) -> Diagram:
    """Exports the controller's inputs and status, ``outputs`` under the station's port
    names and, where there are estimates, their payload and their optional input of a
    measured end position."""
    builder.ExportInput(controller.segment_targets, "segment_targets")
    builder.ExportInput(controller.end_target, "end_target")
    builder.ExportInput(controller.radius_target, "radius_target")
    assert tuple(outputs) == OUTPUT_PORTS
    for name, port in outputs.items():
        builder.ExportOutput(port, name)
    builder.ExportOutput(controller.end_target_status, "end_target_status")
    if estimates is not None:
        if not builder.IsConnectedOrExported(estimates.end_position_measured):
            builder.ExportInput(estimates.end_position_measured, "end_position_measured")
        builder.ExportOutput(estimates.payload, "payload_estimate")
    diagram = builder.Build()
    diagram.set_name("vdscsm_station")
    return diagram
