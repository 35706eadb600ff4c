"""``udp_loopback``: python-can's ``udp_multicast`` interface kept on this machine.

A CAN bus between processes that needs no kernel module (``vcan`` is not available
everywhere): every bus on the same multicast group (the channel, e.g. ``239.74.163.9``)
and port sees every frame the others send (not its own, as on a CAN controller). The
sockets send and join the group on the loopback interface only, with a time-to-live of 0,
so no frame leaves the machine. It is registered as a python-can interface by this
package's entry points:

    can.Bus(interface="udp_loopback", channel="239.74.163.9")

or, in a scenario, ``hardware.bus: !CanDriver {interface: udp_loopback, channel: ...}``.
It runs the host, the simulated drivers and the supervisor as separate processes (the
signal tests). Needs ``msgpack``, as ``udp_multicast`` does.
"""

from __future__ import annotations

import copy
import ipaddress
import socket
import struct
import uuid
from typing import Any

import can
from can.bus import CanProtocol
from can.interfaces.udp_multicast.bus import GeneralPurposeUdpMulticastBus, UdpMulticastBus
from can.interfaces.udp_multicast.utils import is_msgpack_installed

DEFAULT_GROUP = "239.74.163.9"
DEFAULT_PORT = 43114
_LOOPBACK = socket.inet_aton("127.0.0.1")
_SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
_RECEIVE_BUFFER_BYTES = 16 * 1024 * 1024


def _enlarge_receive_buffer(sock: socket.socket) -> None:
    """Room for seconds of traffic, so that a process that stalls (a garbage collection,
    a busy machine) loses no frame: SO_RCVBUFFORCE where allowed, else as much as the
    system's limit gives."""
    for option in (getattr(socket, "SO_RCVBUFFORCE", None), socket.SO_RCVBUF):
        if option is None:
            continue
        try:
            sock.setsockopt(socket.SOL_SOCKET, option, _RECEIVE_BUFFER_BYTES)
            return
        except OSError:
            continue


class _LoopbackGroup(GeneralPurposeUdpMulticastBus):
    """An IPv4 multicast socket that sends and listens on the loopback interface only."""

    def _create_socket(self, address_family: socket.AddressFamily) -> socket.socket:
        if address_family != socket.AF_INET:
            raise can.CanInitializationError("udp_loopback: the channel is an IPv4 group")
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, struct.pack("@I", 0))
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, _LOOPBACK)
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            _enlarge_receive_buffer(sock)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if hasattr(socket, "SO_REUSEPORT"):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
            try:
                sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
                self.timestamp_nanosecond = True
            except OSError:
                self.timestamp_nanosecond = False
            sock.bind((self.group, self.port))
            membership = socket.inet_aton(self.group) + _LOOPBACK
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, membership)
        except OSError as error:
            sock.close()
            raise can.CanInitializationError(f"udp_loopback: {error}") from error
        return sock


class UdpLoopbackBus(UdpMulticastBus):
    """A classic-CAN bus on an IPv4 multicast ``channel`` and ``port``, on loopback only.

    Like a CAN controller (and socketcan by default), a bus does not receive the frames it
    sent itself: each carries the sending bus's token in its channel field, and a bus
    drops the frames with its own.
    """

    def __init__(
        self, channel: str = DEFAULT_GROUP, port: int = DEFAULT_PORT, **kwargs: Any
    ) -> None:
        is_msgpack_installed()
        try:
            multicast = ipaddress.IPv4Address(channel).is_multicast
        except ValueError:
            multicast = False
        if not multicast:
            raise can.CanInitializationError(
                f"udp_loopback: channel {channel!r} is not an IPv4 multicast group"
                " (224.0.0.0 to 239.255.255.255)"
            )
        kwargs.pop("bitrate", None)  # there is no bit rate on a socket
        can.BusABC.__init__(self, channel, **kwargs)
        self._multicast = _LoopbackGroup(channel, port, 0)
        self._can_protocol = CanProtocol.CAN_20
        self._token = f"udp_loopback-{uuid.uuid4().hex}"

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        tagged = copy.copy(msg)
        tagged.channel = self._token
        super().send(tagged, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        message, filtered = super()._recv_internal(timeout)
        if message is None:
            return None, filtered
        if message.channel == self._token:
            return None, False  # our own frame: BusABC.recv goes on waiting
        message.channel = self.channel_info
        return message, filtered
