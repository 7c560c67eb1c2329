"""What every `sofntsm` command shares: exit codes, the one failure line, reading the scenario,
the `--bus` argument, the output checks made before a run computes, and the run's printed summary."""

from __future__ import annotations

import argparse
import contextlib
import gc
import math
import os
import signal
import sys
import threading
from pathlib import Path

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT, EXIT_SAFE_STOP = 0, 1, 2, 3
EXIT_INTERRUPTED = 130  # Ctrl-C or SIGTERM: 128 + SIGINT, as shells report an interrupted command
EXIT_CODES_HELP = ("exit codes: 0 done; 1 failure (drives not answering, bus errors); 2 bad input (a file, an "
                   "argument, an output that must not be written); 3 the run ended in its safe stop (its trace is "
                   "written); 130 interrupted (Ctrl-C, SIGTERM)")

DIRECT, VIRTUAL = "direct", "virtual"  # --bus values that are no python-can INTERFACE:CHANNEL
METRIC_LABELS = (("iae", "IAE (rad s)"), ("itae", "ITAE (rad s^2)"), ("isv", "ISV (N^2 m^2 s)"),
                 ("peak_torque_nm", "peak |tau| (N m)"), ("final_error_rad", "final |e| (rad)"),
                 ("chattering_nm_per_s", "chattering (N m/s)"))


class CommandError(ValueError):
    """Command-line arguments that do not go together (exit 2), as one line."""


REDELIVER_S = 0.02  # SIGTERM during an import: sent again this much later, until it lands outside one


class SigtermAsInterrupt:
    """The SIGTERM handler of a command. Before the command has begun (`begun` False: the parser and
    its imports run, nothing is written or started) the process ends at once with 130 and its line.
    From then on SIGTERM unwinds as Ctrl-C does (KeyboardInterrupt), so no staging folder and no trace
    writer is left behind; once only, so that a second SIGTERM does not break the clean-up the first
    one started; and never inside an import, where the exception may be swallowed by the module's own
    handlers (the run then went on) or make CPython exit by SIGINT (-2) whatever main returns: the
    signal is sent again shortly, until it lands outside one."""

    def __init__(self, command: str):
        self.command, self.begun, self.raised = command, False, False
        self._redelivery: threading.Timer | None = None

    def __call__(self, signum, frame) -> None:
        if not self.begun:
            fail(self.command, "interrupted", EXIT_INTERRUPTED)
            end_interrupted_process()  # nothing to clean up yet; an exception could be swallowed by an import
        if self.raised:
            return
        if _importing(frame):
            if self._redelivery is None or not self._redelivery.is_alive():
                self._redelivery = threading.Timer(REDELIVER_S, os.kill, (os.getpid(), signum))
                self._redelivery.daemon = True
                self._redelivery.start()
            return
        self.raised = True
        raise KeyboardInterrupt


def _importing(frame) -> bool:
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib"):
            return True
        frame = frame.f_back
    return False


def install_sigterm_handler(command: str) -> tuple[SigtermAsInterrupt, object]:
    """SIGTERM handled by a SigtermAsInterrupt from here on, and let through if the process was started
    with it blocked (it arrives now); the handler and the one before, to restore."""
    handler = SigtermAsInterrupt(command)
    previous = signal.signal(signal.SIGTERM, handler)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})
    return handler, previous


def end_interrupted_process() -> None:
    """Exit 130 now, the command's clean-up done: the interpreter's own finalization (module teardown,
    its threads' ends) can take most of a second on a loaded machine, and an interrupted command
    has nothing left to write."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(EXIT_INTERRUPTED)


@contextlib.contextmanager
def imports_uncollected():
    """For a command line's own process (and the forked trace writer's, importing rerun): its
    imports (the parser's: numpy, the controllers) without the cyclic garbage collector, which would
    run a dozen times over objects that all stay, and what they made frozen afterwards (gc.freeze):
    the modules live as long as the process, so no later collection scans them again (a full
    collection of the loaded project takes ~15 ms), nor touches the pages a forked child (the trace
    writer) shares with this process. Not for a caller's main([...]): its own objects would be
    frozen too."""
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        gc.enable()


# libraries with exit work of their own left once a command has returned: rerun flushes what it
# streams (a viewer target, a real-time run's trace), Ray and Dask end their clusters
EXIT_WORK_MODULES = ("rerun", "ray", "distributed")


def end_finished_process(code: int) -> None:
    """Exit with `code` now, without the interpreter's finalization (module teardown and a last
    collection of every object: 50-400 ms of the main command's wall time here, after its last line
    of output), if it has nothing left to finish: no thread it would wait for, no child process of
    multiprocessing's, no library of EXIT_WORK_MODULES loaded; logging's handlers are flushed first.
    Otherwise return, for the usual exit."""
    if any(name in sys.modules for name in EXIT_WORK_MODULES):
        return
    if any(not thread.daemon for thread in threading.enumerate() if thread is not threading.main_thread()):
        return
    multiprocessing = sys.modules.get("multiprocessing")
    if multiprocessing is not None and multiprocessing.active_children():
        return
    if "logging" in sys.modules:
        sys.modules["logging"].shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def fail(command: str, message: str, code: int) -> int:
    print(f"sofntsm {command}: {message}", file=sys.stderr)
    return code


def bad_input_errors() -> tuple[type[Exception], ...]:
    """Every error that means bad input (exit 2). The bridge's modules named here import no python-can."""
    from bridge.bus import BusConfigError
    from bridge.busload import BusLoadError
    from bridge.drive_config import DriveConfigError
    from bridge.timing import PeriodError
    from core.scenario import ScenarioError
    from sofntsm.outputs import OutputError

    return ScenarioError, CommandError, OutputError, DriveConfigError, BusConfigError, BusLoadError, PeriodError


def is_setup_failure(error: Exception) -> bool:
    """Drives that do not come up (exit 1). Asked only on an error: a direct run imports no python-can."""
    from bridge.protocols import DriveSetupError

    return isinstance(error, DriveSetupError)


def bus_modes() -> tuple[str, ...]:
    from bridge.timing import MODES

    return tuple(MODES)


def load_run_scenario(args: argparse.Namespace):
    """The scenario file of the command, with --duration (where the command has it) applied."""
    from core.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    duration = getattr(args, "duration", None)
    if duration is not None:
        if not (math.isfinite(duration) and duration > 0):
            raise CommandError(f"--duration {duration:g}: must be a finite time > 0 s")
        scenario = scenario.with_duration(duration)
    return scenario


TRACE_BYTES_PER_PERIOD = (3000, 1500)  # (fixed, per joint): a trace's peak memory a period it keeps, written out (measured)
# A period's bytes on disk, per trace column: the spill file (core.trace, above its memory budget), trace.npz
# with trace.csv, and trace.rrd (measured on a 1 h paper run: 8, 8 + 19 and 21 bytes; rounded up), and the
# columns of a trace (fixed, per joint: 41 for the paper's two joints with SOFNTSM)
SPILL_BYTES, OUTPUT_BYTES, RRD_BYTES = 8, 8 + 20, 22
TRACE_COLUMNS = (5, 18)


def physical_memory_bytes() -> int:
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def _file_system(path: Path) -> tuple[int, int]:
    """(device id, free bytes) of the file system path is on or, where it does not exist yet, its
    nearest existing folder is on."""
    import shutil

    path = Path(path).absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path.stat().st_dev, shutil.disk_usage(path).free


def check_run_length(scenario, args: argparse.Namespace, traces: int = 1, out_dir: Path | None = None) -> None:
    """At least one control period; traces that fit: each trace spills to disk past its memory
    budget (core.trace), so its periods beyond it are checked against the free disk of TMPDIR, and
    its files against out_dir's; in memory, a comparison's traces (each up to its budget, with the
    copies its recording takes) against this machine's memory. Refused before anything runs, naming
    --duration or the scenario's duration_s."""
    import tempfile

    from core.scenario import ScenarioError
    from core.trace import TRACE_MEMORY_BUDGET_BYTES

    duration = getattr(args, "duration", None)
    def refuse(problem: str):
        if duration is not None:
            return CommandError(f"--duration {duration:g}: {problem}")
        return ScenarioError(scenario.path, "scenario.duration_s", problem)

    n_steps = scenario.n_steps
    if n_steps < 1:
        raise refuse(f"{scenario.duration_s:g} s is shorter than one control period ({scenario.period_s:g} s)")
    columns = TRACE_COLUMNS[0] + TRACE_COLUMNS[1] * scenario.n_joints
    fixed, per_joint = TRACE_BYTES_PER_PERIOD
    in_memory = min(n_steps, TRACE_MEMORY_BUDGET_BYTES // (columns * SPILL_BYTES))  # periods a trace keeps in memory
    needed = traces * in_memory * (fixed + per_joint * scenario.n_joints)
    available = physical_memory_bytes()
    if traces > 1 and needed > available:
        raise refuse(f"{n_steps} periods of {scenario.period_s:g} s need about {needed / 2**30:.3g} GiB for "
                     f"{traces} traces (~{needed // (traces * in_memory)} bytes a period in memory), more than this "
                     f"machine's {available / 2**30:.3g} GiB of memory")
    spill = n_steps * columns * SPILL_BYTES
    rrd = 0 if getattr(args, "rerun", None) == "none" else RRD_BYTES
    wanted: dict[int, tuple[int, int, list[str]]] = {}  # file system: (free bytes, bytes wanted, for what)
    for path, size, what in (
            (Path(tempfile.gettempdir()), traces * spill if spill > TRACE_MEMORY_BUDGET_BYTES else 0,
             "the trace's spill file" if traces == 1 else f"the {traces} traces' spill files"),
            (out_dir, traces * n_steps * columns * (OUTPUT_BYTES + rrd), "the run's files")):
        if path is None or size == 0:
            continue
        device, free = _file_system(path)
        _, total, names = wanted.get(device, (free, 0, []))
        wanted[device] = (free, total + size, [*names, f"{what} ({size / 2**30:.3g} GiB)"])
    for free, total, names in wanted.values():
        if total > free:
            raise refuse(f"{n_steps} periods of {scenario.period_s:g} s need about {total / 2**30:.3g} GiB of disk "
                         f"for {' and '.join(names)}, more than the {free / 2**30:.3g} GiB free there")


def bus_argument(text: str):
    """--bus: "direct", "virtual" (kept as text: neither needs python-can to be named) or a bridge
    BusSpec from INTERFACE:CHANNEL."""
    text = text.strip()
    if text in (DIRECT, VIRTUAL):
        return text
    from bridge.bus import BusConfigError, BusSpec

    try:
        return BusSpec.parse(text)
    except BusConfigError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def shared_bus_spec(bus):
    """The python-can bus of `drive` and `control`, which talk to another process: `virtual` is
    python-can's in-process channel "sofntsm"; `direct` has no bus to talk over."""
    from bridge.bus import BusSpec

    if bus == DIRECT:
        raise CommandError("--bus direct: this command talks to the other side over CAN; give INTERFACE:CHANNEL "
                           "(e.g. socketcan:vcan0)")
    return BusSpec.parse(bus) if bus == VIRTUAL else bus


def check_outputs(args: argparse.Namespace, out_dir: Path) -> None:
    """Everything the command will write and every option it would ignore, before anything runs."""
    from sofntsm.outputs import check_apart, check_can_log, check_out_dir, check_rerun_file
    from sofntsm.rerun_sink import is_viewer

    if args.bus == DIRECT:
        ignored = [option for option, given in (("--can-log", args.can_log), ("--drives", args.drives),
                                                ("--mode realtime", args.mode == "realtime")) if given]
        if ignored:
            raise CommandError(f"{' and '.join(ignored)}: only for a bus run, not with --bus direct")
    check_out_dir(out_dir, args.force)
    if args.can_log is not None:
        check_can_log(args.can_log)
    rerun_file = args.rerun not in (None, "none") and not is_viewer(args.rerun)
    if rerun_file:
        check_rerun_file(args.rerun)
    outputs = {"CAN log": args.can_log, "Rerun trace": Path(args.rerun) if rerun_file else None}
    inputs = {"scenario file": args.scenario, "drive configuration": args.drives}
    check_apart(out_dir, {what: path for what, path in outputs.items() if path is not None},
                {what: path for what, path in inputs.items() if path is not None})


def progress(total: int, label: str):
    """A progress bar on an interactive terminal; nothing otherwise (CI logs stay clean), and then
    tqdm is not even imported (its import costs a command 15-50 ms): (the bar as a context, the
    run loop's on_step, None without a bar)."""
    if not sys.stderr.isatty():  # what tqdm's disable=None would decide
        return contextlib.nullcontext(), None
    from tqdm import tqdm

    bar = tqdm(total=total, desc=label, unit="step", unit_scale=True, leave=False, mininterval=0.25)
    update_every = max(1, total // 200)

    def on_step(k: int) -> None:
        if (k + 1) % update_every == 0:
            bar.update(update_every)

    return bar, on_step


def tracing(args: argparse.Namespace) -> bool:
    """Whether to record a Rerun trace: unless --rerun none, and only with rerun-sdk installed."""
    import importlib.util

    if args.rerun == "none":
        return False
    if importlib.util.find_spec("rerun") is None:
        print("sofntsm: Rerun traces need rerun-sdk: pip install 'sofntsm-hil[rerun]'; writing none", file=sys.stderr)
        return False
    return True


def format_run_metrics(metrics: dict) -> str:
    n_joints = len(next(iter(metrics.values())))
    lines = [f"{'':20s}" + "".join(f"{'joint ' + str(j):>14s}" for j in range(1, n_joints + 1))]
    for key, label in METRIC_LABELS:
        if key in metrics:
            lines.append(f"{label:20s}" + "".join(f"{metrics[key][f'joint{j}']:14.6g}" for j in range(1, n_joints + 1)))
    return "\n".join(lines)


def report_run(command: str, run, bus_label: str, out_dir: Path) -> int:
    """A finished run on stdout (summary, metrics, events, bus report, where it went); its exit code."""
    from core.metrics import isv_caption
    from sofntsm.run import run_summary

    summary = run_summary(run)
    print(f"{run.scenario.name}: {run.controller} over {bus_label}, {summary['duration_s']:g} s simulated in "
          f"{run.wall_time_s:.2f} s ({run.real_time_factor:.1f}x real time)")
    if summary["metrics"]:
        print(format_run_metrics(summary["metrics"]))
        print(isv_caption({run.controller: run.metrics}))
    for event in run.result.events:
        print(f"  t = {event.t_s:.3f} s: {event.text}")
    if run.bus_report:
        from sofntsm.bus_report import format_report

        print(format_report(run.bus_report))
    print(f"written: {out_dir}")
    if run.result.safe_stop:
        return fail(command, f"safe stop: {run.result.safe_stop}", EXIT_SAFE_STOP)
    return EXIT_OK
