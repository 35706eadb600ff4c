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
import os
import re
import stat
import types
import typing
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from vdscsm_drake.errors import InputError, check_in_range

MAX_SEGMENTS = 12
# What a scenario (a file or an override) may be: a few kilobytes, a few levels deep.
MAX_SCENARIO_BYTES = 256 * 1024
MAX_NESTING = 16
MAX_INTEGER_DIGITS = 20
# Physical domains of loads and runs, here once for the parameters and the CLI: what the
# arm could ever carry (10x the paper's heaviest load), and runs of at most an hour.
MAX_END_MASS_KG = 10.0
MAX_END_FORCE_N = 100.0
MAX_END_TORQUE_N_M = 10.0
MAX_GRAVITY_M_PER_S2 = 100.0
MAX_DURATION_S = 3600.0
MAX_UNIT_MASS_KG = 5.0
SPOOL_RADIUS_RANGE_M = (0.001, 0.05)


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
    # Mass of one unit with its joint, springs and fasteners [kg], (0, 5].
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
    # Radius of the cable spool on the gearhead output [m], [0.001, 0.05]. Assumed: 6 mm.
    spool_radius_m: float = 0.006


@dataclass
class SpringParams:
    """Axial springs over the cables of holes 1-3 at every joint (Fig. 10b, eq. 22)."""

    # k_a: axial stiffness of one spring [N/m], [0, inf). Assumed: 5000 N/m, so that the
    # paper's lightest load case (200 g at r = 32 mm) is a stable equilibrium: the cable
    # tension that holds it softens the spring-held bending modes, and at 2000 N/m they
    # buckle (``stiffness`` explains why).
    axial_stiffness_N_per_m: float = 5000.0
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
    # Rotor inertia [kg m^2], (0, inf). Data sheet: 5.55 g cm^2.
    rotor_inertia_kg_m2: float = 5.55e-7
    # No-load current [A], [0, inf). Data sheet: 35.9 mA.
    no_load_current_A: float = 0.0359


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
class StationParams:
    """The simulated station: the Drake plant, the drives and the controller."""

    # Time step of the discrete MultibodyPlant [s], (0, 0.01]. Cables and springs are
    # explicit forces (Drake integrates the joint damping implicitly), so the step must keep
    # the cable-held modes stable: ``build_station`` checks it (see the README's
    # performance section). 5 ms: transients within 2 % of a 1 ms run.
    plant_time_step_s: float = 0.005
    # Period of the controller and the drives, the CAN loop [s], a whole multiple of
    # plant_time_step_s up to 0.05. 10 ms (100 Hz), the drivers' recommended command
    # interval.
    control_period_s: float = 0.01
    # Viscous damping of every universal-joint angle [N m s/rad], [0, inf). Assumed: 1.0,
    # so that the prototype settles under its heaviest load test within about a second.
    joint_damping_N_m_s_per_rad: float = 1.0
    # Viscous damping of a cable along its length [N s/m], [0, inf). Assumed: 0.
    cable_damping_N_s_per_m: float = 0.0
    # Tension the controller keeps in every cable on top of what holds the pose [N],
    # [0, inf). Assumed: 5 N, enough to keep every cable taut in the straight pose.
    pretension_N: float = 5.0
    # Proportional gain of the segment-angle loop [-], [0, inf). Assumed.
    segment_kp: float = 0.5
    # Integral gain of the segment-angle loop [1/s], [0, inf). Assumed.
    segment_ki_per_s: float = 4.0
    # Stiffness and damping of the drives' position loops, at the spool [N m/rad], (0, inf),
    # and [N m s/rad], [0, inf). Assumed: stiff against a cable (E A / u r_s^2 = 1.0-1.5 N m/rad).
    drive_stiffness_N_m_per_rad: float = 100.0
    drive_damping_N_m_s_per_rad: float = 2.0
    # Current limit of the drives [A], (0, inf). Assumed: 1.5 A, above the DCX22S's
    # 0.869 A rated current for peaks, below its 6.51 A stall current.
    drive_current_limit_A: float = 1.5
    # Gain of the radius loop: rod speed per rod-angle error [1/s], (0, inf). Assumed.
    radius_gain_per_s: float = 5.0
    # Mass hung at the end by default [kg], [0, 10]. Assumed: 0.2 kg (the paper's lightest).
    payload_kg: float = 0.2


@dataclass
class SimulationParams:
    """One simulated run (``vdscsm simulate``)."""

    # Simulated time [s], (0, 3600].
    duration_s: float = 2.0
    # Segment bend targets [phi_1, psi_1, ..., phi_m, psi_m] [rad], each within the joint
    # limit; empty for the straight (horizontal) arm.
    segment_targets_rad: list[float] = field(default_factory=list)
    # Radius the screw is driven to [m], inside the operating range; empty for unit.radius_m.
    radius_target_m: list[float] = field(default_factory=list)


@dataclass
class CanDriver:
    """A CAN bus opened with python-can, the prototype's RMDS drivers on it."""

    # python-can interface name (socketcan, pcan, kvaser, slcan, virtual, ...).
    interface: str = "socketcan"
    # Channel of that interface (can0, PCAN_USBBUS1, ...).
    channel: str = "can0"
    # Bit rate [bit/s], [10000, 1000000]. The drivers' factory default: 1 Mbit/s.
    bitrate: int = 1_000_000


@dataclass
class SimulatedDrivers:
    """Simulated RMDS drivers on a python-can ``virtual`` bus in this process (the dry-run
    back end and the tests' peer; ``systems.rmds_simulator``)."""

    # Name of the virtual channel; empty: a fresh one for every run.
    channel: str = ""
    # Time a simulated driver takes to reset before it accepts a mode [s], [0, 10].
    # 0.5 s, what the manual's start-up waits allow for.
    reset_time_s: float = 0.5


@dataclass
class DriverAddress:
    """An RMDS driver's CAN address."""

    # Group [-], [0, 7].
    group: int = 0
    # Number in the group [-], [1, 15] (0 is the group's broadcast address).
    number: int = 1


@dataclass
class HardwareParams:
    """The prototype over CAN (``build_station(prototype=True)``, ``vdscsm lab``)."""

    # The bus: !CanDriver {interface, channel, bitrate} or !SimulatedDrivers {channel}.
    bus: CanDriver | SimulatedDrivers = field(default_factory=CanDriver)
    # The drivers' addresses: the 3m cable motors in model order, then the screw motor;
    # empty: group 0, numbers 1, 2, ... (then group 1, numbers 1, ...).
    drivers: list[DriverAddress] = field(default_factory=list)
    # Encoder counts per motor turn [-], [1, 65536]; the driver counts 4 x this per turn.
    # Assumed: 1024 (the paper names no encoder; Maxon's ENX 16 EASY for the DCX22S).
    encoder_counts_per_turn: int = 1024
    # Period of the drivers' feedback frames [ms], [1, 255]. 10 ms, the control period.
    feedback_period_ms: int = 10
    # Waits of the start-up sequence, after the reset and after the mode select [s],
    # [0, 10]. The manual: 0.5 s.
    startup_wait_s: float = 0.5
    # Age of a driver's latest feedback that is a fault [s], (0, 1]. Assumed: 50 ms, five
    # feedback periods.
    feedback_timeout_s: float = 0.05
    # Lateness of a control cycle behind real time that is a fault [s], (0, 1].
    # Assumed: 50 ms, five control periods.
    deadline_s: float = 0.05
    # Largest pay-out of any cable either way from the start-up pose [m], (0, 1]: targets
    # are clipped to it, a measured pay-out beyond it by 2 mm is a fault. Assumed: 100 mm
    # (every pose within the joint limits at 40 mm needs less).
    payout_limit_m: float = 0.1
    # Coil current that is a fault [A], [station.drive_current_limit_A, 32.767]; the
    # drivers cap the current at station.drive_current_limit_A. Assumed: 2 A.
    current_fault_A: float = 2.0
    # Fastest the host moves a cable's pay-out reference towards its target [m/s],
    # (0, 0.1]: a step of the target is ramped at this speed, never sent at once.
    # Assumed: 50 mm/s, about half the spool's speed at the motor's rated speed.
    cable_speed_limit_m_per_s: float = 0.05
    # Largest difference between a cable's pay-out reference and its measured pay-out
    # [m], (0, 0.05]; beyond it is a fault (a motor that cannot follow, a slipped
    # encoder). Assumed: 5 mm.
    following_error_m: float = 0.005
    # Largest difference between the screw's rod target and its measured rod angle [rad],
    # (0, 100]; beyond it is a fault. Assumed: 4 pi, two rod turns (2 mm of h).
    screw_following_error_rad: float = 4.0 * math.pi
    # Feedback frames in a row with the position frozen (within 2 qc) from a driver
    # commanded away from where it reports, that are a fault (stale or replayed feedback,
    # a blocked motor) [-], [3, 100]. Assumed: 10, 100 ms at the default feedback period.
    stale_feedback_frames: int = 10
    # Start the supervisor process (``systems.supervisor``) that stops the drivers if the
    # host dies without stopping them (SIGKILL, a crash). Only on a !CanDriver bus other
    # than python-can's in-process ``virtual``; turn it off only for an interface that one
    # process alone can open (a serial adapter), and then kill -9 leaves the motors powered.
    supervisor: bool = True


@dataclass
class LabStep:
    """One step of a lab run (``vdscsm lab``): new commands, then a recorded wait."""

    # How long the step lasts [s], (0, 3600].
    duration_s: float = 5.0
    # Radius to drive the screw to [m], inside the operating range; empty: unchanged.
    radius_m: list[float] = field(default_factory=list)
    # Segment bends [phi_1, psi_1, ..., phi_m, psi_m] [rad], within the joint limit; empty:
    # unchanged (the run starts straight).
    segment_targets_rad: list[float] = field(default_factory=list)
    # Mass hung at the end from this step on [kg], [0, 10]; empty: unchanged. On the
    # prototype the run tells the operator to hang it; in a dry run the simulated drivers
    # then hold the tensions that hold the commanded pose with it (statics).
    payload_kg: list[float] = field(default_factory=list)


@dataclass
class LabParams:
    """A scripted experiment on the prototype."""

    # The steps in order; empty: a load test at 32 mm (drive the screw there with 200 g
    # hung, hold horizontal, then 500 g and 1000 g, the paper's masses), 24 s.
    steps: list[LabStep] = field(default_factory=list)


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
    station: StationParams = field(default_factory=StationParams)
    simulation: SimulationParams = field(default_factory=SimulationParams)
    hardware: HardwareParams = field(default_factory=HardwareParams)
    lab: LabParams = field(default_factory=LabParams)


def load_params(
    *, scenario_file: "Path | str | None" = None, overrides: Sequence[str] = ()
) -> "Params":
    """Returns validated parameters: defaults, then ``scenario_file``, then ``overrides``.

    Args:
        scenario_file: a YAML file with any subset of the fields of ``Params``.
        overrides: YAML texts applied in order, e.g. ``"chain: {num_segments: 3}"``
            (``override_from_assignment`` turns the CLI's ``KEY=VALUE`` into one).

    Numbers may be written as YAML 1.2 allows (``3e4`` as well as ``3.0e+4``); a key given
    twice in one mapping is an error.

    Raises:
        InputError: an unreadable file, an unknown or repeated key, a wrong type, or a value
            outside its domain; the message names the key, the value and the valid range.
    """
    if isinstance(overrides, str | bytes | dict) or not all(isinstance(t, str) for t in overrides):
        raise InputError(
            "overrides must be a sequence of YAML texts such as 'chain: {num_segments: 3}'"
        )
    params = Params()
    layers: list[tuple[str, str]] = []
    if scenario_file is not None:
        path = Path(scenario_file)
        layers.append((str(path), _read_scenario(path)))
    for text in overrides:
        if len(text) > MAX_SCENARIO_BYTES:
            raise InputError(
                f"an override of {len(text)} characters: at most {MAX_SCENARIO_BYTES} are read"
            )
    layers.extend((f"override {_shown(text)}", text) for text in overrides)
    for source, text in layers:
        tree = _parse_yaml(text, source=source)
        if tree is None:
            continue
        if not isinstance(tree, dict) and source.startswith("override") and "=" in text:
            raise InputError(
                f"{source}: overrides are YAML mappings; for KEY=VALUE use"
                " override_from_assignment (the CLI's --set does this)"
            )
        _check_structure(tree, Params, prefix="", source=source)
        # Drake's loader reads the normalised text (plain floats, no repeated keys).
        text = yaml.dump(tree, Dumper=_TagDumper)
        params = yaml_load_typed(schema=Params, data=text, defaults=params)
    validate_params(params)
    return params


def _read_scenario(path: Path) -> str:
    """The text of a scenario file: a regular file (never a FIFO or a device, which could
    block or never end) of at most ``MAX_SCENARIO_BYTES``, in UTF-8."""
    try:
        descriptor = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as error:
        raise InputError(f"scenario file {path}: {error.strerror}") from error
    if not stat.S_ISREG(os.fstat(descriptor).st_mode):
        os.close(descriptor)
        raise InputError(f"scenario file {path}: not a regular file")
    with os.fdopen(descriptor, "rb") as file:
        try:
            data = file.read(MAX_SCENARIO_BYTES + 1)
        except OSError as error:
            raise InputError(f"scenario file {path}: {error.strerror}") from error
    if len(data) > MAX_SCENARIO_BYTES:
        raise InputError(
            f"scenario file {path}: larger than {MAX_SCENARIO_BYTES // 1024} KiB (a scenario"
            " is a few kilobytes)"
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise InputError(f"scenario file {path}: not UTF-8 text ({error.reason})") from error


def override_from_assignment(assignment: str) -> str:
    """Turns the CLI's ``KEY=VALUE`` (e.g. ``unit.radius_m=0.05``) into YAML override text."""
    key, sep, value = assignment.partition("=")
    if not sep or not key.strip():
        raise InputError(f"--set {assignment!r}: expected KEY=VALUE, e.g. unit.radius_m=0.05")
    node = _parse_yaml(value, source=f"--set {assignment!r}")
    for part in reversed(key.strip().split(".")):
        node = {part: node}
    return yaml.dump(node, Dumper=_TagDumper, default_flow_style=True)


class _StrictLoader(yaml.SafeLoader):
    """YAML 1.2 floats (``3e4``, which YAML 1.1 reads as a string), no repeated keys, keys
    that are strings, no anchors or aliases (an alias bomb expands without bound), at most
    ``MAX_NESTING`` levels, and integers of at most ``MAX_INTEGER_DIGITS`` digits."""

    def compose_node(self, parent, index):  # type: ignore[no-untyped-def]
        if self.check_event(yaml.AliasEvent) or getattr(self.peek_event(), "anchor", None):
            mark = self.peek_event().start_mark
            raise InputError(f"line {mark.line + 1}: YAML anchors and aliases are not accepted")
        self._depth = getattr(self, "_depth", 0) + 1
        try:
            if self._depth > MAX_NESTING:
                mark = self.peek_event().start_mark
                raise InputError(f"line {mark.line + 1}: nested deeper than {MAX_NESTING} levels")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):  # type: ignore[no-untyped-def]
        seen = set()
        for key_node, _ in node.value:
            mark = key_node.start_mark
            if not isinstance(key_node, yaml.ScalarNode) or key_node.tag.startswith("!"):
                raise InputError(
                    f"line {mark.line + 1}: a key must be a plain name, not a collection or a"
                    " tagged value"
                )
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise InputError(f"line {mark.line + 1}: the key {key!r} is given twice")
            seen.add(key)
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node):  # type: ignore[no-untyped-def]
        digits = len(node.value.lstrip("+-").replace("_", ""))  # in any base, 0x.. too
        if digits > MAX_INTEGER_DIGITS:
            mark = node.start_mark
            raise InputError(
                f"line {mark.line + 1}: an integer of {digits} digits (at most"
                f" {MAX_INTEGER_DIGITS})"
            )
        return super().construct_yaml_int(node)


_StrictLoader.add_constructor("tag:yaml.org,2002:int", _StrictLoader.construct_yaml_int)


_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"^[-+]?(?:[0-9][0-9_]*\.[0-9_]*(?:[eE][-+]?[0-9]+)?|[0-9][0-9_]*[eE][-+]?[0-9]+"
        r"|\.[0-9_]+(?:[eE][-+]?[0-9]+)?|\.inf|\.Inf|\.INF|\.nan|\.NaN|\.NAN)$"
    ),
    list("-+0123456789."),
)


@dataclass(frozen=True)
class _Tagged:
    """A mapping with a YAML tag, ``!CanDriver {channel: can0}``: it picks one class of a
    field that takes several (Drake's loader reads the tag back)."""

    tag: str
    mapping: dict


def _construct_tagged(loader: yaml.SafeLoader, suffix: str, node: yaml.Node) -> _Tagged:
    if isinstance(node, yaml.ScalarNode) and not node.value:
        return _Tagged(tag=suffix, mapping={})
    if not isinstance(node, yaml.MappingNode):
        mark = node.start_mark
        raise InputError(f"line {mark.line + 1}: the tag !{suffix} must be followed by a mapping")
    return _Tagged(tag=suffix, mapping=loader.construct_mapping(node, deep=True))


_StrictLoader.add_multi_constructor("!", _construct_tagged)


class _TagDumper(yaml.SafeDumper):
    pass


_TagDumper.add_representer(
    _Tagged, lambda dumper, tagged: dumper.represent_mapping(f"!{tagged.tag}", tagged.mapping)
)


def _parse_yaml(text: str, *, source: str) -> object:
    try:
        return yaml.load(text, Loader=_StrictLoader)
    except InputError as error:
        raise InputError(f"{source}: {error}") from None
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        raise InputError(f"{source}: not valid YAML: {where}{error.problem}") from error
    except yaml.YAMLError as error:  # one line: the reader's messages span several
        raise InputError(f"{source}: not valid YAML: {' '.join(str(error).split())}") from error


def dump_params(params: Params) -> str:
    """Returns the fully resolved parameters as YAML text that ``load_params`` reads back."""
    return yaml_dump_typed(params)


def _check_structure(tree: object, schema: type, *, prefix: str, source: str) -> None:
    """Names the first unknown key or wrongly typed value before Drake's loader sees it."""
    where = prefix.rstrip(".") or "the top level"
    if not isinstance(tree, dict):
        raise InputError(f"{source}: {where} must be a mapping, got {_shown(tree)}")
    hints = typing.get_type_hints(schema)
    names = [f.name for f in dataclasses.fields(schema)]
    for key, value in tree.items():
        path = f"{prefix}{key}"
        if key not in names:
            raise InputError(
                f"{source}: unknown key '{path}' (valid keys in {where}: {', '.join(names)})"
            )
        expected = hints[key]
        classes = _dataclass_options(expected)
        if classes:
            tree[key] = _check_tagged(value, classes, path=path, source=source)
        elif typing.get_origin(expected) is list and _dataclass_options(
            typing.get_args(expected)[0]
        ):
            if not isinstance(value, list):
                raise InputError(f"{source}: {path} = {_shown(value)} must be a list")
            (item,) = typing.get_args(expected)
            for index, entry in enumerate(value):
                value[index] = _check_tagged(entry, [item], path=f"{path}[{index}]", source=source)
        elif not _scalar_matches(value, expected):
            raise InputError(
                f"{source}: {path} = {_shown(value)} has the wrong type:"
                f" expected {_type_name(expected)}"
            )


def _dataclass_options(expected: object) -> list[type]:
    """The dataclasses a field takes: [itself], the members of a union of them, or []."""
    if dataclasses.is_dataclass(expected):
        return [expected]  # type: ignore[list-item]
    if isinstance(expected, types.UnionType) or typing.get_origin(expected) is typing.Union:
        options = typing.get_args(expected)
        if all(dataclasses.is_dataclass(option) for option in options):
            return list(options)
    return []


def _check_tagged(value: object, classes: list[type], *, path: str, source: str) -> object:
    """Checks a mapping against the class its tag names (the first class when untagged);
    returns it as Drake's loader takes it: tagged only where the field is a union."""
    schema = classes[0]
    if isinstance(value, _Tagged):
        named = [c for c in classes if c.__name__ == value.tag]
        if not named:
            tags = ", ".join(f"!{c.__name__}" for c in classes)
            raise InputError(f"{source}: {path} has the tag !{value.tag}: expected one of {tags}")
        schema = named[0]
        _check_structure(value.mapping, schema, prefix=f"{path}.", source=source)
        return value if len(classes) > 1 else value.mapping
    _check_structure(value, schema, prefix=f"{path}.", source=source)
    return value


def _shown(value: object) -> str:
    """A value as a message shows it: its repr, cut to a line."""
    text = repr(value)
    return text if len(text) <= 60 else f"{text[:57]}..."


def _scalar_matches(value: object, expected: object) -> bool:
    if isinstance(expected, types.UnionType) or typing.get_origin(expected) is typing.Union:
        return any(_scalar_matches(value, option) for option in typing.get_args(expected))
    if typing.get_origin(expected) is list:
        (item,) = typing.get_args(expected)
        return isinstance(value, list) and all(_scalar_matches(v, item) for v in value)
    if expected is type(None):
        return value is None
    if isinstance(value, bool):
        return expected is bool
    if expected is float:
        return isinstance(value, int | float)
    return isinstance(value, expected)  # type: ignore[arg-type]


def _type_name(expected: object) -> str:
    if typing.get_origin(expected) is list:
        return f"a list of {_type_name(typing.get_args(expected)[0]).removeprefix('a ')}s"
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}.get(
        expected,  # type: ignore[arg-type]
        str(expected),
    )


def validate_params(params: Params) -> None:
    """Raises InputError at the first field outside its domain, naming field, value, range.

    Fields are checked in an order where every bound taken from another field has already
    been checked itself.
    """

    def positive(name: str, value: float, unit: str = "") -> None:
        check_in_range(name, value, low=0.0, unit=unit, low_open=True, high_open=True)

    def non_negative(name: str, value: float, unit: str = "") -> None:
        check_in_range(name, value, low=0.0, unit=unit, high_open=True)

    chain, unit, cables = params.chain, params.unit, params.cables
    m = chain.num_segments
    check_in_range("chain.num_segments", m, low=1, high=MAX_SEGMENTS)
    positive("chain.d_a_m", chain.d_a_m, "m")
    positive("chain.d_b_m", chain.d_b_m, "m")
    check_in_range(
        "chain.joint_limit_rad",
        chain.joint_limit_rad,
        low=0.0,
        high=math.pi / 2,
        unit="rad",
        low_open=True,
        high_open=True,
    )

    rod, b = unit.rod_length_m, unit.disk_radius_m
    positive("unit.rod_length_m", rod, "m")
    non_negative("unit.disk_radius_m", b, "m")
    check_in_range(
        "unit.radius_max_m",
        unit.radius_max_m,
        low=b,
        high=b + rod,
        unit="m",
        hint="eq. (1) gives b + l at h = 0: change it together with l or b",
    )
    check_in_range(
        "unit.radius_min_m",
        unit.radius_min_m,
        low=b,
        high=unit.radius_max_m,
        unit="m",
        hint="from b up to unit.radius_max_m",
    )
    check_in_range(
        "unit.radius_m",
        unit.radius_m,
        low=unit.radius_min_m,
        high=unit.radius_max_m,
        unit="m",
        hint="the operating range",
    )
    check_in_range(
        "unit.hole_inset_m",
        unit.hole_inset_m,
        low=0.0,
        high=unit.radius_min_m,
        unit="m",
        high_open=True,
        hint="the holes must stay outside the axis at the smallest radius",
    )
    check_in_range(
        "unit.mass_kg", unit.mass_kg, low=0.0, high=MAX_UNIT_MASS_KG, unit="kg", low_open=True
    )
    check_in_range("unit.com_fraction", unit.com_fraction, low=0.0, high=1.0)

    positive("cables.box_length_m", cables.box_length_m, "m")
    check_in_range(
        "cables.first_hole_angle_rad",
        cables.first_hole_angle_rad,
        low=-math.pi,
        high=math.pi,
        unit="rad",
    )
    check_in_range(
        "cables.group_offset_rad",
        cables.group_offset_rad,
        low=0.0,
        high=2 * math.pi / 3,
        unit="rad",
        high_open=True,
    )
    spread = (m - 1) * cables.group_offset_rad
    if spread >= 2 * math.pi / 3:
        fits = math.ceil(2 * math.pi / 3 / cables.group_offset_rad)
        raise InputError(
            f"cables.group_offset_rad = {cables.group_offset_rad:.6g} rad"
            f" ({math.degrees(cables.group_offset_rad):.4g} deg) with chain.num_segments = {m}"
            f" spreads the hole groups over {math.degrees(spread):.4g} deg, but they must fit"
            f" in less than 120 deg: use at most {fits} segments or a smaller group offset"
        )
    positive("cables.axial_rigidity_N", cables.axial_rigidity_N, "N")
    check_in_range(
        "cables.spool_radius_m",
        cables.spool_radius_m,
        low=SPOOL_RADIUS_RANGE_M[0],
        high=SPOOL_RADIUS_RANGE_M[1],
        unit="m",
    )

    non_negative("springs.axial_stiffness_N_per_m", params.springs.axial_stiffness_N_per_m, "N/m")
    non_negative("springs.preload_N", params.springs.preload_N, "N")

    for prefix, motor in (("cable_motor", params.cable_motor), ("screw.motor", params.screw.motor)):
        positive(f"{prefix}.torque_constant_N_m_per_A", motor.torque_constant_N_m_per_A, "N m/A")
        positive(f"{prefix}.rated_torque_N_m", motor.rated_torque_N_m, "N m")
        positive(f"{prefix}.rated_speed_rad_per_s", motor.rated_speed_rad_per_s, "rad/s")
        check_in_range(f"{prefix}.gear_ratio", motor.gear_ratio, low=1.0)
        check_in_range(
            f"{prefix}.gearhead_efficiency",
            motor.gearhead_efficiency,
            low=0.0,
            high=1.0,
            low_open=True,
        )
        positive(f"{prefix}.gearhead_max_torque_N_m", motor.gearhead_max_torque_N_m, "N m")
        positive(f"{prefix}.rotor_inertia_kg_m2", motor.rotor_inertia_kg_m2, "kg m^2")
        non_negative(f"{prefix}.no_load_current_A", motor.no_load_current_A, "A")

    positive("screw.lead_m", params.screw.lead_m, "m")
    check_in_range("screw.efficiency", params.screw.efficiency, low=0.0, high=1.0, low_open=True)

    station = params.station
    check_in_range(
        "station.plant_time_step_s",
        station.plant_time_step_s,
        low=0.0,
        high=0.01,
        unit="s",
        low_open=True,
    )
    check_in_range(
        "station.control_period_s",
        station.control_period_s,
        low=station.plant_time_step_s,
        high=0.05,
        unit="s",
        hint="from the plant time step up to 50 ms",
    )
    steps = station.control_period_s / station.plant_time_step_s
    if abs(steps - round(steps)) > 1e-9 * steps:
        raise InputError(
            f"station.control_period_s = {station.control_period_s:g} s is not a whole"
            f" multiple of station.plant_time_step_s = {station.plant_time_step_s:g} s:"
            " the controller and the drives act on plant steps"
        )
    non_negative(
        "station.joint_damping_N_m_s_per_rad", station.joint_damping_N_m_s_per_rad, "N m s/rad"
    )
    non_negative("station.cable_damping_N_s_per_m", station.cable_damping_N_s_per_m, "N s/m")
    non_negative("station.pretension_N", station.pretension_N, "N")
    non_negative("station.segment_kp", station.segment_kp)
    non_negative("station.segment_ki_per_s", station.segment_ki_per_s, "1/s")
    positive("station.drive_stiffness_N_m_per_rad", station.drive_stiffness_N_m_per_rad, "N m/rad")
    non_negative(
        "station.drive_damping_N_m_s_per_rad", station.drive_damping_N_m_s_per_rad, "N m s/rad"
    )
    positive("station.drive_current_limit_A", station.drive_current_limit_A, "A")
    positive("station.radius_gain_per_s", station.radius_gain_per_s, "1/s")
    check_in_range(
        "station.payload_kg", station.payload_kg, low=0.0, high=MAX_END_MASS_KG, unit="kg"
    )

    simulation = params.simulation
    check_in_range(
        "simulation.duration_s",
        simulation.duration_s,
        low=0.0,
        high=MAX_DURATION_S,
        unit="s",
        low_open=True,
    )

    def bends(name: str, values: list[float]) -> None:
        check_segment_bends(name, values, num_segments=m, joint_limit_rad=chain.joint_limit_rad)

    def one_or_none(
        name: str, values: list[float], *, low: float, high: float, unit: str, hint: str = ""
    ) -> None:
        if len(values) > 1:
            raise InputError(f"{name} takes one value or none")
        check_in_range(name, values, low=low, high=high, unit=unit, hint=hint)

    operating = {"low": unit.radius_min_m, "high": unit.radius_max_m, "unit": "m"}
    bends("simulation.segment_targets_rad", simulation.segment_targets_rad)
    one_or_none(
        "simulation.radius_target_m",
        simulation.radius_target_m,
        **operating,
        hint="the operating range",
    )

    hardware = params.hardware
    if isinstance(hardware.bus, CanDriver):
        check_in_range(
            "hardware.bus.bitrate", hardware.bus.bitrate, low=10_000, high=1_000_000, unit="bit/s"
        )
    else:
        check_in_range(
            "hardware.bus.reset_time_s", hardware.bus.reset_time_s, low=0.0, high=10.0, unit="s"
        )
    drivers = len(hardware.drivers)
    if drivers and drivers != 3 * m + 1:
        raise InputError(
            f"hardware.drivers has {drivers} addresses: expected 3m + 1 = {3 * m + 1} (the"
            " cable motors in model order, then the screw motor) or none"
        )
    for index, address in enumerate(hardware.drivers):
        check_in_range(f"hardware.drivers[{index}].group", address.group, low=0, high=7)
        check_in_range(
            f"hardware.drivers[{index}].number",
            address.number,
            low=1,
            high=15,
            hint="0 is the group's broadcast address",
        )
    pairs = [(a.group, a.number) for a in hardware.drivers]
    if len(set(pairs)) != len(pairs):
        raise InputError(f"hardware.drivers gives an address twice: {pairs}")
    check_in_range(
        "hardware.encoder_counts_per_turn", hardware.encoder_counts_per_turn, low=1, high=65536
    )
    check_in_range(
        "hardware.feedback_period_ms", hardware.feedback_period_ms, low=1, high=255, unit="ms"
    )
    check_in_range("hardware.startup_wait_s", hardware.startup_wait_s, low=0.0, high=10.0, unit="s")
    check_in_range(
        "hardware.feedback_timeout_s",
        hardware.feedback_timeout_s,
        low=hardware.feedback_period_ms / 1000.0,
        high=1.0,
        unit="s",
        low_open=True,
        hint="longer than hardware.feedback_period_ms",
    )
    check_in_range(
        "hardware.deadline_s", hardware.deadline_s, low=0.0, high=1.0, unit="s", low_open=True
    )
    check_in_range(
        "hardware.payout_limit_m",
        hardware.payout_limit_m,
        low=0.0,
        high=1.0,
        unit="m",
        low_open=True,
    )
    check_in_range(
        "hardware.current_fault_A",
        hardware.current_fault_A,
        low=station.drive_current_limit_A,
        high=32.767,
        unit="A",
        hint="from station.drive_current_limit_A up to the frames' 32767 mA",
    )

    check_in_range(
        "hardware.cable_speed_limit_m_per_s",
        hardware.cable_speed_limit_m_per_s,
        low=0.0,
        high=0.1,
        unit="m/s",
        low_open=True,
    )
    check_in_range(
        "hardware.following_error_m",
        hardware.following_error_m,
        low=0.0,
        high=0.05,
        unit="m",
        low_open=True,
    )
    check_in_range(
        "hardware.screw_following_error_rad",
        hardware.screw_following_error_rad,
        low=0.0,
        high=100.0,
        unit="rad",
        low_open=True,
    )
    check_in_range(
        "hardware.stale_feedback_frames", hardware.stale_feedback_frames, low=3, high=100
    )

    for index, step in enumerate(params.lab.steps):
        where = f"lab.steps[{index}]"
        check_in_range(
            f"{where}.duration_s",
            step.duration_s,
            low=0.0,
            high=MAX_DURATION_S,
            unit="s",
            low_open=True,
        )
        one_or_none(f"{where}.radius_m", step.radius_m, **operating, hint="the operating range")
        bends(f"{where}.segment_targets_rad", step.segment_targets_rad)
        one_or_none(
            f"{where}.payload_kg", step.payload_kg, low=0.0, high=MAX_END_MASS_KG, unit="kg"
        )


def lab_steps(params: Params) -> list[LabStep]:
    """``lab.steps``, or the load test at 32 mm with the paper's masses when it is empty."""
    if params.lab.steps:
        return list(params.lab.steps)
    return [
        LabStep(duration_s=12.0, radius_m=[0.032], payload_kg=[0.2]),
        LabStep(duration_s=6.0, payload_kg=[0.5]),
        LabStep(duration_s=6.0, payload_kg=[1.0]),
    ]


def check_segment_bends(
    name: str,
    values: Sequence[float],
    *,
    num_segments: int,
    joint_limit_rad: float,
    allow_empty: bool = True,
) -> None:
    """InputError unless ``values`` are 2m segment bends [phi_1, psi_1, ..., phi_m, psi_m]
    within +-``joint_limit_rad`` (or none, when ``allow_empty``) [rad]."""
    count = 2 * num_segments
    shape = np.shape(values)
    if shape != (count,) and (not allow_empty or shape not in ((0,), ())):
        raise InputError(
            f"{name} has shape {shape}: expected {count} values (2m,"
            f" [phi_1, psi_1, ..., phi_m, psi_m]){' or none' if allow_empty else ''}"
        )
    check_in_range(
        name,
        values,
        low=-joint_limit_rad,
        high=joint_limit_rad,
        unit="rad",
        hint="chain.joint_limit_rad",
    )


def driver_addresses(params: Params) -> list[DriverAddress]:
    """The RMDS addresses of the 3m cable drivers (model order) and the screw driver, last:
    ``hardware.drivers``, or group 0 numbers 1, 2, ... then group 1, ... when it is empty."""
    if params.hardware.drivers:
        return list(params.hardware.drivers)
    count = 3 * params.chain.num_segments + 1
    return [DriverAddress(group=k // 15, number=k % 15 + 1) for k in range(count)]
