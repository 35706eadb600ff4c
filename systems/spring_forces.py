"""``SpringForces``: the axial springs over the holes of group 1 at every joint (eq. 16, 22).

A spring's length is its joint's span at the hole angle beta_{1,i} (eq. 3-5); its force is
T_s = k_a (L_s - (d_A + d_B)) - preload, positive in tension (``statics.spring_tensions_N``),
and its generalized force on the plant is -J_Ls^T T_s (J_Ls is block-diagonal: each spring
feels one joint). Springs act in tension and compression alike. The bending force T_b is
neglected (Fig. 11).

Ports:
- input ``plant_state`` (8m): the plant's [q'; v'];
- input ``radius`` (1) [m];
- output ``generalized_force`` (4m) [N m], in the plant's velocity order;
- output ``spring_lengths`` (6m) [m] and ``spring_forces`` (6m) [N], spring 3 j + i for
  joint j and hole i.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, LeafSystem, ValueProducer

from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import spans_in_joint_frames
from vdscsm_drake.statics import spring_tensions_N

# The springs sit at the first three hole angles (group 1).
_SPRING_HOLES = slice(0, 3)


class SpringForces(LeafSystem):
    """Spring lengths and forces and their generalized force (one evaluation per step)."""

    def __init__(self, *, arm: Arm) -> None:
        super().__init__()
        self._arm = arm
        n = arm.num_angles
        self.plant_state = self.DeclareVectorInputPort("plant_state", 2 * n)
        self.radius = self.DeclareVectorInputPort("radius", 1)
        springs = arm.num_springs
        self._terms = self.DeclareCacheEntry(
            "spring lengths, forces and generalized force",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(
                    (np.zeros(springs), np.zeros(springs), np.zeros(n))
                ),
                calc=self._CalcTerms,
            ),
            {self.all_input_ports_ticket()},
        )
        prerequisites = {self._terms.ticket()}
        self.generalized_force = self.DeclareVectorOutputPort(
            "generalized_force",
            n,
            lambda c, o: o.SetFromVector(self._terms.Eval(c)[2]),
            prerequisites_of_calc=prerequisites,
        )
        self.spring_lengths = self.DeclareVectorOutputPort(
            "spring_lengths",
            springs,
            lambda c, o: o.SetFromVector(self._terms.Eval(c)[0]),
            prerequisites_of_calc=prerequisites,
        )
        self.spring_forces = self.DeclareVectorOutputPort(
            "spring_forces",
            springs,
            lambda c, o: o.SetFromVector(self._terms.Eval(c)[1]),
            prerequisites_of_calc=prerequisites,
        )

    def _CalcTerms(self, context: Context, value: AbstractValue) -> None:
        n = self._arm.num_angles
        lengths, d_phi, d_psi = spans_in_joint_frames(
            q_prime_rad=self.plant_state.Eval(context)[:n].reshape(-1, 2).T[:, :, None],
            radius_m=float(self.radius.Eval(context)[0]),
            arm=self._arm,
            holes=_SPRING_HOLES,
        )  # each (2m, 3, 1)
        lengths = lengths[:, :, 0]
        forces = spring_tensions_N(spring_lengths_m=lengths, arm=self._arm)
        # Q' = -J_Ls^T T_s, joint by joint: (2m, 1, 3) @ (2m, 3, 2) -> (2m, 1, 2).
        generalized = -(forces[:, None, :] @ np.concatenate((d_phi, d_psi), axis=2))
        value.set_value((lengths.reshape(-1), forces.reshape(-1), generalized.reshape(-1)))
