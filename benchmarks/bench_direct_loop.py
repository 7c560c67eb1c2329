"""The 5 s paper scenario at 1 kHz on the direct loop (plant FMU in-process), SOFNTSM controlling:
wall time and real-time factor, next to baselines measured in the same run: the plant FMU alone
stepped 5000 times, the same loop with a controller that only returns a constant torque, and a
plain numpy transcription of the same loop with no framework (PlainSofntsm, the tests' oracle,
stepping the same FMU, the reference of eq. 23 evaluated per period, the signals kept in arrays
preallocated and written by index).

    python benchmarks/bench_direct_loop.py [--repeats R]

Target (issue 16): the paper scenario at least 50x faster than real time, 20 us per period all
included. The cases alternate repeat by repeat, so the machine's load hits them alike; medians over
R repeats, wall and CPU time, each case also as a ratio to the plant alone and to the plain loop
of the same run."""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "controller")]

from arm_simulation import PaperReference  # noqa: E402  (test helpers: eq. 23 in numpy)
from plain_sofntsm import PlainSofntsm  # noqa: E402  (the plain numpy baseline)

from core.hardware import DirectHardware  # noqa: E402
from core.loop import GridReference, run_loop  # noqa: E402
from core.scenario import load_scenario  # noqa: E402
from plant_fmu.plant import PlantFmu  # noqa: E402
from sofntsm.run import configure_plant, run_direct  # noqa: E402

PAPER = ROOT / "scenarios" / "paper.toml"
TARGET_US_PER_PERIOD = 20.0


class ConstantTorque:
    n_joints, period_s = 2, 1e-3

    def reset(self, t0, q0, qdot0):
        pass

    def step(self, t, q, qdot):
        return np.array([20.0, 5.0])

    def signals(self):
        return {}


def plain_numpy_loop(plant: PlantFmu, scenario) -> dict[str, np.ndarray]:
    """The paper loop written out without the framework: the measured state is the plant's, the
    torque acts over the period it was computed for (the paper scenario's identity measurement and
    immediate actuation)."""
    n, dt = scenario.n_steps, scenario.period_s
    controller = PlainSofntsm(scenario.model, PaperReference(), scenario.controller_options["sofntsm"], dt)
    reference = PaperReference()
    log = {name: np.empty((n, 2)) for name in ("q", "qdot", "q_desired", "qdot_desired", "tau",
                                               "q_true", "qdot_true", "qddot_true", "tau_d")}
    t_log = np.empty(n)
    state = plant.reset(0.0)
    controller.reset(0.0, state.q, state.qdot)
    for k in range(n):
        t = k * dt
        q, qdot = state.q.copy(), state.qdot.copy()
        tau = controller.step(t, q, qdot)
        desired = reference(t)
        t_log[k] = t
        log["q"][k], log["qdot"][k], log["tau"][k] = q, qdot, tau
        log["q_desired"][k], log["qdot_desired"][k] = desired.q, desired.qd
        log["q_true"][k], log["qdot_true"][k] = state.q, state.qdot
        log["qddot_true"][k], log["tau_d"][k] = state.qddot, state.tau_d
        state = plant.step(t, dt, tau)
    return {"t": t_log, **log}


def check_same_run(plain: dict[str, np.ndarray], framework) -> None:
    """The plain loop computes the paper run the framework computes (up to rounding: eq. 23 and the
    law are evaluated in another order)."""
    for name in ("q", "tau"):
        error = float(np.abs(plain[name] - framework[name]).max())
        if not error <= 1e-6 * max(1.0, float(np.abs(framework[name]).max())):
            raise SystemExit(f"the plain numpy loop disagrees with run_direct on {name} by {error}")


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
            return run_direct(scenario, "sofntsm", plant=plant)

        def plain_loop():
            plain_numpy_loop(plant, scenario)

        check_same_run(plain_numpy_loop(plant, scenario), run_direct(scenario, "sofntsm", plant=plant).result.trace)
        cases = {"plant FMU alone": plant_only, "loop, constant torque": loop_constant_torque,
                 "paper scenario, SOFNTSM": paper_sofntsm, "plain numpy loop (baseline)": plain_loop}
        wall: dict[str, list[float]] = {name: [] for name in cases}
        cpu: dict[str, list[float]] = {name: [] for name in cases}
        outside_loop: list[float] = []  # run_direct's wall time less its run_loop's (CompletedRun.wall_time_s)
        for run in cases.values():
            run()  # warm up
        for _ in range(args.repeats):  # alternating: load hits every case alike
            for name, run in cases.items():
                start, start_cpu = time.perf_counter(), time.process_time()
                completed = run()
                wall[name].append(time.perf_counter() - start)
                cpu[name].append(time.process_time() - start_cpu)
                if completed is not None:
                    outside_loop.append(wall[name][-1] - completed.wall_time_s)

    print(f"{simulated_s:g} s at {1 / scenario.period_s:g} Hz on the direct loop, median of {args.repeats}, "
          f"load average {os.getloadavg()[0]:.2f}")
    for clock, samples in (("wall time", wall), ("CPU time of this process (less hit by other processes)", cpu)):
        results = {name: statistics.median(values) for name, values in samples.items()}
        plant_alone, plain = results["plant FMU alone"], results["plain numpy loop (baseline)"]
        print(f" {clock}:")
        for name, seconds in results.items():
            print(f"  {name:28s} {seconds * 1e3:8.1f} ms  {seconds / scenario.n_steps * 1e6:6.1f} us/period"
                  f"  {simulated_s / seconds:6.1f}x real time  {seconds / plant_alone:5.2f} x plant alone"
                  f"  {seconds / plain:5.2f} x plain loop")
    outside_s = statistics.median(outside_loop)
    print(f"  paper scenario outside run_loop (plant set-up, controller, reference grid, metrics): "
          f"{outside_s * 1e3:.2f} ms  {outside_s / scenario.n_steps * 1e6:.2f} us/period (wall)")
    results = {name: statistics.median(values) for name, values in wall.items()}
    plain = results["plain numpy loop (baseline)"]
    per_period_us = results["paper scenario, SOFNTSM"] / scenario.n_steps * 1e6
    verdict = "met" if per_period_us <= TARGET_US_PER_PERIOD else "MISSED"
    print(f"  target: <= {TARGET_US_PER_PERIOD:.0f} us per period (50x real time): {verdict} ({per_period_us:.1f} us); "
          f"the plain numpy loop takes {plain / results['paper scenario, SOFNTSM']:.2f}x the framework's time")


if __name__ == "__main__":
    main()
