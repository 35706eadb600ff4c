"""``PrototypeHostPath``: what stands between the controller and the drives on the
prototype, for the simulated station fed as the prototype is (``station.controller_feedback:
encoders``).

On the prototype the host (``systems.hardware.HardwareInterface``, one cycle per control
period) ramps each cable's pay-out reference towards the controller's target at
``hardware.cable_speed_limit_m_per_s`` (``ramp_payout_references``, the same function), and
the controller sees what the drivers reported at the previous cycle (the host samples the
feedback into its state; the estimates read it at the next cycle). This system does both:

- output ``payout_references`` (3m) [m]: the ramp of its references towards the input
  ``payout_targets`` (3m) [m] by one period, the references the drives follow;
- outputs ``spool_payouts`` (3m) [m], ``cable_currents`` (3m) [A] and ``radius`` (1) [m]:
  the inputs of the same names as sampled at the last update.

The screw's speed command passes straight on (the host's rod target follows it within the
rated speed; a step's transient of the cables is what this path is about).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from systems.hardware import ramp_payout_references


class PrototypeHostPath(LeafSystem):
    """The host's pay-out ramp and its one-cycle feedback sample (see the module)."""

    def __init__(
        self,
        *,
        initial_payouts_m: np.ndarray,
        initial_radius_m: float,
        cable_speed_limit_m_per_s: float,
        period_s: float,
    ) -> None:
        super().__init__()
        cables = len(initial_payouts_m)
        self._step = cable_speed_limit_m_per_s * period_s
        self._cables = cables
        self._references = self.DeclareDiscreteState(np.asarray(initial_payouts_m, dtype=float))
        measured = np.concatenate([initial_payouts_m, np.zeros(cables), [initial_radius_m]])
        self._measured = self.DeclareDiscreteState(measured)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._Update)
        self.payout_targets = self.DeclareVectorInputPort("payout_targets", cables)
        self.spool_payouts_in = self.DeclareVectorInputPort("spool_payouts_in", cables)
        self.cable_currents_in = self.DeclareVectorInputPort("cable_currents_in", cables)
        self.radius_in = self.DeclareVectorInputPort("radius_in", 1)
        self.payout_references = self.DeclareVectorOutputPort(
            "payout_references", cables, self._CalcReferences
        )
        measured_ticket = {self.discrete_state_ticket(self._measured)}
        self.spool_payouts = self.DeclareVectorOutputPort(
            "spool_payouts", cables, self._CalcPayouts, prerequisites_of_calc=measured_ticket
        )
        self.cable_currents = self.DeclareVectorOutputPort(
            "cable_currents", cables, self._CalcCurrents, prerequisites_of_calc=measured_ticket
        )
        self.radius = self.DeclareVectorOutputPort(
            "radius", 1, self._CalcRadius, prerequisites_of_calc=measured_ticket
        )

    def _ramped(self, context: Context) -> np.ndarray:
        return ramp_payout_references(
            references_m=context.get_discrete_state(self._references).get_value(),
            targets_m=self.payout_targets.Eval(context),
            step_m=self._step,
        )

    def _CalcReferences(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._ramped(context))

    def _Update(self, context: Context, discrete: DiscreteValues) -> None:
        discrete.get_mutable_vector(self._references).SetFromVector(self._ramped(context))
        discrete.get_mutable_vector(self._measured).SetFromVector(
            np.concatenate(
                [
                    self.spool_payouts_in.Eval(context),
                    self.cable_currents_in.Eval(context),
                    self.radius_in.Eval(context),
                ]
            )
        )

    def _measurement(self, context: Context) -> np.ndarray:
        return context.get_discrete_state(self._measured).get_value()

    def _CalcPayouts(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._measurement(context)[: self._cables])

    def _CalcCurrents(self, context: Context, output: BasicVector) -> None:
        c = self._cables
        output.SetFromVector(self._measurement(context)[c : 2 * c])

    def _CalcRadius(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._measurement(context)[-1])
