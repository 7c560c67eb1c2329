"""The README's main command, `sofntsm run scenarios/paper.toml` (lockstep over the virtual CAN bus,
CiA 402, the run folder with trace.rrd from a forked child), timed as a whole process, beside
baselines measured in the same run.

    python benchmarks/bench_main_command.py [--repeats R] [--scenario FILE] [--top N] [--against TREE]

Each round runs, in turn, fresh interpreters of: `python -c pass`, `python -c "import numpy"`, the
main command with `--rerun none` (no trace) and the main command itself, each into a new folder
of a temporary directory; medians of R rounds. For the two commands it also gives when their last
line of output arrived (what the user waits for) and what the process took after it (its exit).
Every run folder is checked complete (the README's files, the trace only with a trace). CPU: user +
system time of the process and the children it waited for (the trace writer), less moved by the
machine's load than the wall time.
Target (the speed issue): the main command <= 1.0 s. --against TREE adds the two commands of another
checkout to every round (before and after a change, in one run: e.g. `git archive REV | tar -x -C TREE`),
with its own FMU cache (TREE/.cache/sofntsm).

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


def interpreter_env(tree: Path, pycache: Path) -> dict[str, str]:
    """The environment of a command of `tree`: its code first on the path, bytecode cached, and its
    own FMU cache if it is another tree (its FMU sources may differ: one cache would be rebuilt by turns)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tree), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep),
               PYTHONPYCACHEPREFIX=str(pycache))
    if tree != ROOT:
        env["SOFNTSM_CACHE_DIR"] = str(tree / ".cache" / "sofntsm")
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def timed(argv: list[str], env: dict[str, str], cwd: Path = ROOT) -> tuple[float, float, float]:
    """(wall time of the whole process, when its last line of output came, both in s from its start;
    its CPU time in s, user + system, with that of the children it waited for: the trace writer)."""
    started = time.perf_counter()
    with subprocess.Popen(argv, env=env, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE) as process:
        last_line = started
        for _ in process.stdout:
            last_line = time.perf_counter()
        stderr = process.stderr.read()
        _, status, usage = os.wait4(process.pid, 0)
        ended = time.perf_counter()
        process.returncode = os.waitstatus_to_exitcode(status)
    if process.returncode != 0:
        raise SystemExit(f"{' '.join(argv)}: exit code {process.returncode}\n{stderr.decode(errors='replace')}")
    return ended - started, last_line - started, usage.ru_utime + usage.ru_stime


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
        result = subprocess.run([argv[0], "-X", "importtime", *argv[1:]], env=env, cwd=ROOT,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if result.returncode != 0:
            said = [line for line in result.stderr.splitlines() if not line.startswith("import time:")]
            raise SystemExit(f"{' '.join(argv)} under -X importtime: exit code {result.returncode}\n" + "\n".join(said))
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


class Variant:
    """One command timed in every round: argv (with {k}, the round, in its --out), in `tree`."""

    def __init__(self, argv: list[str], tree: Path, env: dict[str, str], files: set[str] | None = None):
        self.argv, self.tree, self.env, self.files = argv, tree, env, files

    def run(self, k: int) -> tuple[float, float, float]:
        argv = [part.format(k=k) for part in self.argv]
        times = timed(argv, self.env, self.tree)
        if self.files is not None:
            check_folder(Path(argv[argv.index("--out") + 1]), self.files)
        return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="scenarios/paper.toml", help="relative to the tree")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--top", type=int, default=15, help="packages in the import breakdown")
    parser.add_argument("--against", type=Path, metavar="TREE",
                        help="also time the two commands of another checkout (e.g. `git worktree add` of an "
                             "earlier revision) in the same rounds")
    args = parser.parse_args()
    print(f"load average at the start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")

    with tempfile.TemporaryDirectory(prefix="bench-main-") as temporary:
        out = Path(temporary)
        env = interpreter_env(ROOT, out / "pycache")
        python = sys.executable
        trees = {"": ROOT} | ({f" ({args.against})": args.against.resolve()} if args.against else {})
        variants = {"python -c pass": Variant([python, "-c", "pass"], ROOT, env),
                    "python -c 'import numpy'": Variant([python, "-c", "import numpy"], ROOT, env)}
        for suffix, tree in trees.items():
            command = [python, "-m", "sofntsm.cli", "run", args.scenario]
            tree_env = interpreter_env(tree, out / "pycache")
            untraced = command + ["--rerun", "none", "--out", str(out / f"none{len(suffix)}-{{k}}")]
            variants[f"main command, --rerun none{suffix}"] = Variant(untraced, tree, tree_env, RUN_FILES)
            variants[f"main command{suffix}"] = Variant(
                command + ["--out", str(out / f"main{len(suffix)}-{{k}}")], tree, tree_env, TRACED_FILES)
            timed(command + ["--out", str(out / f"warm-up{len(suffix)}")], tree_env, tree)  # bytecode, FMU, page cache
        wall, output, cpu = (collections.defaultdict(list) for _ in range(3))
        for k in range(args.repeats):
            for name, variant in variants.items():
                whole_s, last_line_s, cpu_s = variant.run(k)
                wall[name].append(whole_s)
                output[name].append(last_line_s)
                cpu[name].append(cpu_s)

        print(f"\n{args.scenario}, whole processes, median of {args.repeats} rounds (min-max):")
        width = max(map(len, variants))
        for name in variants:
            line = (f"  {name:{width}s} {statistics.median(wall[name]):6.3f} s  "
                    f"({min(wall[name]):.3f}-{max(wall[name]):.3f}), CPU {statistics.median(cpu[name]):.3f} s")
            if name.startswith("main"):
                last = statistics.median(output[name])
                exit_s = statistics.median(w - o for w, o in zip(wall[name], output[name]))
                line += f"; last output line at {last:.3f} s, exit after it {1e3 * exit_s:.0f} ms"
            print(line)
        for what, times in (("wall", wall), ("CPU", cpu)):
            median = {name: statistics.median(values) for name, values in times.items()}
            numpy_s, pass_s = median["python -c 'import numpy'"], median["python -c pass"]
            for suffix in trees:
                main_s, none_s = median[f"main command{suffix}"], median[f"main command, --rerun none{suffix}"]
                print(f"ratios of {what} times{suffix}: main command / import numpy {main_s / numpy_s:.2f}; "
                      f"/ --rerun none {main_s / none_s:.3f} (the trace adds {100 * (main_s / none_s - 1):+.1f} %); "
                      f"above an empty interpreter: {main_s - pass_s:.3f} s")
            if args.against:
                print(f"  this tree / {args.against}: main command {median['main command'] / main_s:.3f}, "
                      f"--rerun none {median['main command, --rerun none'] / none_s:.3f}")
        print(f"target: the main command <= 1.0 s whole process: "
              f"{'met' if statistics.median(wall['main command']) <= 1.0 else 'not met'}")
        import_breakdown([python, "-m", "sofntsm.cli", "run", args.scenario], out, env, args.top)
    print(f"load average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
