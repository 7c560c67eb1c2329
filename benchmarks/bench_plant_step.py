"""One 1 ms communication step of the plant FMU (10 RK4 sub-steps of 0.1 ms, as the scenarios'
max_step_s), the torques set and the state read back, next to baselines measured in the same run:

- the hand-written two-link FMU with the paper's disturbance (4 sinusoids at every RK4 stage) and load
  change: through the project's wrapper (PlantFmu.step), through FMPy's own set/doStep/get helpers,
  and the FMU's C work alone (doSteps of 100 ms, each call's Python and ctypes cost spread over 100
  steps' RK4): the wrapper's time less this is what Python and ctypes add per step;
- the URDF FMU of controller/models/six_joint_arm.urdf (n = 6, disturbances on every joint, a payload
  picked up): through the wrapper, through FMPy's helpers, and (when Pinocchio is installed) a plain
  numpy RK4 driving pinocchio.aba with the same 10 sub-steps.

    python benchmarks/bench_plant_step.py [--steps N] [--repeats R]

Each repeat runs N steps of every variant of a case in turn, so that the shared machine's slow
spells hit them alike; reported are the medians over R repeats (not means: noisy cores). Targets
(issues 13 and 16): two-link wrapper <= 5 us, six-joint wrapper <= 20 us on a quiet machine."""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from plant_fmu.build import build_fmu
from plant_fmu.plant import PlantFmu
from plant_fmu.urdf.build import build_urdf_fmu

DT = 1e-3  # s, the communication step
MAX_STEP = 1e-4  # s, the RK4 sub-step (scenarios' max_step_s default)
LONG_STEPS = 100  # communication steps per doStep of the C-work-alone variant
SIX_JOINT_URDF = Path(__file__).parents[1] / "controller" / "models" / "six_joint_arm.urdf"
PAPER_DISTURBANCE = dict(d1_amp1=2.0, d1_omega1=1.0, d1_amp2=0.5, d1_omega2=628.3185307179587,
                         d2_amp1=1.0, d2_omega1=2.0, d2_phase1=1.5707963267948966,
                         d2_amp2=0.5, d2_omega2=628.3185307179587)
# N m, held: on the pitch joints only, below the gravity torques they work against, so the undamped
# arm swings without spinning up over a long run
SIX_TAU = np.array([0.0, 10.0, 3.0, 0.5, 0.0, 0.0])


def six_joint_disturbance(n: int) -> dict[str, float]:
    """Two sinusoids per joint (N m, rad/s), as the paper's on its two joints."""
    params = {}
    for j in range(1, n + 1):
        params |= {f"d{j}_amp1": 1.0 / j, f"d{j}_omega1": 1.0 + j, f"d{j}_amp2": 0.2 / j, f"d{j}_omega2": 628.3185307179587}
    return params


class Clock:
    """The time of one plant instance, shared by the variants that step it (s)."""

    t = 0.0


class Clocked:
    """A variant that steps its plant from where the last variant on it stopped."""

    def __init__(self, step: Callable[[float], None], clock: Clock):
        self.step, self.clock = step, clock

    def __call__(self, steps: int) -> None:
        t, step = self.clock.t, self.step
        for _ in range(steps):
            step(t)
            t += DT
        self.clock.t = t


def interleaved_medians(variants: dict[str, Clocked], steps: int, repeats: int) -> dict[str, tuple[float, float]]:
    """(wall, CPU) us per step of each variant, medians over repeats; each repeat runs every variant
    once. The thread's CPU time leaves out the time other processes had the core."""
    for run in variants.values():
        run(max(steps // 10, 20))  # warm up
    samples: dict[str, list[tuple[int, int]]] = {name: [] for name in variants}
    for _ in range(repeats):
        for name, run in variants.items():
            wall, cpu = time.perf_counter_ns(), time.thread_time_ns()
            run(steps)
            samples[name].append((time.perf_counter_ns() - wall, time.thread_time_ns() - cpu))
    return {name: tuple(statistics.median(sample[i] for sample in values) / steps / 1e3 for i in (0, 1))
            for name, values in samples.items()}


def fmpy_variant(plant: PlantFmu, tau: np.ndarray, clock: Clock) -> Clocked:
    """FMPy's own FMU3Slave helpers on the wrapper's instance: set tau and tau_ext, doStep, get the outputs."""
    fmu = plant._fmu
    # one value reference per scalar, or one per FMI 3 array
    in_vr = [vr for signal in plant.signals.inputs for vr in signal.value_references]
    out_vr = [vr for signal in plant.signals.outputs for vr in signal.value_references]
    n_out = sum(signal.size for signal in plant.signals.outputs)
    inputs = list(tau) + [0.0] * plant.n_joints

    def step(t: float) -> None:
        fmu.setFloat64(in_vr, inputs)
        fmu.doStep(t, DT)
        fmu.getFloat64(out_vr, n_out)

    return Clocked(step, clock)


class LongSteps(Clocked):
    """The FMU's C work per 1 ms step: runs the steps asked as doSteps of LONG_STEPS steps at once
    (the rest as single steps), through FMPy's helper, whose cost is then a hundredth per step."""

    def __init__(self, plant: PlantFmu, clock: Clock):
        super().__init__(lambda t: plant._fmu.doStep(t, DT), clock)
        self.do_step = plant._fmu.doStep

    def __call__(self, steps: int) -> None:
        t, do_step = self.clock.t, self.do_step
        for _ in range(steps // LONG_STEPS):
            do_step(t, LONG_STEPS * DT)
            t += LONG_STEPS * DT
        self.clock.t = t
        super().__call__(steps % LONG_STEPS)


def pinocchio_variant(tau: np.ndarray) -> Clocked | None:
    """The six-joint arm in numpy: RK4 over pinocchio.aba, the disturbance at every stage; None
    without Pinocchio."""
    try:
        from controller.urdf_model import UrdfModel
        import pinocchio as pin
    except ImportError:
        return None
    model = UrdfModel(SIX_JOINT_URDF).pinocchio_model
    data = model.createData()
    n = model.nv
    params = six_joint_disturbance(n)
    amp = np.array([[params[f"d{j}_amp{s}"] for s in (1, 2)] for j in range(1, n + 1)])
    omega = np.array([[params[f"d{j}_omega{s}"] for s in (1, 2)] for j in range(1, n + 1)])
    state = {"q": np.zeros(n), "qdot": np.zeros(n)}
    substeps, h = round(DT / MAX_STEP), DT / round(DT / MAX_STEP)

    def qddot(t, q, qdot):
        return pin.aba(model, data, q, qdot, tau + (amp * np.sin(omega * t)).sum(axis=1))

    def step(t: float) -> None:
        q, qdot = state["q"], state["qdot"]
        for k in range(substeps):
            ts = t + k * h
            k1q, k1v = qdot, qddot(ts, q, qdot)
            k2q, k2v = qdot + 0.5 * h * k1v, qddot(ts + 0.5 * h, q + 0.5 * h * k1q, qdot + 0.5 * h * k1v)
            k3q, k3v = qdot + 0.5 * h * k2v, qddot(ts + 0.5 * h, q + 0.5 * h * k2q, qdot + 0.5 * h * k2v)
            k4q, k4v = qdot + h * k3v, qddot(ts + h, q + h * k3q, qdot + h * k3v)
            q = q + h / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
            qdot = qdot + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        state["q"], state["qdot"] = q, qdot

    return Clocked(step, Clock())


def report(title: str, results: dict[str, tuple[float, float]], baseline: str) -> None:
    print(title)
    for name, (wall, cpu) in results.items():
        print(f"  {name:30s} {wall:8.2f} us/step ({wall / results[baseline][0]:.2f} x {baseline}), "
              f"CPU {cpu:7.2f} us/step ({cpu / results[baseline][1]:.2f} x)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=51)
    args = parser.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.1f} (1 min)")

    with PlantFmu(build_fmu(3)) as plant:
        plant.set_parameters(PAPER_DISTURBANCE | dict(load_change=True, max_step=MAX_STEP))
        plant.reset()
        tau = np.array([1.0, 2.0])
        clock = Clock()
        two_link = {"wrapper (PlantFmu.step)": Clocked(lambda t: plant.step(t, DT, tau), clock),
                    "FMPy set/doStep/get": fmpy_variant(plant, tau, clock),
                    "FMU's C work (100 ms doSteps)": LongSteps(plant, clock)}
        results = interleaved_medians(two_link, args.steps, args.repeats)
    report(f"two-link FMU, 1 ms step = 10 RK4 sub-steps, median of {args.repeats} x {args.steps} steps",
           results, "FMPy set/doStep/get")

    steps = max(args.steps // 4, 50)
    with PlantFmu(build_urdf_fmu(SIX_JOINT_URDF, 3)) as plant:
        n = plant.n_joints
        plant.set_parameters(six_joint_disturbance(n) | dict(load_change=True, t_load=1.0, payload_mass=2.0,
                                                             payload_com_x=0.05, max_step=MAX_STEP))
        plant.reset()
        clock = Clock()
        six_joint = {"wrapper (PlantFmu.step)": Clocked(lambda t: plant.step(t, DT, SIX_TAU), clock),
                     "FMPy set/doStep/get": fmpy_variant(plant, SIX_TAU, clock)}
        numpy_rk4 = pinocchio_variant(SIX_TAU)
        if numpy_rk4 is not None:
            six_joint["numpy RK4 of pinocchio.aba"] = numpy_rk4
        results = interleaved_medians(six_joint, steps, args.repeats)
    report(f"six-joint URDF FMU (n = {n}), 1 ms step = 10 RK4 sub-steps, median of {args.repeats} x {steps} steps",
           results, "FMPy set/doStep/get")


if __name__ == "__main__":
    main()
