"""The 8 s six-joint scenario (scenarios/six_joint.toml) at 1 kHz on the direct loop, SOFNTSM with
n = 6 on the URDF model, the plant the URDF FMU of the true arm: wall time and real-time factor of
run_direct, next to baselines measured in the same run, each doing one part of the run's work:

- the plant FMU alone, stepped through the same 8000 periods with the torques the run applied;
- the SOFNTSM controller alone, stepped on the states the run measured;
- the measurement alone (the scenario's encoder noise on the run's true states);
- the loop with a controller that only replays the run's torques (loop, measurement and plant).

    python benchmarks/bench_six_joint.py [--repeats R]

Target (issue 13): the run at least 10x faster than real time. The cases alternate repeat by
repeat, so the machine's load hits them alike; medians over R repeats, wall and CPU time."""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.hardware import DirectHardware  # noqa: E402
from core.loop import GridReference, run_loop  # noqa: E402
from core.plant_setup import configure_plant  # noqa: E402
from core.scenario import load_scenario  # noqa: E402
from sofntsm.run import make_controller, run_direct  # noqa: E402

SIX_JOINT = ROOT / "scenarios" / "six_joint.toml"
TARGET_REAL_TIME_FACTOR = 10.0


class ReplayedTorque:
    """A controller that returns the torques of a recorded run, period by period."""

    def __init__(self, torques: np.ndarray, period_s: float):
        self.torques, self.period_s, self.n_joints = torques, period_s, torques.shape[1]

    def reset(self, t0, q0, qdot0):
        pass

    def step(self, t, q, qdot):
        return self.torques[round(t / self.period_s)]

    def signals(self):
        return {}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    scenario = load_scenario(SIX_JOINT)
    n, dt = scenario.n_steps, scenario.period_s
    simulated_s = n * dt

    with scenario.plant.open() as plant:
        run = run_direct(scenario, "sofntsm", plant=plant)
        trace = run.result.trace
        applied = np.asarray(trace["tau_applied"] if "tau_applied" in trace else trace["tau"])
        measured = [(float(t), q, qdot) for t, q, qdot in zip(trace["t"], np.asarray(trace["q"]),
                                                                np.asarray(trace["qdot"]))]
        true_states = [(float(t), q, qdot) for t, q, qdot in zip(trace["t"], np.asarray(trace["q_true"]),
                                                                   np.asarray(trace["qdot_true"]))]
        if trace.length != n or run.result.safe_stop:
            raise SystemExit(f"the six-joint run stopped early: {run.result.safe_stop}")

        def plant_only():
            configure_plant(plant, scenario)
            for k in range(n):
                plant.step(k * dt, dt, applied[k])

        def controller_only():
            reference = GridReference(scenario.reference, 0.0, dt, n)
            controller = make_controller(scenario, "sofntsm", reference)
            controller.reset(*measured[0])
            for t, q, qdot in measured:
                controller.step(t, q, qdot)

        def measurement_only():
            measurement = scenario.measurement()
            for t, q, qdot in true_states:
                measurement(t, q, qdot)

        def loop_replayed_torque():
            configure_plant(plant, scenario)
            hardware = DirectHardware(plant, dt, scenario.measurement())
            run_loop(ReplayedTorque(applied, dt), hardware, GridReference(scenario.reference, 0.0, dt, n), dt, n)

        def six_joint_sofntsm():
            run_direct(scenario, "sofntsm", plant=plant)

        cases = {"plant FMU alone": plant_only, "SOFNTSM controller alone": controller_only,
                 "measurement (noise) alone": measurement_only, "loop, replayed torques": loop_replayed_torque,
                 "six-joint run, SOFNTSM": six_joint_sofntsm}
        wall: dict[str, list[float]] = {name: [] for name in cases}
        cpu: dict[str, list[float]] = {name: [] for name in cases}
        for _ in range(args.repeats):  # alternating: load hits every case alike
            for name, case in cases.items():
                start, start_cpu = time.perf_counter(), time.process_time()
                case()
                wall[name].append(time.perf_counter() - start)
                cpu[name].append(time.process_time() - start_cpu)

    print(f"{simulated_s:g} s six-joint scenario at {1 / dt:g} Hz on the direct loop, max_step "
          f"{scenario.plant_parameters['max_step']:g} s, median of {args.repeats}, load average "
          f"{os.getloadavg()[0]:.2f}")
    for clock, samples in (("wall time", wall), ("CPU time of this process (less hit by other processes)", cpu)):
        results = {name: statistics.median(values) for name, values in samples.items()}
        whole = results["six-joint run, SOFNTSM"]
        print(f" {clock}:")
        for name, seconds in results.items():
            print(f"  {name:28s} {seconds * 1e3:8.1f} ms  {seconds / n * 1e6:6.1f} us/period"
                  f"  {simulated_s / seconds:6.1f}x real time  {seconds / whole:5.2f} of the run")
    for clock, samples in (("wall", wall), ("CPU", cpu)):
        factor = simulated_s / statistics.median(samples["six-joint run, SOFNTSM"])
        verdict = "met" if factor >= TARGET_REAL_TIME_FACTOR else "MISSED"
        print(f"  target: >= {TARGET_REAL_TIME_FACTOR:.0f}x real time ({clock}): {verdict} ({factor:.1f}x)")


if __name__ == "__main__":
    main()
