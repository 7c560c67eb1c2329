"""How far the torque the drives apply is from the torque the controller commands, per controller, on a
scenario in lockstep over the virtual CAN bus: the drives quantize the target torque to per mille of
the rated torque and clamp it to their max torque 0x6072 (bridge/drives/virtual_two_link.toml). The
trace records the commanded torque (the indices use it); the applied torque follows from it through
the drives' codec, since actuation is immediate and the bus loop equals the direct loop with that codec
(tests/bridge/test_equivalence.py).

    .venv/bin/python scripts/bus_torque_gap.py [SCENARIO]      # default scenarios/paper.toml
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bridge.inprocess import resolve_drive_config  # noqa: E402
from bridge.protocols import for_config  # noqa: E402
from core.scenario import load_scenario  # noqa: E402
from sofntsm.run import PAPER_CONTROLLERS, run_direct, run_on_bus  # noqa: E402


def applied_torque(codec, commanded: np.ndarray) -> np.ndarray:
    """What the drives apply for each commanded torque (N m, (N, n)): per mille, clamped, back to N m."""
    return np.array([codec.torque_from_wire(codec.limit_torque(codec.torque_to_wire(tau))[0]) for tau in commanded])


def main(argv: list[str]) -> int:
    scenario = load_scenario(argv[0] if argv else ROOT / "scenarios" / "paper.toml")
    config = resolve_drive_config(None)
    codec = for_config(config).codec(config, scenario.torque_limit_nm)
    print(f"{scenario.name}: drive torque limits {codec.torque_limit_nm.tolist()} N m; per joint (1, 2)")
    for name in PAPER_CONTROLLERS:
        bus, direct = run_on_bus(scenario, name), run_direct(scenario, name)
        if bus.result.safe_stop:
            print(f"{name}: the bus run ended in its safe state: {bus.result.safe_stop}")
            continue
        t, commanded = bus.result.trace["t"], bus.result.trace["tau"]
        applied = applied_torque(codec, commanded)
        gap = np.abs(commanded - applied)
        over = np.abs(commanded) > codec.torque_limit_nm
        clamped_until = [f"{t[over[:, j]][-1]:.3f} s" if over[:, j].any() else "-" for j in range(over.shape[1])]
        isv = [np.trapezoid(x**2, tt, axis=0).round(1).tolist() for x, tt in
               ((commanded, t), (applied, t), (direct.result.trace["tau"], direct.result.trace["t"]))]
        print(f"{name}: periods over the limit {over.sum(axis=0).tolist()} (last at {clamped_until}), "
              f"max |commanded - applied| {gap.max(axis=0).round(3).tolist()} N m, "
              f"peak commanded {np.abs(commanded).max(axis=0).round(1).tolist()} N m; "
              f"ISV commanded {isv[0]}, applied {isv[1]}, direct loop {isv[2]}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
