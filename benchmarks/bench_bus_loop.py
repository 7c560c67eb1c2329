"""The paper scenario (5 s at 1 kHz) over the CAN bridge on python-can's `virtual` bus, against the
direct loop in the same run.

    python benchmarks/bench_bus_loop.py [--repeats R] [--realtime-s S] [--drives FILE ...]

Each drive file in turn (default: the shipped CiA 402, MIT-mode and ODrive CANSimple ones,
bridge/drives/{virtual_two_link,mit_two_link,odrive_two_link}.toml); the protocol is the file's.

Lockstep: R repeats of each, alternating, medians of the wall-clock time of run_loop (start-up
over SDO included) and its ratio to the direct loop (with the same codec; the traces are checked
identical):
  direct           the plant FMU in-process (DirectHardware with the drive configuration's codec)
  bus, lockstep    the synchronous bus (bridge.lockstep, the default of bridge.inprocess for lockstep):
                   the drives answer inside the master's send, in its thread
  bus, threaded    `virtual`, the drives in their own thread (two hand-overs per period)
Target: the bus run at least 10x faster than real time.

Real time: S seconds at 1 kHz, SYNC from python-can's periodic send (a thread on `virtual`), the
drives in their thread: SYNC period jitter p50/p99/max, deadline misses, SYNC -> TPDO and SYNC ->
RPDO latency. Medians, not means: this runs on shared, noisy cores (the load average is printed)."""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from bridge.drive_config import load_drive_config
from bridge.inprocess import InProcessBus
from sofntsm.bus_report import format_report
from bridge import protocols
from plant_fmu.plant import PlantFmu
from core.hardware import DirectHardware
from core.loop import GridReference, run_loop
from sofntsm.run import make_controller
from core.scenario import load_scenario

PAPER = os.path.join(os.path.dirname(__file__), "..", "scenarios", "paper.toml")
DRIVES = [os.path.join(os.path.dirname(__file__), "..", "bridge", "drives", name)
          for name in ("virtual_two_link.toml", "mit_two_link.toml", "odrive_two_link.toml")]


def timed_run(scenario, hardware):
    reference = GridReference(scenario.reference, 0.0, scenario.period_s, scenario.n_steps)
    controller = make_controller(scenario, scenario.controller, reference)
    started = time.perf_counter()
    result = run_loop(controller, hardware, reference, scenario.period_s, scenario.n_steps)
    return time.perf_counter() - started, result


def lockstep(scenario, config, repeats: int) -> None:
    times: dict[str, list[float]] = {"direct": [], "bus, lockstep": [], "bus, threaded": []}
    identical = True
    with PlantFmu() as plant:
        plant.set_parameters(scenario.plant_parameters)
        for _ in range(repeats):
            hardware = DirectHardware(plant, scenario.period_s, scenario.measurement(), None, scenario.actuation,
                                      codec=protocols.for_config(config).codec(config, scenario.torque_limit_nm))
            wall, direct = timed_run(scenario, hardware)
            times["direct"].append(wall)
            for name, synchronous in (("bus, lockstep", True), ("bus, threaded", False)):
                with InProcessBus(scenario, config, synchronous=synchronous) as setup:
                    wall, bus = timed_run(scenario, setup.master)
                times[name].append(wall)
                different = [n for n in direct.trace.names() if not np.array_equal(direct.trace[n], bus.trace[n])]
                if bus.safe_stop or different:
                    identical = False
                    print(f"  {name}: {bus.safe_stop or 'differs in ' + ', '.join(different)}")
    simulated = scenario.n_steps * scenario.period_s
    base = statistics.median(times["direct"])
    print(f"lockstep, {scenario.name} {simulated:g} s at {1 / scenario.period_s:g} Hz, "
          f"median of {repeats} (start-up included):")
    for name, samples in times.items():
        median = statistics.median(samples)
        print(f"  {name:14s} {median:6.3f} s  {simulated / median:5.1f}x real time  "
              f"{median / base:4.2f}x the direct loop   (all: {', '.join(f'{s:.3f}' for s in samples)})")
    print(f"  traces identical to the direct loop: {'yes' if identical else 'NO'}")


def realtime(scenario, config, seconds: float) -> None:
    scenario = scenario.with_duration(seconds)
    with InProcessBus(scenario, config, mode="realtime") as setup:
        wall, result = timed_run(scenario, setup.master)
        report = setup.master.report()
    print(f"real time, {seconds:g} s at {1 / scenario.period_s:g} Hz over `virtual` "
          f"({result.trace.length} periods served, {'safe stop: ' + result.safe_stop if result.safe_stop else 'completed'}):")
    print("\n".join("  " + line for line in format_report(report).splitlines()[1:]))
    t = report["timing"]
    print(f"  skipped periods {t['skipped_periods']}, late TPDOs {t['late_tpdos']}, wall clock {wall:.2f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--realtime-s", type=float, default=5.0)
    parser.add_argument("--drives", nargs="+", default=DRIVES, help="drive files, each run in turn")
    args = parser.parse_args()
    scenario = load_scenario(PAPER)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    for path in args.drives:
        config = load_drive_config(path)
        print(f"--- {config.protocol}: {path}")
        lockstep(scenario, config, args.repeats)
        if args.realtime_s > 0:
            realtime(scenario, config, args.realtime_s)


if __name__ == "__main__":
    main()
