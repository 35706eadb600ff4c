"""Meshcat drawing of the station: the plant's bodies, plus the parts that move with r.

``MeshcatVisualizer`` draws the plant's illustration geometry (threaded rods, disks,
payload). ``ArmDrawing`` draws what the radius moves, which a rigid body cannot carry:
the three corner blocks of every unit at radius r, and every cable span from hole to hole
(eq. 3-5) as a thin cylinder, posed and stretched to the span at each publish. Both
publish with the simulation time, so a Meshcat recording (``StartRecording``) replays
cables and corner blocks too, in a browser or in ``Meshcat.StaticHtml()``.

Frames: W = the arm frame A. Body B_k of unit k has its hole plane at z = d_B; the box
exit's hole plane is the frame H_0 (``kinematics.R_AH0``, at x = -d_A). Holes lie at
[r_c cos beta, r_c sin beta, 0] in a hole plane (conventions note).

Ports of ``ArmDrawing``: input ``body_poses`` (the plant's body poses, abstract) and input
``radius`` (1) [m].
"""

from __future__ import annotations

import logging

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    Box,
    Cylinder,
    Meshcat,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import Context, DiagramBuilder, LeafSystem, OutputPort

from vdscsm_drake.arm import Arm
from vdscsm_drake.kinematics import R_AH0
from vdscsm_drake.params import Params
from vdscsm_drake.plant import ArmPlant

# Meshcat paths and looks.
PREFIX = "/vdscsm"
_CABLE_RADIUS_M = 0.0008
_CABLE_RGBA = Rgba(0.85, 0.55, 0.1, 1.0)
_BLOCK_RGBA = Rgba(0.25, 0.25, 0.3, 1.0)
_BOX_RGBA = Rgba(0.5, 0.5, 0.55, 0.35)
# Corner block size: radial, tangential, axial [m].
_BLOCK_SIZE_M = (0.010, 0.014, 0.012)


def localhost_meshcat() -> Meshcat:
    """A Meshcat server on localhost, started without Drake's "Meshcat listening for
    connections at ..." log line: a run that only records a replay (``--html``) has no URL
    to show, and ``vdscsm simulate --meshcat`` prints its own."""
    drake = logging.getLogger("drake")  # pydrake forwards its C++ log to this logger
    level = drake.level
    drake.setLevel(logging.WARNING)
    try:
        return Meshcat(MeshcatParams(host="localhost"))
    finally:
        drake.setLevel(level)


def add_visualization(
    builder: DiagramBuilder,
    *,
    arm_plant: ArmPlant,
    params: Params,
    meshcat: Meshcat,
    radius: OutputPort,
    publish_period_s: float = 1.0 / 32.0,
) -> MeshcatVisualizer:
    """Adds the plant's visualizer and the ``ArmDrawing`` of blocks and cables; returns the
    visualizer (whose ``StartRecording``/``PublishRecording`` record both)."""
    # Look at the arm from the front, slightly above, from its middle.
    middle = 0.5 * arm_plant.arm.num_joints * arm_plant.arm.joint_pitch_m
    meshcat.SetCameraPose(
        camera_in_world=[middle, -1.2 * middle - 0.4, 0.35], target_in_world=[middle, 0.0, -0.03]
    )
    visualizer = MeshcatVisualizer.AddToBuilder(
        builder,
        arm_plant.scene_graph,
        meshcat,
        MeshcatVisualizerParams(publish_period=publish_period_s),
    )
    drawing = builder.AddNamedSystem(
        "arm_drawing",
        ArmDrawing(
            arm=arm_plant.arm,
            params=params,
            meshcat=meshcat,
            unit_body_indices=[int(body.index()) for body in arm_plant.units],
            period_s=publish_period_s,
        ),
    )
    builder.Connect(arm_plant.plant.get_body_poses_output_port(), drawing.body_poses)
    builder.Connect(radius, drawing.radius)
    return visualizer


def hole_points_W(
    *, arm: Arm, poses: list[RigidTransform], unit_body_indices: list[int], radius_m: float
) -> np.ndarray:
    """Every cable hole in W, (2m + 1, 3m, 3): hole plane k = 0 (box exit) ... 2m, cable
    order, from the plant's body poses (indexed by body index)."""
    r_c = float(arm.hole_radius_m(radius_m=radius_m))
    beta = arm.cable_hole_angles_rad.reshape(-1)  # cable order (3m,)
    holes_H = np.stack(
        [r_c * np.cos(beta), r_c * np.sin(beta), np.zeros_like(beta), np.ones_like(beta)]
    )
    X_WH0 = RigidTransform(RotationMatrix(R_AH0), [-arm.d_a_m, 0.0, 0.0])
    X_BH = RigidTransform([0.0, 0.0, arm.d_b_m])
    planes = [X_WH0] + [poses[i] @ X_BH for i in unit_body_indices]
    return np.stack([(X_WH.GetAsMatrix34() @ holes_H).T for X_WH in planes])


class ArmDrawing(LeafSystem):
    """Corner blocks at radius r and cable spans, drawn in Meshcat at every publish."""

    def __init__(
        self,
        *,
        arm: Arm,
        params: Params,
        meshcat: Meshcat,
        unit_body_indices: list[int],
        period_s: float,
    ) -> None:
        super().__init__()
        self._arm, self._meshcat = arm, meshcat
        self._body_indices = unit_body_indices  # the plant's bodies of units 1 ... 2m
        self.body_poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self.radius = self.DeclareVectorInputPort("radius", 1)
        self.DeclarePeriodicPublishEvent(period_s, 0.0, self._Draw)
        self.DeclareForcedPublishEvent(self._Draw)
        # Corner blocks sit at the mean angle of each corner's holes.
        self._block_angles = arm.cable_hole_angles_rad.mean(axis=0)  # (3,)
        for unit in range(arm.num_joints):
            for corner in range(3):
                meshcat.SetObject(self._block_path(unit, corner), Box(*_BLOCK_SIZE_M), _BLOCK_RGBA)
        for cable in range(arm.num_cables):
            for joint in range(self._joints_crossed(cable)):
                meshcat.SetObject(
                    self._span_path(cable, joint), Cylinder(_CABLE_RADIUS_M, 1.0), _CABLE_RGBA
                )
        # The driving box, drawn once: its length along -X from the box exit.
        box_length, width = params.cables.box_length_m, 2.0 * params.unit.radius_max_m + 0.02
        meshcat.SetObject(f"{PREFIX}/driving_box", Box(box_length, width, width), _BOX_RGBA)
        meshcat.SetTransform(
            f"{PREFIX}/driving_box", RigidTransform([-arm.d_a_m - 0.5 * box_length, 0.0, 0.0])
        )

    def _Draw(self, context: Context) -> None:
        arm, meshcat, time = self._arm, self._meshcat, context.get_time()
        poses = self.body_poses.Eval(context)
        radius = float(self.radius.Eval(context)[0])
        for unit, index in enumerate(self._body_indices):
            X_WP = poses[index] @ RigidTransform([0.0, 0.0, arm.d_b_m])
            for corner, angle in enumerate(self._block_angles):
                X_PB = RigidTransform(
                    RotationMatrix.MakeZRotation(angle),
                    [radius * np.cos(angle), radius * np.sin(angle), 0.0],
                )
                meshcat.SetTransform(self._block_path(unit, corner), X_WP @ X_PB, time)
        points = hole_points_W(
            arm=arm, poses=poses, unit_body_indices=self._body_indices, radius_m=radius
        )
        for cable in range(arm.num_cables):
            for joint in range(self._joints_crossed(cable)):
                start, end = points[joint, cable], points[joint + 1, cable]
                span = end - start
                length = float(np.linalg.norm(span))
                path = self._span_path(cable, joint)
                X_WS = RigidTransform(
                    RotationMatrix.MakeFromOneVector(span, 2), 0.5 * (start + end)
                )
                meshcat.SetTransform(path, X_WS, time)
                meshcat.SetProperty(path, "scale", [1.0, 1.0, length], time)

    def _joints_crossed(self, cable: int) -> int:
        return int(self._arm.cable_crosses_joint[:, cable].sum())

    @staticmethod
    def _block_path(unit: int, corner: int) -> str:
        return f"{PREFIX}/corner_blocks/unit_{unit + 1}/block_{corner + 1}"

    @staticmethod
    def _span_path(cable: int, joint: int) -> str:
        return f"{PREFIX}/cables/cable_{cable // 3 + 1}_{cable % 3 + 1}/joint_{joint + 1}"
