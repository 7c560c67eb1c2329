"""Bus load: bits per classic CAN frame, the load of one cycle's frames (their lengths come from
the drive protocol), and the refusal of a configuration the bitrate cannot carry at the period.

The estimate is the worst case (CAN-FACTS.md): a classic frame with an 11-bit id and n data bytes
is 47 + 8n bits (SOF, arbitration, control, data, CRC, delimiters, ACK, EOF and the 3-bit
inter-frame space) plus at most floor((34 + 8n - 1) / 4) stuff bits over the 34 + 8n bits from SOF
to the end of the CRC: 135 bits for 8 bytes, 55 for a 0-byte SYNC. Real traffic stuffs less, so
the percentages are upper bounds."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass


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


@dataclass(frozen=True)
class CycleLoad:
    frames_per_cycle: int
    bits_per_cycle: int
    period_s: float
    bitrate: int

    @property
    def frames_per_s(self) -> float:
        return self.frames_per_cycle / self.period_s

    @property
    def percent(self) -> float:
        return 100.0 * self.bits_per_cycle / (self.period_s * self.bitrate)


def cycle_load(payload_lengths: Iterable[int], period_s: float, bitrate: int) -> CycleLoad:
    """The load of frames with these data lengths sent once per period."""
    lengths = list(payload_lengths)
    return CycleLoad(len(lengths), sum(frame_bits(n) for n in lengths), period_s, bitrate)


def check_bus_load(load: CycleLoad, max_percent: float, what: str) -> None:
    """Refuse a cyclic load above max_percent of the bitrate, saying what would fit; `what` is the drive
    file, the message names its key of the limit."""
    if load.percent > max_percent:
        period_min = load.bits_per_cycle / (load.bitrate * max_percent / 100.0)
        raise BusLoadError(
            f"{what}: bus.max_load_percent: {load.frames_per_cycle} frames per {load.period_s * 1e3:g} ms period need "
            f"{load.bits_per_cycle} bits (worst-case bit stuffing), {load.percent:.0f} % of "
            f"{load.bitrate / 1e3:g} kbit/s, over the {max_percent:g} % allowed; "
            f"use a period of at least {period_min * 1e3:.3f} ms, a higher bitrate, fewer joints "
            "per bus, or CAN FD")

