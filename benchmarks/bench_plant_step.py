"""One 1 ms communication step of the plant FMU (10 RK4 sub-steps, the paper's disturbance), with the torque set and the state
read back: through the project's wrapper, next to FMPy's own high-level call path in the same run.

    python benchmarks/bench_plant_step.py [--steps N] [--repeats R]

Reports the median time per step over R repeats of N steps each (medians, not means: this runs on
shared, noisy cores). Target: wrapper median <= 10 us on the project's reference machine."""

from __future__ import annotations

import argparse
import statistics
import time

from plant_fmu.build import build_fmu
from plant_fmu.plant import PlantFmu

DT = 1e-3


def per_step_us(run_steps, steps: int, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter_ns()
        run_steps(steps)
        samples.append((time.perf_counter_ns() - start) / steps / 1e3)
    return statistics.median(samples)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=51)
    args = parser.parse_args()

    plant = PlantFmu(build_fmu(3))
    # the paper's plant: disturbance of eq. (24) (4 sinusoids evaluated at every RK4 stage), load change
    plant.set_parameters(dict(d1_amp1=2.0, d1_omega1=1.0, d1_amp2=0.5, d1_omega2=628.3185307179587,
                              d2_amp1=1.0, d2_omega1=2.0, d2_phase1=1.5707963267948966,
                              d2_amp2=0.5, d2_omega2=628.3185307179587, load_change=True))
    fmu = plant._fmu  # the same FMPy FMU3Slave instance, driven through FMPy's own helpers
    in_vr = [vr for signal in plant.signals.inputs for vr in signal.value_references]
    out_vr = [vr for signal in plant.signals.outputs for vr in signal.value_references]
    clock = {"t": 0.0}

    def wrapper(steps: int) -> None:
        t = clock["t"]
        for _ in range(steps):
            plant.step(t, DT, (1.0, 2.0))
            t += DT
        clock["t"] = t

    def fmpy_path(steps: int) -> None:
        t = clock["t"]
        for _ in range(steps):
            fmu.setFloat64(in_vr, [1.0, 2.0, 0.0, 0.0])
            fmu.doStep(t, DT)
            fmu.getFloat64(out_vr)
            t += DT
        clock["t"] = t

    results = {}
    for name, run in (("wrapper (PlantFmu.step)", wrapper), ("FMPy set/doStep/get", fmpy_path)):
        plant.reset()
        clock["t"] = 0.0
        run(200)  # warm up
        results[name] = per_step_us(run, args.steps, args.repeats)
    plant.close()

    baseline = results["FMPy set/doStep/get"]
    print(f"plant step, 1 ms with 10 RK4 sub-steps, median of {args.repeats} x {args.steps} steps")
    for name, median in results.items():
        print(f"  {name:26s} {median:7.2f} us/step   ({median / baseline:.2f} x FMPy path)")


if __name__ == "__main__":
    main()
