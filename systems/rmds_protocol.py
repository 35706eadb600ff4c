"""The RoboModule RMDS CAN protocol: every function code, both directions, byte-exact.

From ``shared/design/robomodule-can.md`` (RMDS CAN manual, 2018-07-28): standard 11-bit
data frames, DLC 8, unused bytes 0x55, ID = (group << 8) | (number << 4) | function with
group 0-7 and number 0-15 (0 broadcasts to the group), multi-byte fields big-endian and
signed where marked. Every value is range-checked on encode: an out-of-range value is an
InputError naming the field, never a silent wrap. ``decode`` turns any (ID, data) back
into the frame it encodes, and refuses frames that are not RMDS frames with a
``FrameError`` (a garbage frame on the bus is reported, never a crash). The control loop's
paths check exactly as these do: ``encode_columns`` packs the frames of one function to
all drivers in one call, ``decode_fields`` gives a frame's values without a ``Frame``.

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
from collections.abc import Collection, Sequence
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


# Every address an 11-bit ID can name, and every function by its code: those of a
# received frame are looked up, not built and checked again.
_ADDRESSES = {
    (group, number): Address(group=group, number=number)
    for group in range(DRIVER_GROUPS)
    for number in range(DRIVERS_PER_GROUP + 1)
}
_FUNCTIONS = {int(function): function for function in Function}


def split_id(can_id: int) -> tuple[Address, Function]:
    """(address, function) of an 11-bit ID; FrameError for one RMDS does not use."""
    if not 0 <= can_id <= 0x7FF:
        raise FrameError(f"ID 0x{can_id:X} is not an 11-bit standard ID")
    group, number, code = id_fields(can_id=can_id)
    function = _FUNCTIONS.get(code)
    if function is None:
        raise FrameError(f"ID 0x{can_id:03X}: function 0x{code:X} is not an RMDS function")
    return _ADDRESSES[group, number], function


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


# The values of each struct code's type: decode checks only the fields whose range is
# narrower (the type bounds the others).
_TYPE_RANGES = {"B": (0, 255), "h": INT16, "i": INT32}


@dataclass(frozen=True)
class _Codec:
    """A function's layout compiled into one struct for its 8 bytes: the struct packs zeros
    where padding goes (``x``) and skips it on unpack; ``padding`` then sets those bytes to
    0x55."""

    packer: struct.Struct
    padding: int  # the 8 bytes as a big-endian integer: 0x55 at the padding, 0 elsewhere
    fields: tuple[tuple[str, int, int], ...]  # (name, low, high) of each field, in order
    names: tuple[str, ...]
    # The fields whose range is narrower than their type's: (position, name, low, high).
    narrower: tuple[tuple[int, str, int, int], ...]


def _compile(layout: tuple[_Field, ...]) -> _Codec:
    codes, padding, fields, narrower = [">"], bytearray(), [], []
    for field in layout:
        if field is None:
            codes.append("2x")
            padding += bytes([PAD, PAD])
            continue
        name, code, low, high = field
        if (low, high) != _TYPE_RANGES[code]:
            narrower.append((len(fields), name, low, high))
        codes.append(code)
        padding += bytes(struct.calcsize(">" + code))
        fields.append((name, low, high))
    codes.append(f"{DLC - len(padding)}x")
    padding += bytes([PAD]) * (DLC - len(padding))
    return _Codec(
        packer=struct.Struct("".join(codes)),
        padding=int.from_bytes(padding, "big"),
        fields=tuple(fields),
        names=tuple(name for name, _, _ in fields),
        narrower=tuple(narrower),
    )


_CODECS = {function: _compile(layout) for function, layout in _LAYOUTS.items()}


def _checked(function: Function, name: str, low: int, high: int, value: int) -> int:
    """``value`` of field ``name`` as an int, checked: an integer (not a bool), in range."""
    if type(value) is int and low <= value <= high:
        return value
    if not isinstance(value, int) or isinstance(value, bool):
        raise TypeError(f"{function.name}.{name} = {value!r}: expected an integer")
    value = int(value)
    if not low <= value <= high:
        raise InputError(
            f"{function.name}.{name} = {value} is out of range: must be in [{low}, {high}]"
        )
    return value


def _check_names(function: Function, names: Collection[str]) -> None:
    """TypeError unless ``names`` are exactly ``function``'s field names."""
    expected = _CODECS[function].names
    if len(names) != len(expected) or not all(name in names for name in expected):
        raise TypeError(f"{function.name} takes fields {list(expected)}, got {sorted(names)}")


def _checked_values(function: Function, fields: dict[str, int]) -> list[int]:
    """The field values in layout order, each checked (names, integers, ranges)."""
    _check_names(function, fields)
    return [
        _checked(function, name, low, high, fields[name])
        for name, low, high in _CODECS[function].fields
    ]


def _pack(codec: _Codec, values: Sequence[int]) -> bytes:
    """The 8 data bytes of a frame from its checked field values, padded with 0x55."""
    data = codec.packer.pack(*values)
    if not codec.padding:  # the fields fill the frame (commands, feedback)
        return data
    return (int.from_bytes(data, "big") | codec.padding).to_bytes(DLC, "big")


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
    checks them, in one pass."""
    values = _checked_values(function, fields)
    return arbitration_id(address, function), _pack(_CODECS[function], values)


def encode_columns(*, function: Function, **columns: Sequence[int]) -> list[bytes]:
    """The 8 data bytes of one ``function`` frame per index of ``columns`` (a sequence of
    values for each field, all of one length), every value checked as ``make_frame``
    checks it before any frame is packed: a control cycle's frames in one call (the
    control loop's path: the host's commands, the simulated drivers' feedback)."""
    _check_names(function, columns)
    codec = _CODECS[function]
    checked = [
        [_checked(function, name, low, high, value) for value in columns[name]]
        for name, low, high in codec.fields
    ]
    return [_pack(codec, values) for values in zip(*checked, strict=True)]


def encode(frame: Frame) -> tuple[int, bytes]:
    """(11-bit ID, 8 data bytes) of a frame, fields big-endian, the rest 0x55."""
    return encode_fields(frame.address, frame.function, **dict(frame.fields))


def decode_fields(*, can_id: int, data: bytes) -> tuple[Address, Function, tuple[int, ...]]:
    """(address, function, field values in layout order) of the frame that (ID, data)
    encodes, checked as ``decode`` checks it, without building a ``Frame`` (the control
    loop's path, on the host and in the simulated drivers)."""
    address, function = split_id(can_id)
    if len(data) != DLC:
        raise FrameError(f"ID 0x{can_id:03X}: {len(data)} data bytes, RMDS frames have {DLC}")
    codec = _CODECS[function]
    values = codec.packer.unpack(data)
    for position, name, low, high in codec.narrower:
        if not low <= values[position] <= high:
            raise FrameError(
                f"ID 0x{can_id:03X}: {function.name}.{name} = {values[position]} outside"
                f" [{low}, {high}]"
            )
    return address, function, values


def decode(can_id: int, data: bytes) -> Frame:
    """The frame that (ID, data) encodes; FrameError if it is not a valid RMDS frame."""
    address, function, values = decode_fields(can_id=can_id, data=data)
    names = _CODECS[function].names
    return Frame(address=address, function=function, fields=tuple(zip(names, values, strict=True)))
