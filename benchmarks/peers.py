"""The project side by side with general robotics libraries, in one run, on the same chain.

The peers (the ``bench`` extra: ``pip install '.[bench]'``) model the universal-joint
chain from the project's own D-H table (Table I for m segments): the base pose X_AD0,
then per row a revolute joint about z, a translation a along x and a twist alpha about x;
each peer's joint i is the model's angle ``angle_index[i]``.

- robotics-toolbox-python: an ETS of ``ET.SE3``, ``ET.Rz()``, ``ET.tx``, ``ET.Rx``, with
  ``fkine`` + ``jacob0`` and position-only ``ik_LM`` (joint limits on);
- Pinocchio: a ``pin.Model`` of ``JointModelRZ`` joints placed by the same constants and an
  end frame; ``forwardKinematics`` + ``updateFramePlacement`` + ``computeFrameJacobian``;
- Drake: the project's own ``MultibodyPlant`` of the chain (``vdscsm_drake.plant``), with
  ``CalcPointsPositions`` + ``CalcJacobianTranslationalVelocity``, and a plain
  ``InverseKinematics`` (position constraint, joint-limit box, straight start).

Every peer is first checked against the project's forward kinematics and Jacobian on 1000
random configurations inside the joint limits (largest differences saved); a peer that
disagrees by more than 1e-9 m is not timed. Then, in the same run, one core: forward
kinematics + Jacobian per configuration (each peer is called once per configuration, as
its API is made for) against the project's batched call (N = 10^4) and its single call;
IK throughput and success on reachable targets; and the ratios project / peer. Stiffness
maps have no peer: the baseline is the straightforward per-configuration loop on the
Drake plant (hole points and their Jacobians from ``CalcPointsPositions`` and
``CalcJacobianTranslationalVelocity``, eq. (20) assembled with numpy), checked against the
project to 1e-9 relative.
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
from vdscsm_drake.ik import whitney_ik
from vdscsm_drake.kinematics import X_AD0, forward_kinematics, geometric_jacobian
from vdscsm_drake.params import load_params
from vdscsm_drake.plant import R_AH0, ArmPlant, add_arm_plant
from vdscsm_drake.statics import Loads, spring_tensions_N, statics_terms
from vdscsm_drake.stiffness import ARM_AXES, directional_stiffness_eq20

AGREEMENT_M = 1e-9
_PEERS = ("roboticstoolbox", "pinocchio")


def _installed(module: str) -> str | None:
    """The module's version, or None when it is not installed."""
    try:
        return getattr(importlib.import_module(module), "__version__", "?")
    except ImportError:
        return None


# -- the chain in each peer ---------------------------------------------------------------


def _rtb_chain(arm: Arm):
    import roboticstoolbox as rtb
    from spatialmath import SE3

    table, limit = arm.dh, arm.joint_limit_rad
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


class _Peers:
    """Per-configuration FK + Jacobian of every installed peer, in model order q."""

    def __init__(self, arm: Arm, arm_plant: ArmPlant) -> None:
        self.arm, self.arm_plant = arm, arm_plant
        self.order = arm.dh.angle_index  # peer joint i is q[order[i]]
        self.calls: dict[str, Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]] = {}
        if _installed("roboticstoolbox"):
            self.ets = _rtb_chain(arm)
            self.calls["robotics-toolbox"] = self._rtb
        if _installed("pinocchio"):
            self.pin_model, self.pin_data, self.pin_frame = _pin_chain(arm)
            self.calls["pinocchio"] = self._pin
        plant = arm_plant.plant
        self.plant_context = plant.CreateDefaultContext()
        self.calls["drake"] = self._drake

    def _rtb(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        theta = q[self.order]
        p = self.ets.fkine(theta).t
        J = self.ets.jacob0(theta)[:3]
        return p, self._to_model(J)

    def _pin(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        import pinocchio as pin

        theta = q[self.order]
        model, data = self.pin_model, self.pin_data
        pin.forwardKinematics(model, data, theta)
        pin.updateFramePlacement(model, data, self.pin_frame)
        J = pin.computeFrameJacobian(
            model, data, theta, self.pin_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        return data.oMf[self.pin_frame].translation.copy(), self._to_model(J[:3])

    def _drake(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        arm_plant, context = self.arm_plant, self.plant_context
        plant, end = arm_plant.plant, arm_plant.end_frame()
        plant.SetPositions(context, arm_plant.plant_positions(q))
        world = plant.world_frame()
        p = plant.CalcPointsPositions(context, end, np.zeros(3), world)[:, 0]
        J = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kQDot, end, np.zeros(3), world, world
        )
        return p, J @ arm_plant.model_to_plant

    def _to_model(self, J_theta: np.ndarray) -> np.ndarray:
        """Columns in model order: dq_k = dtheta_i where order[i] = k."""
        J = np.empty_like(J_theta)
        J[:, self.order] = J_theta
        return J


def _project_fk_jacobian(q: np.ndarray, arm: Arm) -> np.ndarray:
    pose = forward_kinematics(q_rad=q, arm=arm)
    return geometric_jacobian(pose=pose, arm=arm)


def _agreement(peers: _Peers, q: np.ndarray) -> dict[str, dict[str, float]]:
    """Largest |p_peer - p| [m] and |J_peer - J_v| [m/rad] over the configurations."""
    arm = peers.arm
    pose = forward_kinematics(q_rad=q, arm=arm)
    J = geometric_jacobian(pose=pose, arm=arm)[:, 3:]
    result = {}
    for name, call in peers.calls.items():
        worst_p = worst_J = 0.0
        for k in range(len(q)):
            p, J_peer = call(q[k])
            worst_p = max(worst_p, float(np.abs(p - pose.p_AE[k]).max()))
            worst_J = max(worst_J, float(np.abs(J_peer - J[k]).max()))
        result[name] = {"position_m": worst_p, "jacobian_m_per_rad": worst_J}
    return result


def _per_configuration(call: Callable, q: np.ndarray, *, repeats: int) -> dict[str, float]:
    def loop() -> None:
        for row in q:
            call(row)

    return throughput_per_s(loop, items=len(q), repeats=repeats)


# -- figures --------------------------------------------------------------------------------


def run(*, quick: bool) -> list[dict]:
    results = []
    for segments in (2, 6):
        params = load_params(overrides=[f"chain: {{num_segments: {segments}}}"])
        arm = Arm.from_params(params)
        arm_plant = add_arm_plant(DiagramBuilder(), params=params, time_step_s=0.005)
        judged = segments == 2 and not quick
        results += _kinematics(arm, arm_plant, quick=quick, judged=judged)
        results += _ik(arm, arm_plant, quick=quick, judged=judged)
        results += _stiffness(arm, arm_plant, quick=quick, judged=judged)
        results += _statics(arm, arm_plant, quick=quick)
    return results


def _kinematics(arm: Arm, arm_plant: ArmPlant, *, quick: bool, judged: bool) -> list[dict]:
    m = arm.num_segments
    rng = np.random.default_rng(11)
    limit = arm.joint_limit_rad
    checked = rng.uniform(-limit, limit, (50 if quick else 1000, arm.num_angles))
    batch = rng.uniform(-limit, limit, (200 if quick else 10_000, arm.num_angles))
    per_call = batch[: 50 if quick else 1000]
    repeats = 2 if quick else 7
    peers = _Peers(arm, arm_plant)
    agreement = _agreement(peers, checked)
    batched = throughput_per_s(
        lambda: _project_fk_jacobian(batch, arm), items=len(batch), repeats=repeats
    )
    single = _per_configuration(lambda q: _project_fk_jacobian(q, arm), per_call, repeats=repeats)
    results = [
        figure(f"project fk+jacobian batched, m={m}, N={len(batch)}", "configurations/s", batched),
        figure(
            f"project fk+jacobian one call per configuration, m={m}", "configurations/s", single
        ),
    ]
    for name in ("robotics-toolbox", "pinocchio", "drake"):
        if name not in peers.calls:
            results.append(_not_installed(f"{name} fk+jacobian per configuration, m={m}"))
            continue
        agree = agreement[name]
        if agree["position_m"] > AGREEMENT_M:
            results.append(_disagrees(f"{name} fk+jacobian, m={m}", agree))
            continue
        stats = _per_configuration(peers.calls[name], per_call, repeats=repeats)
        ratio = batched["median"] / stats["median"]
        is_target = name == "pinocchio"
        results.append(
            figure(
                f"{name} fk+jacobian per configuration, m={m}",
                "configurations/s",
                stats,
                target="project batched >= 2 x (m = 2)" if is_target and m == 2 else None,
                met=bool(ratio >= 2.0) if is_target and judged else None,
                ratio_batched=ratio,
                ratio_single=single["median"] / stats["median"],
                agreement=agree,
            )
        )
    return results


def _ik(arm: Arm, arm_plant: ArmPlant, *, quick: bool, judged: bool) -> list[dict]:
    from vdscsm_drake.drake_ik import drake_ik

    m = arm.num_segments
    rng = np.random.default_rng(12)
    count = 10 if quick else 200
    q = rng.uniform(-arm.joint_limit_rad, arm.joint_limit_rad, (count, arm.num_angles))
    targets = forward_kinematics(q_rad=q, arm=arm).p_AE
    results = []

    def whitney_batched() -> np.ndarray:
        return whitney_ik(arm=arm, p_AE_target_m=targets).success

    success = whitney_batched()
    whitney = throughput_per_s(whitney_batched, items=count, repeats=2 if quick else 5)
    results.append(
        figure(
            f"project Whitney IK batched, m={m}, {count} targets",
            "targets/s",
            whitney,
            success_rate=float(np.mean(success)),
        )
    )
    if _installed("roboticstoolbox"):
        ets = _rtb_chain(arm)
        rtb_stats, rtb_success = _solve_each(lambda t: _rtb_ik(ets, t, arm), targets)
        ratio = whitney["median"] / rtb_stats["median"]
        results.append(
            figure(
                f"robotics-toolbox ik_LM position-only, m={m}, {count} targets",
                "targets/s",
                rtb_stats,
                target="project batched Whitney >= 1 x, 100 % solved (m = 2)" if m == 2 else None,
                met=bool(ratio >= 1.0 and np.all(success)) if judged else None,
                ratio_batched=ratio,
                success_rate=rtb_success,
            )
        )
    else:
        results.append(_not_installed(f"robotics-toolbox ik_LM, m={m}"))
    if m == 2:
        plain_stats, plain_success = _solve_each(lambda t: _plain_drake_ik(arm_plant, t), targets)
        project_stats, project_success = _solve_each(
            lambda t: drake_ik(arm_plant=arm_plant, p_AE_target_m=t).success, targets
        )
        plain_ms, project_ms = plain_stats["median_time_ms"], project_stats["median_time_ms"]
        results.append(
            figure(
                f"drake plain InverseKinematics, m={m}, {count} targets",
                "targets/s",
                plain_stats,
                success_rate=plain_success,
            )
        )
        results.append(
            figure(
                f"project MathematicalProgram IK (drake_ik), m={m}, {count} targets",
                "targets/s",
                project_stats,
                target="median time <= 1.5 x plain InverseKinematics's",
                met=bool(project_ms <= 1.5 * plain_ms) if judged else None,
                ratio_time=project_ms / plain_ms,
                success_rate=project_success,
            )
        )
    return results


def _solve_each(solve: Callable[[np.ndarray], bool], targets: np.ndarray) -> tuple[dict, float]:
    """Targets per second over one pass (each target once; p10/p90 of the per-target rate),
    the median time per target [ms], and the success rate."""
    times, outcomes = [], []
    for target in targets:
        started = time.perf_counter()
        outcomes.append(bool(solve(target)))
        times.append(time.perf_counter() - started)
    rates = 1.0 / np.asarray(times)
    return (
        {
            "median": float(len(times) / np.sum(times)),
            "p10": float(np.percentile(rates, 10)),
            "p90": float(np.percentile(rates, 90)),
            "runs": len(times),
            "median_time_ms": float(np.median(times) * 1e3),
            "median_time_solved_ms": (
                float(np.median(np.asarray(times)[outcomes]) * 1e3) if any(outcomes) else None
            ),
        },
        float(np.mean(outcomes)),
    )


def _rtb_ik(ets, target: np.ndarray, arm: Arm) -> bool:
    from spatialmath import SE3

    solution = ets.ik_LM(SE3(*target), mask=[1, 1, 1, 0, 0, 0], joint_limits=True, tol=1e-10)
    if not solution.success:
        return False
    q = np.empty(arm.num_angles)
    q[arm.dh.angle_index] = solution.q
    return bool(np.linalg.norm(forward_kinematics(q_rad=q, arm=arm).p_AE[0] - target) < 1e-6)


def _plain_drake_ik(arm_plant: ArmPlant, target: np.ndarray) -> bool:
    """Drake's InverseKinematics as a user would call it: position, limits, straight start."""
    arm, plant = arm_plant.arm, arm_plant.plant
    ik = InverseKinematics(plant, with_joint_limits=False)
    limit = np.full(arm.num_angles, arm.joint_limit_rad)
    ik.get_mutable_prog().AddBoundingBoxConstraint(-limit, limit, ik.q())
    ik.AddPositionConstraint(
        arm_plant.end_frame(), np.zeros(3), plant.world_frame(), target - 1e-7, target + 1e-7
    )
    result = Solve(ik.prog(), np.zeros(arm.num_angles))
    if not result.is_success():
        return False
    q = arm_plant.model_angles(result.GetSolution(ik.q()))
    return bool(np.linalg.norm(forward_kinematics(q_rad=q, arm=arm).p_AE[0] - target) < 1e-6)


def _stiffness(arm: Arm, arm_plant: ArmPlant, *, quick: bool, judged: bool) -> list[dict]:
    m = arm.num_segments
    rng = np.random.default_rng(13)
    limit = arm.joint_limit_rad
    batch = rng.uniform(-limit, limit, (200 if quick else 10_000, arm.num_angles))
    radius = 0.04
    baseline = _PlantStiffness(arm_plant, radius_m=radius)
    loop_q = batch[: 10 if quick else 300]
    project = directional_stiffness_eq20(q_rad=loop_q, radius_m=radius, arm=arm)
    reference = np.array([baseline(q) for q in loop_q])
    relative = float(np.abs(reference / project - 1.0).max())
    repeats = 2 if quick else 5
    batched = throughput_per_s(
        lambda: directional_stiffness_eq20(q_rad=batch, radius_m=radius, arm=arm),
        items=len(batch),
        repeats=repeats,
    )
    loop = _per_configuration(baseline, loop_q, repeats=repeats)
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
            target="project batched >= 20 x (m = 2)" if m == 2 else None,
            met=bool(ratio >= 20.0 and relative < 1e-9) if judged else None,
            ratio_batched=ratio,
            agreement={"relative": relative},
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

    def end_jacobian(self) -> np.ndarray:
        plant, world = self.arm_plant.plant, self.arm_plant.plant.world_frame()
        return plant.CalcJacobianTranslationalVelocity(
            self.context,
            JacobianWrtVariable.kQDot,
            self.arm_plant.end_frame(),
            np.zeros(3),
            world,
            world,
        )


class _PlantStiffness(_PlantCables):
    """eq. (20) directional stiffness along X, Y, Z of one configuration, (3,) [N/m]."""

    def __call__(self, q: np.ndarray) -> np.ndarray:
        arm = self.arm_plant.arm
        self.set_configuration(q)
        lengths, J_Lc, _, J_Ls = self.cables()
        K = (J_Lc.T * (arm.cable_axial_rigidity_N / lengths)) @ J_Lc
        K += arm.spring_stiffness_N_per_m * J_Ls.T @ J_Ls
        J_end = self.end_jacobian()
        C = J_end @ np.linalg.solve(K, J_end.T)
        return 1.0 / np.einsum("di,ij,dj->d", ARM_AXES, C, ARM_AXES)


class _PlantStatics(_PlantCables):
    """Q(q), the generalized force by virtual work (eq. 16-18) of one configuration with
    given cable tensions and a mass at the end, in model order (4m,) [N m]: gravity from
    the plant (units and payload), minus J_Lc^T T_c and J_Ls^T T_s."""

    def __init__(self, arm_plant: ArmPlant, *, radius_m: float, mass_kg: float) -> None:
        super().__init__(arm_plant, radius_m=radius_m)
        arm_plant.set_payload_mass(self.context, mass_kg=mass_kg)

    def __call__(self, q: np.ndarray, tensions_N: np.ndarray) -> np.ndarray:
        arm = self.arm_plant.arm
        self.set_configuration(q)
        _, J_Lc, spring_lengths, J_Ls = self.cables()
        springs = spring_tensions_N(spring_lengths_m=spring_lengths, arm=arm)
        gravity = self.arm_plant.plant.CalcGravityGeneralizedForces(self.context)
        Q = gravity - J_Lc.T @ tensions_N - J_Ls.T @ springs
        return self.arm_plant.model_to_plant.T @ Q


def _statics(arm: Arm, arm_plant: ArmPlant, *, quick: bool) -> list[dict]:
    m = arm.num_segments
    rng = np.random.default_rng(14)
    limit = arm.joint_limit_rad
    count = 200 if quick else 10_000
    q = rng.uniform(-limit, limit, (count, arm.num_angles))
    tensions = rng.uniform(0.0, 60.0, (count, arm.num_cables))
    radius, mass = 0.04, 0.2
    loads = Loads.with_hanging_mass(mass_kg=mass)
    baseline = _PlantStatics(arm_plant, radius_m=radius, mass_kg=mass)
    loop = range(10 if quick else 300)

    def project(rows: slice) -> np.ndarray:
        return statics_terms(
            q_rad=q[rows], radius_m=radius, arm=arm, loads=loads, cable_tensions=tensions[rows]
        ).generalized_force_N_m

    reference = np.array([baseline(q[k], tensions[k]) for k in loop])
    difference = float(np.abs(reference - project(slice(0, len(loop)))).max())
    repeats = 2 if quick else 5
    batched = throughput_per_s(lambda: project(slice(None)), items=count, repeats=repeats)
    per_config = throughput_per_s(
        lambda: [baseline(q[k], tensions[k]) for k in loop], items=len(loop), repeats=repeats
    )
    return [
        figure(
            f"project statics terms Q(q) and K(q) batched, m={m}, N={count}",
            "configurations/s",
            batched,
        ),
        figure(
            f"baseline Q(q) per configuration on the Drake plant, m={m}",
            "configurations/s",
            per_config,
            ratio_batched=batched["median"] / per_config["median"],
            agreement={"generalized_force_N_m": difference},
        ),
    ]


def _not_installed(name: str) -> dict:
    return figure(name, "not installed (pip install '.[bench]')", {"median": None})


def _disagrees(name: str, agreement: dict) -> dict:
    return figure(name, "disagrees: not timed", {"median": None}, agreement=agreement)
