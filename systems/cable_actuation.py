"""``CableActuation``: the cables and the springs on the plant, one compiled call per step.

Cables: elastic, pull-only, from the spools to their anchors. Each cable's unstretched
length u is its straight-pose length plus the spool's pay-out; its tension is
T = max((E A / u) (L(q, r) - u) + c dL/dt, 0) while taut (L > u) and 0 when slack, with L
the model's cable length (eq. 3-5 over the joints it crosses) and c the optional cable
damping. Their generalized force on the plant is -J_Lc^T T; with hole friction
(``cables.hole_friction_coefficient`` > 0) each span carries its share of T
(``vdscsm_drake.hole_friction``, the cable sliding the way its spool turns, regularised
on the spool's speed by ``station.cable_friction_speed_m_per_s``) and T is the tension at
the spool.

Springs: the axial springs over the holes of group 1 at every joint (eq. 16, 22). A
spring's length is its joint's span at the hole angle beta_{1,i} (the span cable i
crosses too); its force is T_s = k_a (L_s - (d_A + d_B)) - preload, positive in tension,
in tension and compression alike, and its generalized force is -J_Ls^T T_s. The bending
force T_b is neglected (Fig. 11). The holes sit at r_c = r - inset, so they move with the
screw (which is why the springs are not Drake ``LinearSpringDamper`` elements, whose
attachment points are fixed).

Both are ``cables.chain_forces_into``, evaluated in the plant's own joint angles q' (the
plant's positions, joint by joint), so no permutation is needed, once per plant step into
one cache entry that every output reads.

Ports (every vector SI; spring 3 j + i for joint j and hole i):
- input ``plant_state`` (8m): the plant's [q'; v'];
- input ``radius`` (1) [m]: the corner-block radius r (from the screw);
- input ``spool_payouts`` (3m) [m]: cable released from each spool;
- input ``reel_in_speeds`` (3m) [m/s]: cable each spool reels in per second (negative
  paying out);
- output ``tensions`` (3m) [N];
- output ``spring_lengths`` (6m) [m] and ``spring_forces`` (6m) [N];
- output ``cable_generalized_force`` and ``spring_generalized_force`` (4m) [N m], in the
  plant's velocity order;
- output ``generalized_force`` (4m) [N m]: their sum, the plant's applied force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    LeafSystem,
    OutputPort,
    ValueProducer,
)

from vdscsm_drake import cables
from vdscsm_drake.arm import Arm, ArmConstants
from vdscsm_drake.compiled import kernel
from vdscsm_drake.hole_friction import regularised_sliding
from vdscsm_drake.variable_diameter_unit import hole_radius


@dataclass
class _ChainForces:
    """The cache entry: one evaluation's inputs and results (written in place)."""

    unstretched_lengths: np.ndarray  # (3m,) u [m]
    tensions: np.ndarray  # (3m,) [N]
    cable_force: np.ndarray  # (2m, 2) -J_Lc^T T [N m]
    spring_lengths: np.ndarray  # (6m,) [m]
    spring_forces: np.ndarray  # (6m,) [N]
    spring_force: np.ndarray  # (2m, 2) -J_Ls^T T_s [N m]
    generalized_force: np.ndarray  # (4m,) the sum [N m]

    @classmethod
    def zeros(cls, arm: Arm) -> _ChainForces:
        joints = (arm.num_joints, 2)
        return cls(
            unstretched_lengths=np.zeros(arm.num_cables),
            tensions=np.zeros(arm.num_cables),
            cable_force=np.zeros(joints),
            spring_lengths=np.zeros(arm.num_springs),
            spring_forces=np.zeros(arm.num_springs),
            spring_force=np.zeros(joints),
            generalized_force=np.zeros(arm.num_angles),
        )


class CableActuation(LeafSystem):
    """Cable tensions, spring forces and their generalized force on the plant (one
    compiled evaluation per step)."""

    def __init__(
        self, *, arm: Arm, friction_speed_m_per_s: float, damping_N_s_per_m: float = 0.0
    ) -> None:
        super().__init__()
        n = arm.num_angles
        self._check_radius = arm.unit.check_radius
        self._radius_checked = math.nan  # the last radius found in range (it rarely moves)
        # _forces_into's arguments after the inputs.
        self._constants = (
            cables.straight_cable_lengths_m(arm=arm),
            float(damping_N_s_per_m),
            float(friction_speed_m_per_s),
            arm.constants,
        )
        self.plant_state = self.DeclareVectorInputPort("plant_state", 2 * n)
        self.radius = self.DeclareVectorInputPort("radius", 1)
        self.spool_payouts = self.DeclareVectorInputPort("spool_payouts", arm.num_cables)
        self.reel_in_speeds = self.DeclareVectorInputPort("reel_in_speeds", arm.num_cables)
        self._forces = self.DeclareCacheEntry(
            "cable and spring forces",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(_ChainForces.zeros(arm)),
                calc=self._CalcForces,
            ),
            {self.all_input_ports_ticket()},
        )
        self.tensions = self._declare_output("tensions", arm.num_cables, "tensions")
        self.spring_lengths = self._declare_output(
            "spring_lengths", arm.num_springs, "spring_lengths"
        )
        self.spring_forces = self._declare_output("spring_forces", arm.num_springs, "spring_forces")
        self.cable_generalized_force = self._declare_output(
            "cable_generalized_force", n, "cable_force"
        )
        self.spring_generalized_force = self._declare_output(
            "spring_generalized_force", n, "spring_force"
        )
        self.generalized_force = self._declare_output("generalized_force", n, "generalized_force")

    def _declare_output(self, name: str, size: int, field: str) -> OutputPort:
        """An output port that copies ``field`` of the cache entry."""

        def calc(context: Context, output: BasicVector) -> None:
            output.SetFromVector(getattr(self._forces.Eval(context), field).reshape(-1))

        return self.DeclareVectorOutputPort(
            name, size, calc, prerequisites_of_calc={self._forces.ticket()}
        )

    def _CalcForces(self, context: Context, value: AbstractValue) -> None:
        forces: _ChainForces = value.get_mutable_value()
        radius = self.radius.Eval(context)[0]
        if radius != self._radius_checked:  # (NaN never equals: always checked)
            self._check_radius(radius)
            self._radius_checked = radius
        _forces_into(
            self.plant_state.Eval(context),
            radius,
            self.spool_payouts.Eval(context),
            self.reel_in_speeds.Eval(context),
            *self._constants,
            forces.unstretched_lengths,
            forces.tensions,
            forces.cable_force,
            forces.spring_lengths,
            forces.spring_forces,
            forces.spring_force,
            forces.generalized_force,
        )


@kernel
def _forces_into(
    plant_state,
    radius,
    payouts,
    reel_in_speeds,
    straight_lengths,
    damping,
    friction_speed,
    arm_fields,
    unstretched_lengths,
    tensions,
    cable_force,
    spring_lengths,
    spring_forces,
    spring_force,
    generalized_force,
):
    """``cables.chain_forces_into`` at the plant's [q'; v'] (8m), the radius r (holes at
    ``hole_radius``), the pay-outs (``cables.unstretched_length_from_payout``) and the
    cables sliding as their spools reel them in (``hole_friction.regularised_sliding``), then
    the sum of the cables' and springs' generalized forces (4m), all written in place."""
    arm = ArmConstants(*arm_fields)
    joints = cable_force.shape[0]
    state = plant_state.reshape((2, joints, 2))
    sliding = np.empty(payouts.shape[0])
    for c in range(payouts.shape[0]):
        unstretched_lengths[c] = cables.unstretched_length_from_payout(
            payouts[c], straight_lengths[c]
        )
        sliding[c] = regularised_sliding(reel_in_speeds[c], friction_speed)
    cables.chain_forces_into(
        state[0],
        state[1],
        hole_radius(radius, arm.hole_inset_m),
        unstretched_lengths,
        damping,
        sliding,
        arm_fields,
        tensions,
        cable_force,
        spring_lengths,
        spring_forces,
        spring_force,
    )
    for j in range(joints):
        for a in range(2):
            generalized_force[2 * j + a] = cable_force[j, a] + spring_force[j, a]
