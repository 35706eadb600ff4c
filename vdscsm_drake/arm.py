"""The constants of one arm, derived once from its parameters and shared by every model."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from vdscsm_drake.cable_drive_model import cable_tension_limit_N
from vdscsm_drake.compiled import kernel
from vdscsm_drake.errors import InputError
from vdscsm_drake.joint import (
    ORTHOGONAL_ANGLE_MAP,
    ORTHOGONAL_HOLE_OFFSET_RAD,
    hole_group_angles,
    is_yaw_first,
)
from vdscsm_drake.kinematics import DHTable, dh_table
from vdscsm_drake.params import Params
from vdscsm_drake.variable_diameter_unit import VariableDiameterUnit, hole_radius


class ArmConstants(NamedTuple):
    """What the compiled kernels take of an ``Arm`` (``Arm.constants``), in SI units: the
    D-H table (``DHTable``), the span layout of every joint and the members' laws."""

    angle_index: np.ndarray
    link_constants: np.ndarray
    row_of_angle: np.ndarray
    span_angle_index: np.ndarray
    span_angle_sign: np.ndarray
    span_hole_cos: np.ndarray
    span_hole_sin: np.ndarray
    cable_crosses_joint: np.ndarray
    d_a_m: float
    d_b_m: float
    box_length_m: float
    hole_inset_m: float
    cable_axial_rigidity_N: float
    spring_stiffness_N_per_m: float
    spring_preload_N: float
    unit_mass_kg: float
    com_fraction: float
    hole_friction_coefficient: float


@kernel
def joint_own_angles(q_rad, arm_fields):
    """Every joint's own angles q' = ``span_angle_sign`` * q[``span_angle_index``], the
    angles of its eq. (2) frame (see ``joint``), (2m, 2) at one configuration q (4m,)."""
    arm = ArmConstants(*arm_fields)
    joints = arm.cable_crosses_joint.shape[0]
    q_prime = np.empty((joints, 2))
    for a in range(2):
        for j in range(joints):
            q_prime[j, a] = arm.span_angle_sign[a, j, 0] * q_rad[arm.span_angle_index[a, j]]
    return q_prime


@dataclass(frozen=True)
class Arm:
    """An m-segment arm: 2m joints, 4m angles, 3m cables, 6m springs."""

    num_segments: int
    d_a_m: float
    d_b_m: float
    joint_limit_rad: float
    box_length_m: float
    hole_inset_m: float
    # beta_{k,i} = beta_0 + 2 pi (i-1)/3 + (k - (m+1)/2) * group_offset, (m, 3) [rad]
    cable_hole_angles_rad: np.ndarray
    unit: VariableDiameterUnit
    dh: DHTable
    # The spans of joint j are evaluated in that joint's eq. (2) frame (``joint``): for a
    # yaw-first (even) joint, phi' = psi, psi' = -phi and beta' = beta - pi/2.
    # (2m, 3m) cos and sin of beta' of every cable hole at every joint.
    span_hole_cos: np.ndarray
    span_hole_sin: np.ndarray
    # (2, 2m, 1) q indices of (phi', psi') of every joint and their signs (psi' = -phi for
    # a yaw-first joint): q'[a, j] = span_angle_sign[a, j] * q[span_angle_index[a, j]].
    span_angle_index: np.ndarray
    span_angle_sign: np.ndarray
    # (2m, 3m) 1.0 where cable (k, i) crosses joint j, i.e. j <= 2k (1-based), else 0.0.
    cable_crosses_joint: np.ndarray
    # Mechanics (eq. 15-22): E A of a cable [N]; rate [N/m] and preload [N] of a spring;
    # mass of a unit [kg] and its centre of mass along the unit from the joint before it,
    # as a fraction of the joint pitch.
    cable_axial_rigidity_N: float
    spring_stiffness_N_per_m: float
    spring_preload_N: float
    unit_mass_kg: float
    com_fraction: float
    # mu of a cable in its holes (``hole_friction``) [-].
    hole_friction_coefficient: float
    # The largest continuous cable tension of the drives (``drive``) [N].
    cable_tension_limit_N: float

    @classmethod
    def from_params(cls, params: Params) -> Arm:
        m = params.chain.num_segments
        offsets = (np.arange(1, m + 1) - 0.5 * (m + 1)) * params.cables.group_offset_rad
        angles = offsets[:, None] + hole_group_angles(params.cables.first_hole_angle_rad)[None, :]
        pitch = params.chain.d_a_m + params.chain.d_b_m
        joint = np.arange(2 * m)
        yaw_first = is_yaw_first(joint)
        beta_span = (
            angles.reshape(1, -1) + np.where(yaw_first, ORTHOGONAL_HOLE_OFFSET_RAD, 0.0)[:, None]
        )
        # q'[a, j] = sign * q[2 j + column] with (column, sign) the nonzero entry of row a
        # of the joint's angle map (the identity for a pitch-first joint).
        maps = np.where(yaw_first[:, None, None], ORTHOGONAL_ANGLE_MAP, np.eye(2))  # (2m, 2, 2)
        column = np.argmax(np.abs(maps), axis=2)  # (2m, 2)
        sign = np.take_along_axis(maps, column[:, :, None], axis=2)[:, :, 0]
        return cls(
            num_segments=m,
            d_a_m=params.chain.d_a_m,
            d_b_m=params.chain.d_b_m,
            joint_limit_rad=params.chain.joint_limit_rad,
            box_length_m=params.cables.box_length_m,
            hole_inset_m=params.unit.hole_inset_m,
            cable_hole_angles_rad=np.mod(angles + math.pi, 2 * math.pi) - math.pi,
            unit=VariableDiameterUnit.from_params(params.unit),
            dh=dh_table(num_segments=m, joint_pitch_m=pitch),
            span_hole_cos=np.cos(beta_span),
            span_hole_sin=np.sin(beta_span),
            span_angle_index=(2 * joint[:, None] + column).T,
            span_angle_sign=sign.T[:, :, None],
            cable_crosses_joint=(
                (joint[:, None] + 1) <= 2 * np.repeat(np.arange(1, m + 1), 3)[None, :]
            ).astype(float),
            cable_axial_rigidity_N=params.cables.axial_rigidity_N,
            spring_stiffness_N_per_m=params.springs.axial_stiffness_N_per_m,
            spring_preload_N=params.springs.preload_N,
            unit_mass_kg=params.unit.mass_kg,
            com_fraction=params.unit.com_fraction,
            hole_friction_coefficient=params.cables.hole_friction_coefficient,
            cable_tension_limit_N=cable_tension_limit_N(params),
        )

    @functools.cached_property
    def constants(self) -> tuple:
        """The arm as the compiled kernels take it: the fields of ``ArmConstants`` as a
        plain tuple (numba passes a plain tuple several times faster than a named one; a
        kernel names the fields with ``ArmConstants(*fields)``)."""
        return tuple(
            ArmConstants(
                angle_index=self.dh.angle_index,
                link_constants=self.dh.link_constants,
                row_of_angle=self.dh.row_of_angle,
                span_angle_index=np.ascontiguousarray(self.span_angle_index),
                span_angle_sign=np.ascontiguousarray(self.span_angle_sign),
                span_hole_cos=self.span_hole_cos,
                span_hole_sin=self.span_hole_sin,
                cable_crosses_joint=self.cable_crosses_joint,
                d_a_m=float(self.d_a_m),
                d_b_m=float(self.d_b_m),
                box_length_m=float(self.box_length_m),
                hole_inset_m=float(self.hole_inset_m),
                cable_axial_rigidity_N=float(self.cable_axial_rigidity_N),
                spring_stiffness_N_per_m=float(self.spring_stiffness_N_per_m),
                spring_preload_N=float(self.spring_preload_N),
                unit_mass_kg=float(self.unit_mass_kg),
                com_fraction=float(self.com_fraction),
                hole_friction_coefficient=float(self.hole_friction_coefficient),
            )
        )

    @property
    def num_joints(self) -> int:
        return 2 * self.num_segments

    @property
    def num_angles(self) -> int:
        return 4 * self.num_segments

    @property
    def num_cables(self) -> int:
        return 3 * self.num_segments

    @property
    def num_springs(self) -> int:
        return 3 * self.num_joints

    @property
    def joint_pitch_m(self) -> float:
        """j = d_A + d_B, the distance between consecutive joint centres [m]."""
        return self.d_a_m + self.d_b_m

    @property
    def arm_length_m(self) -> float:
        """From the first joint centre to the end point, 2 m j [m] (650 mm on the prototype)."""
        return self.num_joints * self.joint_pitch_m

    def hole_radius_m(self, *, radius_m: np.ndarray | float) -> np.ndarray | float:
        """r_c = r - hole inset (``variable_diameter_unit.hole_radius``): the radius of the
        cable holes where the corner blocks (or the box exit) are at radius r [m]. It does
        not check r: a caller whose r must lie in the operating range checks it
        (``unit.check_radius``)."""
        return hole_radius.py_func(radius_m, self.hole_inset_m)  # one subtraction: no call

    def check_angles(self, q_rad: np.ndarray, *, name: str = "q_rad") -> np.ndarray:
        """Returns q as a float array after checking its last axis holds 4m angles."""
        q = np.asarray(q_rad, dtype=float)
        if q.ndim not in (1, 2) or q.shape[-1] != self.num_angles:
            raise InputError(
                f"{name} has shape {q.shape}: expected ({self.num_angles},) or"
                f" (N, {self.num_angles}), the 4m = {self.num_angles} angles"
                " [phi_1, psi_1, phi_2, psi_2, ...]"
            )
        return q
