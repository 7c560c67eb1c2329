"""Statistics of a bus run, whatever the protocol: the frames and bits a master saw, and its
report (load configured and measured, ignored frames, timing), a dict sofntsm.bus_report formats
and bus.json stores."""

from __future__ import annotations

import numpy as np

from bridge.busload import CycleLoad, frame_bits
from bridge.timing import CycleTimes, percentiles_us
from bridge.wire import WireCounters

_FRAME_BITS = [frame_bits(n) for n in range(9)]


class BusTraffic:
    """Frames and worst-case bits on the wire as one side saw them (sent and received)."""

    def __init__(self) -> None:
        self.frames = self.bits = 0
        self.received = 0  # of the frames, those received (own echoes included)

    def count(self, dlc: int) -> None:
        """A frame sent."""
        self.frames += 1
        self.bits += _FRAME_BITS[dlc]

    def count_received(self, dlc: int) -> None:
        self.frames += 1
        self.bits += _FRAME_BITS[dlc]
        self.received += 1

    def uncount(self, dlc: int) -> None:
        """A frame counted on receipt that was this side's own coming back: not traffic twice."""
        self.frames -= 1
        self.bits -= _FRAME_BITS[dlc]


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
