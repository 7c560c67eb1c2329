"""What the CAN bus adds per control period in lockstep, in CPU time of the run's thread: the paper
scenario (5 s at 1 kHz) over the synchronous lockstep bus against the direct loop with the same
codec, per drive file (protocol).

    python benchmarks/bench_bus_cpu.py [--repeats R] [--drives FILE ...]

In lockstep the master, the virtual drives and the plant FMU all run in the thread of run_loop,
so its CPU time (time.thread_time) is the run's work. On a shared machine that figure moves far
less than the wall clock, which other jobs stretch (at load average 12 on the 2 cores the wall
clock of the same run varied 2x, its thread's CPU time 10-20 %). Start-up is timed apart (wall
clock: on the lockstep bus it is the SDO exchange of CiA 402, canopen's answers arriving inside
each request's send). Minimum of R repeats, alternating direct and bus: the least disturbed.
bench_bus_loop.py gives the wall-clock figures of the same runs' kind."""

from __future__ import annotations

import argparse
import os
import time

from bench_bus_loop import DRIVES, PAPER
from bridge import protocols
from bridge.drive_config import load_drive_config
from bridge.inprocess import InProcessBus
from core.hardware import DirectHardware
from core.loop import GridReference, run_loop
from core.scenario import load_scenario
from plant_fmu.plant import PlantFmu
from sofntsm.run import make_controller


class _StartTimed:
    """The hardware interface with its start() timed (wall clock)."""

    def __init__(self, hardware):
        self._hardware, self.start_s = hardware, 0.0

    def start(self, t0: float) -> None:
        started = time.perf_counter()
        self._hardware.start(t0)
        self.start_s = time.perf_counter() - started

    def __getattr__(self, name):
        return getattr(self._hardware, name)


def cpu_run(scenario, hardware) -> tuple[float, float]:
    """(CPU s of this thread over the run, start-up wall s)."""
    reference = GridReference(scenario.reference, 0.0, scenario.period_s, scenario.n_steps)
    controller = make_controller(scenario, scenario.controller, reference)
    timed = _StartTimed(hardware)
    started = time.thread_time()
    result = run_loop(controller, timed, reference, scenario.period_s, scenario.n_steps)
    cpu_s = time.thread_time() - started
    if result.safe_stop:
        raise SystemExit(f"safe stop: {result.safe_stop}")
    return cpu_s, timed.start_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--drives", nargs="+", default=DRIVES, help="drive files, each run in turn")
    args = parser.parse_args()
    scenario = load_scenario(PAPER)
    n = scenario.n_steps
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; {scenario.name} {n * scenario.period_s:g} s "
          f"at {1 / scenario.period_s:g} Hz, min of {args.repeats}, CPU time of the run's thread:")
    for path in args.drives:
        config = load_drive_config(path)
        direct, bus = [], []
        with PlantFmu() as plant:
            plant.set_parameters(scenario.plant_parameters)
            codec = protocols.for_config(config).codec(config, scenario.torque_limit_nm)
            for _ in range(args.repeats):
                direct.append(cpu_run(scenario, DirectHardware(plant, scenario.period_s, scenario.measurement(),
                                                               None, scenario.actuation, codec=codec)))
                with InProcessBus(scenario, config, synchronous=True) as setup:
                    bus.append(cpu_run(scenario, setup.master))
        d, b = min(c for c, _ in direct), min(c for c, _ in bus)
        print(f"  {config.protocol:7s} direct {d * 1e6 / n:6.1f} us/period  bus {b * 1e6 / n:6.1f} us/period  "
              f"bus adds {(b - d) * 1e6 / n:5.1f} us/period  bus/direct {b / d:4.2f}  "
              f"(start-up {min(s for _, s in bus) * 1e3:.1f} ms wall clock)")


if __name__ == "__main__":
    main()
