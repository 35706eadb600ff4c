"""The mass distribution of one variable-diameter unit at radius r (Section II.B, Fig. 3),
for the Drake plant: as the screw turns, the corner blocks and the rods move outwards
and the unit's inertia grows (the paper's conclusion: "changes in diameter alter the
inertia and dynamic characteristics").

The unit, about its centre of mass (on the axis, ``unit.com_fraction`` of the pitch from
the joint before it; the corner blocks sit in that plane, and the two disks and the rods
are symmetric about it: the screw moves the disks apart or together by equal amounts), z
along the axis:

- fixed part (threaded rod, joint, springs, fasteners): the unit's mass less the moving
  parts, a solid cylinder of the disk radius b and the joint pitch j:
  I_z = m_f b^2 / 2, I_t = m_f (3 b^2 + j^2) / 12;
- two disks of mass m_d, thin, of radius b, at +-h/2 along the axis:
  I_z = m_d b^2, I_t = m_d (b^2 / 2 + h^2 / 2);
- three corner blocks of mass m_b, point masses at radius r, 120 deg apart:
  I_z = 3 m_b r^2, I_t = 3 m_b r^2 / 2;
- twelve rods of mass m_r, thin and uniform, each from a disk rim (radius b, +-h/2 along
  the axis, eq. 1: h = 2 sqrt(l^2 - (r - b)^2)) to a corner block (radius r, 0): a
  uniform rod from x_A to x_B has second moment m (x_A^2 + x_A x_B + x_B^2) / 3 in each
  coordinate, so the twelve have P_rho = 4 m_r (b^2 + b r + r^2) radially and
  P_z = m_r h^2 axially, and (three azimuths 120 deg apart) I_z = P_rho,
  I_t = P_rho / 2 + P_z.

The centre of mass does not move (the moving parts are symmetric about it), so the
statics (eq. 15-18) are unchanged; only the dynamics see r.
"""

from __future__ import annotations

from dataclasses import dataclass

from vdscsm_drake.arm import Arm
from vdscsm_drake.params import Params
from vdscsm_drake.variable_diameter_unit import VariableDiameterUnit


@dataclass(frozen=True)
class UnitMasses:
    """What sets a unit's inertia: its masses, eq. (1) and the joint pitch."""

    mass_kg: float  # the whole unit
    disk_mass_kg: float  # each of 2
    corner_block_mass_kg: float  # each of 3
    rod_mass_kg: float  # each of 12
    unit: VariableDiameterUnit  # eq. (1): h(r), the disk radius b, the operating range
    pitch_m: float  # j

    @classmethod
    def from_params(cls, params: Params) -> UnitMasses:
        unit = params.unit
        return cls(
            mass_kg=unit.mass_kg,
            disk_mass_kg=unit.disk_mass_kg,
            corner_block_mass_kg=unit.corner_block_mass_kg,
            rod_mass_kg=unit.rod_mass_kg,
            unit=VariableDiameterUnit.from_params(unit),
            pitch_m=Arm.from_params(params).joint_pitch_m,
        )


def unit_central_inertia_kg_m2(*, masses: UnitMasses, radius_m: float) -> tuple[float, float]:
    """(I_z, I_t): the unit's moments of inertia about its centre of mass, about its axis
    and about any transverse axis, at corner-block radius ``radius_m`` (in the operating
    range) [kg m^2] (module docstring)."""
    b, j, r = masses.unit.disk_radius_m, masses.pitch_m, radius_m
    h = float(masses.unit.h_m(radius_m=radius_m))
    m_d, m_b, m_r = masses.disk_mass_kg, masses.corner_block_mass_kg, masses.rod_mass_kg
    m_f = masses.mass_kg - 2 * m_d - 3 * m_b - 12 * m_r
    p_rho = 4.0 * m_r * (b * b + b * r + r * r)
    p_z = m_r * h * h
    axial = 0.5 * m_f * b * b + m_d * b * b + 3.0 * m_b * r * r + p_rho
    transverse = (
        m_f * (3.0 * b * b + j * j) / 12.0
        + m_d * (0.5 * b * b + 0.5 * h * h)
        + 1.5 * m_b * r * r
        + 0.5 * p_rho
        + p_z
    )
    return axial, transverse
