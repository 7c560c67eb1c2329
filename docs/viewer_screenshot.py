"""A screenshot of the Rerun viewer showing a trace, taken headlessly (no display, no GPU needed: Mesa's
software Vulkan, Debian package mesa-vulkan-drivers, is enough), for the README.

    python docs/viewer_screenshot.py runs/paper/trace.rrd docs/paper_viewer.png [--size 1600x1000] [--time 0.3]

Starts `rerun --headless` listening on 127.0.0.1 only, opens the file, waits until it is loaded, puts
the time cursor at the end of the run (or --time), saves the screenshot and stops the viewer it started. Prints
any view that reported a problem visualizing its data."""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import time
from pathlib import Path

import rerun_cli
from rerun.experimental import ViewerClient

from sofntsm.rerun_blueprint import TIMELINE


def free_loopback_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def wait_for(condition, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            result = condition()
            if result:
                return result
        except Exception:  # the viewer is still starting up
            if time.monotonic() > deadline:
                raise
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out waiting for {what}")
        time.sleep(0.5)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rrd", type=Path)
    parser.add_argument("png", type=Path)
    parser.add_argument("--size", default="1600x1000", help="window size in logical points")
    parser.add_argument("--time", type=float, help="time cursor on sim_time, s (default: the end of the run)")
    args = parser.parse_args()

    port = free_loopback_port()
    # The viewer binary itself: the `rerun` entry-point script would run it as a child, which terminating
    # the script leaves running.
    rerun = Path(rerun_cli.__file__).with_name("rerun")
    viewer = subprocess.Popen([str(rerun), "--headless", "--bind", "127.0.0.1", "--port", str(port),
                               "--hide-welcome-screen", "--window-size", args.size],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        client = wait_for(lambda: _connected(f"rerun+http://127.0.0.1:{port}/proxy"), 30, "the viewer")
        client.open(str(args.rrd.resolve()))
        state = wait_for(lambda: (s := client.get_state()).recordings and not s.loading and s.views and s, 60,
                         "the recording to load")
        recording = state.recordings[0]
        end_ns = max((t.end for t in recording.timelines if t.name == TIMELINE and t.end is not None), default=None)
        cursor_s = args.time if args.time is not None else (None if end_ns is None else end_ns / 1e9)
        if cursor_s is not None:
            client.set_time(TIMELINE, duration=cursor_s, play_state="paused")
        time.sleep(2.0)  # let the software renderer paint the views once with all data
        args.png.parent.mkdir(parents=True, exist_ok=True)
        client.save_screenshot(str(args.png.resolve()))
        problems = [(view.name, report.summary) for view in client.get_state().views for report in view.reports]
        for name, summary in problems:
            print(f"view {name!r}: {summary}", file=sys.stderr)
    finally:  # the viewer is ours: stopped by its own handle
        if viewer.poll() is None:
            viewer.terminate()
            viewer.wait(10)
    print(args.png)
    return 0


def _connected(url: str) -> ViewerClient | None:
    client = ViewerClient.connect(url)
    client.get_state()
    return client


if __name__ == "__main__":
    sys.exit(main())
