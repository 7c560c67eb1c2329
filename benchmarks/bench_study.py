"""Study throughput: points per second of the 5 s paper scenario (SOFNTSM, direct loop, no traces) on
the local process pool with 1 and 2 workers, and the overhead per point of Dask (a LocalCluster) and
Ray (a local Ray) against the local pool at the same worker count.

    python benchmarks/bench_study.py [--points N] [--workers W]

Each engine runs the same N points (a grid over the payload m2); its wall time counts from the
submission of the first run to the last result, the cluster's start and end included, and the time
to its first result is given apart (mostly start-up), and the rate after it. One pass per engine:
run it on a quiet machine."""

from __future__ import annotations

import argparse
import importlib.util
import os
import tempfile
import time
from pathlib import Path

from core.scenario import load_scenario
from sofntsm.study.engines import run_jobs
from sofntsm.study.job import Job
from sofntsm.study.points import resolve_points
from sofntsm.study.sampling import study_points
from sofntsm.study.study_file import load_study

PAPER = Path(__file__).parents[1] / "scenarios" / "paper.toml"


def jobs_of(folder: Path, n_points: int) -> list[Job]:
    study_file = folder / "bench.toml"
    study_file.write_text(f'[study]\nscenario = "{PAPER}"\ncontrollers = ["sofntsm"]\n\n[[axes]]\n'
                          f'key = "plant.load_change.m2"\nlinspace = {{ start = 1.5, stop = 3.0, num = {n_points} }}\n')
    study = load_study(study_file)
    points = resolve_points(study, study_points(study), load_scenario(PAPER), folder / "points")
    return [Job(p.key("sofntsm"), str(p.scenario_file), "sofntsm", study.metrics) for p in points]


def timed(jobs: list[Job], engine: str, workers: int) -> tuple[float, float]:
    """(wall time s, time to the first result s)."""
    started = time.perf_counter()
    first = None
    for _, result in run_jobs(jobs, engine, workers):
        assert result["error"] is None, result["error"]
        first = first or time.perf_counter() - started
    return time.perf_counter() - started, first


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=24, help=">= 2")
    parser.add_argument("--workers", type=int, default=2, help="of the 2-worker pool and the clusters")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        jobs = jobs_of(Path(folder), args.points)
        print(f"{args.points} points of the 5 s paper scenario, load average {os.getloadavg()[0]:.1f}")
        wall, steady = {}, {}
        for engine, workers in (("local", 1), ("local", args.workers), ("dask", args.workers), ("ray", args.workers)):
            module = {"dask": "distributed", "ray": "ray"}.get(engine)
            if module and importlib.util.find_spec(module) is None:
                print(f"{engine:6s} not installed (extra study-{engine})")
                continue
            total, first = timed(jobs, engine, workers)
            wall[engine, workers] = total
            steady[engine, workers] = (total - first) / (args.points - 1)  # s per point after the first result
            line = (f"{engine:6s} {workers} worker(s): {total:6.2f} s, {args.points / total:5.2f} points/s, "
                    f"first result after {first:.2f} s, then {1 / steady[engine, workers]:5.2f} points/s")
            if engine != "local" and ("local", workers) in wall:
                extra = (total - wall["local", workers]) / args.points
                extra_steady = steady[engine, workers] - steady["local", workers]
                line += (f"; against the local pool {extra * 1e3:+.0f} ms per point, "
                         f"{extra_steady * 1e3:+.0f} ms once started")
            print(line)


if __name__ == "__main__":
    main()
