"""Time one SOFNTSM step (reference evaluation, acceleration estimate, law, integration).

    python benchmarks/bench_controller.py [--repetitions N]

Prints medians of per-step times over many repetitions, each next to baselines measured
in the same run: the plain numpy transcription of the same step
(tests/controller/plain_sofntsm.py, also the tests' oracle) and, for n = 2, the generic
n-joint path on the same analytic model. The target is on the reference of eq. 23 evaluated
per step in numpy (tests/controller/arm_simulation.PaperReference); the run loop gives it as
floats from a precomputed grid (core.loop.GridReference), shown too. All candidates replay the same measured states
and are interleaved repetition by repetition, so machine noise hits them alike.
"""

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
sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "controller")]

from arm_simulation import PaperReference  # noqa: E402  (test helpers: reference eq. 23)
from plain_sofntsm import PlainSofntsm  # noqa: E402  (the plain numpy baseline)

from controller.reference import ReferenceSample  # noqa: E402
from controller.sofntsm import Sofntsm, SofntsmOptions  # noqa: E402
from controller.two_link import TwoLinkArm  # noqa: E402
from core.loop import GridReference  # noqa: E402
from core.references import paper_reference  # noqa: E402

DT = 1e-3
STEPS_PER_REPETITION = 100
TARGET_N2_US = 8.0  # issue 16
TARGET_N6_US = 30.0  # issue 13


class ProtocolOnly:
    """A model seen only through the RobotModel protocol, which forces the generic path."""

    def __init__(self, model):
        self.n_joints = model.n_joints
        for name in ("M", "C", "G", "h", "M_dot", "h_dot"):
            setattr(self, name, getattr(model, name))


class Swing:
    """q_i = c_i + a sin(w_i t) for any joint count, analytic derivatives."""

    def __init__(self, n_joints: int):
        self.n_joints = n_joints
        self.w = np.linspace(1.0, 2.9, n_joints)

    def __call__(self, t: float) -> ReferenceSample:
        s, c, w = np.sin(self.w * t), np.cos(self.w * t), self.w
        return ReferenceSample(0.3 + 0.4 * s, 0.4 * w * c, -0.4 * w**2 * s, -0.4 * w**3 * c)


def measured_states(n_joints: int, steps: int):
    """A smooth made-up measured motion (t, q, q') to replay."""
    t = np.arange(steps) * DT
    freq = np.linspace(0.7, 2.3, n_joints)
    q = 0.8 + 0.5 * np.sin(np.outer(t, freq))
    qdot = 0.5 * freq * np.cos(np.outer(t, freq))
    return [(float(t[k]), q[k].copy(), qdot[k].copy()) for k in range(steps)]


def replay(controller, states) -> np.ndarray:
    _, q0, qdot0 = states[0]
    controller.reset(0.0, q0, qdot0)
    return np.array([controller.step(t, q, qdot) for t, q, qdot in states])


def time_steps(candidates: dict, states, repetitions: int) -> dict[str, list[float]]:
    """Per-step times (us) of each candidate, one sample per repetition of the states."""
    samples: dict[str, list[float]] = {name: [] for name in candidates}
    _, q0, qdot0 = states[0]
    gc.disable()
    try:
        for _ in range(repetitions):
            for name, controller in candidates.items():
                controller.reset(0.0, q0, qdot0)
                step = controller.step
                start = time.perf_counter_ns()
                for t, q, qdot in states:
                    step(t, q, qdot)
                elapsed = time.perf_counter_ns() - start
                samples[name].append(elapsed / len(states) / 1e3)
    finally:
        gc.enable()
    return samples


def report(title: str, samples: dict[str, list[float]]) -> dict[str, float]:
    print(f"\n{title}")
    print(f"  {'candidate':44s} {'median':>9s} {'p10':>8s} {'p90':>8s}   (us per step)")
    medians = {}
    for name, values in samples.items():
        deciles = statistics.quantiles(values, n=10)
        medians[name] = statistics.median(values)
        print(f"  {name:44s} {medians[name]:9.2f} {deciles[0]:8.2f} {deciles[-1]:8.2f}")
    return medians


def check_same_torques(candidates: dict, states) -> None:
    """The candidates compute the same law: compare their torque sequences first."""
    torques = {name: replay(controller, states) for name, controller in candidates.items()}
    first = next(iter(torques.values()))
    for name, tau in torques.items():
        scale = max(1.0, float(np.abs(first).max()))
        if not np.allclose(tau, first, rtol=1e-8, atol=1e-8 * scale):
            raise SystemExit(f"{name} disagrees with the others by {np.abs(tau - first).max()} N m")


def bench_two_joints(repetitions: int) -> None:
    arm, reference, options = TwoLinkArm.paper_nominal(), PaperReference(), SofntsmOptions()
    states = measured_states(2, STEPS_PER_REPETITION)
    grid = GridReference(paper_reference(), 0.0, DT, len(states))  # the reference as the run loop gives it
    candidates = {
        "Sofntsm, TwoLinkArm (float-terms fast path)": Sofntsm(arm, reference, options, DT),
        "Sofntsm, generic n-joint path, same model": Sofntsm(ProtocolOnly(arm), reference, options, DT),
        "baseline: plain numpy transcription": PlainSofntsm(arm, reference, options, DT),
        "fast path, reference as the loop's floats": Sofntsm(arm, grid, options, DT),
    }
    check_same_torques(candidates, states)
    medians = report("n = 2, paper arm (eq. 22), reference eq. 23, Table 2 gains",
                     time_steps(candidates, states, repetitions))
    fast = medians["Sofntsm, TwoLinkArm (float-terms fast path)"]
    verdict = "met" if fast <= TARGET_N2_US else "MISSED"
    print(f"  target: median <= {TARGET_N2_US:.0f} us: {verdict} ({fast:.2f} us); "
          f"{medians['baseline: plain numpy transcription'] / fast:.1f}x faster than the baseline "
          f"(step / baseline = {fast / medians['baseline: plain numpy transcription']:.3f})")


def bench_six_joints(repetitions: int) -> None:
    try:
        from controller.urdf_model import UrdfModel
        model = UrdfModel(ROOT / "controller" / "models" / "six_joint_arm.urdf")
    except ImportError as error:
        print(f"\nn = 6 skipped: {error}")
        return
    reference = Swing(6)
    options = SofntsmOptions(k1=(3.0,) * 6, k2=(3.0,) * 6, alpha=(5.0,) * 6, beta=(50.0,) * 6)
    candidates = {
        "Sofntsm, UrdfModel (Pinocchio)": Sofntsm(model, reference, options, DT),
        "baseline: plain numpy transcription": PlainSofntsm(model, reference, options, DT),
        # The URDF model without its one-call dynamics_terms: the generic path on the four methods.
        "Sofntsm, generic path on M, h, M_dot, h_dot": Sofntsm(ProtocolOnly(model), reference, options, DT),
    }
    states = measured_states(6, STEPS_PER_REPETITION)
    check_same_torques(candidates, states)
    samples = time_steps(candidates, states, repetitions)

    # Where the time goes: the four model evaluations the law needs, alone.
    _, q, qdot = states[0]
    qddot = np.zeros(6)
    model_only = []
    for _ in range(repetitions):
        start = time.perf_counter_ns()
        for _ in range(STEPS_PER_REPETITION):
            model.M(q), model.h(q, qdot), model.M_dot(q, qdot), model.h_dot(q, qdot, qddot)
        model_only.append((time.perf_counter_ns() - start) / STEPS_PER_REPETITION / 1e3)
    samples["(model terms alone: M, h, M_dot, h_dot)"] = model_only
    one_call = []
    for _ in range(repetitions):
        start = time.perf_counter_ns()
        for _ in range(STEPS_PER_REPETITION):
            model.dynamics_terms(q, qdot, qddot)
        one_call.append((time.perf_counter_ns() - start) / STEPS_PER_REPETITION / 1e3)
    samples["(model terms in one call: dynamics_terms)"] = one_call
    medians = report("n = 6, six_joint_arm.urdf through Pinocchio", samples)
    step, baseline = medians["Sofntsm, UrdfModel (Pinocchio)"], medians["baseline: plain numpy transcription"]
    verdict = "met" if step <= TARGET_N6_US else "MISSED"
    print(f"  target: median <= {TARGET_N6_US:.0f} us: {verdict} ({step:.2f} us); "
          f"step / baseline = {step / baseline:.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repetitions", type=int, default=300,
                        help=f"samples per candidate, each {STEPS_PER_REPETITION} steps")
    args = parser.parse_args()
    print(f"Python {sys.version.split()[0]}, numpy {np.__version__}; "
          f"{args.repetitions} repetitions x {STEPS_PER_REPETITION} steps per candidate; "
          f"load average {os.getloadavg()[0]:.2f}")
    bench_two_joints(args.repetitions)
    bench_six_joints(args.repetitions)


if __name__ == "__main__":
    main()
