"""How far the torque the drives apply is from the torque the controller commands, per controller, on a
scenario in lockstep over the virtual CAN bus: the master quantizes the target torque to per mille of
the rated torque and clamps it to the drives' max torque 0x6072 (bridge/drives/virtual_two_link.toml,
lowered by a scenario's torque limit). The trace has both: `tau` commanded, `tau_applied` applied (ISV
integrates the latter); the direct loop's ISV beside them has no drive in between.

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


def main(argv: list[str]) -> int:
    scenario = load_scenario(argv[0] if argv else ROOT / "scenarios" / "paper.toml")
    config = resolve_drive_config(None, scenario.n_joints)
    codec = for_config(config).codec(config, scenario.torque_limit_nm)
    print(f"{scenario.name}: drive torque limits {codec.torque_limit_nm.tolist()} N m; per joint (1, 2)")
    for name in PAPER_CONTROLLERS:
        bus, direct = run_on_bus(scenario, name), run_direct(scenario, name)
        if bus.result.safe_stop:
            print(f"{name}: the bus run ended in its safe state: {bus.result.safe_stop}")
            continue
        t, commanded, applied = (bus.result.trace[signal] for signal in ("t", "tau", "tau_applied"))
        gap = np.abs(commanded - applied)
        over = np.abs(commanded) > codec.torque_limit_nm
        clamped_until = [f"{t[over[:, j]][-1]:.3f} s" if over[:, j].any() else "-" for j in range(over.shape[1])]
        isv = [np.trapezoid(x**2, t, axis=0).round(1).tolist() for x in (commanded, applied)]
        isv.append([round(joint.isv, 1) for joint in direct.metrics.joints])
        print(f"{name}: periods over the limit {over.sum(axis=0).tolist()} (last at {clamped_until}), "
              f"max |commanded - applied| {gap.max(axis=0).round(3).tolist()} N m, "
              f"peak commanded {np.abs(commanded).max(axis=0).round(1).tolist()} N m; "
              f"ISV commanded {isv[0]}, applied {isv[1]}, direct loop {isv[2]}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
