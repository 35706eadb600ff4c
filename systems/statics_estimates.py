"""``StaticsEstimates``: the pose, the payload and the end position of an arm without joint
sensors, from what its drivers measure (the prototype, the digital twin, and the
simulated station's controller when it reads the drives).

- pose: forward statics (``vdscsm_drake.forward_statics``) of the cables' unstretched
  lengths (the measured pay-outs), at the measured radius, under gravity and the estimated
  payload, from the last estimate's q: the equilibrium the spools hold the arm in, sag of
  the springs included;
- payload: the hung mass that best balances the statics at that pose with the tensions the
  coil currents balance (``CableDriveModel.tension_from_current_N``; it ignores the
  gearhead's friction): Q(q, T_measured) = Q_0 + m J_p^T g = 0 in the least-squares sense
  (``statics.hung_mass_fit_kernel``),
  low-passed with ``station.payload_filter_time_constant_s`` and kept in [0,
  ``MAX_END_MASS_KG``] (the largest end mass the parameters accept);
- end position: forward kinematics of the pose or, while the optional input
  ``end_position_measured`` has a fresh sample (a motion-capture system,
  ``systems.motion_capture_replay``), that measurement;
- v: the change of q over the last period (backward difference);
- ``estimate_converged``: 1 while forward statics converged to a stable equilibrium inside
  the joint limits and the payload fit is finite, else 0. An estimate that did not
  converge is a fault on the prototype build (``ArmHardware``) and holds the controller
  still on the simulated one, never a silent value; the next estimate starts again from
  the last converged one.

What it cannot see: anything that the model of the arm does not hold (a spring rate, a
mass or a friction the model gets wrong moves the true arm away from the estimate; the
motion-capture input is what sees that), and the gearhead friction in the currents.

The pose, the tensions and the fit are computed once per input change (cached, with direct
feedthrough, like the drivers' feedback they come from); the periodic update stores q
(the next warm start), v and the filtered payload.

Ports: inputs ``spool_payouts`` (3m) [m], ``cable_currents`` (3m) [A] (the cable motors'
coil currents), ``radius`` (1) [m], optional ``end_position_measured`` (4): [x, y, z [m],
fresh (1) or not (0)]; outputs ``joint_state`` (8m) [rad, rad/s], ``cable_tensions`` (3m)
[N], ``end_position`` (3) [m], ``payload`` (1) [kg], ``estimate_converged`` (1). The
estimates take no other current: in the simulated station the screw motor's follows the
controller's speed command, and an input that held it would have the estimate computed
again after every update of the controller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiscreteValues,
    LeafSystem,
    ValueProducer,
)

from systems.warm_up import warm_up
from vdscsm_drake.arm import Arm
from vdscsm_drake.cable_drive_model import CableDriveModel
from vdscsm_drake.cables import straight_cable_lengths_m, unstretched_length_from_payout
from vdscsm_drake.compiled import kernel, writable
from vdscsm_drake.forward_statics import forward_statics_kernel
from vdscsm_drake.params import MAX_END_MASS_KG, Params
from vdscsm_drake.statics import hung_mass_fit_kernel, standard_gravity_m_per_s2

# Forward statics from the last estimate: at most this many Newton steps, to this residual.
_MAX_ITERATIONS = 30
_TOLERANCE_N_M = 1e-10


@dataclass
class _Estimate:
    """The estimate at the current inputs."""

    q_rad: np.ndarray
    cable_tensions_N: np.ndarray  # from the currents
    p_AE_m: np.ndarray
    payload_fit_kg: float  # this sample's least-squares payload, before the filter
    converged: bool


class StaticsEstimates(LeafSystem):
    """Pose by forward statics, payload from the currents, end position (or motion capture)."""

    def __init__(self, *, params: Params, period_s: float) -> None:
        super().__init__()
        arm = self._arm = Arm.from_params(params)
        self._drive = CableDriveModel.from_params(params)
        self._period = period_s
        self._blend = min(period_s / params.station.payload_filter_time_constant_s, 1.0)
        self._gravity = standard_gravity_m_per_s2()
        self._at_rest = np.zeros((1, arm.num_cables))  # no cable sliding: no hole friction
        self._straight_lengths_m = straight_cable_lengths_m(arm=arm)
        n = arm.num_angles
        self.spool_payouts = self.DeclareVectorInputPort("spool_payouts", arm.num_cables)
        self.cable_currents = self.DeclareVectorInputPort("cable_currents", arm.num_cables)
        self.radius = self.DeclareVectorInputPort("radius", 1)
        self.end_position_measured = self.DeclareVectorInputPort("end_position_measured", 4)
        # [q at the last update [rad]; v over the last period [rad/s]; payload [kg]]
        self._state = self.DeclareDiscreteState(np.zeros(2 * n + 1))
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._Update)
        self._estimate = self.DeclareCacheEntry(
            "the estimate at the current inputs",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(_Estimate(None, None, None, 0.0, False)),
                calc=self._CalcEstimate,
            ),
            {
                self.spool_payouts.ticket(),
                self.cable_currents.ticket(),
                self.radius.ticket(),
                self.xd_ticket(),
            },
        )
        self.joint_state = self.DeclareVectorOutputPort("joint_state", 2 * n, self._CalcState)
        self.cable_tensions = self.DeclareVectorOutputPort(
            "cable_tensions", arm.num_cables, self._CalcTensions
        )
        self.end_position = self.DeclareVectorOutputPort("end_position", 3, self._CalcEnd)
        self.payload = self.DeclareVectorOutputPort("payload", 1, self._CalcPayload)
        self.estimate_converged = self.DeclareVectorOutputPort(
            "estimate_converged", 1, self._CalcConverged
        )
        warm_up(
            self,
            inputs={
                "spool_payouts": np.zeros(arm.num_cables),
                "cable_currents": np.zeros(arm.num_cables),
                "radius": [params.unit.radius_m],
                "end_position_measured": np.zeros(4),
            },
        )

    def _stored(self, context: Context) -> np.ndarray:
        return context.get_discrete_state(self._state).get_value()

    def _CalcEstimate(self, context: Context, value: AbstractValue) -> None:
        arm = self._arm
        stored = self._stored(context)
        hole_radius = float(arm.hole_radius_m(radius_m=float(self.radius.Eval(context)[0])))
        tensions = self._drive.tension_from_current_N(self.cable_currents.Eval(context))
        # The inputs are the drivers', checked by the host: the compiled call directly.
        q, p_AE, fit, converged = _estimate_kernel(
            writable(stored[: arm.num_angles]),
            self.spool_payouts.Eval(context),
            self._straight_lengths_m,
            self._at_rest,
            hole_radius,
            arm.constants,
            self._gravity,
            float(stored[-1]),
            tensions,
            arm.joint_limit_rad,
        )
        estimate: _Estimate = value.get_mutable_value()
        estimate.q_rad = q
        estimate.cable_tensions_N = tensions
        estimate.p_AE_m = p_AE
        estimate.payload_fit_kg = float(fit)
        estimate.converged = bool(converged)

    def _Update(self, context: Context, discrete: DiscreteValues) -> None:
        """The next warm start, v and the filtered payload; an estimate that did not
        converge leaves the last converged ones (and v zero)."""
        estimate: _Estimate = self._estimate.Eval(context)
        stored = self._stored(context)
        n = self._arm.num_angles
        if not estimate.converged:
            discrete.get_mutable_vector(self._state).SetFromVector(
                np.concatenate([stored[:n], np.zeros(n), stored[-1:]])
            )
            return
        payload = stored[-1] + self._blend * (estimate.payload_fit_kg - stored[-1])
        discrete.get_mutable_vector(self._state).SetFromVector(
            np.concatenate(
                [
                    estimate.q_rad,
                    (estimate.q_rad - stored[:n]) / self._period,
                    [min(max(payload, 0.0), MAX_END_MASS_KG)],
                ]
            )
        )

    def _CalcState(self, context: Context, output: BasicVector) -> None:
        n = self._arm.num_angles
        v = self._stored(context)[n : 2 * n]
        output.SetFromVector(np.concatenate([self._estimate.Eval(context).q_rad, v]))

    def _CalcTensions(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._estimate.Eval(context).cable_tensions_N)

    def _CalcEnd(self, context: Context, output: BasicVector) -> None:
        port = self.end_position_measured
        if port.HasValue(context):
            measured = port.Eval(context)
            if measured[3] > 0.5:
                output.SetFromVector(measured[:3])
                return
        output.SetFromVector(self._estimate.Eval(context).p_AE_m)

    def _CalcPayload(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._stored(context)[-1])

    def _CalcConverged(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, float(self._estimate.Eval(context).converged))


@kernel
def _estimate_kernel(
    q_start,
    payouts,
    straight_lengths,
    at_rest,
    hole_radius,
    arm_fields,
    gravity,
    payload_kg,
    tensions,
    joint_limit,
):
    """One estimate (module docstring) in one compiled call: forward statics of the
    unstretched lengths of the pay-outs from q_start under gravity and the payload
    (``forward_statics_kernel``, no hole friction), the hung-mass fit of the tensions at
    its pose (``hung_mass_fit_kernel``), and whether it converged (residual, stable,
    inside the joint limits, a finite fit). Returns (q, p_AE, fit, converged)."""
    no_load = np.zeros(3)
    unstretched = unstretched_length_from_payout(payouts, straight_lengths)
    q, _, _, p_AE, residual, _, stable, _ = forward_statics_kernel(
        q_start.reshape(1, -1).copy(),
        unstretched.reshape(1, -1),
        at_rest,
        hole_radius,
        arm_fields,
        gravity,
        payload_kg * gravity,
        no_load,
        _TOLERANCE_N_M,
        _MAX_ITERATIONS,
        True,
    )
    fit = hung_mass_fit_kernel(q[0], hole_radius, tensions, arm_fields, gravity, no_load, no_load)
    converged = (
        residual[0] < _TOLERANCE_N_M
        and stable[0]
        and np.abs(q[0]).max() <= joint_limit
        and np.isfinite(fit)
    )
    return q[0], p_AE[0], fit, converged
