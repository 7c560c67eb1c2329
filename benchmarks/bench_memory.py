"""A whole `sofntsm run` command's memory against the run's duration: the paper scenario (SOFNTSM,
1 kHz) run end to end (loop, metrics, trace.csv, trace.npz and the .rrd written by the forked
child), its processes' peaks read from /proc while it runs: the parent's and the .rrd child's peak
resident set (VmHWM: every kind of page), and the peaks of its parts, RssAnon (the process's own
memory) and RssFile (pages of mapped files: the libraries, a spilled trace's file if mapped).

    python benchmarks/bench_memory.py [--durations S ...] [--bus direct|virtual] [--budget-mb MB]

A 1 h run (--durations 3600) takes minutes. --budget-mb sets the trace's memory budget (core.trace:
above it the trace spills to disk; default the module's): 0 spills every run, a huge one none. The peaks
are sampled every SAMPLE_S; VmHWM is the kernel's own peak, read up to the process's last SAMPLE_S."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper.toml"
BUDGET_BYTES = 1e9
SAMPLE_S = 0.2
FIELDS = ("VmHWM", "RssAnon", "RssFile")

# the CLI as `python -m sofntsm.cli` runs it (main() of its own process), the budget raised if asked
COMMAND = """
import sys
budget = sys.argv.pop(1)
if budget != "default":
    import core.trace
    core.trace.TRACE_MEMORY_BUDGET_BYTES = int(float(budget) * 1024**2)
from sofntsm.cli import main
main()
"""


def _status(pid: int) -> dict[str, int] | None:
    """The FIELDS of /proc/PID/status in bytes; None once the process is gone."""
    try:
        with open(f"/proc/{pid}/status") as status:
            lines = status.read().splitlines()
    except OSError:
        return None
    values = {line.split(":")[0]: int(line.split()[1]) * 1024 for line in lines if line.startswith(FIELDS)}
    return values if len(values) == len(FIELDS) else None


def _children(pid: int) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as children:
            return [int(child) for child in children.read().split()]
    except OSError:
        return []


def measure(duration_s: float, bus: str, budget_mb: float | None) -> dict:
    """One command, sampled: {"parent": peaks, "child": peaks (the .rrd writer), "wall_s", "files"}."""
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "run"
        command = [sys.executable, "-c", COMMAND, "default" if budget_mb is None else str(budget_mb), "run", str(PAPER),
                   "--bus", bus, "--duration", str(duration_s), "--out", str(out)]
        started = time.perf_counter()
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                   env={**os.environ, "PYTHONPATH": str(ROOT)}, cwd=ROOT)
        peaks: dict[str, dict[str, int]] = {"parent": dict.fromkeys(FIELDS, 0), "child": dict.fromkeys(FIELDS, 0)}
        while process.poll() is None:
            for role, pids in (("parent", [process.pid]), ("child", _children(process.pid))):
                for pid in pids:
                    status = _status(pid)
                    if status is not None:
                        peaks[role] = {field: max(peaks[role][field], status[field]) for field in FIELDS}
            time.sleep(SAMPLE_S)
        wall_s = time.perf_counter() - started
        if process.returncode != 0:
            raise SystemExit(f"the run failed ({process.returncode}): {process.stderr.read()}")
        files = {entry.name: entry.stat().st_size for entry in out.iterdir() if not entry.name.startswith(".")}
    return {**peaks, "wall_s": wall_s, "files": files}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--durations", type=float, nargs="+", default=[60.0, 600.0], help="simulated s")
    parser.add_argument("--bus", default="direct", help="direct or virtual (lockstep)")
    parser.add_argument("--budget-mb", type=float, help="the trace's memory budget (MiB)")
    args = parser.parse_args()
    from core.trace import TRACE_MEMORY_BUDGET_BYTES

    budget_mb = TRACE_MEMORY_BUDGET_BYTES / 1024**2 if args.budget_mb is None else args.budget_mb
    how = f"the trace spilled above {budget_mb:g} MiB"
    print(f"sofntsm run paper.toml --bus {args.bus} (SOFNTSM, 1 kHz), {how}; load average {os.getloadavg()[0]:.2f}")
    print(f"  {'duration':>9s} {'wall':>7s}  {'parent: peak RSS, RssAnon, RssFile':>36s}  "
          f"{'.rrd child: peak RSS, RssAnon, RssFile':>39s}  outputs")
    for duration_s in args.durations:
        run = measure(duration_s, args.bus, args.budget_mb)
        cells = "  ".join(" ".join(f"{run[role][field] / 1e6:9.0f} MB"[-11:] for field in FIELDS)
                          for role in ("parent", "child"))
        total = run["parent"]["VmHWM"] + run["child"]["VmHWM"]
        files = ", ".join(f"{name} {size / 1e6:.0f} MB" for name, size in sorted(run["files"].items()))
        print(f"  {duration_s:8.0f}s {run['wall_s']:6.0f}s  {cells}  {files}")
        print(f"  {'':17s} parent + child peaks {total / 1e9:.2f} GB: "
              f"{'fits' if total <= BUDGET_BYTES else 'DOES NOT FIT'} in {BUDGET_BYTES / 1e9:g} GB")


if __name__ == "__main__":
    main()
