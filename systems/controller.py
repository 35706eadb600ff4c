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

Outputs come from the discrete state, so the controller adds no feedthrough (a command
acts one period after the measurement it answers, as over CAN).

Ports:
- input ``segment_targets`` (2m) [rad]: [phi_1, psi_1, ..., phi_m, psi_m];
- input ``radius_target`` (1) [m];
- input ``joint_state`` (8m): the model's [q; v] (measured);
- input ``radius`` (1) [m] (measured);
- output ``payout_targets`` (3m) [m]; output ``screw_motor_speed`` (1) [rad/s].
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import equal_bend_matrix, spool_payouts_m
from vdscsm_drake.params import Params
from vdscsm_drake.screw_mechanism import ScrewMechanism


class ArmController(LeafSystem):
    """Segment-angle PI through the cable model, and the radius loop of the screw."""

    def __init__(self, *, params: Params, period_s: float, initial_radius_m: float) -> None:
        super().__init__()
        arm = self._arm = Arm.from_params(params)
        self._screw = ScrewMechanism.from_params(params)
        self._period = period_s
        station = params.station
        self._kp, self._ki = station.segment_kp, station.segment_ki_per_s
        # The integral never asks for more than the joint limit on its own.
        self._integral_limit = arm.joint_limit_rad / max(self._ki, 1e-12)
        self._pretension = station.pretension_N
        self._speed_limit = params.screw.motor.rated_speed_rad_per_s
        self._radius_gain = station.radius_gain_per_s
        self._mean = 0.5 * equal_bend_matrix(arm=arm).T  # segment bends: the joints' mean
        self._num_bends = bends = 2 * arm.num_segments  # [phi_s, psi_s] per segment
        initial = self.payouts_m_for(np.zeros(bends), radius_m=initial_radius_m)
        # [integral of the segment error [rad s]; pay-out targets [m]; screw motor speed]
        self._state = self.DeclareDiscreteState(np.concatenate([np.zeros(bends), initial, [0.0]]))
        self._holding = self.DeclareNumericParameter(BasicVector([0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._Update)
        self.segment_targets = self.DeclareVectorInputPort("segment_targets", bends)
        self.radius_target = self.DeclareVectorInputPort("radius_target", 1)
        self.joint_state = self.DeclareVectorInputPort("joint_state", 2 * arm.num_angles)
        self.radius = self.DeclareVectorInputPort("radius", 1)
        ticket = {self.xd_ticket()}
        self.payout_targets = self.DeclareVectorOutputPort(
            "payout_targets", arm.num_cables, self._CalcPayouts, prerequisites_of_calc=ticket
        )
        self.screw_motor_speed = self.DeclareVectorOutputPort(
            "screw_motor_speed", 1, self._CalcScrewSpeed, prerequisites_of_calc=ticket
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

    def _Update(self, context: Context, discrete: DiscreteValues) -> None:
        state = context.get_discrete_state(self._state).get_value()
        if context.get_numeric_parameter(self._holding).GetAtIndex(0):
            held = state.copy()
            held[-1] = 0.0
            discrete.get_mutable_vector(self._state).SetFromVector(held)
            return
        bends, limit = self._num_bends, self._arm.joint_limit_rad
        target = self.segment_targets.Eval(context)
        error = target - self._mean @ self.joint_state.Eval(context)[: self._arm.num_angles]
        integral = np.minimum(
            np.maximum(state[:bends] + self._period * error, -self._integral_limit),
            self._integral_limit,
        )
        command = np.minimum(
            np.maximum(target + self._kp * error + self._ki * integral, -limit), limit
        )
        radius = float(self.radius.Eval(context)[0])
        screw = self._screw
        wanted = screw.rod_angle_for_radius_rad(radius_m=float(self.radius_target.Eval(context)[0]))
        rod_speed = self._radius_gain * (wanted - screw.rod_angle_for_radius_rad(radius_m=radius))
        motor_speed = min(
            max(rod_speed * screw.motor_gear_ratio, -self._speed_limit), self._speed_limit
        )
        discrete.get_mutable_vector(self._state).SetFromVector(
            np.concatenate([integral, self.payouts_m_for(command, radius_m=radius), [motor_speed]])
        )

    def _CalcPayouts(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(
            context.get_discrete_state(self._state).get_value()[self._num_bends : -1]
        )

    def _CalcScrewSpeed(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, context.get_discrete_state(self._state).get_value()[-1])
