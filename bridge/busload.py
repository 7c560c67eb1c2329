"""Bus load: bits per classic CAN frame and per CAN FD frame, the load of one cycle's frames (their
lengths come from the drive protocol), and the refusal of a configuration the bus cannot carry at
the period.

The estimate is the worst case (CAN-FACTS.md): a classic frame with an 11-bit id and n data bytes
is 47 + 8n bits (SOF, arbitration, control, data, CRC, delimiters, ACK, EOF and the 3-bit
inter-frame space) plus at most floor((34 + 8n - 1) / 4) stuff bits over the 34 + 8n bits from SOF
to the end of the CRC: 135 bits for 8 bytes, 55 for a 0-byte SYNC. Real traffic stuffs less, so
the percentages are upper bounds.

A CAN FD frame (ISO 11898-1:2015, FD base format) has two phases. At the nominal (arbitration) bit
rate: SOF, 11-bit id, RRS, IDE, FDF, res and BRS (17 bits), then CRC delimiter, ACK slot and
delimiter, EOF and the inter-frame space (13 bits). At the data bit rate when BRS is set (else at
the nominal one too): ESI, DLC (5 bits), the data (0-8, 12, 16, 20, 24, 32, 48 or 64 bytes: a
length in between is padded to the next), the stuff count (4 bits: 3-bit Gray code and parity)
and the CRC sequence, CRC-17 up to 16 data bytes, CRC-21 above, with fixed stuff bits at the start
of the stuff count and after every fourth bit of the CRC field (6 with CRC-17, 7 with CRC-21).
Dynamic stuffing covers SOF to the end of the data only: at most floor((22 + 8n - 1) / 4) bits, of
which at most 4 fall in the 17 nominal-rate bits (the worst case counts them there, the slower
phase). A frame's time is nominal bits / nominal rate + data bits / data rate; a load is the busy
time over the period.

Most frames go once per period. An event-driven one (EventFrame: sent when its data changes, no
sooner than its inhibit time after the one before) counts at its worst-case rate: once per
max(inhibit time, period), a share of a frame per period."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Union


class BusLoadError(ValueError):
    """The configured bitrate cannot carry the cyclic traffic at this period."""


def frame_bits(n_data_bytes: int, extended_id: bool = False) -> int:
    """Worst-case bits on the wire of one classic data frame, inter-frame space included."""
    if not 0 <= n_data_bytes <= 8:
        raise ValueError(f"a classic CAN frame has 0..8 data bytes, got {n_data_bytes}")
    # 29-bit ids add 20 bits (SRR, IDE, 18 id bits) to the arbitration field
    fixed, stuffable = (67, 54) if extended_id else (47, 34)
    stuffable += 8 * n_data_bytes
    return fixed + 8 * n_data_bytes + (stuffable - 1) // 4


FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)  # data bytes a CAN FD DLC can say


def fd_length(n_data_bytes: int) -> int:
    """The data bytes an FD frame carrying n bytes has on the wire (padded up to a DLC's length)."""
    for length in FD_LENGTHS:
        if length >= n_data_bytes:
            return length
    raise ValueError(f"a CAN FD frame has 0..64 data bytes, got {n_data_bytes}")


def fd_frame_bits(n_data_bytes: int, bit_rate_switch: bool = True) -> tuple[int, int]:
    """Worst-case (nominal-rate bits, data-rate bits) of one CAN FD base-format frame, inter-frame
    space included (module docstring); without bit-rate switch both phases run at the nominal rate."""
    n = fd_length(n_data_bytes)
    dynamic = (22 + 8 * n - 1) // 4  # SOF .. end of data
    nominal_stuff = min(dynamic, 4)
    crc, fixed_stuff = (17, 6) if n <= 16 else (21, 7)
    nominal = 17 + 13 + nominal_stuff
    data = 5 + 8 * n + 4 + crc + fixed_stuff + dynamic - nominal_stuff
    return (nominal + data, 0) if not bit_rate_switch else (nominal, data)


@dataclass(frozen=True)
class EventFrame:
    """A frame of a cycle that is sent on an event, not every period: at most once per
    min_interval_s (its inhibit time; 0: as often as every period)."""

    n_data_bytes: int
    min_interval_s: float

    def per_period(self, period_s: float) -> float:
        """Frames per period at the worst case: once per max(min_interval_s, period_s)."""
        return period_s / max(self.min_interval_s, period_s)


CycleFrame = Union[int, EventFrame]  # data bytes of a frame sent every period, or an event-driven one


@dataclass(frozen=True)
class CycleLoad:
    frames_per_cycle: float  # event-driven frames at their worst-case share of a period
    bits_per_cycle: float  # classic: bits (event-driven frames at their share); FD: nominal-rate bits + data-rate bits at their share of the time
    period_s: float
    bitrate: int  # bit/s (FD: nominal)
    fd: bool = False
    data_bitrate: int = 0  # bit/s of the FD data phase (0: classic)
    busy_s: float = 0.0  # the bus's busy time per period
    classic_bits: float = 0  # what the same frames take as classic frames (FD: of up to 8 bytes)
    event_frames: int = 0  # of the frames, those sent on an event (counted at their worst-case rate)
    event_frames_per_cycle: float = 0.0  # their worst-case share of a period
    busy_every_period_s: float = 0.0  # the busy time were every frame sent every period (0: busy_s)

    @property
    def s_per_classic_bit(self) -> float:
        """Bus time per worst-case classic frame bit: what a count of classic bits (bridge.statistics
        counts frames so) takes on this bus; FD: at this cycle's mix of frames."""
        return self.busy_s / self.classic_bits if self.fd and self.classic_bits else 1.0 / self.bitrate

    @property
    def frames_per_s(self) -> float:
        return self.frames_per_cycle / self.period_s

    @property
    def percent(self) -> float:
        return 100.0 * self.busy_s / self.period_s


def cycle_load(frames: Iterable[CycleFrame], period_s: float, bitrate: int, fd: bool = False,
               data_bitrate: int | None = None) -> CycleLoad:
    """The load of frames with these data lengths sent once per period (an EventFrame: at its
    worst-case rate); fd: as CAN FD frames, with bit-rate switch to data_bitrate where it is above
    bitrate."""
    lengths, shares, events, event_share = [], [], 0, 0.0
    for frame in frames:
        if isinstance(frame, EventFrame):
            lengths.append(frame.n_data_bytes)
            shares.append(frame.per_period(period_s))
            events += 1
            event_share += shares[-1]
        else:
            lengths.append(frame)
            shares.append(1)
    n_frames = sum(shares)  # an int when every frame is cyclic
    extra = {}
    if not fd:
        bits = sum(frame_bits(n) * share for n, share in zip(lengths, shares))
        if events:
            extra = {"event_frames": events, "event_frames_per_cycle": event_share,
                     "busy_every_period_s": sum(map(frame_bits, lengths)) / bitrate}
        return CycleLoad(n_frames, bits, period_s, bitrate, busy_s=bits / bitrate, **extra)
    data_bitrate = data_bitrate or bitrate
    brs = data_bitrate > bitrate
    times = [nominal / bitrate + data / data_bitrate for nominal, data in (fd_frame_bits(n, brs) for n in lengths)]
    busy_s = sum(time * share for time, share in zip(times, shares))
    if events:
        extra = {"event_frames": events, "event_frames_per_cycle": event_share,
                 "busy_every_period_s": sum(times)}
    # in nominal-bit times: what the period's time holds at the nominal rate
    classic = sum(frame_bits(n) * share for n, share in zip(lengths, shares) if n <= 8)
    return CycleLoad(n_frames, round(busy_s * bitrate), period_s, bitrate, True, data_bitrate, busy_s, classic,
                     **extra)


def check_bus_load(load: CycleLoad, max_percent: float, what: str, key: str = "bus", bus_name: str = "") -> None:
    """Refuse a cyclic load above max_percent of the bus's capacity, saying what would fit; `what` is
    the drive file, key its table of the bus (bus, buses[1]: the message names its limit's key),
    bus_name the bus's name where the file has several."""
    if load.percent > max_percent:
        # with event-driven frames, a period at which the load fits even were they sent every period
        period_min = (load.busy_every_period_s or load.busy_s) / (max_percent / 100.0)
        rate = f"{load.bitrate / 1e3:g} kbit/s"
        if load.fd:
            rate = f"CAN FD at {load.bitrate / 1e3:g} kbit/s, data at {load.data_bitrate / 1e6:g} Mbit/s"
            need = f"{load.busy_s * 1e6:.0f} us (worst-case bit stuffing)"
            more = "a higher data bitrate, fewer joints per bus, or more buses"
        else:
            need = f"{load.bits_per_cycle:g} bits (worst-case bit stuffing)"
            more = "a higher bitrate, fewer joints per bus, more buses, or CAN FD"
        raise BusLoadError(
            f"{what}: {key}.max_load_percent: {f'bus {bus_name}: ' if bus_name else ''}{frames_text(load)} per "
            f"{load.period_s * 1e3:g} ms period need {need}, {load.percent:.0f} % of {rate}, over the "
            f"{max_percent:g} % allowed; use a period of at least {period_min * 1e3:.3f} ms, {more}")


def frames_text(load: CycleLoad) -> str:
    """"7 frames", or with event-driven ones "7 frames, 3 of them event-driven (0.3 at their
    worst-case rate)": what a period's load counts."""
    if not load.event_frames:
        return f"{load.frames_per_cycle:g} frames"
    cyclic = round(load.frames_per_cycle - load.event_frames_per_cycle)
    return (f"{cyclic + load.event_frames} frames, {load.event_frames} of them event-driven "
            f"({load.event_frames_per_cycle:.3g} at their worst-case rate)")
