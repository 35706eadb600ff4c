"""``CableDrives``: the cable motors (Maxon DCX22S + GPX22 A 62:1) and their RMDS drivers.

Each drive is ``vdscsm_drake.cable_drive_model.CableDriveModel``: the driver's position loop with
current and speed caps, the motor and gearhead reflected to the spool, and the spool
(radius r_s), stepped every ``period_s`` (the CAN loop's period: the driver acts on the
targets and reports its feedback at that rate). The tension it holds against is sampled
at the same instants. The spool angle is positive when it reels cable in, so the pay-out
is -r_s theta.

``motor_currents`` is the coil current, positive when the motor pulls; it leaves out the
no-load current (35.9 mA while the motor turns), which a real driver's reading includes.

The discrete state is five groups: the spool angles [rad], their speeds [rad/s], the coil
currents [A], the pay-outs -r_s theta [m] and the reel-in speeds r_s theta_dot [m/s]; the
outputs are the last three, as they are (state output ports: Drake copies them without
calling Python, and the cables read the reel-in speeds at every plant step).

Ports:
- input ``payout_targets`` (3m) [m]; input ``tensions`` (3m) [N] (from ``CableActuation``);
- output ``spool_payouts`` (3m) [m]; output ``motor_currents`` (3m) [A]; output
  ``reel_in_speeds`` (3m) [m/s]: r_s times the spools' speeds, cable reeled in per second.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from vdscsm_drake.cable_drive_model import CableDriveModel, drive_step
from vdscsm_drake.compiled import kernel


class CableDrives(LeafSystem):
    """3m position-controlled, current-limited spool drives (discrete, ``period_s``)."""

    def __init__(
        self, *, model: CableDriveModel, initial_payouts_m: np.ndarray, period_s: float
    ) -> None:
        super().__init__()
        count = len(initial_payouts_m)
        self._period = float(period_s)
        self._spool_radius = float(model.spool_radius_m)
        self._laws = model.law_table(count=count)
        angle = -np.asarray(initial_payouts_m, dtype=float) / model.spool_radius_m
        angle, speed, current, payout, reel_in = (
            self.DeclareDiscreteState(value)
            for value in (
                angle,
                np.zeros(count),
                np.zeros(count),
                -model.spool_radius_m * angle,
                np.zeros(count),
            )
        )
        self._groups = [int(group) for group in (angle, speed, current, payout, reel_in)]
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._Update)
        self.payout_targets = self.DeclareVectorInputPort("payout_targets", count)
        self.tensions = self.DeclareVectorInputPort("tensions", count)
        self.spool_payouts = self.DeclareStateOutputPort("spool_payouts", payout)
        self.motor_currents = self.DeclareStateOutputPort("motor_currents", current)
        self.reel_in_speeds = self.DeclareStateOutputPort("reel_in_speeds", reel_in)

    def speeds(self, context: Context) -> np.ndarray:
        """The spools' speeds in ``context`` [rad/s] (positive reeling in)."""
        return context.get_discrete_state(self._groups[1]).get_value()

    def currents(self, context: Context) -> np.ndarray:
        """The coil currents in ``context`` [A]."""
        return context.get_discrete_state(self._groups[2]).get_value()

    def payouts(self, context: Context) -> np.ndarray:
        """The pay-outs -r_s theta in ``context`` [m]."""
        return context.get_discrete_state(self._groups[3]).get_value()

    def set_payouts(self, context: Context, *, payouts_m: np.ndarray) -> None:
        """Turns the spools in ``context`` to these pay-outs, at rest [m]."""
        payouts = np.asarray(payouts_m, dtype=float)
        angle, speed, current, payout, reel_in = (
            context.get_mutable_discrete_state(group) for group in self._groups
        )
        angle.SetFromVector(-payouts / self._spool_radius)
        speed.SetZero()
        current.SetZero()
        payout.SetFromVector(payouts)
        reel_in.SetZero()

    def _Update(self, context: Context, discrete: DiscreteValues) -> None:
        _drives_update_into(
            self.payout_targets.Eval(context),
            self.tensions.Eval(context),
            self._period,
            self._spool_radius,
            self._laws,
            *[discrete.get_mutable_value(group) for group in self._groups],
        )


@kernel
def _drives_update_into(
    payout_targets, tensions, period, spool_radius, laws, angle, speed, current, payout, reel_in
):
    """One period of every drive (``drive_step``) towards the angle -target / r_s, in
    place: the angles, speeds and currents, the pay-outs -r_s theta and the reel-in speeds
    r_s theta_dot."""
    for k in range(angle.shape[0]):
        angle[k], speed[k], current[k] = drive_step(
            angle[k], speed[k], payout_targets[k] / -spool_radius, tensions[k], period, laws, k
        )
        payout[k] = -spool_radius * angle[k]
        reel_in[k] = spool_radius * speed[k]
