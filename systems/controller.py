"""``ArmController``: segment-bend and radius targets in, cable pay-outs and screw speed out.

Every ``period_s`` (the CAN loop, 100 Hz by default):

- the measured bend of segment s is the mean of its two joints' (phi, psi);
- the commanded bend is target + K_p e + K_i integral(e), e = target - measured, within
  the joint limit: the integral takes up the sag that gravity and loads cause, so a held
  segment ends at its target (its two joints may still differ: the arm has 3m cables for
  4m angles, and the springs alone hold the difference);
- the pay-out targets are the cables' lengths at that bend (equal in a segment's two
  joints, eq. 3-5 at the measured radius), shortened by the stretch of the pre-tension:
  u = L / (1 + T_pre / E A), pay-out = u - straight length;
- the screw: the rod angle that gives the radius target, against the one of the measured
  radius; the rod speed is the radius gain times their difference, and the motor speed
  that, within the screw motor's rated speed.

Holding: while the context's ``holding`` parameter (``set_holding``) is on, the
controller keeps its last pay-out targets and stops the screw, so the drives hold the
spools where they are (the eq. (23) stiffness measurement loads an arm held this way).

Outputs are discrete state groups (the integral is a third), so the controller adds no
feedthrough (a command acts one period after the measurement it answers, as over CAN). The
segment loop and the pay-outs are one compiled call per period (``_segment_loop_into``).

Ports:
- input ``segment_targets`` (2m) [rad]: [phi_1, psi_1, ..., phi_m, psi_m];
- input ``radius_target`` (1) [m];
- input ``joint_state`` (8m): the model's [q; v] (measured);
- input ``radius`` (1) [m] (measured);
- output ``payout_targets`` (3m) [m]; output ``screw_motor_speed`` (1) [rad/s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiscreteValues,
    LeafSystem,
    ValueProducer,
)

from systems.warm_up import warm_up
from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import (
    equal_bend_matrix,
    payouts_at_bends_into,
    spool_payouts_m,
    straight_cable_lengths_m,
)
from vdscsm_drake.compiled import kernel
from vdscsm_drake.params import Params
from vdscsm_drake.screw_mechanism import ScrewMechanism


@dataclass
class _RodAngles:
    """The screw's rod angles [rad] at the last radius target and measured radius [m]
    (NaN until the first evaluation)."""

    target_radius_m: float = math.nan
    target_rad: float = math.nan
    radius_m: float = math.nan
    measured_rad: float = math.nan


class ArmController(LeafSystem):
    """Segment-angle PI through the cable model, and the radius loop of the screw."""

    def __init__(self, *, params: Params, period_s: float, initial_radius_m: float) -> None:
        super().__init__()
        arm = self._arm = Arm.from_params(params)
        self._screw = ScrewMechanism.from_params(params)
        self._gear_ratio = float(self._screw.motor_gear_ratio)
        station = params.station
        self._pretension = station.pretension_N
        self._speed_limit = params.screw.motor.rated_speed_rad_per_s
        self._radius_gain = station.radius_gain_per_s
        ki = station.segment_ki_per_s
        # _segment_loop_into's arguments after the measured radius's hole radius, up to
        # its outputs: the period, the gains and limits (the integral never asks for more
        # than the joint limit on its own), the pre-tension, the segment bends of q
        # (half S^T) and the pose of the bends (S), the straight lengths and the arm.
        equal_bend = equal_bend_matrix(arm=arm)
        self._loop_constants = (
            float(period_s),
            float(station.segment_kp),
            float(ki),
            float(arm.joint_limit_rad / max(ki, 1e-12)),
            float(arm.joint_limit_rad),
            float(self._pretension),
            np.ascontiguousarray(0.5 * equal_bend.T),
            equal_bend,
            straight_cable_lengths_m(arm=arm),
            arm.constants,
        )
        bends = 2 * arm.num_segments  # [phi_s, psi_s] per segment
        initial = self.payouts_m_for(np.zeros(bends), radius_m=initial_radius_m)
        integral = self.DeclareDiscreteState(bends)  # of the segment error [rad s]
        payout_targets = self.DeclareDiscreteState(initial)  # [m]
        motor_speed = self.DeclareDiscreteState(1)  # of the screw [rad/s]
        self._groups = [int(group) for group in (integral, payout_targets, motor_speed)]
        self._holding = self.DeclareNumericParameter(BasicVector([0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._Update)
        self.segment_targets = self.DeclareVectorInputPort("segment_targets", bends)
        self.radius_target = self.DeclareVectorInputPort("radius_target", 1)
        self.joint_state = self.DeclareVectorInputPort("joint_state", 2 * arm.num_angles)
        self.radius = self.DeclareVectorInputPort("radius", 1)
        self._rod_angles = self.DeclareCacheEntry(
            "rod angles of the radius target and of the measured radius",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(_RodAngles()), calc=self._CalcRodAngles
            ),
            {self.radius_target.ticket(), self.radius.ticket()},
        )
        self.payout_targets = self.DeclareStateOutputPort("payout_targets", payout_targets)
        self.screw_motor_speed = self.DeclareStateOutputPort("screw_motor_speed", motor_speed)
        warm_up(
            self,
            inputs={
                "segment_targets": np.zeros(bends),
                "radius_target": [initial_radius_m],
                "joint_state": np.zeros(2 * arm.num_angles),
                "radius": [initial_radius_m],
            },
        )

    def set_holding(self, context: Context, *, holding: bool) -> None:
        """Holds (True) or releases (False) the spools and the screw in this context."""
        context.get_mutable_numeric_parameter(self._holding).SetAtIndex(0, float(holding))

    def payouts_m_for(self, segment_bends_rad: np.ndarray, *, radius_m: float) -> np.ndarray:
        """The pay-outs that pose the arm at these segment bends with the pre-tension [m]."""
        return spool_payouts_m(
            segment_bends_rad=segment_bends_rad,
            radius_m=radius_m,
            pretension_N=self._pretension,
            arm=self._arm,
        )

    def _CalcRodAngles(self, context: Context, value: AbstractValue) -> None:
        """Each rod angle anew only where its radius changed (it rarely does)."""
        angles: _RodAngles = value.get_mutable_value()
        screw = self._screw
        target = float(self.radius_target.Eval(context)[0])
        if target != angles.target_radius_m:
            angles.target_rad = float(screw.rod_angle_for_radius_rad(radius_m=target))
            angles.target_radius_m = target
        radius = float(self.radius.Eval(context)[0])
        if radius != angles.radius_m:
            angles.measured_rad = float(screw.rod_angle_for_radius_rad(radius_m=radius))
            angles.radius_m = radius

    def _Update(self, context: Context, discrete: DiscreteValues) -> None:
        """One period: on entry ``discrete`` holds the current state, updated in place."""
        integral, payout_targets, motor_speed = (
            discrete.get_mutable_value(group) for group in self._groups
        )
        if context.get_numeric_parameter(self._holding).GetAtIndex(0):
            motor_speed[0] = 0.0
            return
        angles: _RodAngles = self._rod_angles.Eval(context)
        rod_speed = self._radius_gain * (angles.target_rad - angles.measured_rad)
        limit = self._speed_limit
        motor_speed[0] = min(max(rod_speed * self._gear_ratio, -limit), limit)
        _segment_loop_into(
            self.segment_targets.Eval(context),
            self.joint_state.Eval(context),
            self._arm.hole_radius_m(radius_m=angles.radius_m),
            *self._loop_constants,
            integral,
            payout_targets,
        )


@kernel
def _segment_loop_into(
    target,
    joint_state,
    hole_radius,
    period,
    kp,
    ki,
    integral_limit,
    joint_limit,
    pretension,
    segment_of_q,
    equal_bend,
    straight_lengths,
    arm_fields,
    integral,
    payout_targets,
):
    """One period of the segment loop, in place: the integral (2m) and the pay-out targets
    (3m) of the commanded bends, from the targets (2m) and the model's [q; v] (8m).

    Bend b = [phi_s, psi_s][k] of segment s: measured as the mean of its two joints' angle
    k (``segment_of_q``, half S^T); e = target - measured; integral <- clip(integral + h e,
    +-integral_limit); command = clip(target + K_p e + K_i integral, +-joint_limit). The
    pay-outs pose the arm at the commanded bends with the pre-tension
    (``cables.payouts_at_bends_into``) at hole radius r_c.
    """
    measured = segment_of_q @ joint_state[: segment_of_q.shape[1]]
    command = np.empty(target.shape[0])
    for b in range(target.shape[0]):
        error = target[b] - measured[b]
        integral[b] = min(max(integral[b] + period * error, -integral_limit), integral_limit)
        command[b] = min(max(target[b] + kp * error + ki * integral[b], -joint_limit), joint_limit)
    payouts_at_bends_into(
        command, hole_radius, pretension, equal_bend, straight_lengths, arm_fields, payout_targets
    )
