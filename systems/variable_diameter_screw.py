"""``VariableDiameterScrew``: the front motor, the threaded rods, and the units' radius.

The screw motor runs in velocity mode: the command is its shaft speed; the rods turn at that
speed over the gearhead ratio, and the rod angle (zero at the closed end of the range,
``vdscsm_drake.screw_mechanism``) is the system's discrete state, updated every ``period_s``
together with the radius it gives (a second state group, which the ``radius`` output is).

At the ends of the operating range the rod stops: the angle is held at the end and the
rod speed, and with it dr/dt, is zero, whatever the command (the mechanism's hard stops;
the motor would then stall against them, which the current limit of its driver bounds).

Ports:
- input ``motor_speed_command`` (1) [rad/s]: the screw motor's shaft speed;
- output ``h`` (1) [m], ``radius`` (1) [m], ``radius_rate`` (1) [m/s], ``rod_angle`` (1)
  [rad] (0 at the closed end).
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
        self._period = float(period_s)
        self._gear_ratio = float(screw.motor_gear_ratio)
        self._rod_angle_max = float(screw.rod_angle_max_rad)
        initial_angle = float(screw.rod_angle_for_radius_rad(radius_m=initial_radius_m))
        # [rod angle [rad], rod speed over the last period [rad/s]]
        self._rod = self.DeclareDiscreteState(np.array([initial_angle, 0.0]))
        radius = self.DeclareDiscreteState([self._radius_at(initial_angle)])
        self._groups = int(self._rod), int(radius)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._Update)
        self.motor_speed_command = self.DeclareVectorInputPort("motor_speed_command", 1)
        rod = {self.discrete_state_ticket(self._rod)}
        self.h = self.DeclareVectorOutputPort("h", 1, self._CalcH, prerequisites_of_calc=rod)
        self.radius = self.DeclareStateOutputPort("radius", radius)
        self.radius_rate = self.DeclareVectorOutputPort(
            "radius_rate", 1, self._CalcRadiusRate, prerequisites_of_calc=rod
        )
        self.rod_angle = self.DeclareVectorOutputPort(
            "rod_angle",
            1,
            lambda context, output: output.SetAtIndex(0, self.rod_angle_rad(context)),
            prerequisites_of_calc=rod,
        )

    def rod_angle_rad(self, context: Context) -> float:
        """The rod angle in ``context`` [rad]."""
        return context.get_discrete_state(self._rod).GetAtIndex(0)

    def rod_speed_rad_per_s(self, context: Context) -> float:
        """The rod's speed over the last period in ``context`` [rad/s]."""
        return context.get_discrete_state(self._rod).GetAtIndex(1)

    def _radius_at(self, rod_angle_rad: float) -> float:
        return float(self._screw.radius_at_rod_angle_m(rod_angle_rad=rod_angle_rad))

    def _Update(self, context: Context, discrete: DiscreteValues) -> None:
        rod, radius = (discrete.get_mutable_value(group) for group in self._groups)
        angle = rod[0]
        rod_speed = self.motor_speed_command.Eval(context)[0] / self._gear_ratio
        stopped = min(max(angle + self._period * rod_speed, 0.0), self._rod_angle_max)
        rod[0], rod[1] = stopped, (stopped - angle) / self._period
        if stopped != angle:  # else the radius is the one the state holds
            radius[0] = self._radius_at(stopped)

    def _h(self, context: Context) -> float:
        return float(self._screw.h_m(rod_angle_rad=self.rod_angle_rad(context)))

    def _CalcH(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._h(context))

    def _CalcRadiusRate(self, context: Context, output: BasicVector) -> None:
        rate = self._screw.radius_rate_m_per_s(
            h_m=self._h(context), rod_speed_rad_per_s=self.rod_speed_rad_per_s(context)
        )
        output.SetAtIndex(0, float(rate))
