"""``ArmController``: segment-bend or end-position targets and a radius target in, cable
pay-outs and screw speed out, every ``period_s`` (the CAN loop, 100 Hz by default).

``station.control_target`` chooses what it holds, on the simulated and the prototype
build alike.

"segment_bends" (input ``segment_targets``):

- the measured bend of segment s is the mean of its two joints' (phi, psi);
- the commanded bend is target + K_p e + K_i integral(e), e = target - measured, within
  the joint limit: the integral takes up the sag that gravity and loads cause, so a held
  segment ends at its target (its two joints may still differ: the arm has 3m cables for
  4m angles, and the springs alone hold the difference);
- the gains follow the measured radius (``gain_schedule``, ``station.
  segment_gain_schedule``): scaled by sqrt(k(r) / k(r_g)), k the stiffness of the spring-
  held bending mode of the straight arm (eq. 19), so that the loop's bandwidth follows
  that mode's natural frequency and a step settles alike at every radius;
- the pay-out targets are the cables' lengths at that bend (equal in a segment's two
  joints, eq. 3-5 at the measured radius), shortened by the stretch of the pre-tension:
  u = L / (1 + T_pre / E A), pay-out = u - straight length. The segment loop and the
  pay-outs are one compiled call per period (``_segment_loop_into``).

"end_position" (input ``end_target``, with the measured or estimated ``end_position``,
the ``payload`` estimate and ``estimate_converged``; ``vdscsm_drake.end_hold``):

- feedforward: the stable least-tension pose that holds the end at the corrected target
  c = target + integral under the estimated payload at the measured radius (statics-
  constrained IK, every cable at least ``station.pretension_N``), and the pay-outs of the
  cables' unstretched lengths at that pose. A new target is solved afresh by Newton's
  method (milliseconds); then every period one warm-started Newton step tracks c, the
  radius and the payload, and every ``_RESOLVE_PERIODS`` periods (or when the step
  cannot keep the pose held) a warm fresh solve brings it back to the least tension;
- feedback: the correction K_i integral(target - end_position) (``station.end_ki_per_s``),
  within +-``END_CORRECTION_LIMIT_M`` on each axis, integrated only in the periods that
  hold the end;
- a target that cannot be held (out of reach, beyond the tension bounds or the joint
  limits, or held only by a pose that buckles; the reason is Newton's, the one
  ``StationSimulation.command`` gives names the bound) is refused with the reason (output
  ``end_target_status``): the controller goes on holding the target it held, and tries
  the refused one again once the radius or the payload estimate has moved
  (``RETRY_RADIUS_M``, ``RETRY_PAYLOAD_FRACTION``);
- the arm is held still (the pay-outs as they are, the screw stopped; ``paused`` in the
  status) while ``estimate_converged`` is 0 (on the prototype that is also a latched
  fault, ``ArmHardware``) and while the held target cannot be held at this radius and
  payload (a fresh solve every ``_RESOLVE_PERIODS`` periods checks the tracked pose
  against the bounds and for buckling).

Both modes share the screw: the rod angle that gives the radius target, against the one
of the measured radius; the rod speed is the radius gain times their difference, and the
motor speed that, within the screw motor's rated speed.

Holding: while the context's ``holding`` parameter (``set_holding``) is on, the
controller keeps its last pay-out targets and stops the screw, so the drives hold the
spools where they are (the eq. (23) stiffness measurement loads an arm held this way).

Outputs are state, so the controller adds no feedthrough (a command acts one period after
the measurement it answers, as over CAN).

Ports:
- input ``segment_targets`` (2m) [rad]: [phi_1, psi_1, ..., phi_m, psi_m];
- input ``end_target`` (3) [m]: the end point in the arm frame;
- input ``radius_target`` (1) [m];
- input ``joint_state`` (8m): the model's [q; v] (measured or estimated; segment mode);
- input ``radius`` (1) [m] (measured);
- inputs ``end_position`` (3) [m], ``payload`` (1) [kg], ``estimate_converged`` (1)
  (end mode);
- output ``payout_targets`` (3m) [m]; output ``screw_motor_speed`` (1) [rad/s];
- output ``end_target_status`` (abstract ``EndTargetStatus``; end mode).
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
    State,
    ValueProducer,
)

from systems.warm_up import warm_up
from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import (
    equal_bend_matrix,
    payouts_at_bends_into,
    payouts_at_pose_into,
    spool_payouts_m,
    straight_cable_lengths_m,
)
from vdscsm_drake.compiled import kernel
from vdscsm_drake.end_hold import (
    HeldPose,
    hold_end,
    horizontal_end_target_m,
    track_held_pose,
)
from vdscsm_drake.params import Params
from vdscsm_drake.screw_mechanism import ScrewMechanism
from vdscsm_drake.statics import Loads
from vdscsm_drake.stiffness import least_held_stiffness_N_m_per_rad

# The end loop's correction of the target, on each axis [m]: enough for the model errors
# the loop is for, small enough that a wrong measurement cannot walk the arm away.
END_CORRECTION_LIMIT_M = 0.01
# A tracking step this far from held [mm, N m] (a jump of the payload estimate) is
# replaced by a fresh solve.
_RESOLVE_RESIDUAL = 1.0
# A refused end target is tried again once the radius or the payload estimate moved this
# far from where it was refused [m], [-].
RETRY_RADIUS_M = 5e-4
RETRY_PAYLOAD_FRACTION = 0.05
# A tracking step keeps the pose held but not least-tension; a warm fresh solve every
# this many periods keeps it at the optimum, so that a change of the cables that carry
# the load (the least-tension pose is continuous in the radius and the load) never jumps.
_RESOLVE_PERIODS = 50


@dataclass
class _RodAngles:
    """The screw's rod angles [rad] at the last radius target and measured radius [m], and
    the segment loop's gains (K_p [-], K_i [1/s]) at that measured radius (NaN until the
    first evaluation)."""

    target_radius_m: float = math.nan
    target_rad: float = math.nan
    radius_m: float = math.nan
    measured_rad: float = math.nan
    gains: tuple[float, float] = (math.nan, math.nan)


@dataclass(frozen=True)
class EndTargetStatus:
    """What the end-position mode holds, and what it refused."""

    held_target_m: tuple[float, ...] = ()  # the accepted end target [m], () before one
    refused_target_m: tuple[float, ...] = ()  # the latest refused target [m], or ()
    # Why it was refused or why the arm is held still, or what holds the target.
    reason: str = "no end target yet"
    # The pay-outs and the screw are held still: the estimate did not converge, or the
    # held target can no longer be held (at this radius and payload).
    paused: bool = False
    # Where the refused target was tried: the measured radius [m] and the payload [kg].
    refused_at: tuple[float, float] = (math.nan, math.nan)

    def __deepcopy__(self, memo: dict[int, object]) -> EndTargetStatus:
        # Frozen, of immutable fields: a copy is the status itself. (Drake copies the
        # abstract state by ``copy.deepcopy`` at every unrestricted update, twice a period
        # in the end mode; the generic copy took about a tenth of that mode's run.)
        return self


class ArmController(LeafSystem):
    """Segment-angle PI or end-position hold through the cable model, and the radius loop
    of the screw."""

    def __init__(self, *, params: Params, period_s: float, initial_radius_m: float) -> None:
        super().__init__()
        arm = self._arm = Arm.from_params(params)
        self._screw = ScrewMechanism.from_params(params)
        self._gear_ratio = float(self._screw.motor_gear_ratio)
        station = params.station
        self._period = float(period_s)
        self._pretension = station.pretension_N
        self._speed_limit = params.screw.motor.rated_speed_rad_per_s
        self._radius_gain = station.radius_gain_per_s
        self._end_ki = station.end_ki_per_s
        self._end_mode = station.control_target == "end_position"
        self._kp, self._ki = float(station.segment_kp), float(station.segment_ki_per_s)
        self._gain_radii_m, self._gain_scales = gain_schedule(params=params)
        # _segment_loop_into's arguments after the gains, up to its outputs: the period,
        # the joint limit, the pre-tension, the segment bends of q (half S^T) and the pose
        # of the bends (S), the straight lengths and the arm.
        equal_bend = equal_bend_matrix(arm=arm)
        self._loop_constants = (
            float(period_s),
            float(arm.joint_limit_rad),
            float(self._pretension),
            np.ascontiguousarray(0.5 * equal_bend.T),
            equal_bend,
            straight_cable_lengths_m(arm=arm),
            arm.constants,
        )
        bends = 2 * arm.num_segments  # [phi_s, psi_s] per segment
        initial = self.payouts_m_for(np.zeros(bends), radius_m=initial_radius_m)
        # Of the segment error [rad s], or the end mode's correction K_i integral(e) [m].
        integral = self.DeclareDiscreteState(3 if self._end_mode else bends)
        payout_targets = self.DeclareDiscreteState(initial)  # [m]
        motor_speed = self.DeclareDiscreteState(1)  # of the screw [rad/s]
        # The end mode's held pose [q [rad]; T [N]], NaN before the first, and the periods
        # since its last fresh solve.
        pose = self.DeclareDiscreteState(np.full(arm.num_angles + arm.num_cables, np.nan))
        since_solve = self.DeclareDiscreteState(1)
        self._groups = [
            int(group) for group in (integral, payout_targets, motor_speed, pose, since_solve)
        ]
        self._status = self.DeclareAbstractState(AbstractValue.Make(EndTargetStatus()))
        self._holding = self.DeclareNumericParameter(BasicVector([0.0]))
        if self._end_mode:
            self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._UpdateEnd)
            self.DeclareForcedUnrestrictedUpdateEvent(self._UpdateEnd)  # for warm_up
        else:
            self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._Update)
        self.segment_targets = self.DeclareVectorInputPort("segment_targets", bends)
        self.end_target = self.DeclareVectorInputPort("end_target", 3)
        self.radius_target = self.DeclareVectorInputPort("radius_target", 1)
        self.joint_state = self.DeclareVectorInputPort("joint_state", 2 * arm.num_angles)
        self.radius = self.DeclareVectorInputPort("radius", 1)
        self.end_position = self.DeclareVectorInputPort("end_position", 3)
        self.payload = self.DeclareVectorInputPort("payload", 1)
        self.estimate_converged = self.DeclareVectorInputPort("estimate_converged", 1)
        self._rod_angles = self.DeclareCacheEntry(
            "rod angles of the radius target and of the measured radius, gains at the latter",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(_RodAngles()), calc=self._CalcRodAngles
            ),
            {self.radius_target.ticket(), self.radius.ticket()},
        )
        self.payout_targets = self.DeclareStateOutputPort("payout_targets", payout_targets)
        self.screw_motor_speed = self.DeclareStateOutputPort("screw_motor_speed", motor_speed)
        self.end_target_status = self.DeclareAbstractOutputPort(
            "end_target_status",
            lambda: AbstractValue.Make(EndTargetStatus()),
            self._CalcStatus,
            prerequisites_of_calc={self.abstract_state_ticket(self._status)},
        )
        horizontal = horizontal_end_target_m(arm=arm)
        warm_up(
            self,
            inputs={
                "segment_targets": np.zeros(bends),
                "end_target": horizontal,
                "radius_target": [initial_radius_m],
                "joint_state": np.zeros(2 * arm.num_angles),
                "radius": [initial_radius_m],
                "end_position": horizontal,
                "payload": [params.station.payload_kg],
                "estimate_converged": [1.0],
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

    def segment_gains(self, *, radius_m: float) -> tuple[float, float]:
        """The segment loop's (K_p [-], K_i [1/s]) at ``radius_m`` (``gain_schedule``)."""
        scale = float(np.interp(radius_m, self._gain_radii_m, self._gain_scales))
        return self._kp * scale, self._ki * scale

    def _CalcRodAngles(self, context: Context, value: AbstractValue) -> None:
        """Each rod angle, and the gains, anew only where its radius changed (it rarely
        does)."""
        angles: _RodAngles = value.get_mutable_value()
        screw = self._screw
        target = float(self.radius_target.Eval(context)[0])
        if target != angles.target_radius_m:
            angles.target_rad = float(screw.rod_angle_for_radius_rad(radius_m=target))
            angles.target_radius_m = target
        radius = float(self.radius.Eval(context)[0])
        if radius != angles.radius_m:
            angles.measured_rad = float(screw.rod_angle_for_radius_rad(radius_m=radius))
            angles.gains = self.segment_gains(radius_m=radius)
            angles.radius_m = radius

    def _CalcStatus(self, context: Context, output: AbstractValue) -> None:
        output.set_value(context.get_abstract_state(self._status).get_value())

    def _screw_speed(self, context: Context) -> tuple[float, _RodAngles]:
        """The screw motor's speed command [rad/s], and the rod angles it came from."""
        angles: _RodAngles = self._rod_angles.Eval(context)
        rod_speed = self._radius_gain * (angles.target_rad - angles.measured_rad)
        limit = self._speed_limit
        return min(max(rod_speed * self._gear_ratio, -limit), limit), angles

    def _holding_now(self, context: Context) -> bool:
        return bool(context.get_numeric_parameter(self._holding).GetAtIndex(0))

    def _Update(self, context: Context, discrete: DiscreteValues) -> None:
        """One period of the segment mode: on entry ``discrete`` holds the current state,
        updated in place."""
        integral, payout_targets, motor_speed, _, _ = (
            discrete.get_mutable_value(group) for group in self._groups
        )
        if self._holding_now(context):
            motor_speed[0] = 0.0
            return
        motor_speed[0], angles = self._screw_speed(context)
        kp, ki = angles.gains
        _segment_loop_into(
            self.segment_targets.Eval(context),
            self.joint_state.Eval(context),
            self._arm.hole_radius_m(radius_m=angles.radius_m),
            kp,
            ki,
            # The integral never asks for more than the joint limit on its own.
            self._arm.joint_limit_rad / max(ki, 1e-12),
            *self._loop_constants,
            integral,
            payout_targets,
        )

    def _UpdateEnd(self, context: Context, state: State) -> None:
        """One period of the end mode (module docstring): on entry ``state`` holds the
        current state, updated in place."""
        discrete = state.get_mutable_discrete_state()
        integral, payout_targets, motor_speed, pose, since_solve = (
            discrete.get_mutable_value(group) for group in self._groups
        )
        motor_speed[0] = 0.0  # until the period holds the end
        if self._holding_now(context):
            return
        status_value = state.get_mutable_abstract_state(self._status)
        status: EndTargetStatus = status_value.get_value()
        if self.estimate_converged.Eval(context)[0] < 0.5:
            status_value.set_value(
                _paused(status, "the estimate did not converge: the arm is held still")
            )
            return
        speed, angles = self._screw_speed(context)
        radius = angles.radius_m
        payload = max(float(self.payload.Eval(context)[0]), 0.0)
        loads = Loads.with_hanging_mass(mass_kg=payload)
        target = tuple(float(x) for x in self.end_target.Eval(context))
        if target != status.held_target_m and _worth_trying(status, target, radius, payload):
            held = self._solve(target, radius, loads, pose)
            if held.held:
                integral[:] = 0.0
                self._commit(held.q_rad, held.cable_tensions_N, radius, pose, payout_targets)
                since_solve[0] = 0.0
                status_value.set_value(EndTargetStatus(target, (), held.reason))
                motor_speed[0] = speed
                return
            status = EndTargetStatus(
                status.held_target_m,
                target,
                held.reason,
                status.paused,
                (radius, payload),
            )
            status_value.set_value(status)
        if not status.held_target_m:
            return  # nothing accepted yet: the arm stays as it is
        # Hold the accepted target: the integral of its error corrects it.
        held_target = np.array(status.held_target_m)
        error = held_target - self.end_position.Eval(context)
        limit = END_CORRECTION_LIMIT_M
        correction = np.clip(integral + self._period * self._end_ki * error, -limit, limit)
        corrected = held_target + correction
        n = self._arm.num_angles
        step = track_held_pose(
            arm=self._arm,
            q_rad=pose[:n],
            cable_tensions_N=pose[n:],
            p_AE_target_m=corrected,
            radius_m=radius,
            loads=loads,
            tension_min_N=self._pretension,
        )
        q, tensions = step.q_rad, step.cable_tensions_N
        since_solve[0] += 1.0
        if not step.held or step.residual > _RESOLVE_RESIDUAL or since_solve[0] >= _RESOLVE_PERIODS:
            since_solve[0] = 0.0
            held = self._solve(tuple(corrected), radius, loads, pose)
            if not held.held:
                # Not even the tracked pose may be commanded (it may buckle or leave the
                # bounds the fresh solve checks): hold still until it can be held again.
                status_value.set_value(
                    _paused(status, f"cannot hold the target here any more: {held.reason}")
                )
                return
            q, tensions = held.q_rad, held.cable_tensions_N
        integral[:] = correction
        self._commit(q, tensions, radius, pose, payout_targets)
        motor_speed[0] = speed
        if status.paused:
            status_value.set_value(
                EndTargetStatus(
                    status.held_target_m,
                    status.refused_target_m,
                    f"held again, with tensions up to {tensions.max():.2f} N",
                    False,
                    status.refused_at,
                )
            )

    def _solve(
        self, target: tuple[float, ...], radius_m: float, loads: Loads, pose: np.ndarray
    ) -> HeldPose:
        """A fresh Newton solve of the held pose (``hold_end``), warm from ``pose`` if it
        holds one."""
        n = self._arm.num_angles
        warm = {}
        if np.all(np.isfinite(pose)):
            warm = {"q_initial_rad": pose[:n], "cable_tensions_initial_N": pose[n:]}
        return hold_end(
            arm=self._arm,
            p_AE_target_m=np.array(target),
            radius_m=radius_m,
            loads=loads,
            tension_min_N=self._pretension,
            solver="newton",
            **warm,
        )

    def _commit(
        self,
        q_rad: np.ndarray,
        tensions_N: np.ndarray,
        radius_m: float,
        pose: np.ndarray,
        payout_targets: np.ndarray,
    ) -> None:
        """Stores the held pose and commands its pay-outs (in place): those of
        ``payouts_at_pose_m``, whose compiled call it makes directly (the pose and the radius
        come from the solve and the measurement the controller checked)."""
        arm = self._arm
        n = arm.num_angles
        pose[:n], pose[n:] = q_rad, tensions_N
        straight_lengths, arm_fields = self._loop_constants[-2:]
        payouts_at_pose_into(
            pose[:n].reshape(1, n),
            arm.hole_radius_m(radius_m=radius_m),
            pose[n:],
            straight_lengths,
            arm_fields,
            payout_targets,
        )


def _paused(status: EndTargetStatus, reason: str) -> EndTargetStatus:
    return EndTargetStatus(
        status.held_target_m, status.refused_target_m, reason, True, status.refused_at
    )


def _worth_trying(
    status: EndTargetStatus, target: tuple[float, ...], radius_m: float, payload_kg: float
) -> bool:
    """A target not refused yet, or refused where the radius or the payload was another:
    ``RETRY_RADIUS_M`` or ``RETRY_PAYLOAD_FRACTION`` away."""
    if target != status.refused_target_m:
        return True
    radius, payload = status.refused_at
    return abs(radius_m - radius) > RETRY_RADIUS_M or abs(
        payload_kg - payload
    ) > RETRY_PAYLOAD_FRACTION * max(payload, 0.01)


def gain_schedule(*, params: Params, count: int = 33) -> tuple[np.ndarray, np.ndarray]:
    """The segment gains' scale at ``count`` radii over the operating range, to
    interpolate: sqrt(k(r) / k(r_g)) with k the least eigenvalue of eq. (19) of the
    straight arm held at the pre-tension under gravity (``station.segment_gain_schedule``
    "stiffness"), or 1 ("fixed")."""
    unit, station = params.unit, params.station
    radii = np.linspace(unit.radius_min_m, unit.radius_max_m, count)
    if station.segment_gain_schedule == "fixed":
        return radii, np.ones(count)
    arm = Arm.from_params(params)
    bends, straight = np.zeros(2 * arm.num_segments), np.zeros(arm.num_angles)

    def stiffness(radius_m: float) -> float:
        payouts = spool_payouts_m(
            segment_bends_rad=bends,
            radius_m=radius_m,
            pretension_N=station.pretension_N,
            arm=arm,
        )
        return least_held_stiffness_N_m_per_rad(
            arm=arm, q_rad=straight, payouts_m=payouts, radius_m=radius_m, loads=Loads()
        )

    reference = stiffness(station.segment_gain_radius_m)
    return radii, np.sqrt(np.array([stiffness(r) for r in radii]) / reference)


@kernel
def _segment_loop_into(
    target,
    joint_state,
    hole_radius,
    kp,
    ki,
    integral_limit,
    period,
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
