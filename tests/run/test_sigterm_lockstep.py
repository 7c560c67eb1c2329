"""SIGTERM at any moment of a lockstep run over the bus (start-up, the cyclic exchange, the drives'
watchdogs, clean-up) ends `sofntsm run` within a few seconds with 130 and no run folder."""

import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

PAPER = (Path(__file__).parents[2] / "scenarios" / "paper.toml").resolve()
EXIT_INTERRUPTED = 130
SEED = random.randrange(2**32)


# SIGTERM after the parser (from ~0.3 s: the bus start-up, the run), then at random moments well into the run;
# the first moments (the parser's and the command's imports) are test_sigterm_early's.
MOMENTS = ["0.6", "1.0"] + [f"random{k}" for k in range(8)]


@pytest.mark.parametrize("moment", MOMENTS)
def test_sigterm_at_a_random_moment_of_a_lockstep_run_exits_130_leaving_nothing(tmp_path, moment):
    delay_s = random.Random(f"{SEED}{moment}").uniform(0.6, 3.0) if moment.startswith("random") else float(moment)
    proc = subprocess.Popen([sys.executable, "-m", "sofntsm.cli", "run", str(PAPER), "--bus", "virtual",
                             "--duration", "60", "--out", str(tmp_path / "out"), "--rerun", "none"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(delay_s)
        proc.send_signal(signal.SIGTERM)  # our own child, by PID
        sent = time.monotonic()
        _, err = proc.communicate(timeout=20)
        ended_s = time.monotonic() - sent
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == EXIT_INTERRUPTED, f"seed {SEED}, SIGTERM after {delay_s:.3f} s: {err}"
    assert err.strip().splitlines()[-1] == "sofntsm run: interrupted"
    assert ended_s < 3.0, f"seed {SEED}, SIGTERM after {delay_s:.3f} s: ended {ended_s:.1f} s later"
    assert list(tmp_path.iterdir()) == []
