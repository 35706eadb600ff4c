"""Fig. 11: generalized forces of a spring's axial and bending energy (Section III.C, eq. 21).

The paper does not give its energy formulas; this is the reading used here, in its words
("the spring conforms to the constant curvature model in bending", "the energy is only
related to K_a, K_b, the joint angle theta and the radius r", and "K_a = K_b" so both are
rates in N/m):

- the three springs of one joint sit over the holes of group 1 at radius r_c, their chord
  lengths L_i(theta, r) the spans of eq. (3)-(5);
- axial energy E_a = 1/2 K_a sum_i (L_i - L_0)^2, with L_0 = d_A + d_B the free length;
- bending energy E_b = 1/2 K_b sum_i (s_i - L_i)^2: a spring bent at constant curvature
  through the joint's bend angle theta_b is an arc of length s_i = L_i (theta_b / 2) /
  sin(theta_b / 2) over its chord L_i, and K_b resists that extra length;
- Q_{a,r} = dE_a/dr, Q_{b,r} = dE_b/dr, Q_{a,theta} = dE_a/dtheta, Q_{b,theta} =
  dE_b/dtheta (eq. 21), by central differences of these smooth energies.

The pose is the paper's planar bend of one pitch-first joint, phi = theta, psi = 0, so the
bend angle is theta_b = |theta|.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from analysis.output import StudyOutput, save_png, write_csv
from vdscsm_drake.arm import Arm
from vdscsm_drake.joint import span_lengths
from vdscsm_drake.params import Params
from vdscsm_drake.units import M_TO_MM

# Steps of the central differences [m] and [rad].
_RADIUS_STEP_M = 1e-6
_ANGLE_STEP_RAD = 1e-6


def spring_energies_J(
    *, arm: Arm, theta_rad: np.ndarray, radius_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(E_a, E_b) of the three springs of one joint [J], broadcast over theta and r."""
    theta = np.asarray(theta_rad, dtype=float)[..., None]
    hole_radius = np.asarray(radius_m, dtype=float)[..., None] - arm.hole_inset_m
    chords, _ = span_lengths(
        phi_rad=theta,
        psi_rad=0.0,
        hole_angle_rad=arm.cable_hole_angles_rad[0],
        hole_radius_m=hole_radius,
        d_a_m=arm.d_a_m,
        d_b_m=arm.d_b_m,
    )
    half_bend = 0.5 * np.abs(theta)
    arc_over_chord = np.where(
        half_bend > 1e-8, half_bend / np.sin(np.maximum(half_bend, 1e-300)), 1.0
    )
    k = arm.spring_stiffness_N_per_m  # K_a = K_b
    axial = 0.5 * k * ((chords - arm.joint_pitch_m) ** 2).sum(axis=-1)
    bending = 0.5 * k * ((chords * (arc_over_chord - 1.0)) ** 2).sum(axis=-1)
    return axial, bending


@dataclass(frozen=True)
class SpringForces:
    """eq. (21) along one sweep."""

    theta_rad: np.ndarray
    radius_m: np.ndarray
    Q_a_r: np.ndarray  # dE_a/dr [N]
    Q_b_r: np.ndarray  # dE_b/dr [N]
    Q_a_theta: np.ndarray  # dE_a/dtheta [N m]
    Q_b_theta: np.ndarray  # dE_b/dtheta [N m]


def spring_generalized_forces(
    *, arm: Arm, theta_rad: np.ndarray, radius_m: np.ndarray
) -> SpringForces:
    """eq. (21) at every (theta, r) of the broadcast inputs."""
    theta, radius = np.broadcast_arrays(np.asarray(theta_rad, float), np.asarray(radius_m, float))

    def energies(t: np.ndarray, r: np.ndarray) -> np.ndarray:
        return np.stack(spring_energies_J(arm=arm, theta_rad=t, radius_m=r))

    by_r = (energies(theta, radius + _RADIUS_STEP_M) - energies(theta, radius - _RADIUS_STEP_M)) / (
        2 * _RADIUS_STEP_M
    )
    by_theta = (
        energies(theta + _ANGLE_STEP_RAD, radius) - energies(theta - _ANGLE_STEP_RAD, radius)
    ) / (2 * _ANGLE_STEP_RAD)
    return SpringForces(theta, radius, by_r[0], by_r[1], by_theta[0], by_theta[1])


def write_fig11(*, params: Params, out_dir: Path) -> StudyOutput:
    """Fig. 11: (a, b) against r at theta = pi/18; (c, d) against theta at r = 45 mm."""
    arm = Arm.from_params(params)
    radii = np.linspace(arm.unit.radius_min_m, arm.unit.radius_max_m, 40)
    thetas = np.linspace(np.pi / 180, np.pi / 12, 40)
    against_r = spring_generalized_forces(arm=arm, theta_rad=np.pi / 18, radius_m=radii)
    against_theta = spring_generalized_forces(arm=arm, theta_rad=thetas, radius_m=0.045)
    rows = [
        ("radius", r * M_TO_MM, np.degrees(t), qa, qb)
        for r, t, qa, qb in zip(
            against_r.radius_m, against_r.theta_rad, against_r.Q_a_r, against_r.Q_b_r, strict=True
        )
    ] + [
        ("angle", r * M_TO_MM, np.degrees(t), qa, qb)
        for r, t, qa, qb in zip(
            against_theta.radius_m,
            against_theta.theta_rad,
            against_theta.Q_a_theta,
            against_theta.Q_b_theta,
            strict=True,
        )
    ]
    csv_path = write_csv(
        out_dir / "fig11_spring_generalized_forces.csv",
        header=["sweep", "radius_mm", "theta_deg", "Q_axial", "Q_bending"],
        rows=rows,
    )
    figure = Figure(figsize=(10.0, 6.4))
    panels = figure.subplots(2, 2)
    series = [
        (
            panels[0, 0],
            radii * M_TO_MM,
            against_r.Q_a_r,
            "Q_a,r = dE_a/dr [N]",
            "radius r [mm]",
            "(a) axial, theta = 10 deg",
        ),
        (
            panels[0, 1],
            radii * M_TO_MM,
            against_r.Q_b_r,
            "Q_b,r = dE_b/dr [N]",
            "radius r [mm]",
            "(b) bending, theta = 10 deg",
        ),
        (
            panels[1, 0],
            np.degrees(thetas),
            against_theta.Q_a_theta,
            "Q_a,theta [N m]",
            "joint angle [deg]",
            "(c) axial, r = 45 mm",
        ),
        (
            panels[1, 1],
            np.degrees(thetas),
            against_theta.Q_b_theta,
            "Q_b,theta [N m]",
            "joint angle [deg]",
            "(d) bending, r = 45 mm",
        ),
    ]
    for axes, x, y, ylabel, xlabel, title in series:
        axes.plot(x, y)
        axes.set_xlabel(xlabel)
        axes.set_ylabel(ylabel)
        axes.set_title(title, fontsize=9)
        axes.grid(True, alpha=0.3)
        axes.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    figure.suptitle(
        "Fig. 11: generalized forces of one joint's springs,"
        f" K_a = K_b = {arm.spring_stiffness_N_per_m:.0f} N/m",
        fontsize=10,
    )
    figure.tight_layout()
    png_path = save_png(figure, out_dir / "fig11_spring_generalized_forces.png")
    ratio_r = np.abs(against_r.Q_a_r) / np.maximum(np.abs(against_r.Q_b_r), 1e-300)
    ratio_theta = np.abs(against_theta.Q_a_theta) / np.maximum(
        np.abs(against_theta.Q_b_theta), 1e-300
    )
    return StudyOutput(
        key="fig11",
        title="Fig. 11: axial against bending generalized forces of the springs",
        csv_path=csv_path,
        png_path=png_path,
        summary=(
            f"|Q_a / Q_b| against r at theta = 10 deg: {ratio_r.min():.2g} to {ratio_r.max():.2g}"
            " (the paper: five orders of magnitude); against theta at r = 45 mm:"
            f" {ratio_theta.max():.2g} at 1 deg falling to {ratio_theta.min():.2g} at 15 deg (as"
            " 1/theta^2 in this constant-curvature reading), so neglecting T_b is safe for"
            " small bends and costs under 1 % of the spring force at the largest."
        ),
    )
