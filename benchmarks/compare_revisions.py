"""The benchmarks of this tree next to those of an earlier revision, in one run on one machine.

    python benchmarks/compare_revisions.py REV [--rounds N] [BENCH.py ...]

REV (a commit, tag or branch) is checked out into a temporary git worktree; each benchmark script
(default: every benchmarks/bench_*.py that both revisions have) runs in the revision's own tree with
the same interpreter, alternating between the two for N rounds so that the machine's slow spells hit
both alike. Each output line with a time in it (us, ms or s; headers saying "median of" aside) is paired with the same line of the
other revision, and the median over the rounds of each is printed with their ratio (this tree /
REV: above 1 is slower). A script whose lines differ between the revisions is shown whole instead.
The worktree is removed at the end."""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TIME = re.compile(r"(\d+(?:\.\d+)?)\s*(us|µs|ms|s)\b")
TO_SECONDS = {"us": 1e-6, "µs": 1e-6, "ms": 1e-3, "s": 1.0}


def run_bench(tree: Path, script: str, timeout_s: float) -> list[str]:
    env = dict(os.environ, SOFNTSM_CACHE_DIR=str(tree / ".cache" / "sofntsm"), PYTHONPATH=str(tree))
    result = subprocess.run([sys.executable, str(tree / "benchmarks" / script)], cwd=tree, env=env,
                            capture_output=True, text=True, timeout=timeout_s)
    if result.returncode != 0:
        raise RuntimeError(f"{script} in {tree} failed ({result.returncode}):\n{result.stderr[-2000:]}")
    return result.stdout.splitlines()


def first_time_s(line: str) -> float | None:
    match = TIME.search(line)
    return float(match.group(1)) * TO_SECONDS[match.group(2)] if match else None


def label(line: str) -> str:
    """The line with its numbers blanked: what pairs it with the other revision's line."""
    return re.sub(r"\d+(?:\.\d+)?", "#", line).strip()


def compare(script: str, base: Path, rounds: int, timeout_s: float) -> None:
    outputs = {"base": [], "head": []}
    for _ in range(rounds):
        for name, tree in (("base", base), ("head", ROOT)):
            outputs[name].append(run_bench(tree, script, timeout_s))
    print(f"== {script} ({rounds} rounds, alternating)")
    base_lines, head_lines = outputs["base"][0], outputs["head"][0]
    if [label(line) for line in base_lines] != [label(line) for line in head_lines]:
        print("  (the output differs between the revisions; both shown, last round)")
        print("  base:\n    " + "\n    ".join(outputs["base"][-1]))
        print("  head:\n    " + "\n    ".join(outputs["head"][-1]))
        return
    for i, line in enumerate(head_lines):
        if first_time_s(line) is None or "median of" in line:  # a header: its times are settings
            continue
        base_s = statistics.median(first_time_s(run[i]) for run in outputs["base"])
        head_s = statistics.median(first_time_s(run[i]) for run in outputs["head"])
        print(f"  {line.strip()[:90]}\n    median: base {base_s * 1e3:.4g} ms, head {head_s * 1e3:.4g} ms, "
              f"head/base {head_s / base_s:.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rev")
    parser.add_argument("scripts", nargs="*")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--timeout", type=float, default=900.0, help="per benchmark run, s")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="sofntsm-bench-") as scratch:
        base = Path(scratch) / "base"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(base), args.rev], check=True)
        try:
            scripts = args.scripts or sorted(
                p.name for p in (ROOT / "benchmarks").glob("bench_*.py") if (base / "benchmarks" / p.name).exists())
            for script in scripts:
                compare(script, base, args.rounds, args.timeout)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], check=False)


if __name__ == "__main__":
    main()
