"""Run inside a private network namespace by test_udp_multicast.py: the lockstep run over
udp_multicast (drives in a thread, master here, each its own socket) against the direct loop.
Prints one JSON line; exit 0 when the traces are identical."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from bridge.bus import BusSpec  # noqa: E402
from bridge.drive_config import load_drive_config  # noqa: E402
from bridge.inprocess import InProcessBus  # noqa: E402
from core.scenario import load_scenario  # noqa: E402
from tests.bridge.conftest import SCENARIOS, run, run_direct  # noqa: E402


def main() -> int:
    scenario = load_scenario(SCENARIOS / "paper.toml").with_duration(float(sys.argv[1]))
    config = load_drive_config()
    expected = run_direct(scenario, config)
    with InProcessBus(scenario, config, spec=BusSpec("udp_multicast", "239.74.163.2")) as setup:
        actual = run(scenario, setup.master)
        wire = setup.master.wire.as_dict()
    different = [n for n in expected.trace.names() if not np.array_equal(expected.trace[n], actual.trace[n])]
    print(json.dumps({"steps": actual.trace.length, "safe_stop": actual.safe_stop, "different": different,
                      "master_wire": wire}))
    return 0 if not different and actual.safe_stop is None else 1


if __name__ == "__main__":
    sys.exit(main())
