"""What a command line's own process does to start and end quickly (sofntsm.cli_common): what its
process imports, the collector around the parser's imports, the exit without finalization and
when it is not taken."""

import gc
import os
import subprocess
import sys
import textwrap
from pathlib import Path

PAPER = Path(__file__).parents[2] / "scenarios" / "paper.toml"


def probe(code: str, *args: str, buffered: bool = True) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    if buffered:  # a pipe's stdout is block-buffered unless PYTHONUNBUFFERED says otherwise
        env.pop("PYTHONUNBUFFERED", None)
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code), *args], capture_output=True, text=True,
                          timeout=120, env=env)


def test_the_run_process_imports_neither_rerun_nor_tqdm_off_a_terminal(tmp_path):
    """rerun (about 0.5 s) and the recording code (sofntsm.rerun_log, the URDF reader's xml.etree:
    5-8 ms after the run) only in the forked trace writer; tqdm (15-50 ms) only for a bar on a terminal."""
    result = probe(f"""
        import sys
        from sofntsm.cli import main
        code = main(['run', {str(PAPER)!r}, '--duration', '0.05', '--out', {str(tmp_path / 'run')!r}])
        print(sorted(m for m in ('rerun', 'tqdm', 'sofntsm.rerun_log', 'xml.etree.ElementTree') if m in sys.modules))
        sys.exit(code)
        """)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "[]"
    assert (tmp_path / "run" / "trace.rrd").stat().st_size > 10_000  # the child did write it


def test_a_finished_command_line_exits_with_its_code_and_its_buffered_output():
    result = probe("""
        from sofntsm.cli_common import end_finished_process
        print("the command's last line")
        end_finished_process(3)
        print("not reached")
        """)
    assert result.returncode == 3, result.stderr
    assert result.stdout == "the command's last line\n"


def test_the_process_still_waits_for_a_thread_it_would_wait_for(tmp_path):
    result = probe("""
        import sys, threading, time
        from pathlib import Path
        from sofntsm.cli_common import end_finished_process

        def late():
            time.sleep(0.3)
            Path(sys.argv[1]).write_text("written")

        threading.Thread(target=late).start()
        end_finished_process(0)
        print("usual exit")
        """, str(tmp_path / "late.txt"))
    assert result.returncode == 0, result.stderr
    assert result.stdout == "usual exit\n"
    assert (tmp_path / "late.txt").read_text() == "written"


def test_a_library_with_exit_work_gets_its_exit_handlers(tmp_path):
    """rerun's atexit handler flushes the recordings it streams: with rerun loaded, the usual exit."""
    result = probe("""
        import atexit, sys, types
        from pathlib import Path
        from sofntsm.cli_common import end_finished_process

        sys.modules["rerun"] = types.ModuleType("rerun")  # stands for rerun-sdk: only its presence counts
        atexit.register(Path(sys.argv[1]).write_text, "flushed")
        end_finished_process(0)
        """, str(tmp_path / "exit.txt"))
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "exit.txt").read_text() == "flushed"


def test_the_parser_imports_run_uncollected_and_stay_frozen():
    from sofntsm.cli_common import imports_uncollected

    assert gc.isenabled()
    frozen = gc.get_freeze_count()
    try:
        try:
            with imports_uncollected():
                assert not gc.isenabled()
                kept = [[] for _ in range(10)]
                raise KeyboardInterrupt  # as Ctrl-C during an import
        except KeyboardInterrupt:
            pass
        assert gc.isenabled()
        assert gc.get_freeze_count() >= frozen + len(kept)
    finally:
        gc.unfreeze()


def test_a_callers_main_freezes_nothing(tmp_path):
    from sofntsm.cli import EXIT_BAD_INPUT, main

    frozen = gc.get_freeze_count()
    assert main(["report", str(tmp_path)]) == EXIT_BAD_INPUT  # not a run folder: the parser did run
    assert gc.isenabled() and gc.get_freeze_count() == frozen


def test_a_command_lines_run_modules_are_imported_with_the_parsers(tmp_path):
    """In its own process a bus run's modules (python-can, the in-process bus) are imported before the
    handler runs, inside the parser's collector-free window (the set-up's collections then scan only
    what the set-up makes); a direct run's leave the bus out."""
    for bus, expected in (("virtual", "True True"), ("direct", "True False")):
        result = probe(f"""
            import sys
            import sofntsm.run_commands as commands
            from sofntsm import cli

            def handler(args):
                print('sofntsm.run' in sys.modules, 'bridge.multibus_inprocess' in sys.modules)
                return 0

            commands.run_command = handler
            sys.exit(cli._main(['run', {str(PAPER)!r}, '--bus', {bus!r}, '--out', {str(tmp_path / bus)!r}], True))
            """)
        assert result.returncode == 0, result.stderr
        assert result.stdout.strip() == expected, (bus, result.stdout)


def test_the_run_process_leaves_out_what_it_does_not_need(tmp_path):
    """Imports a bus run once paid for nothing: urllib and http (xml.sax.saxutils, for quoting the
    model description's attributes), numpy.ma (np.percentile of the bus timing), concurrent.futures'
    process pool (the study engines', imported by the parser)."""
    result = probe(f"""
        import sys
        from sofntsm.cli import main
        code = main(['run', {str(PAPER)!r}, '--duration', '0.05', '--rerun', 'none', '--out', {str(tmp_path / 'run')!r}])
        print(sorted(m for m in ('urllib.request', 'http.client', 'xml.sax', 'numpy.ma', 'concurrent.futures.process')
                     if m in sys.modules))
        sys.exit(code)
        """)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "[]"
