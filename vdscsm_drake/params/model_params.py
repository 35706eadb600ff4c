"""The arm's parameters: the chain, the units, the cables, the springs, the motors and the
screw (Sections II-V.A). Defaults are the paper's prototype; every value the paper does not
give is marked "Assumed" with the reason.

Note: no ``from __future__ import annotations`` here; Drake's YAML loader reads the field
types, which that import would turn into strings.
"""

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from vdscsm_drake.errors import InputError
from vdscsm_drake.params.domains import Range, Rule, domain, non_negative, positive

MAX_SEGMENTS = 12
MAX_UNIT_MASS_KG = 5.0
SPOOL_RADIUS_RANGE_M = (0.001, 0.05)

if TYPE_CHECKING:
    from vdscsm_drake.params.root import Params


def operating_range(*, at_most_one: bool = False) -> Range:
    """[unit.radius_min_m, unit.radius_max_m], the screw's operating radius range [m]."""
    return Range(
        low=lambda p: p.unit.radius_min_m,
        high=lambda p: p.unit.radius_max_m,
        unit="m",
        hint="the operating range",
        at_most_one=at_most_one,
    )


@dataclass
class ChainParams:
    """The chain of universal joints (Section III.A, Fig. 8, Table I)."""

    # m: number of segments, each of two units and the two joints before them [-].
    # Paper: 2 (prototype), 3 (stiffness study).
    num_segments: int = field(default=2, metadata=domain(Range(low=1, high=MAX_SEGMENTS)))
    # d_A: from the proximal hole plane to the joint centre [m].
    # Assumed: half the joint pitch j = d_A + d_B = 162.5 mm (4 units over the 650 mm arm).
    d_a_m: float = field(default=0.08125, metadata=domain(positive("m")))
    # d_B: from the joint centre to the distal hole plane [m]. Assumed: j / 2.
    d_b_m: float = field(default=0.08125, metadata=domain(positive("m")))
    # Limit of every joint angle, |phi| and |psi| <= limit [rad].
    # Assumed: 30 deg (cross-shaft universal joints of this size).
    joint_limit_rad: float = field(
        default=math.radians(30.0),
        metadata=domain(
            Range(low=0.0, high=math.pi / 2, unit="rad", low_open=True, high_open=True)
        ),
    )


def _moving_parts_fit(name: str, value: object, params: "Params") -> None:
    """The disks, corner blocks and rods are part of the unit's mass, less than all of it."""
    unit = params.unit
    moving = 2 * unit.disk_mass_kg + 3 * unit.corner_block_mass_kg + 12 * unit.rod_mass_kg
    if moving >= unit.mass_kg:
        raise InputError(
            f"{name} = {value:g} kg: the two disks, three corner blocks and twelve rods"
            f" ({moving:g} kg) must weigh less than the whole unit, unit.mass_kg ="
            f" {unit.mass_kg:g} kg"
        )


@dataclass
class UnitParams:
    """One umbrella-skeleton variable-diameter unit (Section II.B, eq. 1)."""

    # l: connecting-rod length [m]. Paper: 50 mm.
    rod_length_m: float = field(default=0.050, metadata=domain(positive("m")))
    # b: radius of the central and the base disk [m]. Paper: 10 mm.
    disk_radius_m: float = field(default=0.010, metadata=domain(non_negative("m")))
    # Open end of the operating radius range [m]. Paper: 60 mm (h = 0).
    radius_max_m: float = field(
        default=0.060,
        metadata=domain(
            Range(
                low=lambda p: p.unit.disk_radius_m,
                high=lambda p: p.unit.disk_radius_m + p.unit.rod_length_m,
                unit="m",
                hint="eq. (1) gives b + l at h = 0: change it together with l or b",
            )
        ),
    )
    # Closed end of the operating radius range [m]. Paper: 29.6 mm.
    radius_min_m: float = field(
        default=0.0296,
        metadata=domain(
            Range(
                low=lambda p: p.unit.disk_radius_m,
                high=lambda p: p.unit.radius_max_m,
                unit="m",
                hint="from b up to unit.radius_max_m",
            )
        ),
    )
    # Radius used where a command gives none [m].
    # Assumed: 40 mm, inside the range and one of the paper's test radii.
    radius_m: float = field(default=0.040, metadata=domain(operating_range()))
    # r - r_c: how far inside the corner-block radius the cable holes sit [m].
    # Assumed: 0 (conventions note; gives the paper's r^2 stiffness law).
    hole_inset_m: float = field(
        default=0.0,
        metadata=domain(
            Range(
                low=0.0,
                high=lambda p: p.unit.radius_min_m,
                unit="m",
                high_open=True,
                hint="the holes must stay outside the axis at the smallest radius",
            )
        ),
    )
    # Mass of one unit with its joint, springs and fasteners [kg].
    # Assumed: 120 g (aluminium disks, blocks and rods, steel threaded rod).
    mass_kg: float = field(
        default=0.120,
        metadata=domain(Range(low=0.0, high=MAX_UNIT_MASS_KG, unit="kg", low_open=True)),
    )
    # Centre of mass of a unit along its axis, from the joint centre before it, as a
    # fraction of the joint pitch [-]; the corner blocks sit in that plane.
    # Assumed: 0.5 (symmetric unit).
    com_fraction: float = field(default=0.5, metadata=domain(Range(low=0.0, high=1.0)))
    # Mass of one of the two disks, part of mass_kg [kg]: they move along the unit with r.
    # Assumed: 10 g (an aluminium disk of 10 mm radius with its rod hinges).
    disk_mass_kg: float = field(
        default=0.010, metadata=domain(non_negative("kg"), Rule(_moving_parts_fit))
    )
    # Mass of one of the three corner blocks, part of mass_kg [kg]: they move out with r.
    # Assumed: 10 g (an aluminium block with its cable holes).
    corner_block_mass_kg: float = field(
        default=0.010, metadata=domain(non_negative("kg"), Rule(_moving_parts_fit))
    )
    # Mass of one of the twelve rods, part of mass_kg [kg]: they open with r.
    # Assumed: 2 g (a 50 mm aluminium rod of 4 mm diameter weighs 1.7 g).
    rod_mass_kg: float = field(
        default=0.002, metadata=domain(non_negative("kg"), Rule(_moving_parts_fit))
    )


def _groups_fit(name: str, offset_rad: object, params: "Params") -> None:
    """(m - 1) * offset < 2 pi / 3: the hole groups of the m segments never share a hole."""
    m = params.chain.num_segments
    spread = (m - 1) * offset_rad  # type: ignore[operator]
    if spread >= 2 * math.pi / 3:
        fits = math.ceil(2 * math.pi / 3 / offset_rad)  # type: ignore[operator]
        raise InputError(
            f"{name} = {offset_rad:.6g} rad ({math.degrees(offset_rad):.4g} deg) with"
            f" chain.num_segments = {m} spreads the hole groups over"
            f" {math.degrees(spread):.4g} deg, but they must fit in less than 120 deg: use at"
            f" most {fits} segments or a smaller group offset"
        )


@dataclass
class CableParams:
    """Driving cables and their routing (Section II.C, conventions note)."""

    # Cable length inside the driving box, spool to exit hole plane [m].
    # Paper: the driving box is 415 mm long.
    box_length_m: float = field(default=0.415, metadata=domain(positive("m")))
    # beta_0: hole angle of cable 1 of the middle group, measured in the hole plane from
    # the pitch axis towards the yaw axis [rad]. Assumed: 90 deg (on top).
    first_hole_angle_rad: float = field(
        default=math.pi / 2, metadata=domain(Range(low=-math.pi, high=math.pi, unit="rad"))
    )
    # Angle between the hole groups of consecutive segments [rad]; the m groups must fit
    # in less than 120 deg. Assumed: 15 deg.
    group_offset_rad: float = field(
        default=math.radians(15.0),
        metadata=domain(
            Range(low=0.0, high=2 * math.pi / 3, unit="rad", high_open=True), Rule(_groups_fit)
        ),
    )
    # E A of one cable [N]. Assumed: 3.0e4 N (0.8 mm 7x19 stainless wire rope).
    axial_rigidity_N: float = field(default=3.0e4, metadata=domain(positive("N")))
    # Radius of the cable spool on the gearhead output [m]. Assumed: 6 mm.
    spool_radius_m: float = field(
        default=0.006, metadata=domain(Range(*SPOOL_RADIUS_RANGE_M, unit="m"))
    )
    # mu: friction coefficient of a cable in its holes [-], in [0, 1]: across a hole the
    # tension changes by exp(mu xi), xi the angle between cable and hole axis (Fig. 6),
    # ``hole_friction``. Paper: neglected in the statics (lubricated holes, Section III.B);
    # Fig. 6 names it. Assumed: 0.
    hole_friction_coefficient: float = field(default=0.0, metadata=domain(Range(low=0.0, high=1.0)))


@dataclass
class SpringParams:
    """Axial springs over the cables of holes 1-3 at every joint (Fig. 10b, eq. 22)."""

    # k_a: axial stiffness of one spring [N/m]. Assumed: 5000 N/m, so that the paper's
    # lightest load case (200 g at r = 32 mm) is a stable equilibrium: the cable tension
    # that holds it softens the spring-held bending modes, and at 2000 N/m they buckle
    # (``stiffness`` explains why).
    axial_stiffness_N_per_m: float = field(default=5000.0, metadata=domain(non_negative("N/m")))
    # Compression force of each spring at the straight span [N].
    # Assumed: 0 (free length equal to the straight span, no preload).
    preload_N: float = field(default=0.0, metadata=domain(non_negative("N")))


@dataclass
class MotorParams:
    """A Maxon DCX22S motor with a GPX22 A gearhead (Section V.A, Maxon data sheets)."""

    # Torque constant [N m/A]. Data sheet: 18.4 mNm/A.
    torque_constant_N_m_per_A: float = field(default=0.0184, metadata=domain(positive("N m/A")))
    # Rated (nominal) motor torque [N m]. Paper: 15.3 mNm.
    rated_torque_N_m: float = field(default=0.0153, metadata=domain(positive("N m")))
    # Rated motor speed [rad/s]. Paper: 10800 rpm.
    rated_speed_rad_per_s: float = field(
        default=10800.0 * 2.0 * math.pi / 60.0, metadata=domain(positive("rad/s"))
    )
    # Gearhead reduction ratio [-]. Paper: 62.
    gear_ratio: float = field(default=62.0, metadata=domain(Range(low=1.0)))
    # Gearhead efficiency [-]. Data sheet: 74 % maximum.
    gearhead_efficiency: float = field(
        default=0.74, metadata=domain(Range(low=0.0, high=1.0, low_open=True))
    )
    # Maximum continuous gearhead output torque [N m]. Data sheet: 1.2 Nm.
    gearhead_max_torque_N_m: float = field(default=1.2, metadata=domain(positive("N m")))
    # Rotor inertia [kg m^2]. Data sheet: 5.55 g cm^2.
    rotor_inertia_kg_m2: float = field(default=5.55e-7, metadata=domain(positive("kg m^2")))
    # No-load current [A]. Data sheet: 35.9 mA.
    no_load_current_A: float = field(default=0.0359, metadata=domain(non_negative("A")))


@dataclass
class ScrewParams:
    """The threaded rods that open and close every unit (Section II.B, conventions note)."""

    # p: lead of the threaded rod, travel of the central disk per rod turn [m].
    # Assumed: 1 mm (M6 coarse thread).
    lead_m: float = field(default=0.001, metadata=domain(positive("m")))
    # eta: screw efficiency, rod torque to axial force [-].
    # Assumed: 0.25 (metric steel thread in aluminium, friction coefficient about 0.15).
    efficiency: float = field(
        default=0.25, metadata=domain(Range(low=0.0, high=1.0, low_open=True))
    )
    # The front motor that turns the rods (the paper names one model for all motors).
    motor: MotorParams = field(default_factory=MotorParams)
