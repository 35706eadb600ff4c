"""The project side by side with general robotics libraries, in one run, on the same chain.

The peers (the ``bench`` extra: ``pip install '.[bench]'``) model the universal-joint
chain from the project's own D-H table (Table I for m segments): the base pose X_AD0,
then per row a revolute joint about z, a translation a along x and a twist alpha about x;
peer joint i is the model's angle ``angle_index[i]``. Drake's plant is built
independently (universal joints, ``vdscsm_drake.plant``), so it also checks the table.

- robotics-toolbox-python: an ETS of ``ET.SE3``, ``ET.Rz()``, ``ET.tx``, ``ET.Rx``;
  ``fkine`` + ``jacob0``, and position-only ``ik_LM`` (joint limits on, its tolerance set
  to the project's 1 um, started from the same arc as Whitney's IK);
- Pinocchio: a ``pin.Model`` of ``JointModelRZ`` joints placed by the same constants and an
  end frame; ``computeFrameJacobian`` (which runs the forward kinematics and places the
  frame) and the frame's translation;
- Drake: the plant, ``SetPositions`` + ``CalcPointsPositions`` +
  ``CalcJacobianTranslationalVelocity``, and a plain ``InverseKinematics`` (position
  constraint, the joint-limit box), started from the arc as ``drake_ik`` is and, in a
  second row, from the straight pose.

First, every peer's end position and translational Jacobian are compared with the
project's on 1000 random configurations inside the joint limits; a peer off by more than
1e-9 (m, m/rad; NaN counts as off) is not timed. Then each peer is timed on its own calls
only (configurations converted to its joint order beforehand), once per configuration as
its API is made for, against the project's batched call (N = 10^4) and its single call,
and the ratios project / peer are taken in the same run. IK times are per target, after
one warm-up solve; its ratio is taken on the targets both solve.

Stiffness and statics have no peer: the baseline is the straightforward per-configuration
loop on the Drake plant. Every cable hole is a point on its body (``CalcPointsPositions``,
``CalcJacobianTranslationalVelocity``); the spans, the cables that cross each joint and
the springs are assembled with numpy; eq. (20) from those, and Q(q) by virtual work with
``CalcGravityGeneralizedForces``, its tangent stiffness K(q) as the cables' E A / L_c
J_Lc^T J_Lc plus central differences of Q at the fixed tensions. Both are checked against
the project (eq. 20 to 1e-9 relative, Q to 1e-9 N m, K to the differences' accuracy). The
baseline takes the hole layout, the spring law and the box length from the project's arm.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable

import numpy as np
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import Solve
from pydrake.systems.framework import DiagramBuilder

from benchmarks.timing import figure, throughput_per_s
from vdscsm_drake.arm import Arm
from vdscsm_drake.drake_ik import drake_ik
from vdscsm_drake.ik import arc_start_rad, whitney_ik
from vdscsm_drake.kinematics import X_AD0, forward_kinematics, geometric_jacobian
from vdscsm_drake.params import load_params
from vdscsm_drake.plant import R_AH0, ArmPlant, add_arm_plant
from vdscsm_drake.statics import Loads, spring_tensions_N, statics_terms
from vdscsm_drake.stiffness import ARM_AXES, directional_stiffness_eq20

AGREEMENT = 1e-9  # largest difference from the project before a peer is timed [m, m/rad]
IK_TOLERANCE_M = 1e-6  # a solved target, by the project's forward kinematics
_FD_STEP_RAD = 1e-6  # central differences of Q in the statics baseline
NOT_INSTALLED = "not installed (pip install '.[bench]')"


def _installed(module: str) -> bool:
    """Whether the peer imports (a broken install counts as not installed)."""
    try:
        importlib.import_module(module)
    except Exception:
        return False
    return True


def _reached(q: np.ndarray, target: np.ndarray, arm: Arm) -> bool:
    error = forward_kinematics(q_rad=q, arm=arm).p_AE[0] - target
    return bool(np.linalg.norm(error) < IK_TOLERANCE_M)


# -- the chain in each peer ---------------------------------------------------------------


def _rtb_chain(arm: Arm):
    import roboticstoolbox as rtb
    from spatialmath import SE3

    table, limit = arm.dh, arm.joint_limit_rad
    assert not table.d_m.any(), "Table I has d = 0 in every row"
    ets = rtb.ET.SE3(SE3(X_AD0, check=False))
    for a, alpha in zip(table.a_m, table.alpha_rad, strict=True):
        ets = ets * rtb.ET.Rz(qlim=[-limit, limit])
        if a:
            ets = ets * rtb.ET.tx(float(a))
        if alpha:
            ets = ets * rtb.ET.Rx(float(alpha))
    return ets


def _pin_chain(arm: Arm):
    import pinocchio as pin

    table = arm.dh
    assert not table.d_m.any(), "Table I has d = 0 in every row"
    model = pin.Model()
    parent, placement = 0, pin.SE3(X_AD0)
    for i, (a, alpha) in enumerate(zip(table.a_m, table.alpha_rad, strict=True)):
        parent = model.addJoint(parent, pin.JointModelRZ(), placement, f"theta_{i + 1}")
        placement = pin.SE3(_tx_rx(a, alpha))
    frame = model.addFrame(pin.Frame("end", parent, 0, placement, pin.FrameType.OP_FRAME))
    return model, model.createData(), frame


def _tx_rx(a: float, alpha: float) -> np.ndarray:
    """Tx(a) Rx(alpha), the fixed part of a D-H row."""
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[1, 0, 0, a], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]], dtype=float)


class _Peer:
    """A peer's FK + Jacobian: ``native`` converts model q (untimed), ``call`` is timed,
    ``to_model`` turns its (p, J_v) back into model order (untimed)."""

    def __init__(
        self,
        *,
        native: Callable[[np.ndarray], object],
        call: Callable[[object], tuple[np.ndarray, np.ndarray]],
        to_model: Callable[[np.ndarray], np.ndarray],
    ) -> None:
        self.native, self.call, self.to_model = native, call, to_model


def _peers(arm: Arm, arm_plant: ArmPlant, ets) -> dict[str, _Peer | None]:
    """Every peer, None where it is not installed."""
    order = arm.dh.angle_index  # peer joint i is q[order[i]]

    def from_theta(J_theta: np.ndarray) -> np.ndarray:
        J = np.empty_like(J_theta)
        J[:, order] = J_theta
        return J

    peers: dict[str, _Peer | None] = {"robotics-toolbox": None, "pinocchio": None}
    if ets is not None:
        peers["robotics-toolbox"] = _Peer(
            native=lambda q: q[order],
            call=lambda theta: (ets.fkine(theta).t, ets.jacob0(theta)),
            to_model=from_theta,
        )
    if _installed("pinocchio"):
        import pinocchio as pin

        model, data, frame = _pin_chain(arm)
        world_aligned = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

        def pin_call(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            J = pin.computeFrameJacobian(model, data, theta, frame, world_aligned)
            return data.oMf[frame].translation, J

        peers["pinocchio"] = _Peer(native=lambda q: q[order], call=pin_call, to_model=from_theta)
    plant, context = arm_plant.plant, arm_plant.plant.CreateDefaultContext()
    end, world, origin = arm_plant.end_frame(), arm_plant.plant.world_frame(), np.zeros(3)
    kqdot = JacobianWrtVariable.kQDot

    def drake_call(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        plant.SetPositions(context, positions)
        p = plant.CalcPointsPositions(context, end, origin, world)
        J = plant.CalcJacobianTranslationalVelocity(context, kqdot, end, origin, world, world)
        return p, J

    peers["drake"] = _Peer(
        native=arm_plant.plant_positions,
        call=drake_call,
        to_model=lambda J: J @ arm_plant.model_to_plant,
    )
    return peers


def _project_fk_jacobian(q: np.ndarray, arm: Arm) -> np.ndarray:
    pose = forward_kinematics(q_rad=q, arm=arm)
    return geometric_jacobian(pose=pose, arm=arm)


def _agreement(peer: _Peer, q: np.ndarray, arm: Arm) -> dict[str, float]:
    """Largest |p_peer - p| [m] and |J_peer - J_v| [m/rad] (NaN stays NaN)."""
    pose = forward_kinematics(q_rad=q, arm=arm)
    J = geometric_jacobian(pose=pose, arm=arm)[:, 3:]
    p_errors, J_errors = [], []
    for k in range(len(q)):
        p, J_native = peer.call(peer.native(q[k]))
        p_errors.append(np.abs(np.reshape(p, 3) - pose.p_AE[k]).max())
        J_errors.append(np.abs(peer.to_model(np.asarray(J_native)[:3]) - J[k]).max())
    return {"position_m": float(np.max(p_errors)), "jacobian_m_per_rad": float(np.max(J_errors))}


def _per_item(call: Callable, items: list, *, repeats: int) -> dict[str, float]:
    def loop() -> None:
        for item in items:
            call(item)

    return throughput_per_s(loop, items=len(items), repeats=repeats)


# -- figures --------------------------------------------------------------------------------


def run(*, quick: bool) -> list[dict]:
    results = []
    for segments in (2, 6):
        params = load_params(overrides=[f"chain: {{num_segments: {segments}}}"])
        arm = Arm.from_params(params)
        arm_plant = add_arm_plant(DiagramBuilder(), params=params, time_step_s=0.005)
        ets = _rtb_chain(arm) if _installed("roboticstoolbox") else None
        judged = segments == 2 and not quick
        results += _kinematics(arm, arm_plant, ets, quick=quick, judged=judged)
        results += _ik(arm, arm_plant, ets, quick=quick, judged=judged)
        results += _stiffness(arm, arm_plant, quick=quick, judged=judged)
        results += _statics(arm, arm_plant, quick=quick)
    return results


def _kinematics(arm: Arm, arm_plant: ArmPlant, ets, *, quick: bool, judged: bool) -> list[dict]:
    m = arm.num_segments
    rng = np.random.default_rng(11)
    limit = arm.joint_limit_rad
    checked = rng.uniform(-limit, limit, (50 if quick else 1000, arm.num_angles))
    batch = rng.uniform(-limit, limit, (200 if quick else 10_000, arm.num_angles))
    per_call = batch[: 50 if quick else 1000]
    repeats = 2 if quick else 7
    batched = throughput_per_s(
        lambda: _project_fk_jacobian(batch, arm), items=len(batch), repeats=repeats
    )
    single = _per_item(lambda q: _project_fk_jacobian(q, arm), list(per_call), repeats=repeats)
    results = [
        figure(f"project fk+jacobian batched, m={m}, N={len(batch)}", "configurations/s", batched),
        figure(
            f"project fk+jacobian one call per configuration, m={m}", "configurations/s", single
        ),
    ]
    for name, peer in _peers(arm, arm_plant, ets).items():
        label = f"{name} fk+jacobian per configuration, m={m}"
        is_target = name == "pinocchio"
        batched_at_least = 3.0 if m == 2 else 2.0
        target = (
            f"project batched >= {batched_at_least:g} x, one call per configuration >= 0.5 x"
            if is_target
            else None
        )
        if peer is None:
            results.append(_unavailable(label, NOT_INSTALLED, target=target))
            continue
        agree = _agreement(peer, checked, arm)
        if not max(agree.values()) <= AGREEMENT:
            results.append(_unavailable(label, "disagrees: not timed", target, agreement=agree))
            continue
        native = [peer.native(q) for q in per_call]
        stats = _per_item(peer.call, native, repeats=repeats)
        ratio = batched["median"] / stats["median"]
        results.append(
            figure(
                label,
                "configurations/s",
                stats,
                target=target,
                met=bool(ratio >= batched_at_least and single["median"] >= 0.5 * stats["median"])
                if is_target and not quick
                else None,
                ratio_batched=ratio,
                ratio_single=single["median"] / stats["median"],
                agreement=agree,
            )
        )
    return results


def _ik(arm: Arm, arm_plant: ArmPlant, ets, *, quick: bool, judged: bool) -> list[dict]:
    m = arm.num_segments
    rng = np.random.default_rng(12)
    count = 10 if quick else 200
    q = rng.uniform(-arm.joint_limit_rad, arm.joint_limit_rad, (count, arm.num_angles))
    targets = forward_kinematics(q_rad=q, arm=arm).p_AE
    starts = arc_start_rad(p_AE_targets_m=targets, arm=arm)
    success = whitney_ik(arm=arm, p_AE_target_m=targets).success
    whitney = throughput_per_s(
        lambda: whitney_ik(arm=arm, p_AE_target_m=targets), items=count, repeats=2 if quick else 5
    )
    results = [
        figure(
            f"project Whitney IK batched, m={m}, {count} targets",
            "targets/s",
            whitney,
            success_rate=float(np.mean(success)),
        )
    ]
    label = f"robotics-toolbox ik_LM position-only, m={m}, {count} targets"
    target = "project batched Whitney >= 20 x, 100 % solved" if m == 2 else None
    if ets is None:
        results.append(_unavailable(label, NOT_INSTALLED, target=target))
    else:
        rtb_times, rtb_solved = _solve_each(_rtb_solver(ets, arm), targets, starts)
        rtb = _per_target(rtb_times)
        ratio = whitney["median"] / rtb["median"]
        results.append(
            figure(
                label,
                "targets/s",
                rtb,
                target=target,
                met=bool(ratio >= 20.0 and np.all(success)) if judged else None,
                ratio_batched=ratio,
                success_rate=float(np.mean(rtb_solved)),
            )
        )
    if m != 2:
        return results
    project_times, project_solved = _solve_each(
        lambda t, _: drake_ik(arm_plant=arm_plant, p_AE_target_m=t).success, targets, starts
    )
    for start_name, plain_starts in (("the arc", starts), ("straight", np.zeros_like(starts))):
        plain_times, plain_solved = _solve_each(
            lambda t, start: _plain_drake_ik(arm_plant, t, start), targets, plain_starts
        )
        both = project_solved & plain_solved
        ratio = (
            float(np.median(project_times[both]) / np.median(plain_times[both]))
            if both.any()
            else None
        )
        is_target = start_name == "the arc"
        results.append(
            figure(
                f"drake plain InverseKinematics from {start_name}, m={m}, {count} targets",
                "targets/s",
                _per_target(plain_times),
                target="project drake_ik median time <= 1.0 x, on the targets both solve"
                if is_target
                else None,
                met=bool(ratio is not None and ratio <= 1.0) if is_target and judged else None,
                ratio_time=ratio,
                success_rate=float(np.mean(plain_solved)),
                solved_by_both=int(both.sum()),
            )
        )
    results.append(
        figure(
            f"project MathematicalProgram IK (drake_ik), m={m}, {count} targets",
            "targets/s",
            _per_target(project_times),
            success_rate=float(np.mean(project_solved)),
        )
    )
    return results


def _solve_each(
    solve: Callable[[np.ndarray, np.ndarray], bool], targets: np.ndarray, starts: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Each target solved once (after one warm-up solve): times [s] and successes."""
    solve(targets[0], starts[0])
    times, solved = np.empty(len(targets)), np.empty(len(targets), dtype=bool)
    for k, (target, start) in enumerate(zip(targets, starts, strict=True)):
        started = time.perf_counter()
        solved[k] = solve(target, start)
        times[k] = time.perf_counter() - started
    return times, solved


def _per_target(times: np.ndarray) -> dict[str, float]:
    """Targets per second from the median time per target (p10/p90 of 1/time)."""
    rates = 1.0 / times
    return {
        "median": float(1.0 / np.median(times)),
        "p10": float(np.percentile(rates, 10)),
        "p90": float(np.percentile(rates, 90)),
        "runs": len(times),
        "median_time_ms": float(np.median(times) * 1e3),
    }


def _rtb_solver(ets, arm: Arm) -> Callable[[np.ndarray, np.ndarray], bool]:
    """ik_LM on one target; its error measure is E = e^T e / 2, so 1 um is E = 5e-13. The
    timing includes building the target's SE3 and the project's check of the answer
    (~20 us), as every IK row's does (``drake_ik`` checks its own)."""
    from spatialmath import SE3

    order = arm.dh.angle_index

    def solve(target: np.ndarray, start: np.ndarray) -> bool:
        solution = ets.ik_LM(
            SE3(*target),
            q0=start[order],
            mask=[1, 1, 1, 0, 0, 0],
            joint_limits=True,
            tol=0.5 * IK_TOLERANCE_M**2,
        )
        if not solution.success:
            return False
        q = np.empty(arm.num_angles)
        q[order] = solution.q
        return _reached(q, target, arm)

    return solve


def _plain_drake_ik(arm_plant: ArmPlant, target: np.ndarray, start: np.ndarray) -> bool:
    """Drake's InverseKinematics as a user would call it: position within 1e-7 m, the
    joint-limit box, ``start`` (model order) as the initial guess."""
    arm, plant = arm_plant.arm, arm_plant.plant
    ik = InverseKinematics(plant, with_joint_limits=False)
    limit = np.full(arm.num_angles, arm.joint_limit_rad)
    ik.get_mutable_prog().AddBoundingBoxConstraint(-limit, limit, ik.q())
    ik.AddPositionConstraint(
        arm_plant.end_frame(), np.zeros(3), plant.world_frame(), target - 1e-7, target + 1e-7
    )
    result = Solve(ik.prog(), arm_plant.plant_positions(start))
    if not result.is_success():
        return False
    return _reached(arm_plant.model_angles(result.GetSolution(ik.q())), target, arm)


def _stiffness(arm: Arm, arm_plant: ArmPlant, *, quick: bool, judged: bool) -> list[dict]:
    m = arm.num_segments
    rng = np.random.default_rng(13)
    limit = arm.joint_limit_rad
    batch = rng.uniform(-limit, limit, (200 if quick else 10_000, arm.num_angles))
    radius_m = 0.04
    baseline = _PlantStiffness(arm_plant, radius_m=radius_m)
    loop_q = list(batch[: 10 if quick else 300])
    project = directional_stiffness_eq20(q_rad=np.array(loop_q), radius_m=radius_m, arm=arm)
    reference = np.array([baseline(q) for q in loop_q])
    relative = float(np.max(np.abs(reference / project - 1.0)))
    repeats = 2 if quick else 5
    batched = throughput_per_s(
        lambda: directional_stiffness_eq20(q_rad=batch, radius_m=radius_m, arm=arm),
        items=len(batch),
        repeats=repeats,
    )
    loop = _per_item(baseline, loop_q, repeats=repeats)
    ratio = batched["median"] / loop["median"]
    return [
        figure(
            f"project eq. (20) stiffness map batched, m={m}, N={len(batch)}",
            "configurations/s",
            batched,
        ),
        figure(
            f"baseline eq. (20) per configuration on the Drake plant, m={m}",
            "configurations/s",
            loop,
            target="project batched >= 20 x" if m == 2 else None,
            met=bool(ratio >= 20.0 and relative < 1e-9) if judged else None,
            ratio_batched=ratio,
            agreement={"relative": relative},
        ),
    ]


def _statics(arm: Arm, arm_plant: ArmPlant, *, quick: bool) -> list[dict]:
    m = arm.num_segments
    rng = np.random.default_rng(14)
    limit = arm.joint_limit_rad
    count = 200 if quick else 10_000
    q = rng.uniform(-limit, limit, (count, arm.num_angles))
    tensions_N = rng.uniform(0.0, 60.0, (count, arm.num_cables))
    radius_m, mass_kg = 0.04, 0.2
    loads = Loads.with_hanging_mass(mass_kg=mass_kg)
    baseline = _PlantStatics(arm_plant, radius_m=radius_m, mass_kg=mass_kg)
    size = 10 if quick else 100
    loop = list(zip(q[:size], tensions_N[:size], strict=True))

    def project(rows: slice):
        return statics_terms(
            q_rad=q[rows], radius_m=radius_m, arm=arm, loads=loads, cable_tensions=tensions_N[rows]
        )

    terms = project(slice(0, len(loop)))
    reference = [baseline(*item) for item in loop]
    Q_error = float(
        np.max(
            [np.abs(Q - terms.generalized_force_N_m[k]).max() for k, (Q, _) in enumerate(reference)]
        )
    )
    K_scale = np.abs(terms.stiffness_N_m_per_rad).max(axis=(1, 2))
    K_error = float(
        np.max(
            [
                np.abs(K - terms.stiffness_N_m_per_rad[k]).max() / K_scale[k]
                for k, (_, K) in enumerate(reference)
            ]
        )
    )
    repeats = 2 if quick else 5
    batched = throughput_per_s(lambda: project(slice(None)), items=count, repeats=repeats)
    per_config = _per_item(lambda item: baseline(*item), loop, repeats=repeats)
    return [
        figure(
            f"project statics Q(q) and K(q) batched, m={m}, N={count}",
            "configurations/s",
            batched,
        ),
        figure(
            f"baseline Q(q) and K(q) per configuration on the Drake plant, m={m}",
            "configurations/s",
            per_config,
            ratio_batched=batched["median"] / per_config["median"],
            agreement={"generalized_force_N_m": Q_error, "stiffness_relative": K_error},
        ),
    ]


class _PlantCables:
    """One configuration the plain way on the Drake plant: the cable holes as points on
    the plant's bodies, their Jacobians, numpy for the rest (plant coordinates)."""

    def __init__(self, arm_plant: ArmPlant, *, radius_m: float) -> None:
        arm, plant = arm_plant.arm, arm_plant.plant
        self.arm_plant, self.context = arm_plant, plant.CreateDefaultContext()
        r_c = float(arm.hole_radius_m(radius_m=radius_m))
        beta = arm.cable_hole_angles_rad.reshape(-1)
        circle = np.stack([r_c * np.cos(beta), r_c * np.sin(beta), np.zeros_like(beta)])
        # Hole planes: the box exit (fixed in A) and each unit's plane, d_B from its joint.
        self.p_BH = circle + np.array([[0.0], [0.0], [arm.d_b_m]])
        self.p_AH0 = R_AH0 @ circle - np.array([[arm.d_a_m], [0.0], [0.0]])
        self.frames = [body.body_frame() for body in arm_plant.units]
        self.segment_of_cable = np.repeat(np.arange(arm.num_segments), 3)

    def set_configuration(self, q: np.ndarray) -> None:
        self.arm_plant.plant.SetPositions(self.context, self.arm_plant.plant_positions(q))

    def cables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Cable lengths (3m,), J_Lc (3m, 4m'), spring lengths (6m,), J_Ls (6m, 4m')."""
        arm, plant, context = self.arm_plant.arm, self.arm_plant.plant, self.context
        world = plant.world_frame()
        points = [self.p_AH0]
        jacobians = [np.zeros((3 * arm.num_cables, arm.num_angles))]
        for frame in self.frames:
            points.append(plant.CalcPointsPositions(context, frame, self.p_BH, world))
            jacobians.append(
                plant.CalcJacobianTranslationalVelocity(
                    context, JacobianWrtVariable.kQDot, frame, self.p_BH, world, world
                )
            )
        lengths = np.full(arm.num_cables, arm.box_length_m)
        J_Lc = np.zeros((arm.num_cables, arm.num_angles))
        spring_rows, spring_lengths = [], []
        for joint in range(arm.num_joints):
            span = points[joint + 1] - points[joint]  # (3, 3m)
            span_length = np.linalg.norm(span, axis=0)
            dJ = (jacobians[joint + 1] - jacobians[joint]).reshape(arm.num_cables, 3, -1)
            rows = np.einsum("ic,cij->cj", span / span_length, dJ)  # d|span|/dq', (3m, 4m)
            crossing = self.segment_of_cable >= joint // 2
            lengths[crossing] += span_length[crossing]
            J_Lc[crossing] += rows[crossing]
            # The springs sit at the holes of group 1 (the first three), one per joint.
            spring_rows.append(rows[:3])
            spring_lengths.append(span_length[:3])
        return lengths, J_Lc, np.concatenate(spring_lengths), np.concatenate(spring_rows)


class _PlantStiffness(_PlantCables):
    """eq. (20) directional stiffness along X, Y, Z of one configuration, (3,) [N/m]."""

    def __call__(self, q: np.ndarray) -> np.ndarray:
        arm_plant = self.arm_plant
        arm, plant = arm_plant.arm, arm_plant.plant
        self.set_configuration(q)
        lengths, J_Lc, _, J_Ls = self.cables()
        K = (J_Lc.T * (arm.cable_axial_rigidity_N / lengths)) @ J_Lc
        K += arm.spring_stiffness_N_per_m * J_Ls.T @ J_Ls
        world = plant.world_frame()
        J_end = plant.CalcJacobianTranslationalVelocity(
            self.context,
            JacobianWrtVariable.kQDot,
            arm_plant.end_frame(),
            np.zeros(3),
            world,
            world,
        )
        C = J_end @ np.linalg.solve(K, J_end.T)
        return 1.0 / np.einsum("di,ij,dj->d", ARM_AXES, C, ARM_AXES)


class _PlantStatics(_PlantCables):
    """Q(q) by virtual work (eq. 16-18) with given cable tensions and a mass at the end:
    gravity from the plant (units and payload) minus J_Lc^T T_c and J_Ls^T T_s; and K(q) =
    E A / L_c J_Lc^T J_Lc - dQ/dq at the fixed tensions, by central differences; model
    order, [N m] and [N m/rad]."""

    def __init__(self, arm_plant: ArmPlant, *, radius_m: float, mass_kg: float) -> None:
        super().__init__(arm_plant, radius_m=radius_m)
        arm_plant.set_payload_mass(self.context, mass_kg=mass_kg)

    def generalized_force(self, q: np.ndarray, tensions_N: np.ndarray) -> np.ndarray:
        arm_plant = self.arm_plant
        self.set_configuration(q)
        _, J_Lc, spring_lengths, J_Ls = self.cables()
        springs = spring_tensions_N(spring_lengths_m=spring_lengths, arm=arm_plant.arm)
        gravity = arm_plant.plant.CalcGravityGeneralizedForces(self.context)
        return arm_plant.model_to_plant.T @ (gravity - J_Lc.T @ tensions_N - J_Ls.T @ springs)

    def __call__(self, q: np.ndarray, tensions_N: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        arm, P = self.arm_plant.arm, self.arm_plant.model_to_plant
        steps = _FD_STEP_RAD * np.eye(arm.num_angles)
        dQ = np.stack(
            [
                self.generalized_force(q + step, tensions_N)
                - self.generalized_force(q - step, tensions_N)
                for step in steps
            ],
            axis=1,
        ) / (2.0 * _FD_STEP_RAD)
        Q = self.generalized_force(q, tensions_N)
        lengths, J_Lc, _, _ = self.cables()
        J_Lc_model = J_Lc @ P
        K = (J_Lc_model.T * (arm.cable_axial_rigidity_N / lengths)) @ J_Lc_model - dQ
        return Q, K


def _unavailable(name: str, reason: str, target: str | None = None, **extra) -> dict:
    """The row of a peer that is not installed or was not timed."""
    return figure(name, reason, {"median": None}, target=target, **extra)
