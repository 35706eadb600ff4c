"""``VariableDiameterScrew``: the front motor, the threaded rods, and the units' radius.

The screw motor runs in velocity mode: the command is its shaft speed; the rods turn at that
speed over the gearhead ratio, and the rod angle (zero at the closed end of the range,
``vdscsm_drake.screw_mechanism``) is the system's discrete state, updated every ``period_s``.

At the ends of the operating range the rod stops: the angle is held at the end and the
rod speed, and with it dr/dt, is zero, whatever the command (the mechanism's hard stops;
the motor would then stall against them, which the current limit of its driver bounds).

Ports:
- input ``motor_speed_command`` (1) [rad/s]: the screw motor's shaft speed;
- output ``h`` (1) [m], ``radius`` (1) [m], ``radius_rate`` (1) [m/s].
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from vdscsm_drake.screw_mechanism import ScrewMechanism


class VariableDiameterScrew(LeafSystem):
    """Rod angle as state; h, r and dr/dt out; stops at the ends of the range."""

    def __init__(self, *, screw: ScrewMechanism, initial_radius_m: float, period_s: float) -> None:
        super().__init__()
        self._screw = screw
        self._period = period_s
        initial_angle = float(screw.rod_angle_for_radius_rad(radius_m=initial_radius_m))
        # [rod angle [rad], rod speed over the last period [rad/s]]
        self._state = self.DeclareDiscreteState(np.array([initial_angle, 0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._Update)
        self.motor_speed_command = self.DeclareVectorInputPort("motor_speed_command", 1)
        self.h = self.DeclareVectorOutputPort(
            "h", 1, self._CalcH, prerequisites_of_calc={self.xd_ticket()}
        )
        self.radius = self.DeclareVectorOutputPort(
            "radius", 1, self._CalcRadius, prerequisites_of_calc={self.xd_ticket()}
        )
        self.radius_rate = self.DeclareVectorOutputPort(
            "radius_rate", 1, self._CalcRadiusRate, prerequisites_of_calc={self.xd_ticket()}
        )

    def _Update(self, context: Context, discrete: DiscreteValues) -> None:
        angle = context.get_discrete_state(self._state).GetAtIndex(0)
        rod_speed = self.motor_speed_command.Eval(context)[0] / self._screw.motor_gear_ratio
        stopped = float(
            np.clip(angle + self._period * rod_speed, 0.0, self._screw.rod_angle_max_rad)
        )
        discrete.get_mutable_vector(self._state).SetFromVector(
            [stopped, (stopped - angle) / self._period]
        )

    def _h(self, context: Context) -> float:
        angle = context.get_discrete_state(self._state).GetAtIndex(0)
        return float(self._screw.h_m(rod_angle_rad=angle))

    def _CalcH(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._h(context))

    def _CalcRadius(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, float(self._screw.unit.radius_m(h_m=self._h(context))))

    def _CalcRadiusRate(self, context: Context, output: BasicVector) -> None:
        rod_speed = context.get_discrete_state(self._state).GetAtIndex(1)
        rate = self._screw.radius_rate_m_per_s(h_m=self._h(context), rod_speed_rad_per_s=rod_speed)
        output.SetAtIndex(0, float(rate))
