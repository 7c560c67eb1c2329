"""The CAN bus from configuration: "INTERFACE:CHANNEL" -> can.Bus(interface=..., channel=...).

One code path for every python-can interface: `virtual` (in-process, threads), `socketcan`
(vcan0, can0, ...), `udp_multicast` (between processes over IP multicast), and the hardware
interfaces python-can has (pcan, kvaser, ...), which also get the configured bitrate.

CAN FD (a drive file's `fd = true`) is the link layer's alone: FdFrames sends every frame a
protocol sends as an FD frame (bit-rate switch where the data bitrate is above the nominal one)
and hands it FD frames of up to 8 bytes as the classic frames they carry, so a protocol's frames
and checks (bridge.wire.is_unsupported refuses FD frames) stay as they are."""

from __future__ import annotations

import socket
import struct
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import can

# python-can is imported where a bus is named or opened, not with this module: the CLI registers the
# bus commands on every start, and a direct run needs no CAN at all (importing python-can: ~70 ms).

# Interfaces whose bitrate is not set through python-can (socketcan: `ip link`; the others have none).
_NO_BITRATE = ("socketcan", "virtual", "udp_multicast")
DEFAULT_CHANNEL = {"virtual": "sofntsm", "udp_multicast": "239.74.163.2", "socketcan": "vcan0"}


# Linux socket options (asm-generic/socket.h; Python's socket module names neither): SO_MEMINFO gives
# the socket's sk_meminfo counters, SO_RCVBUFFORCE a receive buffer past net.core.rmem_max (CAP_NET_ADMIN)
_SO_MEMINFO, _SK_MEMINFO_VARS, _SK_MEMINFO_DROPS = 55, 9, 8
_SO_RCVBUFFORCE = 33


class BusConfigError(ValueError):
    """A bus specification that cannot be opened as given."""


@dataclass(frozen=True)
class BusSpec:
    interface: str
    channel: str

    @classmethod
    def parse(cls, text: str) -> "BusSpec":
        """"socketcan:vcan0", "virtual", "virtual:name", "udp_multicast:239.74.163.2" (first colon splits,
        so IPv6 groups keep theirs)."""
        from can.interfaces import VALID_INTERFACES

        interface, _, channel = text.partition(":")
        interface = interface.strip()
        if interface not in VALID_INTERFACES:
            raise BusConfigError(f"bus {text!r}: unknown python-can interface {interface!r} "
                                 f"(known: {', '.join(sorted(VALID_INTERFACES))})")
        channel = channel.strip() or DEFAULT_CHANNEL.get(interface, "")
        if not channel:
            raise BusConfigError(f"bus {text!r}: give a channel, as {interface}:CHANNEL")
        return cls(interface, channel)

    def __str__(self) -> str:
        return f"{self.interface}:{self.channel}"


def non_loopback_interfaces(names=None) -> list[str]:
    """This network namespace's interfaces but lo (socket.if_nameindex asks the kernel for the
    caller's namespace; /sys/class/net would show the namespace sysfs was mounted in)."""
    if names is None:
        try:
            names = [name for _, name in socket.if_nameindex()]
        except OSError as error:
            return [f"(unknown: {error})"]
    return sorted(name for name in names if name != "lo")


def open_bus(spec: BusSpec, bitrate: int | None = None, receive_own_messages: bool = False, fd: bool = False,
             data_bitrate: int | None = None) -> can.BusABC:
    """Open the bus. fd: for CAN FD frames (python-can fd=True; `virtual` as a CAN FD bus; the hardware
    interfaces also get data_bitrate, socketcan's comes from `ip link ... dbitrate`), as fd_frames(),
    with bit-rate switch where data_bitrate is above bitrate. udp_multicast is refused outside a
    private network namespace: its datagrams would leave the host through the first non-loopback
    interface."""
    import can

    kwargs: dict = {"interface": spec.interface, "channel": spec.channel}
    if spec.interface == "udp_multicast":
        others = non_loopback_interfaces()
        if others:
            raise BusConfigError(
                f"bus {spec}: udp_multicast would send IP multicast out of {', '.join(others)}; run it only in a "
                "private network namespace: unshare -n sh -c 'ip link set lo up && "
                "ip route add 224.0.0.0/4 dev lo && ...'")
    if bitrate is not None and spec.interface not in _NO_BITRATE:
        kwargs["bitrate"] = bitrate
    if receive_own_messages:
        kwargs["receive_own_messages"] = True
    if fd:
        if spec.interface == "virtual":
            kwargs["protocol"] = can.CanProtocol.CAN_FD
        else:
            kwargs["fd"] = True
            if data_bitrate is not None and spec.interface not in _NO_BITRATE:
                kwargs["data_bitrate"] = data_bitrate
    try:
        bus = can.Bus(**kwargs)
    except (can.CanError, OSError, ValueError) as error:
        raise BusConfigError(f"bus {spec}: cannot open: {error}") from None
    return fd_frames(bus, bit_rate_switch=(data_bitrate or 0) > (bitrate or 0)) if fd else bus


def classic_view(msg: can.Message) -> can.Message:
    """A received FD frame of up to 8 bytes as the classic frame it carries (a copy: the frame may be
    the sender's own object, handed over by a synchronous bus); any other frame as it is."""
    import can

    if not msg.is_fd or msg.dlc > 8:
        return msg
    return can.Message(timestamp=msg.timestamp, arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
                       is_error_frame=msg.is_error_frame, channel=msg.channel, dlc=msg.dlc, data=msg.data,
                       is_rx=msg.is_rx, check=False)


def fd_frames(bus: can.BusABC, bit_rate_switch: bool) -> can.BusABC:
    """The bus as FdFrames: every frame sent as CAN FD, received FD frames of <= 8 bytes as classic; its
    shutdown() shuts the bus down."""
    import can

    class FdFrames(can.BusABC):
        def __init__(self, inner: can.BusABC, bit_rate_switch: bool):
            self.wrapped, self.bit_rate_switch = inner, bit_rate_switch
            super().__init__(channel=getattr(inner, "channel", None))
            self.channel_info = f"{getattr(inner, 'channel_info', 'bus')}, CAN FD"
            self._can_protocol = can.CanProtocol.CAN_FD

        def _as_fd(self, msg: can.Message) -> can.Message:
            msg.is_fd, msg.bitrate_switch = True, self.bit_rate_switch
            return msg

        def send(self, msg: can.Message, timeout: float | None = None) -> None:
            self.wrapped.send(self._as_fd(msg), timeout)

        def _recv_internal(self, timeout: float | None):
            msg = self.wrapped.recv(timeout)  # filtered there
            if msg is not None and msg.is_fd and msg.dlc <= 8:
                msg.is_fd = msg.bitrate_switch = False  # a received copy: ours to change
            return msg, True

        def _send_periodic_internal(self, msgs, period, duration=None, autostart=True, modifier_callback=None):
            msgs = [self._as_fd(m) for m in ([msgs] if isinstance(msgs, can.Message) else msgs)]
            return self.wrapped.send_periodic(msgs, period, duration, store_task=False, autostart=autostart,
                                              modifier_callback=modifier_callback)

        def set_filters(self, filters=None) -> None:
            self.wrapped.set_filters(filters)

        def shutdown(self) -> None:
            super().shutdown()
            self.wrapped.shutdown()

    return FdFrames(bus, bit_rate_switch)


def filter_to_ids(bus: can.BusABC, ids) -> list[dict] | None:
    """Let through only these standard ids, where the interface filters in the kernel (socketcan:
    CAN_RAW_FILTER, so frames for others never wake this process); returns the filters installed,
    or None where filtering would be python-can's, per frame in this process, which costs more than
    counting what comes. Frames that get through unexpectedly are still the side's to count."""
    from can.interfaces.socketcan import SocketcanBus

    bus = getattr(bus, "wrapped", bus)  # an FdFrames: the bus it sends on
    if not isinstance(bus, SocketcanBus):
        return None
    filters = [{"can_id": cob, "can_mask": 0x7FF, "extended": False} for cob in sorted(ids)]
    bus.set_filters(filters)
    return filters


def _kernel_socket(bus: can.BusABC) -> socket.socket | None:
    """The bus's own kernel socket where it has one (socketcan; an FdFrames: its inner bus's)."""
    sock = getattr(getattr(bus, "wrapped", bus), "socket", None)
    return sock if isinstance(sock, socket.socket) else None


def receive_drops(bus: can.BusABC) -> int | None:
    """Frames the kernel dropped for this bus's socket since it was opened because its receive queue
    was full (the reader did not keep up: a stalled process), or None where the interface has no
    kernel socket. SO_MEMINFO's drop counter, the one SO_RXQ_OVFL reports per frame (python-can 4.6
    takes exactly one control message per frame, its timestamp, so SO_RXQ_OVFL cannot be switched on)."""
    sock = _kernel_socket(bus)
    if sock is None:
        return None
    try:
        info = sock.getsockopt(socket.SOL_SOCKET, _SO_MEMINFO, 4 * _SK_MEMINFO_VARS)
    except OSError:  # a kernel older than 4.12
        return None
    return struct.unpack_from(f"{_SK_MEMINFO_VARS}I", info)[_SK_MEMINFO_DROPS]


def enlarge_receive_buffer(bus: can.BusABC, nbytes: int) -> int | None:
    """Ask for a receive buffer of nbytes on the bus's kernel socket (past net.core.rmem_max where the
    process may: SO_RCVBUFFORCE), so that a reader stalled for a while loses no frame; returns the
    buffer the kernel granted (bytes, as it accounts them: frames with their overhead), None without a socket."""
    sock = _kernel_socket(bus)
    if sock is None:
        return None
    try:
        sock.setsockopt(socket.SOL_SOCKET, _SO_RCVBUFFORCE, nbytes)
    except OSError:  # not permitted: as much as net.core.rmem_max allows
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, nbytes)
    return sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)


def dropped_frames_text(bus: can.BusABC) -> str | None:
    """What to say when frames are missing on this bus: the kernel's count of frames dropped from its
    full receive queue, or None if it dropped none (or cannot tell)."""
    drops = receive_drops(bus)
    if not drops:
        return None
    return (f"the kernel dropped {drops} frame{'s' if drops != 1 else ''} for this side's socket: its receive "
            "queue was full (the process did not read in time: a stall)")
