"""The RMDS CAN codec: golden frames from the manual, round trips, range checks, garbage."""

import contextlib
import copy

import can
import numpy as np
import pytest

from systems.can_message import data_frame
from systems.rmds_protocol import (
    _LAYOUTS,
    Address,
    FrameError,
    Function,
    decode,
    decode_fields,
    encode,
    encode_columns,
    encode_fields,
    make_frame,
)
from vdscsm_drake.errors import InputError

DRIVER = Address(group=0, number=1)


def test_golden_open_loop_frames_from_the_manual() -> None:
    can_id, data = encode(make_frame(DRIVER, Function.OPEN_LOOP, pwm=500))
    assert can_id == 0x012 and data == bytes.fromhex("01F4555555555555")
    can_id, data = encode(make_frame(DRIVER, Function.OPEN_LOOP, pwm=-500))
    assert can_id == 0x012 and data == bytes.fromhex("FE0C555555555555")


@pytest.mark.parametrize(
    ("function", "fields", "can_id", "data"),
    [
        (Function.RESET, {}, 0x010, "55 55 55 55 55 55 55 55"),
        (Function.MODE_SELECT, {"mode": 8}, 0x011, "08 55 55 55 55 55 55 55"),
        (
            Function.CURRENT_VELOCITY_POSITION,
            {"current_limit_mA": 1500, "velocity_limit_rpm": 10800, "position_qc": -253952},
            0x019,
            "05 DC 2A 30 FF FC 20 00",
        ),
        (
            Function.CONFIG,
            {"feedback_period_ms": 10, "misc_period_ms": 0},
            0x01A,
            "0A 00 55 55 55 55 55 55",
        ),
        (
            Function.FEEDBACK,
            {"current_mA": -36, "velocity_rpm": 1200, "position_qc": 70000},
            0x01B,
            "FF DC 04 B0 00 01 11 70",
        ),
        (Function.ERROR, {"error": 0x01}, 0x01D, "01 55 55 55 55 55 55 55"),
        (Function.ONLINE_CHECK, {}, 0x01F, "55 55 55 55 55 55 55 55"),
    ],
)
def test_golden_frames_of_the_functions_the_host_and_drivers_use(
    function, fields, can_id, data
) -> None:
    """Hand-computed bytes (group 0, number 1): big-endian, two's complement, 0x55 pad."""
    address = Address(group=0, number=1)
    assert encode(make_frame(address, function, **fields)) == (can_id, bytes.fromhex(data))
    assert decode(can_id, bytes.fromhex(data)) == make_frame(address, function, **fields)


def test_position_fields_are_big_endian_signed_with_padding() -> None:
    frame = make_frame(
        Address(group=2, number=7), Function.CURRENT_POSITION, current_limit_mA=1500, position_qc=-2
    )
    can_id, data = encode(frame)
    assert can_id == (2 << 8) | (7 << 4) | 0x8
    assert data == bytes.fromhex("05DC5555FFFFFFFE")
    assert encode(make_frame(DRIVER, Function.RESET)) == (0x010, bytes([0x55] * 8))
    assert encode(make_frame(DRIVER, Function.ONLINE_CHECK))[0] == 0x01F


def test_every_function_round_trips(rng) -> None:
    for function, layout in _LAYOUTS.items():
        for _ in range(20):
            fields = {
                name: int(rng.integers(low, high, endpoint=True))
                for name, _, low, high in (f for f in layout if f is not None)
            }
            address = Address(group=int(rng.integers(0, 8)), number=int(rng.integers(0, 16)))
            frame = make_frame(address, function, **fields)
            can_id, data = encode(frame)
            assert len(data) == 8 and 0 <= can_id <= 0x7FF
            assert decode(can_id, data) == frame


@pytest.mark.parametrize(
    ("function", "fields", "message"),
    [
        (
            Function.OPEN_LOOP,
            {"pwm": 5001},
            r"OPEN_LOOP.pwm = 5001 is out of range: must be in \[-5000, 5000\]",
        ),
        (Function.MODE_SELECT, {"mode": 9}, r"MODE_SELECT.mode = 9 is out of range"),
        (
            Function.CONFIG,
            {"feedback_period_ms": 256, "misc_period_ms": 0},
            r"feedback_period_ms = 256",
        ),
        (
            Function.CURRENT_VELOCITY_POSITION,
            {"current_limit_mA": 100, "velocity_limit_rpm": 100, "position_qc": 2**31},
            r"position_qc = 2147483648 is out of range",
        ),
    ],
)
def test_out_of_range_values_are_errors_never_wraps(function, fields, message) -> None:
    with pytest.raises(InputError, match=message):
        make_frame(DRIVER, function, **fields)


@pytest.mark.parametrize(
    ("fields", "message"),
    [({"pwm": 1.5}, r"pwm = 1.5: expected an integer"), ({}, r"OPEN_LOOP takes fields \['pwm'\]")],
)
def test_wrong_fields_are_a_programming_error(fields, message) -> None:
    with pytest.raises(TypeError, match=message):
        make_frame(DRIVER, Function.OPEN_LOOP, **fields)


def test_addresses_are_checked() -> None:
    with pytest.raises(InputError, match=r"group = 8 is out of range"):
        Address(group=8, number=1)
    with pytest.raises(InputError, match=r"number = 16 is out of range"):
        Address(group=0, number=16)


@pytest.mark.parametrize(
    ("can_id", "data"),
    [
        (0x01E, bytes(8)),  # function 0xE does not exist
        (0x012, bytes(7)),  # wrong length
        (0x800, bytes(8)),  # not an 11-bit ID
        (0x011, bytes([9] + [0x55] * 7)),  # mode 9
        (0x012, bytes.fromhex("7FFF555555555555")),  # pwm 32767 > 5000
    ],
)
def test_garbage_frames_are_refused_not_crashed_on(can_id, data) -> None:
    with pytest.raises(FrameError):
        decode(can_id, data)


def test_random_garbage_never_raises_anything_but_frame_error(rng) -> None:
    for _ in range(2000):
        can_id = int(rng.integers(0, 0x900))
        data = bytes(rng.integers(0, 256, int(rng.integers(0, 10))).astype(np.uint8))
        with contextlib.suppress(FrameError):
            decode(can_id, data)


def test_padding_is_written_0x55_and_not_checked_on_decode() -> None:
    """The decision of the module docstring: encode pads with 0x55 byte-exact, decode
    reads the fields and ignores the padding bytes."""
    address = Address(group=0, number=1)
    can_id, data = encode_fields(address, Function.ERROR, error=1)
    assert data == bytes([0x01]) + b"\x55" * 7
    frame = decode(can_id, bytes([0x01]) + b"\x00" * 7)
    assert frame.function is Function.ERROR and frame.value("error") == 1


def test_encode_columns_packs_the_frames_encode_fields_packs(rng) -> None:
    """The control loop's batch: one frame per index, byte for byte ``encode_fields``'s."""
    for function, layout in _LAYOUTS.items():
        fields = [f for f in layout if f is not None]
        if not fields:
            continue
        columns = {
            name: [int(v) for v in rng.integers(low, high, size=7, endpoint=True)]
            for name, _, low, high in fields
        }
        frames = encode_columns(function=function, **columns)
        for index, data in enumerate(frames):
            row = {name: values[index] for name, values in columns.items()}
            assert data == encode_fields(DRIVER, function, **row)[1]
    golden = encode_columns(
        function=Function.CURRENT_VELOCITY_POSITION,
        current_limit_mA=[1500],
        velocity_limit_rpm=[10800],
        position_qc=[-253952],
    )
    assert golden == [bytes.fromhex("05DC2A30FFFC2000")]


def test_encode_columns_checks_every_value_before_packing_any() -> None:
    with pytest.raises(InputError, match=r"CURRENT_VELOCITY_POSITION.velocity_limit_rpm = -1"):
        encode_columns(
            function=Function.CURRENT_VELOCITY_POSITION,
            current_limit_mA=[1500, 1500],
            velocity_limit_rpm=[100, -1],
            position_qc=[0, 0],
        )
    with pytest.raises(TypeError, match=r"position_qc = 1.5: expected an integer"):
        encode_columns(
            function=Function.CURRENT_VELOCITY_POSITION,
            current_limit_mA=[1500],
            velocity_limit_rpm=[100],
            position_qc=[1.5],
        )
    with pytest.raises(TypeError, match=r"CURRENT_VELOCITY_POSITION takes fields"):
        encode_columns(function=Function.CURRENT_VELOCITY_POSITION, current_limit_mA=[1500])
    with pytest.raises(ValueError):  # columns of different lengths
        encode_columns(
            function=Function.CURRENT_VELOCITY_POSITION,
            current_limit_mA=[1500, 1500],
            velocity_limit_rpm=[100],
            position_qc=[0, 0],
        )


def test_decode_fields_is_decode_without_the_frame(rng) -> None:
    for function, layout in _LAYOUTS.items():
        fields = {
            name: int(rng.integers(low, high, endpoint=True))
            for name, _, low, high in (f for f in layout if f is not None)
        }
        address = Address(group=int(rng.integers(0, 8)), number=int(rng.integers(0, 16)))
        can_id, data = encode_fields(address, function, **fields)
        frame = decode(can_id, data)
        assert decode_fields(can_id=can_id, data=data) == (
            frame.address,
            frame.function,
            tuple(value for _, value in frame.fields),
        )
    with pytest.raises(FrameError, match=r"MODE_SELECT.mode = 9 outside \[1, 8\]"):
        decode_fields(can_id=0x011, data=bytes([9] + [0x55] * 7))


def test_a_data_frame_deep_copies_as_python_can_does() -> None:
    """The frames' cheaper deep copy (what the ``virtual`` bus gives each receiver) equals
    python-can's own field for field and shares nothing."""
    can_id, data = encode_fields(
        DRIVER, Function.FEEDBACK, current_mA=-5, velocity_rpm=7, position_qc=-253952
    )
    frame = data_frame(can_id=can_id, data=data, timestamp_s=12.5, is_rx=False)
    frame.channel = ["vcan", 0]  # a mutable channel, to see it copied too
    ours, theirs = copy.deepcopy(frame), can.Message.__deepcopy__(frame, {})
    assert type(ours) is can.Message and ours.equals(theirs, timestamp_delta=0.0)
    assert ours.data is not frame.data and ours.channel is not frame.channel
    assert bytes(ours.data) == data and ours.channel == ["vcan", 0]
    ours.data[0] ^= 0xFF
    assert bytes(frame.data) == data


def test_a_data_frame_crosses_the_virtual_bus_whole() -> None:
    """What the receiver of a DataFrame gets is the frame sent, field by field."""
    can_id, data = encode_fields(DRIVER, Function.RESET)
    with (
        can.Bus(interface="virtual", channel="data_frame") as sender,
        can.Bus(interface="virtual", channel="data_frame") as receiver,
    ):
        sender.send(data_frame(can_id=can_id, data=data))
        received = receiver.recv(timeout=1.0)
    assert received is not None and received.arbitration_id == can_id == 0x010
    assert bytes(received.data) == data and not received.is_extended_id and received.dlc == 8
