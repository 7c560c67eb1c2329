"""A run's memory against its duration: the paper scenario (SOFNTSM, 1 kHz, direct loop) run for D
and for 2D simulated seconds, each in a process of its own, peak RSS and tracemalloc's peak of each
phase of the run (the loop, its metrics, writing its trace.csv and trace.npz). What a run adds per
simulated second should be its trace's bytes per second and nothing else; from it, the projection
of a 1 h run at 1 kHz, against 1 GB.

    python benchmarks/bench_memory.py [--duration D]

(The child processes are this script with --child.)"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper.toml"
HOUR_S, BUDGET_BYTES = 3600.0, 1e9
MARGIN = 0.05  # of the trace's bytes per second, over which the growth counts as more than the trace


def _rss_bytes() -> int:
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def child(duration_s: float, traced: bool) -> None:
    """One run in phases (as sofntsm.run.run_direct and write_run_dir do them), the peak of each:
    the loop, the metrics from its trace, writing trace.csv and trace.npz."""
    sys.path.insert(0, str(ROOT))
    import numpy as np

    from core.hardware import DirectHardware
    from core.loop import GridReference, run_loop
    from core.metrics import trace_metrics
    from core.scenario import load_scenario
    from plant_fmu.plant import PlantFmu
    from sofntsm.run import configure_plant, make_controller, run_direct

    scenario = load_scenario(PAPER).with_duration(duration_s)
    peaks = {}

    def peak(phase: str) -> None:
        if traced:
            peaks[phase] = tracemalloc.get_traced_memory()[1]
            tracemalloc.reset_peak()
        else:
            peaks[phase] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # the peak so far

    with PlantFmu() as plant:
        run_direct(scenario.with_duration(0.01), "sofntsm", plant=plant)  # everything imported and warm
        configure_plant(plant, scenario)
        before = _rss_bytes()
        if traced:
            tracemalloc.start()
        n, dt = scenario.n_steps, scenario.period_s
        reference = GridReference(scenario.reference, 0.0, dt, n)
        limit = np.array(scenario.torque_limit_nm) if scenario.torque_limit_nm else None
        hardware = DirectHardware(plant, dt, scenario.measurement(), limit, scenario.actuation)
        trace = run_loop(make_controller(scenario, "sofntsm", reference), hardware, reference, dt, n).trace
        peak("loop")
        trace_metrics(trace)
        peak("metrics")
        with tempfile.TemporaryDirectory() as folder:
            trace.write_csv(Path(folder) / "trace.csv")
            trace.write_npz(Path(folder) / "trace.npz")
        peak("writing")
    print(json.dumps({"before": before, **peaks, "trace_bytes": trace.nbytes, "periods": trace.length}))


def measure(duration_s: float, traced: bool) -> dict:
    command = [sys.executable, __file__, "--child", str(duration_s)] + (["--traced"] if traced else [])
    done = subprocess.run(command, capture_output=True, text=True, check=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    return json.loads(done.stdout.splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="D (s); the second run lasts 2D")
    parser.add_argument("--child", type=float, help=argparse.SUPPRESS)
    parser.add_argument("--traced", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        child(args.child, args.traced)
        return
    d = args.duration
    print(f"paper scenario, SOFNTSM, 1 kHz, direct loop: {d:g} s against {2 * d:g} s, load average {os.getloadavg()[0]:.2f}")
    short_rss, long_rss = measure(d, False), measure(2 * d, False)
    short_py, long_py = measure(d, True), measure(2 * d, True)
    trace_per_s = (long_rss["trace_bytes"] - short_rss["trace_bytes"]) / d
    per_period = long_rss["trace_bytes"] / long_rss["periods"]
    print(f"  trace: {per_period:.0f} bytes per period, {trace_per_s / 1e6:.3f} MB per simulated second")
    verdicts = []
    for what, short, long in (("peak RSS", short_rss, long_rss), ("tracemalloc peak", short_py, long_py)):
        for phase, label in (("loop", "the loop"), ("metrics", "+ its metrics"), ("writing", "+ trace.csv, .npz")):
            growth_per_s = (long[phase] - short[phase]) / d
            fits = abs(growth_per_s - trace_per_s) <= MARGIN * trace_per_s
            verdicts.append((what, label, fits))
            print(f"  {what + ', ' + label:36s} {short[phase] / 1e6:8.1f} MB at {d:g} s, {long[phase] / 1e6:8.1f} MB "
                  f"at {2 * d:g} s: {growth_per_s / 1e6:.3f} MB/s, {growth_per_s / trace_per_s:.3f} x the trace's "
                  f"({'within' if fits else 'OUTSIDE'} {MARGIN:.0%})")
    hour_peak = max(long_rss[phase] for phase in ("loop", "metrics", "writing"))
    hour_peak += (hour_peak - max(short_rss[phase] for phase in ("loop", "metrics", "writing"))) / d * (HOUR_S - 2 * d)
    hour_trace = per_period * HOUR_S * 1000
    print(f"  1 h at 1 kHz, projected: peak RSS {hour_peak / 1e9:.2f} GB (the trace alone {hour_trace / 1e9:.2f} GB, "
          f"the process before the run {long_rss['before'] / 1e6:.0f} MB) against {BUDGET_BYTES / 1e9:g} GB: "
          f"{'fits' if hour_peak <= BUDGET_BYTES else 'DOES NOT FIT'}")
    outside = [f"{what}, {label}" for what, label, fits in verdicts if not fits]
    print(f"  growth beyond the trace's: {'none, within the margin' if not outside else 'in ' + '; '.join(outside)}")


if __name__ == "__main__":
    main()
