"""The universal-joint chain as a Drake MultibodyPlant (the model's geometry, in Drake).

World frame W = the arm frame A (X along the arm, Z up, standard gravity along -Z, as in
``statics``). Body B_k of
unit k has its origin at joint centre k and the orientation of the unit's hole frame H_k
(z along the unit, x its pitch axis, y its yaw axis; see ``joint``). Joint k is a
``UniversalJoint`` between the parent's frame at joint centre k (the world's origin for
k = 1, else j along z of B_{k-1}) and B_k's origin, with the joint's damping (no stops:
Drake's discrete solver takes no limits on a two-angle joint, so ``chain.joint_limit_rad``
bounds the controller's commands, not the plant); for a yaw-first (even) joint both
joint frames are turned by +90 deg about z, so that Drake's R_FM = Rx(t1) Ry(t2) is eq. (2)
in that joint's own frame. Drake's positions are therefore the model's q' of ``joint``:
q'_plant = P q with the signed permutation P of ``Arm.span_angle_index/sign``, and
velocities and generalized forces map the same way (P is orthogonal).

Mass and inertia: each unit has the unit's mass with its centre of mass
``unit.com_fraction`` of the pitch from its joint and the inertia of its fixed part, its
corner blocks and its rods at the radius (``unit_inertia``), built at ``unit.radius_m``
and a context parameter after that (``set_unit_radius``: the simulations set it every
control period as the screw turns). A payload body is welded at the end point; its mass
is a context parameter (``set_payload_mass``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Cylinder, SceneGraph, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    RigidBody,
    RotationalInertia,
    SpatialInertia,
    UniversalJoint,
    WeldJoint,
)
from pydrake.systems.framework import Context, DiagramBuilder

from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import cable_lengths_m, unstretched_lengths_m
from vdscsm_drake.errors import InputError
from vdscsm_drake.kinematics import R_AH0
from vdscsm_drake.params import Params
from vdscsm_drake.statics import STANDARD_GRAVITY_M_PER_S2, Loads, statics_terms
from vdscsm_drake.unit_inertia import UnitMasses, unit_central_inertia_kg_m2

# The payload: a small sphere whose mass the context sets [m].
_PAYLOAD_RADIUS_M = 0.01
_DISK_THICKNESS_M = 0.005
_QUARTER_TURN_Z = RotationMatrix.MakeZRotation(0.5 * np.pi)


@dataclass(frozen=True)
class ArmPlant:
    """The plant of one arm and what maps between it and the model."""

    plant: MultibodyPlant
    scene_graph: SceneGraph
    arm: Arm
    units: list[RigidBody]  # units 1 ... 2m
    payload: RigidBody
    # P (4m, 4m): plant positions q' = P q, velocities v' = P v, forces Q' = P Q. The
    # plant's positions are [phi'_1, psi'_1, phi'_2, ...], joint by joint, so that
    # reshaping them to (2m, 2) gives ``cables.chain_forces_into`` its q'.
    model_to_plant: np.ndarray
    masses: UnitMasses

    def plant_positions(self, q_rad: np.ndarray) -> np.ndarray:
        """The plant's positions for model angles q (4m,)."""
        return self.model_to_plant @ q_rad

    def model_angles(self, plant_positions: np.ndarray) -> np.ndarray:
        """Model angles q (4m,) from the plant's positions."""
        return self.model_to_plant.T @ plant_positions

    def end_frame(self):
        """The end frame E: at the end point, x along the last unit (as in ``kinematics``)."""
        return self.plant.GetFrameByName("end")

    def set_payload_mass(self, context: Context, *, mass_kg: float) -> None:
        """Sets the payload's mass in a plant context (a parameter of the context)."""
        self.payload.SetMass(context, max(mass_kg, 1e-9))

    def set_unit_radius(self, context: Context, *, radius_m: float) -> None:
        """Sets every unit's inertia for corner-block radius ``radius_m`` in a plant
        context (parameters of the context)."""
        inertia = unit_spatial_inertia(masses=self.masses, arm=self.arm, radius_m=radius_m)
        for body in self.units:
            body.SetSpatialInertiaInBodyFrame(context, inertia)


def unit_spatial_inertia(*, masses: UnitMasses, arm: Arm, radius_m: float) -> SpatialInertia:
    """A unit's spatial inertia about its body origin (the joint centre before it), in its
    frame (z along the unit), at ``radius_m`` (``unit_inertia``)."""
    axial, transverse = unit_central_inertia_kg_m2(masses=masses, radius_m=radius_m)
    return SpatialInertia.MakeFromCentralInertia(
        masses.mass_kg,
        [0.0, 0.0, arm.com_fraction * arm.joint_pitch_m],
        RotationalInertia(transverse, transverse, axial),
    )


def add_arm_plant(builder: DiagramBuilder, *, params: Params, time_step_s: float) -> ArmPlant:
    """Adds the arm's MultibodyPlant (discrete, ``time_step_s``) and a SceneGraph."""
    arm = Arm.from_params(params)
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=time_step_s)
    # Live output ports: the plant's state output is its state, so the cable and spring
    # forces are computed once per step (sampled ports add an update that invalidates them).
    plant.SetUseSampledOutputPorts(False)
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -STANDARD_GRAVITY_M_PER_S2])
    pitch = arm.joint_pitch_m
    masses = UnitMasses.from_params(params)
    inertia = unit_spatial_inertia(masses=masses, arm=arm, radius_m=params.unit.radius_m)
    damping = params.station.joint_damping_N_m_s_per_rad
    units, joints = [], []
    parent_frame, X_parent_joint = (
        plant.world_frame(),
        RigidTransform(RotationMatrix(R_AH0), [0, 0, 0]),
    )
    for k in range(arm.num_joints):
        body = plant.AddRigidBody(f"unit_{k + 1}", inertia)
        yaw_first = k % 2 == 1
        turn = _QUARTER_TURN_Z if yaw_first else RotationMatrix()
        X_PF = X_parent_joint @ RigidTransform(turn)
        frame_F = plant.AddFrame(FixedOffsetFrame(f"joint_{k + 1}_F", parent_frame, X_PF))
        frame_M = plant.AddFrame(
            FixedOffsetFrame(f"joint_{k + 1}_M", body.body_frame(), RigidTransform(turn))
        )
        joints.append(plant.AddJoint(UniversalJoint(f"joint_{k + 1}", frame_F, frame_M, damping)))
        _add_unit_visuals(plant, body, arm=arm, params=params, index=k)
        units.append(body)
        parent_frame, X_parent_joint = body.body_frame(), RigidTransform([0.0, 0.0, pitch])
    # E: j beyond the last joint centre, x along the unit axis (R_HE = R_AH0^T).
    X_BE = RigidTransform(RotationMatrix(R_AH0.T), [0.0, 0.0, pitch])
    end = plant.AddFrame(FixedOffsetFrame("end", units[-1].body_frame(), X_BE))
    payload = plant.AddRigidBody(
        "payload",
        SpatialInertia.SolidSphereWithMass(max(params.station.payload_kg, 1e-9), _PAYLOAD_RADIUS_M),
    )
    plant.AddJoint(WeldJoint("payload_weld", end, payload.body_frame(), RigidTransform()))
    plant.RegisterVisualGeometry(
        payload, RigidTransform(), Sphere(_PAYLOAD_RADIUS_M), "payload", [0.8, 0.2, 0.2, 1.0]
    )
    plant.Finalize()
    return ArmPlant(
        plant=plant,
        scene_graph=scene_graph,
        arm=arm,
        units=units,
        payload=payload,
        model_to_plant=_model_to_plant(arm, plant, joints),
        masses=masses,
    )


def _model_to_plant(arm: Arm, plant: MultibodyPlant, joints: list[UniversalJoint]) -> np.ndarray:
    """P with plant position joint.position_start() + a = sign[a, j] q[index[a, j]]."""
    P = np.zeros((arm.num_angles, arm.num_angles))
    for j, joint in enumerate(joints):
        if joint.position_start() != 2 * j or joint.velocity_start() != 2 * j:
            raise RuntimeError("the plant's joints are not numbered in chain order")  # a bug
        for a in range(2):
            P[joint.position_start() + a, arm.span_angle_index[a, j]] = arm.span_angle_sign[a, j, 0]
    if plant.num_positions() != arm.num_angles or plant.num_velocities() != arm.num_angles:
        raise RuntimeError("the plant's state is not the chain's 4m angles")  # a bug if so
    return P


def _add_unit_visuals(
    plant: MultibodyPlant, body: RigidBody, *, arm: Arm, params: Params, index: int
) -> None:
    """The threaded rod and the two disks of a unit (corner blocks and cables move with the
    radius and are drawn by ``systems.visualization``)."""
    pitch = arm.joint_pitch_m
    rod = RigidTransform([0.0, 0.0, 0.5 * pitch])
    plant.RegisterVisualGeometry(
        body, rod, Cylinder(0.003, pitch), f"rod_{index + 1}", [0.6, 0.6, 0.6, 1.0]
    )
    hole_plane = arm.d_b_m
    for side, z in (("base", hole_plane - 0.01), ("centre", hole_plane + 0.01)):
        plant.RegisterVisualGeometry(
            body,
            RigidTransform([0.0, 0.0, z]),
            Cylinder(params.unit.disk_radius_m, _DISK_THICKNESS_M),
            f"disk_{side}_{index + 1}",
            [0.3, 0.4, 0.6, 1.0],
        )


def stable_time_step_s(*, arm_plant: ArmPlant, params: Params) -> float:
    """The longest plant step that keeps the arm stable, held straight at the largest radius.

    The discrete plant integrates the explicit cable and spring forces by semi-implicit
    Euler and the joint damping C implicitly. Linearized about the straight pose, held by
    cables at the controller's pre-tension with the payload hung at the end (stiffness K of
    eq. (19) with elastic cables, ``statics_terms``; explicit cable damping
    D = c J_Lc^T J_Lc), one step is

        (M + h C) v' = (M - h D) v - h K q,    q' = q + h v',

    stable while the spectral radius of that map is at most 1. The largest radius has the
    stiffest cables (K grows with r_c^2, the inertia far less: the units' distances from
    the joints dominate it). Returns the largest stable h [s], found to 1 %, at most
    0.05 s. Raises InputError if the straight
    arm is statically unstable (K not positive definite): no step can fix that.
    """
    arm, station = arm_plant.arm, params.station
    radius = params.unit.radius_max_m
    context = arm_plant.plant.CreateDefaultContext()
    arm_plant.set_payload_mass(context, mass_kg=station.payload_kg)
    arm_plant.set_unit_radius(context, radius_m=radius)
    P = arm_plant.model_to_plant
    M = P.T @ arm_plant.plant.CalcMassMatrix(context) @ P
    q = np.zeros(arm.num_angles)
    lengths = cable_lengths_m(q_rad=q, radius_m=radius, arm=arm)[0]
    terms = statics_terms(
        q_rad=q,
        radius_m=radius,
        arm=arm,
        loads=Loads.with_hanging_mass(mass_kg=station.payload_kg),
        unstretched_lengths_m=unstretched_lengths_m(
            cable_lengths_m=lengths, tension_N=station.pretension_N, arm=arm
        ),
    )
    K = terms.stiffness_N_m_per_rad[0]
    if np.linalg.eigvalsh(0.5 * (K + K.T))[0] <= 0.0:
        raise InputError(
            f"the straight arm at unit.radius_max_m = {radius:g} m with station.payload_kg ="
            f" {station.payload_kg:g} kg is statically unstable (its stiffness is not positive"
            " definite): use stiffer springs, more pre-tension or a lighter payload"
        )
    C = station.joint_damping_N_m_s_per_rad * np.eye(arm.num_angles)
    J_Lc = terms.cables.J_Lc[0]
    D = station.cable_damping_N_s_per_m * J_Lc.T @ J_Lc

    def stable(h: float) -> bool:
        inverse = np.linalg.inv(M + h * C)
        step = np.block(
            [
                [np.eye(arm.num_angles) - h * h * inverse @ K, h * inverse @ (M - h * D)],
                [-h * inverse @ K, inverse @ (M - h * D)],
            ]
        )
        return bool(np.abs(np.linalg.eigvals(step)).max() <= 1.0 + 1e-9)

    longest = 0.05
    steps = np.geomspace(1e-4, longest, 40)
    unstable = [h for h in steps if not stable(h)]
    if not unstable:
        return longest
    low, high = steps[max(np.searchsorted(steps, unstable[0]) - 1, 0)], unstable[0]
    while high - low > 0.01 * low:
        middle = 0.5 * (low + high)
        low, high = (middle, high) if stable(middle) else (low, middle)
    return float(low)
