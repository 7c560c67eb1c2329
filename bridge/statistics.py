"""Statistics of a bus run, whatever the protocol: the frames and bits a master saw, and its
report (load configured and measured, ignored frames, timing), a dict sofntsm.bus_report formats
and bus.json stores."""

from __future__ import annotations

import numpy as np

from bridge.busload import CycleLoad, fd_frame_bits, frame_bits
from bridge.timing import CycleTimes, percentiles_us
from bridge.wire import WireCounters

# worst-case bits by data length: classic frames (0..8 bytes), and FD frames of 9..64 bytes (the
# bits of both phases), counted, not an IndexError: only a forged one reaches a master (an FD bus
# hands its master the classic frames it carries), which takes it as unsupported
_FRAME_BITS = [frame_bits(n) for n in range(9)] + [sum(fd_frame_bits(n)) for n in range(9, 65)]


class BusTraffic:
    """Frames and worst-case bits on the wire as one side saw them (sent and received), counted by
    data length (0..64 bytes): a hot path adds one to a list slot, the totals are summed when read."""

    def __init__(self) -> None:
        self.sent_by_length = [0] * len(_FRAME_BITS)
        self.received_by_length = [0] * len(_FRAME_BITS)  # own echoes included
        self.echoes_by_length = [0] * len(_FRAME_BITS)  # of those received, this side's own coming back

    def count(self, dlc: int) -> None:
        """A frame sent."""
        self.sent_by_length[dlc] += 1

    def count_received(self, dlc: int) -> None:
        self.received_by_length[dlc] += 1

    def uncount(self, dlc: int) -> None:
        """A frame counted on receipt that was this side's own coming back: not traffic twice."""
        self.echoes_by_length[dlc] += 1

    @property
    def received(self) -> int:
        """Frames received (own echoes included)."""
        return sum(self.received_by_length)

    @property
    def frames(self) -> int:
        return sum(self.sent_by_length) + self.received - sum(self.echoes_by_length)

    @property
    def bits(self) -> int:
        return sum((s + r - e) * b for s, r, e, b in zip(self.sent_by_length, self.received_by_length,
                                                        self.echoes_by_length, _FRAME_BITS))


def bus_report(bus_name: str, mode: str, actuation: str, periods: int, period_s: float, load: CycleLoad,
               traffic: BusTraffic, wire: WireCounters, times: CycleTimes, wall_s: float) -> dict:
    """The report of `periods` periods served over wall_s seconds of cyclic exchange."""
    served = max(periods, 1)
    wall = max(wall_s, 1e-9)
    # lockstep runs as fast as it can: the rate that matters is per simulated second
    span = served * period_s if mode == "lockstep" else wall
    out = {
        "bus": bus_name, "mode": mode, "actuation": actuation, "periods": periods,
        "configured_load": {"frames_per_s": load.frames_per_s, "percent_worst_case": load.percent,
                            "bitrate": load.bitrate, **({"data_bitrate": load.data_bitrate} if load.fd else {})},
        "measured_load": {"frames_per_s": traffic.frames / span,
                          "percent_worst_case": 100.0 * traffic.bits * load.s_per_classic_bit / span,
                          "per": "simulated second" if mode == "lockstep" else "wall-clock second"},
        "ignored_frames": wire.as_dict(),
    }
    if mode == "realtime":
        out["timing"] = times.summary()
    else:
        n = min(len(times.sync), len(times.tpdos_in))
        out["timing"] = {"sync_to_tpdos": percentiles_us(np.subtract(times.tpdos_in[:n], times.sync[:n])),
                         "wall_clock_s": wall, "real_time_factor": served * period_s / wall}
    return out
