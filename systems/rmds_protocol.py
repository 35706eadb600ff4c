"""The RoboModule RMDS CAN protocol: every function code, both directions, byte-exact.

From ``shared/design/robomodule-can.md`` (RMDS CAN manual, 2018-07-28): standard 11-bit
data frames, DLC 8, unused bytes 0x55, ID = (group << 8) | (number << 4) | function with
group 0-7 and number 0-15 (0 broadcasts to the group), multi-byte fields big-endian and
signed where marked. Every value is range-checked on encode: an out-of-range value is an
InputError naming the field, never a silent wrap. ``decode`` turns any (ID, data) back
into the frame it encodes, and refuses frames that are not RMDS frames with a
``FrameError`` (a garbage frame on the bus is reported, never a crash).

Padding: ``encode`` always pads with 0x55, byte-exact. ``decode`` checks the ID, the
length and every field's range, but not the padding bytes: the manual documents 0x55 for
unused bytes without saying that the drivers check it, a driver's fields carry all that a
frame means, and CAN's CRC already protects every bit on the wire. Refusing other padding
would turn a harmless firmware difference into a fault that stops every run.

Units at this edge are the driver's: pwm (+-5000), mA, rpm (motor shaft), quadrature
counts (qc) and ms.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.params.hardware_params import DRIVER_GROUPS, DRIVERS_PER_GROUP

PAD = 0x55
DLC = 8
PWM_LIMIT = 5000
INT16 = (-32768, 32767)
INT32 = (-(2**31), 2**31 - 1)


class Function(IntEnum):
    RESET = 0x0
    MODE_SELECT = 0x1
    OPEN_LOOP = 0x2
    CURRENT = 0x3
    VELOCITY = 0x4
    POSITION = 0x5
    VELOCITY_POSITION = 0x6
    CURRENT_VELOCITY = 0x7
    CURRENT_POSITION = 0x8
    CURRENT_VELOCITY_POSITION = 0x9
    CONFIG = 0xA
    FEEDBACK = 0xB
    MISC_FEEDBACK = 0xC
    ERROR = 0xD
    ONLINE_CHECK = 0xF


class Mode(IntEnum):
    """D0 of the mode-select frame."""

    OPEN_LOOP = 1
    CURRENT = 2
    VELOCITY = 3
    POSITION = 4
    VELOCITY_POSITION = 5
    CURRENT_VELOCITY = 6
    CURRENT_POSITION = 7
    CURRENT_VELOCITY_POSITION = 8


class FrameError(ValueError):
    """A frame that is not a valid RMDS frame (wrong length, unknown function, ...)."""


@dataclass(frozen=True)
class Address:
    group: int  # 0-7
    number: int  # 0-15, 0 = every driver of the group

    def __post_init__(self) -> None:
        for name in ("group", "number"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool):
                raise TypeError(f"Address.{name} must be an int, got {value!r}")
        check_in_range("group", self.group, low=0, high=DRIVER_GROUPS - 1)
        check_in_range(
            "number", self.number, low=0, high=DRIVERS_PER_GROUP, hint="0 broadcasts to the group"
        )


def arbitration_id(address: Address, function: Function) -> int:
    """ID = (group << 8) | (number << 4) | function."""
    return (address.group << 8) | (address.number << 4) | int(function)


def id_fields(*, can_id: int) -> tuple[int, int, int]:
    """(group, number, function code) of an 11-bit ID, unchecked (the inverse of
    ``arbitration_id``, for a receiver that sorts every frame before decoding any)."""
    return (can_id >> 8) & 0x7, (can_id >> 4) & 0xF, can_id & 0xF


def split_id(can_id: int) -> tuple[Address, Function]:
    """(address, function) of an 11-bit ID; FrameError for one RMDS does not use."""
    if not 0 <= can_id <= 0x7FF:
        raise FrameError(f"ID 0x{can_id:X} is not an 11-bit standard ID")
    group, number, code = id_fields(can_id=can_id)
    try:
        function = Function(code)
    except ValueError:
        raise FrameError(
            f"ID 0x{can_id:03X}: function 0x{code:X} is not an RMDS function"
        ) from None
    return Address(group=group, number=number), function


@dataclass(frozen=True)
class Frame:
    """One RMDS frame: its address, function and field values (driver units)."""

    address: Address
    function: Function
    # Field values by name, in the driver's units; empty for reset and online check.
    fields: tuple[tuple[str, int], ...] = ()

    def value(self, name: str) -> int:
        return dict(self.fields)[name]


# The data layout of every function: (name, struct format, low, high) per field, in order;
# None marks two padding bytes (0x55 0x55) inside the frame.
_Field = tuple[str, str, int, int] | None
_LAYOUTS: dict[Function, tuple[_Field, ...]] = {
    Function.RESET: (),
    Function.MODE_SELECT: (("mode", "B", 1, 8),),
    Function.OPEN_LOOP: (("pwm", "h", -PWM_LIMIT, PWM_LIMIT),),
    Function.CURRENT: (("pwm_limit", "h", 0, PWM_LIMIT), ("current_mA", "h", *INT16)),
    Function.VELOCITY: (("pwm_limit", "h", 0, PWM_LIMIT), ("velocity_rpm", "h", *INT16)),
    Function.POSITION: (("pwm_limit", "h", 0, PWM_LIMIT), None, ("position_qc", "i", *INT32)),
    Function.VELOCITY_POSITION: (
        ("pwm_limit", "h", 0, PWM_LIMIT),
        ("velocity_limit_rpm", "h", 0, 32767),
        ("position_qc", "i", *INT32),
    ),
    Function.CURRENT_VELOCITY: (
        ("current_limit_mA", "h", 0, 32767),
        ("velocity_rpm", "h", *INT16),
    ),
    Function.CURRENT_POSITION: (
        ("current_limit_mA", "h", 0, 32767),
        None,
        ("position_qc", "i", *INT32),
    ),
    Function.CURRENT_VELOCITY_POSITION: (
        ("current_limit_mA", "h", 0, 32767),
        ("velocity_limit_rpm", "h", 0, 32767),
        ("position_qc", "i", *INT32),
    ),
    Function.CONFIG: (("feedback_period_ms", "B", 0, 255), ("misc_period_ms", "B", 0, 255)),
    Function.FEEDBACK: (
        ("current_mA", "h", *INT16),
        ("velocity_rpm", "h", *INT16),
        ("position_qc", "i", *INT32),
    ),
    Function.MISC_FEEDBACK: (
        ("ctl1", "B", 0, 255),
        ("ctl2", "B", 0, 255),
        ("digital_in", "B", 0, 255),
        ("analog_in_mV", "h", *INT16),
    ),
    Function.ERROR: (("error", "B", 0, 255),),
    Function.ONLINE_CHECK: (),
}
ERROR_STALL = 0x01
ERROR_NAMES = {ERROR_STALL: "stall protection"}
# Frames to one driver at least this far apart (2 ms in open-loop mode) [s].
MIN_COMMAND_INTERVAL_S = 0.001


@dataclass(frozen=True)
class _Codec:
    """A function's layout compiled into one struct for all 8 bytes, padding included."""

    packer: struct.Struct
    template: tuple[bytes | None, ...]  # padding bytes, None where a field goes
    names: tuple[str, ...]
    slots: tuple[int, ...]  # where each field sits among the packed values
    ranges: tuple[tuple[int, int], ...]


def _compile(layout: tuple[_Field, ...]) -> _Codec:
    codes, template, names, slots, ranges, used = [], [], [], [], [], 0
    for field in layout:
        if field is None:
            codes.append("2s")
            template.append(bytes([PAD, PAD]))
            used += 2
            continue
        name, code, low, high = field
        slots.append(len(codes))
        codes.append(code)
        template.append(None)
        names.append(name)
        ranges.append((low, high))
        used += struct.calcsize(">" + code)
    if used < DLC:
        codes.append(f"{DLC - used}s")
        template.append(bytes([PAD]) * (DLC - used))
    return _Codec(
        packer=struct.Struct(">" + "".join(codes)),
        template=tuple(template),
        names=tuple(names),
        slots=tuple(slots),
        ranges=tuple(ranges),
    )


_CODECS = {function: _compile(layout) for function, layout in _LAYOUTS.items()}


def _checked_values(function: Function, fields: dict[str, int]) -> list[int]:
    """The field values in layout order, each checked (names, integers, ranges)."""
    codec = _CODECS[function]
    if len(fields) != len(codec.names) or not all(name in fields for name in codec.names):
        raise TypeError(f"{function.name} takes fields {list(codec.names)}, got {sorted(fields)}")
    values = []
    for name, (low, high) in zip(codec.names, codec.ranges, strict=True):
        value = fields[name]
        if type(value) is not int:
            if not isinstance(value, int) or isinstance(value, bool):
                raise TypeError(f"{function.name}.{name} = {value!r}: expected an integer")
            value = int(value)
        if not low <= value <= high:
            raise InputError(
                f"{function.name}.{name} = {value} is out of range: must be in [{low}, {high}]"
            )
        values.append(value)
    return values


def make_frame(address: Address, function: Function, **fields: int) -> Frame:
    """A frame with its fields checked against the layout (names, integers, ranges)."""
    values = _checked_values(function, fields)
    return Frame(
        address=address,
        function=function,
        fields=tuple(zip(_CODECS[function].names, values, strict=True)),
    )


def encode_fields(address: Address, function: Function, **fields: int) -> tuple[int, bytes]:
    """(11-bit ID, 8 data bytes) of the frame with these fields, checked as ``make_frame``
    checks them, in one pass (the control loop's path)."""
    codec = _CODECS[function]
    packed = list(codec.template)
    for slot, value in zip(codec.slots, _checked_values(function, fields), strict=True):
        packed[slot] = value
    return arbitration_id(address, function), codec.packer.pack(*packed)


def encode(frame: Frame) -> tuple[int, bytes]:
    """(11-bit ID, 8 data bytes) of a frame, fields big-endian, the rest 0x55."""
    return encode_fields(frame.address, frame.function, **dict(frame.fields))


def decode(can_id: int, data: bytes) -> Frame:
    """The frame that (ID, data) encodes; FrameError if it is not a valid RMDS frame."""
    address, function = split_id(can_id)
    if len(data) != DLC:
        raise FrameError(f"ID 0x{can_id:03X}: {len(data)} data bytes, RMDS frames have {DLC}")
    codec = _CODECS[function]
    unpacked = codec.packer.unpack(data)
    fields = []
    for name, slot, (low, high) in zip(codec.names, codec.slots, codec.ranges, strict=True):
        value = unpacked[slot]
        if not low <= value <= high:
            raise FrameError(
                f"ID 0x{can_id:03X}: {function.name}.{name} = {value} outside [{low}, {high}]"
            )
        fields.append((name, value))
    return Frame(address=address, function=function, fields=tuple(fields))
