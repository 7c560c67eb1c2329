"""sofntsm: adaptive SOFNTSM control of robot arms against an FMU plant, over CAN or direct."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
from pathlib import Path

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT, EXIT_SAFE_STOP = 0, 1, 2, 3
EXIT_INTERRUPTED = 130  # Ctrl-C or SIGTERM: 128 + SIGINT, as shells report an interrupted command
METRIC_LABELS = (("iae", "IAE (rad s)"), ("itae", "ITAE (rad s^2)"), ("isv", "ISV (N^2 m^2 s)"),
                 ("peak_torque_nm", "peak |tau| (N m)"), ("final_error_rad", "final |e| (rad)"),
                 ("chattering_nm_per_s", "chattering (N m/s)"))


def _fail(command: str, message: str, code: int) -> int:
    print(f"sofntsm {command}: {message}", file=sys.stderr)
    return code


def _fmu_build(args: argparse.Namespace) -> int:
    from plant_fmu.build import FmuBuildError, build_fmu

    try:
        path = build_fmu(args.fmi, args.output, force=args.force)
    except FmuBuildError as error:
        return _fail("fmu build", str(error), EXIT_FAILURE)
    print(path)
    return EXIT_OK


def _load(args: argparse.Namespace):
    from core.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if getattr(args, "duration", None) is not None:
        scenario = scenario.with_duration(args.duration)
    return scenario


def _progress(total: int, label: str):
    """A progress bar on an interactive terminal; nothing otherwise (CI logs stay clean)."""
    from tqdm import tqdm

    bar = tqdm(total=total, desc=label, unit="step", unit_scale=True, disable=None, leave=False,
               mininterval=0.25)
    update_every = max(1, total // 200)

    def on_step(k: int) -> None:
        if (k + 1) % update_every == 0:
            bar.update(update_every)

    return bar, on_step


def format_run_metrics(metrics: dict) -> str:
    n_joints = len(next(iter(metrics.values())))
    lines = [f"{'':20s}" + "".join(f"{'joint ' + str(j):>14s}" for j in range(1, n_joints + 1))]
    for key, label in METRIC_LABELS:
        if key in metrics:
            lines.append(f"{label:20s}" + "".join(f"{metrics[key][f'joint{j}']:14.6g}" for j in range(1, n_joints + 1)))
    return "\n".join(lines)


def _rerun_available() -> bool:
    import importlib.util

    if importlib.util.find_spec("rerun") is None:
        print("sofntsm: Rerun traces need rerun-sdk: pip install 'sofntsm-hil[rerun]'; writing none", file=sys.stderr)
        return False
    return True


def _execute(args: argparse.Namespace, scenario, controller: str, on_step, plant=None):
    """One run over the chosen transport: `direct` (the FMU in-process) or `virtual` (the CiA 402
    exchange over python-can's in-process bus)."""
    from sofntsm.run import run_direct, run_on_virtual_bus

    if args.bus == "direct":
        return run_direct(scenario, controller, plant=plant, on_step=on_step)
    return run_on_virtual_bus(scenario, controller, args.drives, args.mode, args.can_log, on_step=on_step)


def _run(args: argparse.Namespace) -> int:
    from sofntsm.run import run_summary, write_bus_json, write_run_dir
    from sofntsm.trace_writer import trace_extra_writer, trace_writer

    scenario = _load(args)
    controller = args.controller or scenario.controller
    out_dir = args.out or Path("runs") / scenario.name / controller
    traced = args.rerun != "none" and _rerun_available()
    with trace_writer(traced, args.rerun, args.mode) as background:
        bar, on_step = _progress(scenario.n_steps, f"{scenario.name}/{controller}")
        with bar:
            run = _execute(args, scenario, controller, on_step)
        writers = (write_bus_json, trace_extra_writer(args.rerun, background)) if traced else (write_bus_json,)
        write_run_dir(run, out_dir, extra_writers=writers)
    summary = run_summary(run)
    print(f"{scenario.name}: {controller} over {args.bus}, {summary['duration_s']:g} s simulated in "
          f"{run.wall_time_s:.2f} s ({run.real_time_factor:.1f}x real time)")
    if summary["metrics"]:
        print(format_run_metrics(summary["metrics"]))
    for event in run.result.events:
        print(f"  t = {event.t_s:.3f} s: {event.text}")
    if run.bus_report:
        from bridge.master import format_report

        print(format_report(run.bus_report))
    print(f"written: {out_dir}")
    if run.result.safe_stop:
        return _fail("run", f"safe stop: {run.result.safe_stop}", EXIT_SAFE_STOP)
    return EXIT_OK


def _compare(args: argparse.Namespace) -> int:
    from plant_fmu.plant import PlantFmu
    from core.metrics import format_table
    from sofntsm.run import PAPER_CONTROLLERS, write_bus_json, write_run_dir
    from sofntsm.trace_writer import trace_writer

    scenario = _load(args)
    controllers = args.controllers or list(PAPER_CONTROLLERS)
    out_dir = args.out or Path("runs") / scenario.name / "compare"
    runs = {}
    traced = args.rerun != "none" and _rerun_available()
    with trace_writer(traced, args.rerun, args.mode) as background:
        # the direct loop reuses one plant instance for all controllers; bus runs bring their own
        with PlantFmu() if args.bus == "direct" else contextlib.nullcontext() as plant:
            for name in controllers:
                bar, on_step = _progress(scenario.n_steps, f"{scenario.name}/{name}")
                with bar:
                    runs[name] = _execute(args, scenario, name, on_step, plant=plant)
        to = args.rerun or out_dir / "compare.rrd"
        wait = background.send_comparison(runs, Path(to)) if background is not None else None
        for name, run in runs.items():
            write_run_dir(run, out_dir / name, extra_writers=(write_bus_json,))
        if wait is not None:
            wait()
        elif traced:
            from sofntsm.rerun_log import write_comparison_rrd

            write_comparison_rrd(runs, to)
    stopped = {name: run.result.safe_stop for name, run in runs.items() if run.result.safe_stop}
    table = format_table({name: run.metrics for name, run in runs.items() if run.metrics})
    print(f"{scenario.name}: {', '.join(controllers)} over {args.bus}, {scenario.duration_s:g} s (Table 4 layout)")
    print(table)
    (out_dir / "table.txt").write_text(table + "\n")
    print(f"written: {out_dir}")
    for name, reason in stopped.items():
        print(f"sofntsm compare: {name} ended in a safe stop: {reason}", file=sys.stderr)
    return EXIT_SAFE_STOP if stopped else EXIT_OK


def _report(args: argparse.Namespace) -> int:
    from sofntsm.report import write_report

    if not (args.run_dir / "metrics.json").exists() and not any(args.run_dir.glob("*/metrics.json")):
        return _fail("report", f"{args.run_dir}: not a run folder (no metrics.json in it or its subfolders)",
                     EXIT_BAD_INPUT)
    print(f"written: {write_report(args.run_dir, args.out)}")
    return EXIT_OK


RERUN_HELP = ("Rerun trace: an .rrd file, 'spawn' (a local viewer) or a viewer URL; 'none' for no trace "
              "(default: an .rrd in the output folder)")


def _transport(parser: argparse.ArgumentParser) -> None:
    from bridge.drive_config import DEFAULT_DRIVE_CONFIG
    from bridge.timing import MODES

    parser.add_argument("--bus", choices=("virtual", "direct"), default="virtual",
                        help="virtual: the CiA 402 exchange over python-can's in-process bus (default); "
                             "direct: the plant FMU called in-process. Two processes over vcan0 or real "
                             "drives: `sofntsm drive` and `sofntsm control`")
    parser.add_argument("--mode", choices=MODES, default="lockstep",
                        help="bus runs: lockstep (simulated time, as fast as possible) or realtime (SYNC paced by "
                             "the wall clock)")
    parser.add_argument("--drives", type=Path, default=DEFAULT_DRIVE_CONFIG,
                        help="bus runs: drive configuration (TOML; default: the virtual two-link drives)")
    parser.add_argument("--can-log", type=Path, metavar="FILE.log", help="bus runs: write every frame in candump format")


def build_parser() -> argparse.ArgumentParser:
    from sofntsm import bus_commands
    from sofntsm.study import cli as study_cli
    from controller.registry import CONTROLLERS

    parser = argparse.ArgumentParser(prog="sofntsm", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)

    run = commands.add_parser("run", help="run a scenario and write its metrics and trace")
    run.add_argument("scenario", type=Path, help="scenario file (TOML)")
    run.add_argument("--controller", choices=tuple(CONTROLLERS), help="controller (default: the scenario's)")
    run.add_argument("--duration", type=float, help="simulated time (s), instead of the scenario's")
    run.add_argument("--out", type=Path, help="output folder (default: runs/SCENARIO/CONTROLLER)")
    run.add_argument("--rerun", metavar="TARGET", help=RERUN_HELP)
    _transport(run)
    run.set_defaults(handler=_run)

    compare = commands.add_parser("compare", help="run a scenario with several controllers; print Table 4")
    compare.add_argument("scenario", type=Path, help="scenario file (TOML)")
    compare.add_argument("--controllers", nargs="+", choices=tuple(CONTROLLERS),
                         help="controllers to compare (default: the paper's three)")
    compare.add_argument("--duration", type=float, help="simulated time (s), instead of the scenario's")
    compare.add_argument("--out", type=Path, help="output folder (default: runs/SCENARIO/compare)")
    compare.add_argument("--rerun", metavar="TARGET", help=RERUN_HELP)
    _transport(compare)
    compare.set_defaults(handler=_compare)

    bus_commands.register(commands)
    study_cli.register(commands)

    report = commands.add_parser("report", help="PNG figures and a Table 4 Markdown table of a run folder")
    report.add_argument("run_dir", type=Path, help="a folder written by `sofntsm run` or `sofntsm compare`")
    report.add_argument("--out", type=Path, help="where to write (default: RUN_DIR/report)")
    report.set_defaults(handler=_report)

    fmu = commands.add_parser("fmu", help="the plant FMU").add_subparsers(dest="fmu_command", required=True)
    build = fmu.add_parser("build", help="build the two-link arm FMU from its C sources (if they changed)")
    build.add_argument("--fmi", type=int, choices=(3, 2), default=3, help="FMI version (default 3)")
    build.add_argument("-o", "--output", type=Path, help="FMU file to write (default: the user cache)")
    build.add_argument("--force", action="store_true", help="rebuild even if the FMU is up to date")
    build.set_defaults(handler=_fmu_build)
    return parser


def _terminated(signum, frame) -> None:
    raise KeyboardInterrupt  # unwinds as Ctrl-C does: no staging folder, no trace writer left behind


def main(argv: list[str] | None = None) -> int:
    from sofntsm.bus_commands import BAD_INPUT
    from core.scenario import ScenarioError

    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminated) if in_main_thread else None
    try:
        return args.handler(args)
    except (ScenarioError, *BAD_INPUT) as error:
        return _fail(args.command, str(error), EXIT_BAD_INPUT)
    except KeyboardInterrupt:
        return _fail(args.command, "interrupted", EXIT_INTERRUPTED)
    except Exception as error:
        from bridge.master import DriveSetupError  # here, not above: a direct run needs no python-can

        if isinstance(error, DriveSetupError):
            return _fail(args.command, str(error), EXIT_FAILURE)
        raise
    finally:
        if previous is not None:  # None: not ours to set (another thread, or a handler set outside Python)
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
