"""``data_frame``: the CAN data frames that the host and the simulated drivers send.

They are ``can.Message`` objects in every respect but one: python-can's ``virtual`` bus
hands each receiver a deep copy of every frame sent (``copy.deepcopy``), and a
``can.Message`` deep-copies its data ``bytearray`` through Python's generic
``__reduce_ex__`` path, about two thirds of the copy's time. A ``DataFrame`` copies it
with ``bytearray(data)``: the same deep copy (no byte shared), three times faster, which
a lockstep twin's cycle of 14 frames feels. A real bus copies nothing, and there the class
changes nothing.
"""

from __future__ import annotations

import copy

import can


class DataFrame(can.Message):
    """A ``can.Message`` with a cheaper deep copy (the copy is a plain ``can.Message``)."""

    __slots__ = ()

    def __deepcopy__(self, memo: dict[int, object]) -> can.Message:
        duplicate = copy.copy(self)  # python-can's ``__copy__``: every field, the data shared
        duplicate.data = bytearray(self.data)
        duplicate.channel = copy.deepcopy(self.channel, memo)
        return duplicate


def data_frame(
    *, can_id: int, data: bytes, timestamp_s: float = 0.0, is_rx: bool = True
) -> DataFrame:
    """A standard (11-bit) data frame: ``can_id``, ``data`` (up to 8 bytes), stamped at
    ``timestamp_s`` on the bus's time scale [s]."""
    return DataFrame(
        timestamp=timestamp_s, arbitration_id=can_id, is_extended_id=False, data=data, is_rx=is_rx
    )
