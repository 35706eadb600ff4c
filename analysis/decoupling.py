"""Section II.C: what the synchronous variable-diameter mechanism of the driving box buys.

When the units open, their cable holes move out with r_c. With the synchronous mechanism
the box's cable exit moves out with them (the conventions note's routing), so in the
straight pose every cable stays parallel to the axis and its length does not change.
Without it the exit stays at the radius the box was built for (here the closed end of
the range): the first span then slants, which lengthens every cable with r (coupling
radius to pose) and opens the angle xi between the cable and the hole axis (friction).

For every cable the study takes the hole positions from the eq. (2) product
(``kinematics.hole_frames_by_eq2``) and reports, against r, the change of cable length
from the closed end and the largest xi over all holes, in the straight pose and in the
paper's bent pose theta = pi/18.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from analysis.output import StudyOutput, save_png, write_csv
from vdscsm_drake.arm import Arm
from vdscsm_drake.kinematics import hole_frames_by_eq2
from vdscsm_drake.params import Params
from vdscsm_drake.stiffness import planar_bend
from vdscsm_drake.unit_conversions import M_TO_MM


def cable_paths(
    *, arm: Arm, q_rad: np.ndarray, radius_m: float, exit_radius_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Cable lengths (3m,) [m] and the largest cable-to-hole-axis angle xi of each cable
    over its holes, the box exit included (3m,) [rad].

    The box exit's holes sit at ``exit_radius_m`` minus the inset; the units' at r minus
    the inset. A cable leaves the box along the box axis.
    """
    frames = hole_frames_by_eq2(q_rad=q_rad, arm=arm)
    lengths, xi = [], []
    for segment, angles in enumerate(arm.cable_hole_angles_rad, start=1):
        for beta in angles:
            direction = np.array([np.cos(beta), np.sin(beta), 0.0])
            radii = [exit_radius_m] + [radius_m] * (2 * segment)
            points = np.array(
                [
                    frame[:3, :3] @ (direction * arm.hole_radius_m(radius_m=r)) + frame[:3, 3]
                    for frame, r in zip(frames[: 2 * segment + 1], radii, strict=True)
                ]
            )
            spans = np.diff(points, axis=0)
            units = spans / np.linalg.norm(spans, axis=1, keepdims=True)
            # xi at every hole: against the incoming span and the outgoing one.
            axes = frames[: 2 * segment + 1, :3, 2]
            cosines = np.concatenate(
                [np.einsum("ij,ij->i", units, axes[:-1]), np.einsum("ij,ij->i", units, axes[1:])]
            )
            lengths.append(arm.box_length_m + np.linalg.norm(spans, axis=1).sum())
            xi.append(np.arccos(np.clip(cosines, -1.0, 1.0)).max())
    return np.array(lengths), np.array(xi)


@dataclass(frozen=True)
class DecouplingCase:
    """One pose, with or without the synchronous mechanism, over the radius range."""

    pose: str
    synchronous: bool
    radius_m: np.ndarray  # (S,)
    length_change_m: np.ndarray  # (S, 3m) L(r) - L(r_min)
    xi_max_rad: np.ndarray  # (S,) largest xi over all cables and holes


def decoupling_cases(*, params: Params, samples: int = 31) -> list[DecouplingCase]:
    """The straight and the bent pose, each with and without the synchronous mechanism."""
    arm = Arm.from_params(params)
    radii = np.linspace(arm.unit.radius_min_m, arm.unit.radius_max_m, samples)
    poses = {
        "straight": np.zeros(arm.num_angles),
        "bent (theta = pi/18)": planar_bend(arm=arm, theta_rad=np.pi / 18),
    }
    cases = []
    for name, q in poses.items():
        for synchronous in (True, False):
            results = [
                cable_paths(
                    arm=arm,
                    q_rad=q,
                    radius_m=r,
                    exit_radius_m=r if synchronous else arm.unit.radius_min_m,
                )
                for r in radii
            ]
            lengths = np.array([length for length, _ in results])
            cases.append(
                DecouplingCase(
                    pose=name,
                    synchronous=synchronous,
                    radius_m=radii,
                    length_change_m=lengths - lengths[0],
                    xi_max_rad=np.array([xi.max() for _, xi in results]),
                )
            )
    return cases


def write_decoupling(*, params: Params, out_dir: Path) -> StudyOutput:
    """Cable length change and xi against r, with and without the synchronous mechanism."""
    cases = decoupling_cases(params=params)
    rows = [
        (case.pose, case.synchronous, r * M_TO_MM, np.abs(dl).max() * M_TO_MM, np.degrees(xi))
        for case in cases
        for r, dl, xi in zip(case.radius_m, case.length_change_m, case.xi_max_rad, strict=True)
    ]
    csv_path = write_csv(
        out_dir / "decoupling.csv",
        header=["pose", "synchronous", "radius_mm", "max_cable_length_change_mm", "xi_max_deg"],
        rows=rows,
    )
    figure = Figure(figsize=(10.0, 3.8))
    length_axes, xi_axes = figure.subplots(1, 2)
    for case in cases:
        style = "-" if case.synchronous else "--"
        label = f"{case.pose}, {'synchronous' if case.synchronous else 'fixed exit radius'}"
        r_mm = case.radius_m * M_TO_MM
        length_axes.plot(
            r_mm, np.abs(case.length_change_m).max(axis=1) * M_TO_MM, style, label=label
        )
        xi_axes.plot(r_mm, np.degrees(case.xi_max_rad), style, label=label)
    length_axes.set_xlabel("radius r [mm]")
    length_axes.set_ylabel("largest cable length change from r_min [mm]")
    xi_axes.set_xlabel("radius r [mm]")
    xi_axes.set_ylabel("largest cable-to-hole angle xi [deg]")
    for axes in (length_axes, xi_axes):
        axes.grid(True, alpha=0.3)
    xi_axes.legend(fontsize=7)
    figure.suptitle(
        "Section II.C: decoupling of radius and cables by the synchronous mechanism", fontsize=10
    )
    png_path = save_png(figure, out_dir / "decoupling.png")

    def describe(case: DecouplingCase) -> str:
        change = np.abs(case.length_change_m[-1]).max() * M_TO_MM
        return f"{change:.2f} mm and xi up to {np.degrees(case.xi_max_rad.max()):.1f} deg"

    straight_sync, straight_fixed, bent_sync, bent_fixed = cases
    return StudyOutput(
        key="decoupling",
        title="Decoupling: cable lengths and cable-to-hole angle against radius",
        csv_path=csv_path,
        png_path=png_path,
        summary=(
            "Opening the arm from the closed to the open end changes the cable lengths by"
            f" {describe(straight_sync)} in the straight pose with the synchronous mechanism,"
            f" against {describe(straight_fixed)} with a fixed exit radius; in the bent pose"
            f" {describe(bent_sync)} against {describe(bent_fixed)}. The mechanism removes"
            " the coupling that the exit causes; what remains in a bent pose is the spans'"
            " own dependence on r_c, which the controller's cable model accounts for."
        ),
    )
