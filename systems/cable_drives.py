"""``CableDrives``: the cable motors (Maxon DCX22S + GPX22 A 62:1) and their RMDS drivers.

Each drive is ``vdscsm_drake.cable_drive_model.CableDriveModel``: the driver's position loop with
current and speed caps, the motor and gearhead reflected to the spool, and the spool
(radius r_s), stepped every ``period_s`` (the CAN loop's period: the driver acts on the
targets and reports its feedback at that rate). The tension it holds against is sampled
at the same instants. The spool angle is positive when it reels cable in, so the pay-out
is -r_s theta.

``motor_currents`` is the coil current, positive when the motor pulls; it leaves out the
no-load current (35.9 mA while the motor turns), which a real driver's reading includes.

Ports:
- input ``payout_targets`` (3m) [m]; input ``tensions`` (3m) [N] (from ``CableActuation``);
- output ``spool_payouts`` (3m) [m]; output ``motor_currents`` (3m) [A].
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from vdscsm_drake.cable_drive_model import CableDriveModel


class CableDrives(LeafSystem):
    """3m position-controlled, current-limited spool drives (discrete, ``period_s``)."""

    def __init__(
        self, *, model: CableDriveModel, initial_payouts_m: np.ndarray, period_s: float
    ) -> None:
        super().__init__()
        self._model = model
        self._cables = count = len(initial_payouts_m)
        self._period = period_s
        angle = -np.asarray(initial_payouts_m, dtype=float) / model.spool_radius_m
        # [spool angles (reel-in positive) [rad]; speeds [rad/s]; coil currents [A]]
        self._state = self.DeclareDiscreteState(np.concatenate([angle, np.zeros(2 * count)]))
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._Update)
        self.payout_targets = self.DeclareVectorInputPort("payout_targets", count)
        self.tensions = self.DeclareVectorInputPort("tensions", count)
        ticket = {self.xd_ticket()}
        self.spool_payouts = self.DeclareVectorOutputPort(
            "spool_payouts", count, self._CalcPayouts, prerequisites_of_calc=ticket
        )
        self.motor_currents = self.DeclareVectorOutputPort(
            "motor_currents", count, self._CalcCurrents, prerequisites_of_calc=ticket
        )

    def _Update(self, context: Context, discrete: DiscreteValues) -> None:
        n = self._cables
        state = context.get_discrete_state(self._state).get_value()
        step = self._model.step(
            angle_rad=state[:n],
            speed_rad_per_s=state[n : 2 * n],
            target_angle_rad=self.payout_targets.Eval(context) / -self._model.spool_radius_m,
            tension_N=self.tensions.Eval(context),
            period_s=self._period,
        )
        discrete.get_mutable_vector(self._state).SetFromVector(
            np.concatenate([step.angle_rad, step.speed_rad_per_s, step.current_A])
        )

    def _CalcPayouts(self, context: Context, output: BasicVector) -> None:
        angle = context.get_discrete_state(self._state).get_value()[: self._cables]
        output.SetFromVector(-self._model.spool_radius_m * angle)

    def _CalcCurrents(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(
            context.get_discrete_state(self._state).get_value()[2 * self._cables :]
        )
