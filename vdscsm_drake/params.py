"""The typed description of the arm: defaults, YAML loading in layers, validation.

Defaults are the paper's prototype (Section V.A: 2 segments x 2 units, l = 50 mm,
b = 10 mm, arm 650 mm, driving box 415 mm, radius 29.6-60 mm, Maxon DCX22S with a GPX22 A
62:1 gearhead). Every value the paper does not give is marked "Assumed" with the reason.
Every field is SI, its name ends in its unit, and its comment gives its domain.

Layers (``load_params``): the defaults below, then a YAML file, then YAML text overrides
(the CLI's ``--set KEY=VALUE``). Loading goes through ``pydrake.common.yaml.yaml_load_typed``
after a structural check that names the offending key; ``validate_params`` then checks
every domain. The dataclasses are mutable because ``yaml_load_typed`` needs that.

Note: this module must not use ``from __future__ import annotations``; Drake's YAML loader
reads the dataclass field types, which that import would turn into strings.
"""

import dataclasses
import math
import types
import typing
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from vdscsm_drake.errors import InputError, check_in_range

MAX_SEGMENTS = 12


@dataclass
class ChainParams:
    """The chain of universal joints (Section III.A, Fig. 8, Table I)."""

    # m: number of segments, each of two units and the two joints before them [-],
    # integer in [1, 12]. Paper: 2 (prototype), 3 (stiffness study).
    num_segments: int = 2
    # d_A: from the proximal hole plane to the joint centre [m], (0, inf).
    # Assumed: half the joint pitch j = d_A + d_B = 162.5 mm (4 units over the 650 mm arm).
    d_a_m: float = 0.08125
    # d_B: from the joint centre to the distal hole plane [m], (0, inf). Assumed: j / 2.
    d_b_m: float = 0.08125
    # Limit of every joint angle, |phi| and |psi| <= limit [rad], (0, pi/2).
    # Assumed: 30 deg (cross-shaft universal joints of this size).
    joint_limit_rad: float = math.radians(30.0)


@dataclass
class UnitParams:
    """One umbrella-skeleton variable-diameter unit (Section II.B, eq. 1)."""

    # l: connecting-rod length [m], (0, inf). Paper: 50 mm.
    rod_length_m: float = 0.050
    # b: radius of the central and the base disk [m], [0, inf). Paper: 10 mm.
    disk_radius_m: float = 0.010
    # Closed end of the operating radius range [m], [b, radius_max_m]. Paper: 29.6 mm.
    radius_min_m: float = 0.0296
    # Open end of the operating radius range [m], [radius_min_m, b + l]. Paper: 60 mm (h = 0).
    radius_max_m: float = 0.060
    # Radius used where a command gives none [m], [radius_min_m, radius_max_m].
    # Assumed: 40 mm, inside the range and one of the paper's test radii.
    radius_m: float = 0.040
    # r - r_c: how far inside the corner-block radius the cable holes sit [m],
    # [0, radius_min_m). Assumed: 0 (conventions note; gives the paper's r^2 stiffness law).
    hole_inset_m: float = 0.0
    # Mass of one unit with its joint, springs and fasteners [kg], (0, inf).
    # Assumed: 120 g (aluminium disks, blocks and rods, steel threaded rod).
    mass_kg: float = 0.120
    # Centre of mass of a unit along its axis, from the joint centre before it, as a
    # fraction of the joint pitch [-], [0, 1]. Assumed: 0.5 (symmetric unit).
    com_fraction: float = 0.5


@dataclass
class CableParams:
    """Driving cables and their routing (Section II.C, conventions note)."""

    # Cable length inside the driving box, spool to exit hole plane [m], (0, inf).
    # Paper: the driving box is 415 mm long.
    box_length_m: float = 0.415
    # beta_0: hole angle of cable 1 of the middle group, measured in the hole plane from
    # the pitch axis towards the yaw axis [rad], [-pi, pi]. Assumed: 90 deg (on top).
    first_hole_angle_rad: float = math.pi / 2
    # Angle between the hole groups of consecutive segments [rad], [0, 2 pi / 3),
    # and (m - 1) * offset < 2 pi / 3 so that groups never share a hole. Assumed: 15 deg.
    group_offset_rad: float = math.radians(15.0)
    # E A of one cable [N], (0, inf). Assumed: 3.0e4 N (0.8 mm 7x19 stainless wire rope).
    axial_rigidity_N: float = 3.0e4
    # Radius of the cable spool on the gearhead output [m], (0, inf). Assumed: 6 mm.
    spool_radius_m: float = 0.006


@dataclass
class SpringParams:
    """Axial springs over the cables of holes 1-3 at every joint (Fig. 10b, eq. 22)."""

    # k_a: axial stiffness of one spring [N/m], [0, inf). Assumed: 2000 N/m.
    axial_stiffness_N_per_m: float = 2000.0
    # Compression force of each spring at the straight span [N], [0, inf).
    # Assumed: 0 (free length equal to the straight span, no preload).
    preload_N: float = 0.0


@dataclass
class MotorParams:
    """A Maxon DCX22S motor with a GPX22 A gearhead (Section V.A, Maxon data sheets)."""

    # Torque constant [N m/A], (0, inf). Data sheet: 18.4 mNm/A.
    torque_constant_N_m_per_A: float = 0.0184
    # Rated (nominal) motor torque [N m], (0, inf). Paper: 15.3 mNm.
    rated_torque_N_m: float = 0.0153
    # Rated motor speed [rad/s], (0, inf). Paper: 10800 rpm.
    rated_speed_rad_per_s: float = 10800.0 * 2.0 * math.pi / 60.0
    # Gearhead reduction ratio [-], [1, inf). Paper: 62.
    gear_ratio: float = 62.0
    # Gearhead efficiency [-], (0, 1]. Data sheet: 74 % maximum.
    gearhead_efficiency: float = 0.74
    # Maximum continuous gearhead output torque [N m], (0, inf). Data sheet: 1.2 Nm.
    gearhead_max_torque_N_m: float = 1.2


@dataclass
class ScrewParams:
    """The threaded rods that open and close every unit (Section II.B, conventions note)."""

    # p: lead of the threaded rod, travel of the central disk per rod turn [m], (0, inf).
    # Assumed: 1 mm (M6 coarse thread).
    lead_m: float = 0.001
    # eta: screw efficiency, rod torque to axial force [-], (0, 1].
    # Assumed: 0.25 (metric steel thread in aluminium, friction coefficient about 0.15).
    efficiency: float = 0.25
    # The front motor that turns the rods (the paper names one model for all motors).
    motor: MotorParams = field(default_factory=MotorParams)


@dataclass
class Params:
    """Everything the model needs to know about one arm."""

    chain: ChainParams = field(default_factory=ChainParams)
    unit: UnitParams = field(default_factory=UnitParams)
    cables: CableParams = field(default_factory=CableParams)
    springs: SpringParams = field(default_factory=SpringParams)
    # The motors at the back of the driving box, one per cable.
    cable_motor: MotorParams = field(default_factory=MotorParams)
    screw: ScrewParams = field(default_factory=ScrewParams)


def load_params(
    *, scenario_file: "Path | str | None" = None, overrides: Sequence[str] = ()
) -> "Params":
    """Returns validated parameters: defaults, then ``scenario_file``, then ``overrides``.

    Args:
        scenario_file: a YAML file with any subset of the fields of ``Params``.
        overrides: YAML texts applied in order, e.g. ``"chain: {num_segments: 3}"``.

    Raises:
        InputError: an unreadable file, an unknown key, a wrong type, or a value outside
            its domain; the message names the key, the value and the valid range.
    """
    params = Params()
    layers: list[tuple[str, str]] = []
    if scenario_file is not None:
        path = Path(scenario_file)
        try:
            layers.append((str(path), path.read_text(encoding="utf-8")))
        except OSError as error:
            raise InputError(f"scenario file {path}: {error.strerror}") from error
    layers.extend(("override", text) for text in overrides)
    for source, text in layers:
        try:
            tree = yaml.safe_load(text)
        except yaml.YAMLError as error:
            detail = str(error).replace("\n", " ")
            raise InputError(f"{source}: not valid YAML: {detail}") from error
        if tree is None:
            continue
        _check_structure(tree, Params, prefix="", source=source)
        params = yaml_load_typed(schema=Params, data=text, defaults=params)
    validate_params(params)
    return params


def override_from_assignment(assignment: str) -> str:
    """Turns the CLI's ``KEY=VALUE`` (e.g. ``unit.radius_m=0.05``) into YAML override text."""
    key, sep, value = assignment.partition("=")
    if not sep or not key.strip():
        raise InputError(f"--set {assignment!r}: expected KEY=VALUE, e.g. unit.radius_m=0.05")
    try:
        node: object = yaml.safe_load(value)
    except yaml.YAMLError as error:
        raise InputError(f"--set {assignment!r}: the value is not valid YAML") from error
    for part in reversed(key.strip().split(".")):
        node = {part: node}
    return yaml.safe_dump(node, default_flow_style=True)


def dump_params(params: Params) -> str:
    """Returns the fully resolved parameters as YAML text that ``load_params`` reads back."""
    return yaml_dump_typed(params)


def _check_structure(tree: object, schema: type, *, prefix: str, source: str) -> None:
    """Names the first unknown key or wrongly typed value before Drake's loader sees it."""
    where = prefix.rstrip(".") or "the top level"
    if not isinstance(tree, dict):
        raise InputError(f"{source}: {where} must be a mapping, got {tree!r}")
    hints = typing.get_type_hints(schema)
    names = [f.name for f in dataclasses.fields(schema)]
    for key, value in tree.items():
        path = f"{prefix}{key}"
        if key not in names:
            raise InputError(
                f"{source}: unknown key '{path}' (valid keys in {where}: {', '.join(names)})"
            )
        expected = hints[key]
        if dataclasses.is_dataclass(expected):
            _check_structure(value, expected, prefix=f"{path}.", source=source)
        elif not _scalar_matches(value, expected):
            raise InputError(
                f"{source}: {path} = {value!r} has the wrong type: expected {_type_name(expected)}"
            )


def _scalar_matches(value: object, expected: object) -> bool:
    if isinstance(expected, types.UnionType) or typing.get_origin(expected) is typing.Union:
        return any(_scalar_matches(value, option) for option in typing.get_args(expected))
    if expected is type(None):
        return value is None
    if isinstance(value, bool):
        return expected is bool
    if expected is float:
        return isinstance(value, int | float)
    return isinstance(value, expected)  # type: ignore[arg-type]


def _type_name(expected: object) -> str:
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}.get(
        expected,  # type: ignore[arg-type]
        str(expected),
    )


def validate_params(params: Params) -> None:
    """Raises InputError at the first field outside its domain, naming field, value, range."""
    for name, value, low, high, unit, open_ends, hint in _domain_checks(params):
        check_in_range(
            name,
            value,
            low=low,
            high=high,
            unit=unit,
            low_open="low" in open_ends,
            high_open="high" in open_ends,
            hint=hint,
        )


def _domain_checks(
    p: Params,
) -> Iterator[tuple[str, float, float, float, str, str, str]]:
    """Yields (field, value, low, high, unit, open ends, hint), in an order where every
    bound used by a later check has already been checked itself."""
    inf = math.inf
    m = p.chain.num_segments
    yield "chain.num_segments", m, 1, MAX_SEGMENTS, "", "", ""
    yield "chain.d_a_m", p.chain.d_a_m, 0.0, inf, "m", "low", ""
    yield "chain.d_b_m", p.chain.d_b_m, 0.0, inf, "m", "low", ""
    yield "chain.joint_limit_rad", p.chain.joint_limit_rad, 0.0, math.pi / 2, "rad", "low high", ""

    u = p.unit
    rod, b = u.rod_length_m, u.disk_radius_m
    yield "unit.rod_length_m", rod, 0.0, inf, "m", "low", ""
    yield "unit.disk_radius_m", b, 0.0, inf, "m", "", ""
    yield (
        "unit.radius_max_m",
        u.radius_max_m,
        b,
        b + rod,
        "m",
        "",
        "eq. (1): b at h = 2l, b + l at h = 0",
    )
    yield (
        "unit.radius_min_m",
        u.radius_min_m,
        b,
        u.radius_max_m,
        "m",
        "",
        "b up to unit.radius_max_m",
    )
    yield (
        "unit.radius_m",
        u.radius_m,
        u.radius_min_m,
        u.radius_max_m,
        "m",
        "",
        "the operating range",
    )
    yield (
        "unit.hole_inset_m",
        u.hole_inset_m,
        0.0,
        u.radius_min_m,
        "m",
        "high",
        "holes inside r_min",
    )
    yield "unit.mass_kg", u.mass_kg, 0.0, inf, "kg", "low", ""
    yield "unit.com_fraction", u.com_fraction, 0.0, 1.0, "", "", ""

    c = p.cables
    yield "cables.box_length_m", c.box_length_m, 0.0, inf, "m", "low", ""
    yield "cables.first_hole_angle_rad", c.first_hole_angle_rad, -math.pi, math.pi, "rad", "", ""
    spread = 2.0 * math.pi / 3.0 / max(m - 1, 1)
    yield (
        "cables.group_offset_rad",
        c.group_offset_rad,
        0.0,
        spread,
        "rad",
        "high",
        (f"(m - 1) * offset < 2 pi / 3 with m = {m}, so groups never share a hole"),
    )
    yield "cables.axial_rigidity_N", c.axial_rigidity_N, 0.0, inf, "N", "low", ""
    yield "cables.spool_radius_m", c.spool_radius_m, 0.0, inf, "m", "low", ""

    s = p.springs
    yield "springs.axial_stiffness_N_per_m", s.axial_stiffness_N_per_m, 0.0, inf, "N/m", "", ""
    yield "springs.preload_N", s.preload_N, 0.0, inf, "N", "", ""

    for prefix, motor in (("cable_motor", p.cable_motor), ("screw.motor", p.screw.motor)):
        yield (
            f"{prefix}.torque_constant_N_m_per_A",
            motor.torque_constant_N_m_per_A,
            0.0,
            inf,
            "N m/A",
            "low",
            "",
        )
        yield f"{prefix}.rated_torque_N_m", motor.rated_torque_N_m, 0.0, inf, "N m", "low", ""
        yield (
            f"{prefix}.rated_speed_rad_per_s",
            motor.rated_speed_rad_per_s,
            0.0,
            inf,
            "rad/s",
            "low",
            "",
        )
        yield f"{prefix}.gear_ratio", motor.gear_ratio, 1.0, inf, "", "", ""
        yield f"{prefix}.gearhead_efficiency", motor.gearhead_efficiency, 0.0, 1.0, "", "low", ""
        yield (
            f"{prefix}.gearhead_max_torque_N_m",
            motor.gearhead_max_torque_N_m,
            0.0,
            inf,
            "N m",
            "low",
            "",
        )

    yield "screw.lead_m", p.screw.lead_m, 0.0, inf, "m", "low", ""
    yield "screw.efficiency", p.screw.efficiency, 0.0, 1.0, "", "low", ""
