"""Fig. 11: generalized forces of a spring's axial and bending energy (Section III.C, eq. 21).

The paper gives neither E_a nor E_b. It says the spring "conforms to the constant
curvature model in bending", that "the energy is only related to K_a, K_b, the joint angle
theta and the radius r", and plots with "K_a = K_b", so both are rates in N/m. Readings
used here, for the three springs of one joint, over the holes of group 1 at radius r_c,
chord lengths L_i(theta, r) = the spans of eq. (3)-(5), free length L_0 = d_A + d_B:

- axial energy E_a = 1/2 K_a sum_i (L_i - L_0)^2;
- bending energy, the reading of the figure, E_b = 1/2 K_b sum_i (s_i - L_i)^2: a spring
  bent at constant curvature through the joint's bend angle theta_b is an arc of length
  s_i = L_i (theta_b / 2) / sin(theta_b / 2) over its chord, and K_b resists that extra
  length. Because s_i - L_i ~ L_i theta_b^2 / 24, this reading makes Q_b small by
  construction: its ratio to Q_a follows from the geometry, it is not a measurement;
- for contrast, a beam reading, E_b,beam = sum_i 1/2 (K_b L_0^3 / 3) theta_b^2 / L_i: K_b
  as the lateral stiffness of the spring as a cantilever (E I = K_b L_0^3 / 3) bent at
  constant curvature theta_b / L_i. It gives a bending term as large as the axial one, so
  the paper's conclusion (drop T_b) rests on which E_b it used.

Q_{a,r} = dE_a/dr, Q_{b,r} = dE_b/dr, Q_{a,theta} = dE_a/dtheta, Q_{b,theta} = dE_b/dtheta
(eq. 21) by central differences of these smooth energies. The pose is the paper's planar
bend of one pitch-first joint, phi = theta, psi = 0, so theta_b = |theta|.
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
from vdscsm_drake.unit_conversions import M_TO_MM

# Steps of the central differences [m] and [rad].
_RADIUS_STEP_M = 1e-6
_ANGLE_STEP_RAD = 1e-6


def spring_energies_J(
    *, arm: Arm, theta_rad: np.ndarray, radius_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(E_a, E_b, E_b,beam) of the three springs of one joint [J], broadcast over theta, r."""
    theta = np.asarray(theta_rad, dtype=float)[..., None]
    hole_radius = arm.hole_radius_m(radius_m=np.asarray(radius_m, dtype=float)[..., None])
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
    free = arm.joint_pitch_m
    axial = 0.5 * k * ((chords - free) ** 2).sum(axis=-1)
    bending = 0.5 * k * ((chords * (arc_over_chord - 1.0)) ** 2).sum(axis=-1)
    beam = 0.5 * (k * free**3 / 3.0) * (theta**2 / chords).sum(axis=-1)
    return axial, bending, beam


@dataclass(frozen=True)
class SpringGeneralizedForces:
    """eq. (21) along one sweep; [:, 0] axial, [:, 1] bending, [:, 2] beam bending."""

    theta_rad: np.ndarray  # (S,)
    radius_m: np.ndarray  # (S,)
    by_radius_N: np.ndarray  # (S, 3) dE/dr
    by_angle_N_m: np.ndarray  # (S, 3) dE/dtheta


def spring_generalized_forces(
    *, arm: Arm, theta_rad: np.ndarray, radius_m: np.ndarray
) -> SpringGeneralizedForces:
    """eq. (21) at every (theta, r) of the broadcast inputs."""
    theta, radius = np.broadcast_arrays(np.asarray(theta_rad, float), np.asarray(radius_m, float))

    def energies(t: np.ndarray, r: np.ndarray) -> np.ndarray:
        return np.stack(spring_energies_J(arm=arm, theta_rad=t, radius_m=r), axis=-1)

    dr, dt = _RADIUS_STEP_M, _ANGLE_STEP_RAD
    by_radius = (energies(theta, radius + dr) - energies(theta, radius - dr)) / (2 * dr)
    by_angle = (energies(theta + dt, radius) - energies(theta - dt, radius)) / (2 * dt)
    return SpringGeneralizedForces(theta, radius, by_radius, by_angle)


def write_fig11(*, params: Params, out_dir: Path) -> StudyOutput:
    """Fig. 11: (a, b) against r at theta = pi/18; (c, d) against theta at r = 45 mm."""
    arm = Arm.from_params(params)
    radii = np.linspace(arm.unit.radius_min_m, arm.unit.radius_max_m, 40)
    thetas = np.linspace(np.pi / 180, np.pi / 12, 40)
    sweeps = {
        "radius": spring_generalized_forces(arm=arm, theta_rad=np.pi / 18, radius_m=radii),
        "angle": spring_generalized_forces(arm=arm, theta_rad=thetas, radius_m=0.045),
    }
    header = ["sweep", "radius_mm", "theta_deg"]
    header += [f"dE{n}_dr_N" for n in ("a", "b", "b_beam")]
    header += [f"dE{n}_dtheta_N_m" for n in ("a", "b", "b_beam")]
    rows = [
        (name, r * M_TO_MM, np.degrees(t), *by_r, *by_t)
        for name, f in sweeps.items()
        for r, t, by_r, by_t in zip(
            f.radius_m, f.theta_rad, f.by_radius_N, f.by_angle_N_m, strict=True
        )
    ]
    csv_path = write_csv(out_dir / "fig11_spring_generalized_forces.csv", header=header, rows=rows)
    against_r, against_theta = sweeps["radius"], sweeps["angle"]
    figure = Figure(figsize=(10.0, 6.4))
    panels = figure.subplots(2, 2)
    series = [
        (
            panels[0, 0],
            radii * M_TO_MM,
            against_r.by_radius_N[:, 0],
            "dE_a/dr [N]",
            "radius r [mm]",
            "(a) axial, theta = 10 deg",
        ),
        (
            panels[0, 1],
            radii * M_TO_MM,
            against_r.by_radius_N[:, 1],
            "dE_b/dr [N]",
            "radius r [mm]",
            "(b) bending, theta = 10 deg",
        ),
        (
            panels[1, 0],
            np.degrees(thetas),
            against_theta.by_angle_N_m[:, 0],
            "dE_a/dtheta [N m]",
            "joint angle [deg]",
            "(c) axial, r = 45 mm",
        ),
        (
            panels[1, 1],
            np.degrees(thetas),
            against_theta.by_angle_N_m[:, 1],
            "dE_b/dtheta [N m]",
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
        f" K_a = K_b = {arm.spring_stiffness_N_per_m:.0f} N/m (arc-excess reading of E_b)",
        fontsize=10,
    )
    figure.tight_layout()
    png_path = save_png(figure, out_dir / "fig11_spring_generalized_forces.png")

    def ratio(forces: np.ndarray, column: int) -> np.ndarray:
        return np.abs(forces[:, 0]) / np.maximum(np.abs(forces[:, column]), 1e-300)

    by_r, by_theta = ratio(against_r.by_radius_N, 1), ratio(against_theta.by_angle_N_m, 1)
    beam = ratio(against_theta.by_angle_N_m, 2)
    return StudyOutput(
        key="fig11",
        title="Fig. 11: axial against bending generalized forces of the springs",
        csv_path=csv_path,
        png_path=png_path,
        summary=(
            f"Arc-excess reading of E_b: |Q_a / Q_b| = {by_r.min():.2g} against r at theta ="
            f" 10 deg (the paper: five orders of magnitude), and against theta at r = 45 mm"
            f" from {by_theta.max():.2g} at 1 deg to {by_theta.min():.2g} at 15 deg; this"
            " follows from the reading itself (s - L ~ L theta^2 / 24). A beam reading of"
            f" K_b gives |Q_a / Q_b| = {np.median(beam):.2g} (bending dominates), so the"
            " paper's case for dropping T_b depends on the E_b it used, which it does not give."
        ),
    )
