"""The README's main command, `sofntsm run scenarios/paper.toml` (lockstep over the virtual CAN bus,
CiA 402, the run folder with trace.rrd from a forked child), timed as a whole process, beside
baselines measured in the same run.

    python benchmarks/bench_main_command.py [--repeats R] [--scenario FILE] [--top N]

Each round runs, in turn, fresh interpreters of: `python -c pass`, `python -c "import numpy"`, the
main command with `--rerun none` (no trace) and the main command itself, each into a new folder
of a temporary directory; medians of R rounds. For the two commands it also gives when their last
line of output arrived (what the user waits for) and what the process took after it (its exit).
Every run folder is checked complete (the README's files, the trace only with a trace).
Target (the speed issue): the main command <= 1.0 s.

The interpreters get PYTHONPATH = this tree (so this tree's code runs, not the venv's editable
install) and their bytecode cached in a temporary PYTHONPYCACHEPREFIX, as an installed project has
its .pyc files even where PYTHONDONTWRITEBYTECODE is set; a first, untimed run warms it (and builds
the plant FMU into SOFNTSM_CACHE_DIR if it is not there).

Then one more run of each command under `python -X importtime`: the main process's imports (from
the `--rerun none` run) by top-level package, the N largest, and what the forked trace writer
imports besides (the modules only the traced run has), which overlaps the run in the child.
Medians, not means: shared, noisy cores (the load average is printed)."""

from __future__ import annotations

import argparse
import collections
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUN_FILES = {".sofntsm-run", "metrics.json", "trace.csv", "trace.npz", "bus.json"}  # README: a run folder
TRACED_FILES = RUN_FILES | {"trace.rrd"}


def interpreter_env(pycache: Path) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep),
               PYTHONPYCACHEPREFIX=str(pycache))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def timed(argv: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(wall time of the whole process, when its last line of output came), both in s from the start."""
    started = time.perf_counter()
    with subprocess.Popen(argv, env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE) as process:
        last_line = started
        for _ in process.stdout:
            last_line = time.perf_counter()
        stderr = process.stderr.read()
        code = process.wait()
    ended = time.perf_counter()
    if code != 0:
        raise SystemExit(f"{' '.join(argv)}: exit code {code}\n{stderr.decode(errors='replace')}")
    return ended - started, last_line - started


def check_folder(folder: Path, expected: set[str]) -> None:
    found = {path.name for path in folder.iterdir()}
    if found != expected:
        raise SystemExit(f"{folder}: holds {sorted(found)}, expected {sorted(expected)}")


def import_rows(stderr: str) -> list[tuple[int, str, int, int]]:
    """`-X importtime` lines as (depth, module, self us, cumulative us), in the order printed."""
    rows = []
    for line in stderr.splitlines():
        if not line.startswith("import time:") or "self [us]" in line:
            continue
        self_us, cumulative_us, name = line[len("import time:"):].split("|")
        rows.append(((len(name) - len(name.lstrip(" ")) - 1) // 2, name.strip(), int(self_us), int(cumulative_us)))
    return rows


def by_package(rows) -> collections.Counter:
    totals = collections.Counter()
    for _, name, self_us, _ in rows:
        totals[name.split(".")[0]] += self_us
    return totals


def import_breakdown(command: list[str], out: Path, env: dict[str, str], top: int) -> None:
    def imports(argv: list[str]) -> list[tuple[int, str, int, int]]:
        result = subprocess.run([argv[0], "-X", "importtime", *argv[1:]], env=env, cwd=ROOT, check=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        return import_rows(result.stderr)

    parent = imports(command + ["--rerun", "none", "--out", str(out / "imports-none")])
    traced = imports(command + ["--out", str(out / "imports-traced")])
    total_ms = sum(row[2] for row in parent) / 1e3
    print(f"\nimports of the main process (`--rerun none`, -X importtime): {len(parent)} modules, {total_ms:.0f} ms "
          f"(self times; importtime's own cost included)")
    for package, self_us in by_package(parent).most_common(top):
        print(f"  {self_us / 1e3:7.1f} ms  {package}")
    print("  imported at the top level, in this order (cumulative, >= 5 ms):")
    for depth, name, _, cumulative_us in parent:
        if depth == 0 and cumulative_us >= 5000:
            print(f"  {cumulative_us / 1e3:7.1f} ms  {name}")
    in_parent = {row[1] for row in parent}
    child_only = [row for row in traced if row[1] not in in_parent]
    child_ms = sum(row[2] for row in child_only) / 1e3
    print(f"imported besides by the forked trace writer (modules the traced run has, the untraced one not): "
          f"{len(child_only)} modules, {child_ms:.0f} ms, overlapping the run")
    for package, self_us in by_package(child_only).most_common(min(top, 6)):
        print(f"  {self_us / 1e3:7.1f} ms  {package}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "paper.toml")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--top", type=int, default=15, help="packages in the import breakdown")
    args = parser.parse_args()
    print(f"load average at the start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")

    with tempfile.TemporaryDirectory(prefix="bench-main-") as temporary:
        out = Path(temporary)
        env = interpreter_env(out / "pycache")
        command = [sys.executable, "-m", "sofntsm.cli", "run", str(args.scenario)]
        variants = {
            "python -c pass": lambda k: ([sys.executable, "-c", "pass"], None),
            "python -c 'import numpy'": lambda k: ([sys.executable, "-c", "import numpy"], None),
            "main command, --rerun none": lambda k: (command + ["--rerun", "none", "--out", str(out / f"none{k}")],
                                                     (out / f"none{k}", RUN_FILES)),
            "main command": lambda k: (command + ["--out", str(out / f"main{k}")], (out / f"main{k}", TRACED_FILES)),
        }
        timed(command + ["--out", str(out / "warm-up")], env)  # bytecode, FMU cache, page cache
        wall, output = collections.defaultdict(list), collections.defaultdict(list)
        for k in range(args.repeats):
            for name, make in variants.items():
                argv, check = make(k)
                whole_s, last_line_s = timed(argv, env)
                wall[name].append(whole_s)
                output[name].append(last_line_s)
                if check is not None:
                    check_folder(*check)

        print(f"\n{args.scenario.name}, whole processes, median of {args.repeats} rounds (min-max):")
        for name in variants:
            line = f"  {name:28s} {statistics.median(wall[name]):6.3f} s  ({min(wall[name]):.3f}-{max(wall[name]):.3f})"
            if name.startswith("main"):
                last = statistics.median(output[name])
                exit_s = statistics.median(w - o for w, o in zip(wall[name], output[name]))
                line += f"   last output line at {last:.3f} s, exit after it {1e3 * exit_s:.0f} ms"
            print(line)
        median = {name: statistics.median(times) for name, times in wall.items()}
        main_s, none_s = median["main command"], median["main command, --rerun none"]
        numpy_s, pass_s = median["python -c 'import numpy'"], median["python -c pass"]
        print(f"ratios: main command / import numpy {main_s / numpy_s:.2f}; / --rerun none {main_s / none_s:.3f} "
              f"(the trace adds {100 * (main_s / none_s - 1):+.1f} %); above an empty interpreter: "
              f"{main_s - pass_s:.3f} s; target <= 1.0 s: {'met' if main_s <= 1.0 else 'not met'}")
        import_breakdown(command, out, env, args.top)
    print(f"load average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
