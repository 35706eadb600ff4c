"""``CableActuation``: elastic, pull-only cables from the spools to their anchors.

Each cable's unstretched length u is its straight-pose length plus the spool's pay-out;
its tension is T = max((E A / u) (L(q, r) - u) + c dL/dt, 0) while taut (L > u) and 0
when slack (``statics.cable_tensions_N`` plus the damping), with L the model's cable
length (eq. 3-5 over the joints it crosses) and c the optional cable damping. The
generalized force on the plant is -J_Lc^T T, evaluated joint by joint in the plant's
own joint angles q' (``cables.spans_in_joint_frames``), so no permutation is needed.

Ports (every vector SI):
- input ``plant_state`` (8m): the plant's [q'; v'];
- input ``radius`` (1) [m]: the corner-block radius r (from the screw);
- input ``spool_payouts`` (3m) [m]: cable released from each spool;
- output ``tensions`` (3m) [N];
- output ``generalized_force`` (4m) [N m]: in the plant's velocity order.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem, ValueProducer

from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import (
    cable_lengths_from_spans,
    spans_in_joint_frames,
    unstretched_lengths_from_payout_m,
)
from vdscsm_drake.statics import cable_tensions_N


class CableActuation(LeafSystem):
    """Cable tensions and their generalized force on the plant (one evaluation per step)."""

    def __init__(self, *, arm: Arm, damping_N_s_per_m: float = 0.0) -> None:
        super().__init__()
        self._arm = arm
        self._damping = damping_N_s_per_m
        self._crosses = arm.cable_crosses_joint[:, :, None]  # (2m, 3m, 1)
        n = arm.num_angles
        self.plant_state = self.DeclareVectorInputPort("plant_state", 2 * n)
        self.radius = self.DeclareVectorInputPort("radius", 1)
        self.spool_payouts = self.DeclareVectorInputPort("spool_payouts", arm.num_cables)
        self._forces = self.DeclareCacheEntry(
            "cable tensions and generalized force",
            ValueProducer(
                allocate=lambda: AbstractValue.Make((np.zeros(arm.num_cables), np.zeros(n))),
                calc=self._CalcForces,
            ),
            {self.all_input_ports_ticket()},
        )
        prerequisites = {self._forces.ticket()}
        self.tensions = self.DeclareVectorOutputPort(
            "tensions", arm.num_cables, self._CalcTensions, prerequisites_of_calc=prerequisites
        )
        self.generalized_force = self.DeclareVectorOutputPort(
            "generalized_force", n, self._CalcGeneralizedForce, prerequisites_of_calc=prerequisites
        )

    def _CalcForces(self, context: Context, value: AbstractValue) -> None:
        arm, n = self._arm, self._arm.num_angles
        state = self.plant_state.Eval(context)
        spans, d_phi, d_psi = spans_in_joint_frames(
            q_prime_rad=state[:n].reshape(-1, 2).T[:, :, None],
            radius_m=float(self.radius.Eval(context)[0]),
            arm=arm,
        )  # each (2m, 3m, 1)
        crosses = self._crosses
        lengths = cable_lengths_from_spans(spans, arm=arm)[0]
        unstretched = unstretched_lengths_from_payout_m(
            payout_m=self.spool_payouts.Eval(context), arm=arm
        )
        tension, _ = cable_tensions_N(
            cable_lengths_m=lengths, unstretched_lengths_m=unstretched, arm=arm
        )
        # dL/dq' of every span a cable crosses, (2m, 3m, 2) over [phi', psi'].
        J = np.concatenate((d_phi, d_psi), axis=2) * crosses
        if self._damping:
            v_prime = state[n:].reshape(-1, 2)[:, None, :]  # (2m, 1, 2)
            rates = (J * v_prime).sum(axis=(0, 2))
            tension = np.where(tension > 0.0, np.maximum(tension + self._damping * rates, 0), 0)
        # Q' = -J_Lc^T T, joint by joint: (3m,) @ (2m, 3m, 2) -> (2m, 2), in plant order.
        value.set_value((tension, -(tension @ J).reshape(-1)))

    def _CalcTensions(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._forces.Eval(context)[0])

    def _CalcGeneralizedForce(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._forces.Eval(context)[1])
