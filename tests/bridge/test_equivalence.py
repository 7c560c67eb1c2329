"""The property every layer is tested against: the paper scenario in lockstep over the virtual bus
gives a trace identical to the direct loop with the same codec quantization and actuation timing."""

from __future__ import annotations

import dataclasses

import can
import cantools
import numpy as np

from bridge.cia402.codec import Cia402Codec
from bridge.cia402.dbc import SHIPPED_DBC
from bridge.inprocess import InProcessBus, virtual_bus_hardware
from tests.bridge.conftest import assert_traces_identical, run, run_direct


def test_paper_scenario_over_the_virtual_bus_is_identical_to_the_direct_loop(paper, config):
    expected = run_direct(paper, config)
    with virtual_bus_hardware(paper, config) as master:
        actual = run(paper, master)
        report = master.report()
    assert actual.trace.length == paper.n_steps == 5000
    assert_traces_identical(expected, actual)  # every signal: q, qdot, tau, q_true, the controller's own
    assert report["ignored_frames"] == {k: 0 for k in report["ignored_frames"]}


def test_the_comparison_sees_the_codec(paper, config):
    """Without the codec the direct loop differs: the equivalence above is not vacuous."""
    short = paper.with_duration(0.2)
    unquantized = run_direct(short, None)
    with virtual_bus_hardware(short, config) as master:
        actual = run(short, master)
    assert not np.array_equal(unquantized.trace["q"], actual.trace["q"])
    assert not np.array_equal(unquantized.trace["tau"], actual.trace["tau"])


def test_noise_and_next_period_actuation_are_identical_too(paper_noise, config):
    """Drive-side measurement noise (seeded per joint and period) and synchronous RPDOs (torque
    from the next SYNC on), with the drives in their own thread the whole run."""
    scenario = dataclasses.replace(paper_noise.with_duration(1.0), actuation="next_period")
    expected = run_direct(scenario, config)
    with InProcessBus(scenario, config, synchronous=False) as setup:
        actual = run(scenario, setup.master)
    assert_traces_identical(expected, actual)
    assert not np.array_equal(actual.trace["q"], actual.trace["q_true"])  # the noise is there


def test_over_limit_torque_is_clamped_by_the_master_counted_and_identical(paper, config, tmp_path):
    """A scenario torque limit lowers the drives' max torque 0x6072, and the master clamps to it
    itself: no RPDO on the wire (the CAN log, decoded with the DBC) carries a target over the limit,
    the drives have nothing left to clamp, and the master counts the clamped periods as the direct
    loop does; both record the torque applied."""
    scenario = dataclasses.replace(paper.with_duration(0.5), torque_limit_nm=(20.0, 8.0))
    expected = run_direct(scenario, config)
    log = tmp_path / "limited.log"
    with InProcessBus(scenario, config, can_log=log) as setup:
        actual = run(scenario, setup.master)
        setup.master.close()  # the last RPDO reaches the drives
        drives_clamped = setup.drives.report.clamped
        max_torque = [setup.drives._od_value(jt.node, 0x6072) for jt in setup.drives.joints]
        master_clamped = setup.master.clamped_commands
    assert_traces_identical(expected, actual)  # tau_applied included
    limit = np.floor(np.array([20.0, 8.0]) * 1000 / np.array([j.rated_joint_torque_nm for j in config.joints]))
    assert max_torque == limit.tolist()  # 0x6072 as the master configured it: 666 and 400 per mille
    codec = Cia402Codec(config.joints)
    commanded = np.array([codec.torque_to_wire(tau) for tau in actual.trace["tau"]])
    over = np.abs(commanded) > limit
    assert over.sum(axis=0).min() > 0, "the limit must bite in this test"
    assert master_clamped == expected.clamped_commands == over.any(axis=1).sum()
    assert drives_clamped == [0, 0]

    db = cantools.database.load_file(SHIPPED_DBC)
    targets = {name: [] for name in ("shoulder", "elbow")}
    for msg in can.LogReader(str(log)):
        if msg.arbitration_id in (0x201, 0x202):  # RPDO1 of nodes 1 and 2
            message = db.get_message_by_frame_id(msg.arbitration_id)
            name = message.name.removeprefix("RPDO1_")
            targets[name].append(message.decode(msg.data, scaling=False)[f"{name}_target_torque"])
    on_wire = np.array([targets["shoulder"][:actual.trace.length], targets["elbow"][:actual.trace.length]]).T
    assert np.all(np.abs(on_wire) <= limit)  # none over the limit
    assert np.array_equal(on_wire, np.clip(commanded, -limit, limit))  # the commands, clamped
    # the torque the drives apply is what they were sent, decoded: the trace's tau_applied
    np.testing.assert_array_equal(actual.trace["tau_applied"], [codec.torque_from_wire(w) for w in on_wire])
