"""The CAN bus from configuration: "INTERFACE:CHANNEL" -> can.Bus(interface=..., channel=...).

One code path for every python-can interface: `virtual` (in-process, threads), `socketcan`
(vcan0, can0, ...), `udp_multicast` (between processes over IP multicast), and the hardware
interfaces python-can has (pcan, kvaser, ...), which also get the configured bitrate."""

from __future__ import annotations

import socket
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import can

# python-can is imported where a bus is named or opened, not with this module: the CLI registers the
# bus commands on every start, and a direct run needs no CAN at all (importing python-can: ~70 ms).

# Interfaces whose bitrate is not set through python-can (socketcan: `ip link`; the others have none).
_NO_BITRATE = ("socketcan", "virtual", "udp_multicast")
DEFAULT_CHANNEL = {"virtual": "sofntsm", "udp_multicast": "239.74.163.2", "socketcan": "vcan0"}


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
    """Open the bus; fd: for CAN FD frames (python-can fd=True; `virtual` as a CAN FD bus; the hardware
    interfaces also get data_bitrate, socketcan's comes from `ip link ... dbitrate`). udp_multicast is
    refused outside a private network namespace: its datagrams would leave the host through the first
    non-loopback interface."""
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
        return can.Bus(**kwargs)
    except (can.CanError, OSError, ValueError) as error:
        raise BusConfigError(f"bus {spec}: cannot open: {error}") from None


def filter_to_ids(bus: can.BusABC, ids) -> list[dict] | None:
    """Let through only these standard ids, where the interface filters in the kernel (socketcan:
    CAN_RAW_FILTER, so frames for others never wake this process); returns the filters installed,
    or None where filtering would be python-can's, per frame in this process, which costs more than
    counting what comes. Frames that get through unexpectedly are still the side's to count."""
    from can.interfaces.socketcan import SocketcanBus

    if not isinstance(bus, SocketcanBus):
        return None
    filters = [{"can_id": cob, "can_mask": 0x7FF, "extended": False} for cob in sorted(ids)]
    bus.set_filters(filters)
    return filters
