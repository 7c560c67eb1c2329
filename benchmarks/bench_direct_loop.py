"""The 5 s paper scenario at 1 kHz on the direct loop (plant FMU in-process), SOFNTSM controlling:
wall time and real-time factor, next to two baselines measured in the same run: the plant FMU alone
stepped 5000 times, and the same loop with a controller that only returns a constant torque.

    python benchmarks/bench_direct_loop.py [--repeats R]

Target: the paper scenario at least 20x faster than real time. Medians over R repeats."""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from plant_fmu.plant import PlantFmu
from core.hardware import DirectHardware
from core.loop import GridReference, run_loop
from sofntsm.run import configure_plant, run_direct
from core.scenario import load_scenario

PAPER = Path(__file__).parents[1] / "scenarios" / "paper.toml"


class ConstantTorque:
    n_joints, period_s = 2, 1e-3

    def reset(self, t0, q0, qdot0):
        pass

    def step(self, t, q, qdot):
        return np.array([20.0, 5.0])

    def signals(self):
        return {}


def median_seconds(run, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    scenario = load_scenario(PAPER)
    simulated_s = scenario.n_steps * scenario.period_s

    with PlantFmu() as plant:
        configure_plant(plant, scenario)

        def plant_only():
            plant.reset()
            for k in range(scenario.n_steps):
                plant.step(k * scenario.period_s, scenario.period_s, (20.0, 5.0))

        def loop_constant_torque():
            hardware = DirectHardware(plant, scenario.period_s, scenario.measurement())
            reference = GridReference(scenario.reference, 0.0, scenario.period_s, scenario.n_steps)
            run_loop(ConstantTorque(), hardware, reference, scenario.period_s, scenario.n_steps)

        def paper_sofntsm():
            run_direct(scenario, "sofntsm", plant=plant)

        cases = {"plant FMU alone": plant_only, "loop, constant torque": loop_constant_torque,
                 "paper scenario, SOFNTSM": paper_sofntsm}
        for run in cases.values():
            run()  # warm up
        results = {name: median_seconds(run, args.repeats) for name, run in cases.items()}

    baseline = results["plant FMU alone"]
    print(f"{simulated_s:g} s at {1 / scenario.period_s:g} Hz on the direct loop, median of {args.repeats}")
    for name, seconds in results.items():
        print(f"  {name:26s} {seconds * 1e3:8.1f} ms  {simulated_s / seconds:6.1f}x real time"
              f"  ({seconds / baseline:.2f} x plant alone)")


if __name__ == "__main__":
    main()
