"""`sofntsm sweep STUDY.toml`: the study subcommand, registered on the main parser by register()."""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable
from pathlib import Path

from sofntsm.cli_common import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_OK, fail
from sofntsm.study.engines import ENGINES


def register(commands) -> None:
    sweep = commands.add_parser("sweep", help="run a study: sweeps, Monte Carlo, gain grids (a study file)")
    sweep.add_argument("study", type=Path, help="study file (TOML)")
    sweep.add_argument("--engine", choices=ENGINES, default="local",
                       help="local: a process pool (default); dask or ray: a cluster (extras study-dask, study-ray)")
    sweep.add_argument("--address", help="dask: the scheduler's address; ray: the cluster's (default: start a "
                                         "local cluster on loopback)")
    sweep.add_argument("--workers", type=_positive, default=os.cpu_count() or 1,
                       help="worker processes of the local pool or cluster (default: the CPU count)")
    sweep.add_argument("--out", type=Path, help="output folder (default: runs/studies/STUDY_NAME)")
    sweep.add_argument("--resume", action="store_true", help="go on with the runs an interrupted study left")
    sweep.add_argument("--keep-traces", type=_count, default=0, metavar="N",
                       help="re-run the N worst runs (failed first, then by the first metric) with their Rerun "
                            "traces into OUT/traces/KEY.rrd, listed in the summary")
    sweep.set_defaults(handler=_sweep)

    tune = commands.add_parser("tune", help="multi-objective tuning of one controller over a study's ranges (Optuna)")
    tune.add_argument("study", type=Path, help="study file (TOML): uniform or log_uniform axes, one controller")
    tune.add_argument("--trials", type=_positive, default=32, help="trials (default 32)")
    tune.add_argument("--workers", type=_positive, default=os.cpu_count() or 1,
                      help="trials run at once on the local pool (default: the CPU count)")
    tune.add_argument("--engine", choices=ENGINES, default="local", help="where the trials run, as for sweep")
    tune.add_argument("--address", help="dask: the scheduler's address; ray: the cluster's (default: a local cluster)")
    tune.add_argument("--out", type=Path, help="output folder (default: runs/tune/STUDY_NAME)")
    tune.add_argument("--resume", action="store_true",
                      help="go on with the tuning in OUT/optuna.journal up to --trials in all")
    tune.set_defaults(handler=_tune)


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _count(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _failing(command: str, work: Callable[[], int]) -> int:
    """work(), a bad study or scenario file as exit 2 and an engine that cannot be had as exit 1."""
    from core.spec import InputFileError
    from sofntsm.study.engines import EngineUnavailable

    try:
        return work()
    except InputFileError as error:
        return fail(command, str(error), EXIT_BAD_INPUT)
    except EngineUnavailable as error:
        return fail(command, str(error), EXIT_FAILURE)


def _sweep(args: argparse.Namespace) -> int:
    return _failing("sweep", lambda: _report_sweep(args))


def _report_sweep(args: argparse.Namespace) -> int:
    from sofntsm.study.sweep import sweep

    outcome = sweep(args.study, args.engine, args.workers, args.address, args.out, args.resume,
                    keep_traces=args.keep_traces)
    kept = f", {outcome.runs - outcome.ran} kept from before" if outcome.runs > outcome.ran else ""
    print(f"{args.study}: {outcome.runs} runs ({outcome.ran} on {args.engine}{kept}), {outcome.failures} failed")
    if outcome.summary_path is not None:
        print(outcome.summary_path.read_text())
    print(f"written: {outcome.out_dir}")
    return EXIT_OK


def _tune(args: argparse.Namespace) -> int:
    return _failing("tune", lambda: _report_tune(args))


def _report_tune(args: argparse.Namespace) -> int:
    from sofntsm.study.tune import tune

    outcome = tune(args.study, args.trials, args.workers, args.out, args.engine, args.address, args.resume)
    kept = outcome.trials.num_rows - outcome.ran
    print(f"{args.study}: {outcome.trials.num_rows} trials ({outcome.ran} on {args.engine}"
          f"{f', {kept} kept from before' if kept else ''})")
    print((outcome.out_dir / "pareto.md").read_text())
    print(f"written: {outcome.out_dir}")
    return EXIT_OK
