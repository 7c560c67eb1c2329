"""`sofntsm run` and `sofntsm compare`: a scenario in this process, over one of the transports of
`--bus`: direct (the plant FMU called in-process), virtual (the CiA 402 master and the virtual drives
over python-can's in-process bus) or INTERFACE:CHANNEL (the same two over that bus)."""

from __future__ import annotations

import argparse
import contextlib
from pathlib import Path

from sofntsm.cli_common import (DIRECT, EXIT_OK, EXIT_SAFE_STOP, VIRTUAL, check_outputs, check_run_length,
                                load_run_scenario, progress, report_run, tracing)


def run_imports(args: argparse.Namespace) -> None:
    """The modules a run or comparison imports, imported while the parser's are (cli_common's
    imports_uncollected: without the garbage collector, then frozen): imported later, during the
    set-up, they cost the collector's scans of all they create (some 20 ms of the main command)."""
    import core.scenario  # noqa: F401
    import sofntsm.run  # noqa: F401
    import sofntsm.trace_writer  # noqa: F401

    if args.bus != DIRECT:
        import bridge.multibus_inprocess  # noqa: F401  (bridge.inprocess, python-can)


def _execute(args: argparse.Namespace, scenario, controller: str, on_step, plant=None, can_log: Path | None = None):
    from sofntsm.run import run_direct, run_on_bus

    if args.bus == DIRECT:
        return run_direct(scenario, controller, plant=plant, on_step=on_step)
    spec = None if args.bus == VIRTUAL else args.bus  # None: a `virtual` channel of the run's own
    return run_on_bus(scenario, controller, args.drives, args.mode, can_log, spec=spec, on_step=on_step)


def _can_log_of(can_log: Path | None, controller: str, controllers: list[str]) -> Path | None:
    """A comparison's CAN log per controller (FILE-CONTROLLER.log), so that none overwrites another."""
    if can_log is None or len(controllers) == 1:
        return can_log
    return can_log.with_name(f"{can_log.stem}-{controller}{can_log.suffix}")


def run_command(args: argparse.Namespace) -> int:
    from sofntsm.run import write_bus_json, write_run_dir
    from sofntsm.trace_writer import trace_extra_writer, trace_writer

    scenario = load_run_scenario(args)
    controller = args.controller or scenario.controller
    out_dir = args.out or Path("runs") / scenario.name / controller
    check_outputs(args, out_dir)
    check_run_length(scenario, args, out_dir=out_dir)
    traced = tracing(args)
    with trace_writer(traced, args.rerun, args.mode) as background:
        bar, on_step = progress(scenario.n_steps, f"{scenario.name}/{controller}")
        with bar:
            run = _execute(args, scenario, controller, on_step, can_log=args.can_log)
        writers = (write_bus_json, trace_extra_writer(args.rerun, background)) if traced else (write_bus_json,)
        write_run_dir(run, out_dir, extra_writers=writers, force=args.force)
    return report_run("run", run, str(args.bus), out_dir)


def compare_command(args: argparse.Namespace) -> int:
    from core.metrics import format_table
    from sofntsm.cli_common import fail
    from sofntsm.outputs import staged_folder
    from sofntsm.paper_table import write_side_by_side
    from sofntsm.run import PAPER_CONTROLLERS, run_summary, write_bus_json, write_run_dir
    from sofntsm.table_marks import comparison_marks
    from sofntsm.trace_writer import trace_writer

    scenario = load_run_scenario(args)
    controllers = args.controllers or list(PAPER_CONTROLLERS)
    out_dir = args.out or Path("runs") / scenario.name / "compare"
    check_outputs(args, out_dir)
    check_run_length(scenario, args, traces=len(controllers), out_dir=out_dir)
    runs = {}
    traced = tracing(args)
    with trace_writer(traced, args.rerun, args.mode) as background:
        # the direct loop reuses one plant instance for all controllers; bus runs bring their own
        with scenario.plant.open() if args.bus == DIRECT else contextlib.nullcontext() as plant:
            for name in controllers:
                bar, on_step = progress(scenario.n_steps, f"{scenario.name}/{name}")
                with bar:
                    runs[name] = _execute(args, scenario, name, on_step, plant=plant,
                                          can_log=_can_log_of(args.can_log, name, controllers))
        marks = comparison_marks({name: run_summary(run) for name, run in runs.items()})
        measured = {name: run.metrics for name, run in runs.items() if run.metrics}
        table = format_table(measured, marks)
        # the whole comparison folder is staged and replaced at once, as a run folder is
        with staged_folder(out_dir, "sofntsm compare", args.force) as staging:
            to = args.rerun or staging / "compare.rrd"
            wait = background.send_comparison(runs, Path(to)) if background is not None else None
            for name, run in runs.items():
                write_run_dir(run, staging / name, extra_writers=(write_bus_json,))
            (staging / "table.txt").write_text(table + "\n")
            side_by_side = write_side_by_side(staging, measured, marks, scenario.duration_s, wanted=args.paper)
            if wait is not None:
                wait()
            elif traced:
                from sofntsm.rerun_log import write_comparison_rrd

                write_comparison_rrd(runs, to)
    print(f"{scenario.name}: {', '.join(controllers)} over {args.bus}, {scenario.duration_s:g} s (Table 4 layout)")
    print(table)
    if side_by_side:
        print(f"\n{side_by_side}")
    print(f"written: {out_dir}")
    stopped = {name: run.result.safe_stop for name, run in runs.items() if run.result.safe_stop}
    for name, reason in stopped.items():
        fail("compare", f"{name} ended in a safe stop: {reason}", EXIT_SAFE_STOP)
    return EXIT_SAFE_STOP if stopped else EXIT_OK
