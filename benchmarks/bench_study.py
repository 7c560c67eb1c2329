"""Study throughput: points per second of the 5 s paper scenario (SOFNTSM, direct loop, no traces) on
the local process pool with 1 and W workers, and the overhead per point of Dask (a LocalCluster) and
Ray (a local Ray) against the local pool at W workers, all measured in the same run.

    python benchmarks/bench_study.py [--points N] [--workers W] [--repeats R]

Each engine runs the same N points (a grid over the payload m2). A cluster is started first
(study.engines.engine_session: a Dask LocalCluster, a local Ray), its start-up timed apart; its wall
time then counts from the submission of the first run to the last result, as the local pool's does
(whose start, a fork server and its workers, is inside it); both are printed, the overhead per point
once started and with the start-up spread over the N points. "steady" is the rate after the first
result; "outside the runs" is the workers' time (wall time x W) less the runs' own wall times, per
point: what the engine costs a point, less sensitive to the load than the wall times. The engines
take turns, R rounds, and every figure is the median over the rounds, so a load that comes and goes
hits all of them alike. Printed against the baseline of the same run: the local pool's scaling from
1 to W workers (the target is >= 1.7x at W = 2, which a shared or loaded machine cannot show) and
each cluster's overhead per point against the local pool at W workers (the target is <= 10 % at 5 s
points, once started), with the load average before and after. Run it on a quiet machine for
numbers to quote."""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import tempfile
import time
from pathlib import Path

from core.scenario import load_scenario
from sofntsm.study.engines import engine_session, run_jobs
from sofntsm.study.job import Job
from sofntsm.study.points import resolve_points
from sofntsm.study.sampling import study_points
from sofntsm.study.study_file import load_study

PAPER = Path(__file__).parents[1] / "scenarios" / "paper.toml"
SCALING_TARGET = 1.7  # local pool, 2 workers against 1
OVERHEAD_TARGET = 0.10  # a cluster's extra wall time per point, of the local pool's


def jobs_of(folder: Path, n_points: int) -> list[Job]:
    study_file = folder / "bench.toml"
    study_file.write_text(f'[study]\nscenario = "{PAPER}"\ncontrollers = ["sofntsm"]\n\n[[axes]]\n'
                          f'key = "plant.load_change.m2"\nlinspace = {{ start = 1.5, stop = 3.0, num = {n_points} }}\n')
    study = load_study(study_file)
    points = resolve_points(study, study_points(study), load_scenario(PAPER), folder / "points")
    return [Job(p.key("sofntsm"), str(p.scenario_file), "sofntsm", study.metrics) for p in points]


def timed(jobs: list[Job], engine: str, workers: int) -> tuple[float, float, float, float, float]:
    """(start-up s, wall time s once started, time to the first result s, s per point after it, the
    runs' own wall times summed s)."""
    started = time.perf_counter()
    with engine_session(engine, workers, None) as address:
        startup = time.perf_counter() - started
        started = time.perf_counter()
        first, busy = None, 0.0
        for _, result in run_jobs(jobs, engine, workers, address):
            assert result["error"] is None, result["error"]
            first = first or time.perf_counter() - started
            busy += result["wall_time_s"]
        total = time.perf_counter() - started
    return startup, total, first, (total - first) / (len(jobs) - 1), busy


def installed(engine: str) -> bool:
    module = {"dask": "distributed", "ray": "ray"}.get(engine)
    return module is None or importlib.util.find_spec(module) is not None


def load_text() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} CPUs"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=48, help=">= 2")
    parser.add_argument("--workers", type=int, default=2, help="of the W-worker pool and the clusters")
    parser.add_argument("--repeats", type=int, default=3, help="rounds; the figures are their medians")
    args = parser.parse_args()
    configs = [("local", 1), ("local", args.workers)]
    for engine in ("dask", "ray"):
        if installed(engine):
            configs.append((engine, args.workers))
        else:
            print(f"{engine}: not installed (extra study-{engine})")
    walls: dict[tuple[str, int], list[float]] = {config: [] for config in configs}
    steadies: dict[tuple[str, int], list[float]] = {config: [] for config in configs}
    firsts: dict[tuple[str, int], list[float]] = {config: [] for config in configs}
    startups: dict[tuple[str, int], list[float]] = {config: [] for config in configs}
    idles: dict[tuple[str, int], list[float]] = {config: [] for config in configs}
    with tempfile.TemporaryDirectory() as folder:
        jobs = jobs_of(Path(folder), args.points)
        print(f"{args.points} points of the 5 s paper scenario, {args.repeats} rounds; before: {load_text()}")
        for round_ in range(args.repeats):
            for config in configs:
                startup, wall, first, steady, busy = timed(jobs, *config)
                idles[config].append((wall * config[1] - busy) / args.points)
                startups[config].append(startup)
                walls[config].append(wall)
                firsts[config].append(first)
                steadies[config].append(steady)
                print(f"  round {round_ + 1} {config[0]:5s} {config[1]} worker(s): {wall:6.2f} s"
                      + (f" after a start-up of {startup:.2f} s" if config[0] != "local" else ""), flush=True)
    print(f"after: {load_text()}")

    wall = {config: statistics.median(values) for config, values in walls.items()}
    steady = {config: statistics.median(values) for config, values in steadies.items()}
    startup = {config: statistics.median(values) for config, values in startups.items()}
    idle = {config: statistics.median(values) for config, values in idles.items()}
    for config in configs:
        print(f"{config[0]:5s} {config[1]} worker(s): {args.points / wall[config]:6.2f} points/s "
              f"(median of {min(walls[config]):.2f}-{max(walls[config]):.2f} s), "
              f"first result after {statistics.median(firsts[config]):.2f} s, steady {1 / steady[config]:6.2f} points/s"
              + (f", start-up {startup[config]:.2f} s" if config[0] != "local" else "")
              + f"; {idle[config] * 1e3:.0f} ms a point outside the runs")
    base, pool = ("local", 1), ("local", args.workers)
    scaling = wall[base] / wall[pool]
    verdict = "meets" if scaling >= SCALING_TARGET else "does not meet"
    print(f"scaling local 1 -> {args.workers} workers: {scaling:.2f}x ({verdict} {SCALING_TARGET}x), "
          f"steady {steady[base] / steady[pool]:.2f}x")
    for config in configs[2:]:
        extra = (wall[config] - wall[pool]) / args.points
        share = wall[config] / wall[pool] - 1
        with_startup = (wall[config] + startup[config]) / wall[pool] - 1
        steady_share = steady[config] / steady[pool] - 1
        verdict = "meets" if share <= OVERHEAD_TARGET else "does not meet"
        print(f"{config[0]:5s} against local at {args.workers}, once started: {extra * 1e3:+.0f} ms per point, "
              f"{share:+.1%} ({verdict} <= {OVERHEAD_TARGET:.0%}), steady {steady_share:+.1%}; with its start-up "
              f"of {startup[config]:.2f} s: {with_startup:+.1%} "
              f"({(wall[config] + startup[config] - wall[pool]) / args.points * 1e3:+.0f} ms per point)")

if __name__ == "__main__":
    main()
