"""What each layer of the direct loop costs per control period, on the 5 s paper scenario (SOFNTSM,
1 kHz): each layer timed alone over the run's own sequence of inputs, and the whole loop, in the
same run, so that the parts can be added up against the whole.

    python benchmarks/bench_period_profile.py [--repeats R]

Layers, each over the 5000 periods of a recorded paper run, medians over R repeats (the cases
alternate repeat by repeat, so the machine's load hits them alike), wall and CPU time in us per period:
  plant step        PlantFmu.step with the run's applied torques;
  controller step   Sofntsm.step on the run's measured states, less its reference look-up;
  reference         GridReference.sample_floats twice at t_k (the controller's look-up and the
                    loop's, which finds it kept);
  measurement       the scenario's measurement stage on the run's true states;
  hardware layer    DirectHardware read, write, applied and diagnostics_row around a plant that
                    replays the run's states, less the replay and the measurement;
  trace recording   Trace.record_row of the run's rows;
  loop overhead     run_loop around stand-ins that replay everything, less the stand-ins and the trace.
The whole loop is run_loop with the real pieces (what run_direct times)."""

from __future__ import annotations

import argparse
import gc
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.hardware import DirectHardware, JointSample, plant_diagnostics_layout  # noqa: E402
from core.loop import GridReference, run_loop  # noqa: E402
from core.scenario import load_scenario  # noqa: E402
from core.trace import Trace  # noqa: E402
from plant_fmu.plant import PlantFmu  # noqa: E402
from sofntsm.run import configure_plant, make_controller, run_direct  # noqa: E402

PAPER = ROOT / "scenarios" / "paper.toml"


def rows_of(trace: Trace, layout: dict) -> list[list[float]]:
    """The trace's values of the signals in layout, one flat list of floats per period."""
    columns = [trace[name].reshape(trace.length, -1) for name in layout]
    return np.column_stack(columns).tolist()


class ReplayPlant:
    """The run's plant states again, without integrating: DirectHardware's cost around a plant."""

    def __init__(self, states, n_joints: int):
        self.n_joints, self._states, self._k = n_joints, states, 0

    def reset(self, start_time: float = 0.0):
        self._k = 0
        return self._states[0]

    def step(self, t, dt, tau):
        self._k += 1
        return self._states[self._k]

    def take_messages(self):
        return []


class ReplayHardware:
    """Hardware that hands out the run's samples, applied torques and diagnostics."""

    def __init__(self, samples, applied, diagnostics_layout, diagnostics_rows):
        self.n_joints = 2
        self._samples, self._applied = samples, applied
        self._layout, self._rows = diagnostics_layout, diagnostics_rows
        self._k = 0

    def start(self, t0):
        self._k = 0

    def read(self):
        return self._samples[self._k]

    def write(self, tau):
        self._k += 1

    def applied(self):
        return self._applied[self._k - 1]

    def diagnostics(self):
        raise AssertionError("the loop takes diagnostics_row")

    def diagnostics_layout(self):
        return self._layout

    def diagnostics_row(self):
        return self._rows[self._k]

    def events(self):
        return []

    def stop(self):
        pass


class ReplayController:
    """A controller that hands out the run's torques and signal rows."""

    def __init__(self, torques, layout, rows, period_s):
        self.n_joints, self.period_s = 2, period_s
        self._torques, self._layout, self._rows, self._k = torques, layout, rows, -1

    def reset(self, t0, q0, qdot0):
        self._k = -1

    def step(self, t, q, qdot):
        self._k += 1
        return self._torques[self._k]

    def signals(self):
        raise AssertionError("the loop takes signal_row")

    def signal_layout(self):
        return self._layout

    def signal_row(self):
        return self._rows[self._k]


class ReplayReference:
    n_joints = 2

    def __init__(self, samples: dict):
        self._samples = samples

    def sample_floats(self, t):
        return self._samples[t]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    scenario = load_scenario(PAPER)
    n, dt = scenario.n_steps, scenario.period_s

    with PlantFmu() as plant:
        configure_plant(plant, scenario)
        trace = run_direct(scenario, "sofntsm", plant=plant).result.trace
        t = trace["t"].tolist()
        measured = [(tk, q, qdot) for tk, q, qdot in zip(t, trace["q"].copy(), trace["qdot"].copy())]
        torques = list(trace["tau"].copy())
        applied = list(trace["tau_applied"].copy())
        true_states = list(zip(trace["q_true"].copy(), trace["qdot_true"].copy()))
        states = [plant.reset(0.0)] + [plant.step(tk, dt, tau) for tk, tau in zip(t, applied)]
        controller_layout = make_controller(scenario, "sofntsm").signal_layout()
        diagnostics_layout = plant_diagnostics_layout(states[0])
        trace_layout = {name: trace[name].shape[1:] for name in trace.names()}
        trace_rows = rows_of(trace, trace_layout)
        controller_rows = rows_of(trace, controller_layout)
        diagnostics_rows = rows_of(trace, diagnostics_layout)
        samples = [JointSample(tk, q, qdot) for tk, q, qdot in measured]
        grid = GridReference(scenario.reference, 0.0, dt, n)
        reference_samples = {tk: grid.sample_floats(tk) for tk in t}

        gc.collect()
        gc.freeze()  # the recorded run's many small objects: the collector need not walk them in every case

        def plant_step():
            plant.reset(0.0)
            for tk, tau in zip(t, applied):
                plant.step(tk, dt, tau)

        def controller_step():
            controller = make_controller(scenario, "sofntsm", GridReference(scenario.reference, 0.0, dt, n))
            controller.reset(0.0, measured[0][1], measured[0][2])
            step = controller.step
            for tk, q, qdot in measured:
                step(tk, q, qdot)

        def reference_once():
            look_up = GridReference(scenario.reference, 0.0, dt, n).sample_floats
            for tk in t:
                look_up(tk)

        def reference_twice():
            look_up = GridReference(scenario.reference, 0.0, dt, n).sample_floats
            for tk in t:
                look_up(tk)
                look_up(tk)

        def measurement():
            stage = scenario.measurement()
            stage.reset()
            for tk, (q, qdot) in zip(t, true_states):
                stage(tk, q, qdot)

        def hardware_layer():
            hardware = DirectHardware(ReplayPlant(states, 2), dt, scenario.measurement())
            hardware.start(0.0)
            read, write, applied_of, diagnostics_row = (hardware.read, hardware.write, hardware.applied,
                                                        hardware.diagnostics_row)
            for tau in torques:
                read()
                diagnostics_row()
                write(tau)
                applied_of()

        def replay_plant():
            replay = ReplayPlant(states, 2)
            replay.reset(0.0)
            for tk, tau in zip(t, torques):
                replay.step(tk, dt, tau)

        def trace_recording():
            recorded = Trace(n)
            recorded.declare(trace_layout)
            record_row = recorded.record_row
            for k, row in enumerate(trace_rows):
                record_row(k, row)

        def replay_loop():
            hardware = ReplayHardware(samples, applied, diagnostics_layout, diagnostics_rows)
            controller = ReplayController(torques, controller_layout, controller_rows, dt)
            run_loop(controller, hardware, ReplayReference(reference_samples), dt, n)

        def replay_stand_ins():
            hardware = ReplayHardware(samples, applied, diagnostics_layout, diagnostics_rows)
            controller = ReplayController(torques, controller_layout, controller_rows, dt)
            reference = ReplayReference(reference_samples)
            hardware.start(0.0)
            controller.reset(0.0, None, None)
            for _ in range(n):
                sample = hardware.read()
                tau = controller.step(sample.t, sample.q, sample.qdot)
                reference.sample_floats(sample.t)
                hardware.diagnostics_row()
                controller.signal_row()
                hardware.write(tau)
                hardware.applied()

        def whole_loop():
            reference = GridReference(scenario.reference, 0.0, dt, n)
            controller = make_controller(scenario, "sofntsm", reference)
            limit = np.array(scenario.torque_limit_nm) if scenario.torque_limit_nm else None
            hardware = DirectHardware(plant, dt, scenario.measurement(), limit, scenario.actuation)
            run_loop(controller, hardware, reference, dt, n)

        cases = {"plant_step": plant_step, "controller_step": controller_step, "reference_once": reference_once,
                 "reference_twice": reference_twice, "measurement": measurement, "hardware_layer": hardware_layer,
                 "replay_plant": replay_plant, "trace_recording": trace_recording, "replay_loop": replay_loop,
                 "replay_stand_ins": replay_stand_ins, "whole_loop": whole_loop}
        wall: dict[str, list[float]] = {name: [] for name in cases}
        cpu: dict[str, list[float]] = {name: [] for name in cases}
        for case in cases.values():
            case()  # warm up
        for _ in range(args.repeats):
            for name, case in cases.items():
                start, start_cpu = time.perf_counter(), time.process_time()
                case()
                wall[name].append((time.perf_counter() - start) / n * 1e6)
                cpu[name].append((time.process_time() - start_cpu) / n * 1e6)

    print(f"per-period cost of the direct loop, paper scenario, SOFNTSM, {n} periods, median of {args.repeats}, "
          f"load average {os.getloadavg()[0]:.2f}")
    print(f"  {'layer':44s} {'wall us':>8s} {'CPU us':>8s}")
    for clock in (wall, cpu):
        m = {name: statistics.median(values) for name, values in clock.items()}
        clock["layers"] = {
            "plant step": m["plant_step"],
            "controller step (less its reference look-up)": m["controller_step"] - m["reference_once"],
            "reference (looked up once, then kept)": m["reference_twice"],
            "measurement": m["measurement"],
            "hardware layer": m["hardware_layer"] - m["replay_plant"] - m["measurement"],
            "trace recording": m["trace_recording"],
            "loop overhead": m["replay_loop"] - m["replay_stand_ins"] - m["trace_recording"],
        }
        clock["whole"] = m["whole_loop"]
    for name in wall["layers"]:
        print(f"  {name:44s} {wall['layers'][name]:8.2f} {cpu['layers'][name]:8.2f}")
    parts_wall, parts_cpu = sum(wall["layers"].values()), sum(cpu["layers"].values())
    print(f"  {'sum of the layers':44s} {parts_wall:8.2f} {parts_cpu:8.2f}")
    print(f"  {'whole loop (run_loop, real pieces)':44s} {wall['whole']:8.2f} {cpu['whole']:8.2f}")
    print(f"  the layers add up to {parts_wall / wall['whole']:.0%} of the whole loop (wall), "
          f"{parts_cpu / cpu['whole']:.0%} (CPU)")


if __name__ == "__main__":
    main()
