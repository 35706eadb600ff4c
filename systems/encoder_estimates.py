"""``EncoderEstimates``: the joint state, cable tensions and end position of the prototype,
from what its drivers measure.

The prototype has no joint sensors: the prototype build estimates the station's
``joint_state``, ``cable_tensions`` and ``end_position`` from the spools'
pay-outs, the coil currents and the radius:

- q: the equal-bend pose whose cables, stretched by the controller's pre-tension, take
  the measured pay-outs (``vdscsm_drake.cables.joint_angles_from_payouts``, the inverse of
  the controller's own map, so an arm whose drives reach their targets reads as at its
  target; the sag of the springs under a load is invisible to the encoders), solved once
  per step from the last update's q (output ``joint_angles``, cached);
- v: the change of q over the last period (backward difference, discrete state);
- tensions: what each holding cable motor's current balances (``CableDriveModel.
  tension_from_current_N``; it ignores the gearhead's friction);
- end position: forward kinematics (eq. 8-10) of q.

Ports: inputs ``spool_payouts`` (3m) [m], ``motor_currents`` (3m + 1) [A], ``radius`` (1)
[m]; outputs ``joint_state`` (8m) [rad, rad/s], ``cable_tensions`` (3m) [N],
``end_position`` (3) [m].
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from systems.warm_up import warm_up
from vdscsm_drake.arm import Arm
from vdscsm_drake.cable_drive_model import CableDriveModel
from vdscsm_drake.cables import equal_bend_matrix, joint_angles_from_payouts
from vdscsm_drake.kinematics import forward_kinematics
from vdscsm_drake.params import Params


class EncoderEstimates(LeafSystem):
    """q, v, tensions and the end point from the encoders and currents."""

    def __init__(self, *, params: Params, period_s: float) -> None:
        super().__init__()
        arm = self._arm = Arm.from_params(params)
        self._drive = CableDriveModel.from_params(params)
        self._pretension = params.station.pretension_N
        self._period = period_s
        n = arm.num_angles
        self.spool_payouts = self.DeclareVectorInputPort("spool_payouts", arm.num_cables)
        self.motor_currents = self.DeclareVectorInputPort("motor_currents", arm.num_cables + 1)
        self.radius = self.DeclareVectorInputPort("radius", 1)
        self._half_S_T = 0.5 * equal_bend_matrix(arm=arm).T  # segment bends from q
        # [q at the last update [rad]; v over the last period [rad/s]]
        self._state = self.DeclareDiscreteState(np.zeros(2 * n))
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._Update)
        # q once per input change (cached), from the last update's q.
        self.joint_angles = self.DeclareVectorOutputPort("joint_angles", n, self._CalcAngles)
        self.joint_state = self.DeclareVectorOutputPort("joint_state", 2 * n, self._CalcState)
        self.cable_tensions = self.DeclareVectorOutputPort(
            "cable_tensions", arm.num_cables, self._CalcTensions
        )
        self.end_position = self.DeclareVectorOutputPort("end_position", 3, self._CalcEnd)
        warm_up(
            self,
            inputs={
                "spool_payouts": np.zeros(arm.num_cables),
                "motor_currents": np.zeros(arm.num_cables + 1),
                "radius": [params.unit.radius_m],
            },
        )

    def _previous_q(self, context: Context) -> np.ndarray:
        return context.get_discrete_state(self._state).get_value()[: self._arm.num_angles]

    def _CalcAngles(self, context: Context, output: BasicVector) -> None:
        inverse = joint_angles_from_payouts(
            payouts_m=self.spool_payouts.Eval(context),
            radius_m=float(self.radius.Eval(context)[0]),
            pretension_N=self._pretension,
            arm=self._arm,
            segment_bends_start_rad=self._half_S_T @ self._previous_q(context),
        )
        output.SetFromVector(inverse.q_rad[0])

    def _Update(self, context: Context, discrete: DiscreteValues) -> None:
        q = self.joint_angles.Eval(context)
        discrete.get_mutable_vector(self._state).SetFromVector(
            np.concatenate([q, (q - self._previous_q(context)) / self._period])
        )

    def _CalcState(self, context: Context, output: BasicVector) -> None:
        v = context.get_discrete_state(self._state).get_value()[self._arm.num_angles :]
        output.SetFromVector(np.concatenate([self.joint_angles.Eval(context), v]))

    def _CalcTensions(self, context: Context, output: BasicVector) -> None:
        currents = self.motor_currents.Eval(context)[: self._arm.num_cables]
        output.SetFromVector(self._drive.tension_from_current_N(currents))

    def _CalcEnd(self, context: Context, output: BasicVector) -> None:
        pose = forward_kinematics(q_rad=self.joint_angles.Eval(context), arm=self._arm)
        output.SetFromVector(pose.p_AE.reshape(3))
