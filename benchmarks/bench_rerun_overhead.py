"""What writing the Rerun trace (.rrd with blueprint, arm and events) adds to a direct run of the paper
scenario: as `sofntsm run` does it (whole commands), and in the same process (the library path).

    python benchmarks/bench_rerun_overhead.py [--scenario FILE] [--controller NAME] [--repeats R]

`sofntsm run` writes its trace.rrd from a child forked before the run, which imports rerun while the
run computes and writes the .rrd while the parent writes the CSV: the figure that counts for it is
the whole command with the default trace against `--rerun none`, interleaved, medians. Target: <= 10 %.

In the same process (what `sofntsm control`, real-time runs and viewer targets do): each repeat
times one direct run (run_direct: FMU set-up and the 5 s loop at 1 kHz), the run folder without a
trace (metrics.json, trace.csv, trace.npz), the same folder with trace.rrd (started before the CSV, finished
after it), and the .rrd written alone; the trace's share is the median of what it adds to the
folder, over the median direct run. The one-off `import rerun` is measured apart, in fresh
interpreters. Medians throughout: shared, noisy cores."""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from sofntsm.rerun_log import start_run_rrd, write_run_rrd
from sofntsm.run import run_direct, write_run_dir
from core.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def import_time_s(repeats: int = 5) -> float:
    """Median wall time of `import rerun` in a fresh interpreter, less that of an empty one."""
    def run(code: str) -> float:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True)
        return time.perf_counter() - start
    return statistics.median(run("import rerun") - run("pass") for _ in range(repeats))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "paper.toml")
    parser.add_argument("--controller", default="sofntsm")
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--cli-repeats", type=int, default=9)
    args = parser.parse_args()

    scenario = load_scenario(args.scenario)
    run_s, folder_s, folder_rrd_s, log_s, size = [], [], [], [], 0
    with tempfile.TemporaryDirectory() as folder:
        for k in range(args.repeats + 1):  # the first repeat warms up (imports, first-call costs) and is dropped
            start = time.perf_counter()
            run = run_direct(scenario, args.controller)
            ran = time.perf_counter()
            write_run_dir(run, Path(folder) / f"plain{k}")
            written = time.perf_counter()
            write_run_dir(run, Path(folder) / f"traced{k}", extra_writers=(start_run_rrd,))
            traced = time.perf_counter()
            path = write_run_rrd(run, Path(folder), f"alone{k}.rrd")
            logged = time.perf_counter()
            if k:
                run_s.append(ran - start)
                folder_s.append(written - ran)
                folder_rrd_s.append(traced - written)
                log_s.append(logged - traced)
                size = path.stat().st_size
    entities = len([name for name in run.result.trace.names() if name != "t"])
    run_median = statistics.median(run_s)
    added = statistics.median(b - a for a, b in zip(folder_s, folder_rrd_s))
    print(f"{scenario.name}, {args.controller}: {run.result.trace.length} periods, {entities} signals, "
          f"median of {args.repeats} repeats")
    print(f"  direct run                         {1e3 * run_median:8.1f} ms")
    print(f"  run folder without trace (csv, npz, json) {1e3 * statistics.median(folder_s):6.1f} ms")
    print(f"  run folder with trace.rrd          {1e3 * statistics.median(folder_rrd_s):8.1f} ms   "
          f"(the .rrd started before the CSV, finished after it)")
    print(f"  added by the trace in-process      {1e3 * added:8.1f} ms = {100 * added / run_median:.1f} % "
          f"of the direct run")
    print(f"  trace.rrd written alone            {1e3 * statistics.median(log_s):8.1f} ms = "
          f"{100 * statistics.median(log_s) / run_median:.1f} % ({size / 1e6:.1f} MB)")
    print(f"  import rerun, once per process     {1e3 * import_time_s():8.1f} ms   (fresh interpreter, not in the above)")

    # What a user sees: whole `sofntsm run` invocations, without a trace and with the default one
    # (written by the forked child).
    def cli_seconds(*extra: str) -> float:
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            subprocess.run([sys.executable, "-m", "sofntsm.cli", "run", str(args.scenario), "--bus", "direct",
                            "--controller", args.controller, "--out", out, *extra],
                           check=True, stdout=subprocess.DEVNULL)
            return time.perf_counter() - start

    plain, traced = [], []
    for _ in range(args.cli_repeats):  # interleaved, so drifts of the machine's load hit both alike
        plain.append(cli_seconds("--rerun", "none"))
        traced.append(cli_seconds())
    plain_median, traced_median = statistics.median(plain), statistics.median(traced)
    print(f"  `sofntsm run --bus direct`, whole command, median of {args.cli_repeats}:")
    print(f"    --rerun none                     {1e3 * plain_median:8.1f} ms")
    print(f"    with trace.rrd (default)         {1e3 * traced_median:8.1f} ms = "
          f"+{100 * (traced_median / plain_median - 1):.1f} % (target <= 10 %)")


if __name__ == "__main__":
    main()
