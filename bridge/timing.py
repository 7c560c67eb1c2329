"""Timing of a bus run: the control period on the wire (whole microseconds) and the figures a
real-time run reports (period jitter, deadline misses, frame latency).

The vocabulary is the first protocol's, kept because the report's keys and the traces use it:
"SYNC" is the frame that starts a period (the time base), "TPDOs" the drives' state frames of the
period, "RPDOs" the master's command frames."""

from __future__ import annotations

import gc
from array import array
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

Mode = Literal["lockstep", "realtime"]
MODES = ("lockstep", "realtime")


class PeriodError(ValueError):
    """A control period the wire cannot carry exactly (in whole microseconds)."""


def period_us(period_s: float) -> int:
    """The period in whole us, as drive protocols carry it (e.g. CiA 402's 0x1006 communication cycle
    period, UNSIGNED32). The drive's simulated time step is period_us / 1e6: refused unless that is the very same float as period_s, so that
    drive time and direct-loop time t0 + k dt agree bit for bit."""
    us = round(period_s * 1e6)
    if not 1 <= us <= 0xFFFFFFFF or us / 1e6 != period_s:
        raise PeriodError(f"control period {period_s!r} s is not a whole number of microseconds "
                          "(the drives take the period in whole microseconds)")
    return us


def freeze_collector(collect: bool = True) -> None:
    """Before a real-time section: what exists now (the imported project, the set-up) is moved out of
    the garbage collector's reach (gc.freeze), so a full collection during the cyclic exchange scans
    only what the run allocates. Unfrozen, one full collection of the loaded project took 14 ms on a
    quiet machine: fourteen 1 ms periods with no SYNC served. collect False (lockstep, where the
    run's time counts, not its pauses): no collection first either; the garbage of the set-up waits
    for release_collector."""
    if collect:
        gc.collect()
    gc.freeze()


def release_collector() -> None:
    """After the real-time section: the frozen objects are collectable again."""
    gc.unfreeze()


def percentiles_us(values_s) -> dict[str, float]:
    """p50, p99 and max of durations given in s, in us; empty for no values."""
    values = np.asarray(values_s, dtype=float)
    if values.size == 0:
        return {}
    # np.percentile's linear interpolation between the sorted values, without np.percentile: it
    # imports numpy.ma (some 10 ms of every bus run's start)
    p50, p99 = np.interp(np.array([0.50, 0.99]) * (values.size - 1), np.arange(values.size), np.sort(values))
    return {"p50_us": p50 * 1e6, "p99_us": p99 * 1e6, "max_us": values.max() * 1e6}


@dataclass
class CycleTimes:
    """Per period served, wall clock (s, the frames' timestamps): when SYNC went out, when the last
    TPDO of that SYNC arrived, when the RPDOs went out; and (real time) every SYNC seen, for the
    period jitter."""

    # array("d"), not lists: 8 bytes a time instead of a float object's 32 (a 1 h lockstep run at
    # 1 kHz kept ~330 MB of these)
    period_s: float
    sync_seen: array = field(default_factory=lambda: array("d"))  # real time: every SYNC, served or not
    sync: array = field(default_factory=lambda: array("d"))
    tpdos_in: array = field(default_factory=lambda: array("d"))
    rpdos_out: array = field(default_factory=lambda: array("d"))
    skipped_cycles: int = 0  # real time: SYNC periods the master had no time to serve
    late_tpdos: int = 0  # real time: TPDOs that came after a later SYNC (the drive answered late)

    def summary(self) -> dict:
        sync = np.asarray(self.sync)
        n = min(len(self.sync), len(self.tpdos_in), len(self.rpdos_out))
        tpdo_latency = np.asarray(self.tpdos_in[:n]) - sync[:n]
        rpdo_latency = np.asarray(self.rpdos_out[:n]) - sync[:n]
        intervals = np.diff(np.asarray(self.sync_seen))
        # a deadline is missed when the torque of SYNC k goes out after SYNC k+1 is due
        late = int(np.count_nonzero(rpdo_latency > self.period_s)) + self.skipped_cycles
        return {
            "cycles": n,
            "sync_period": percentiles_us(intervals),
            "sync_jitter": percentiles_us(np.abs(intervals - self.period_s)),
            "sync_to_tpdos": percentiles_us(tpdo_latency),
            "sync_to_rpdos": percentiles_us(rpdo_latency),
            "deadline_misses": late,
            "skipped_periods": self.skipped_cycles,
            "late_tpdos": self.late_tpdos,
        }
