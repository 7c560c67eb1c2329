"""MIT mode over the virtual bus in lockstep gives the direct loop's trace with the same codec, and the
paper case tracks as it does over CiA 402 (IAE within 1 %)."""

from __future__ import annotations

import dataclasses

import numpy as np

from bridge.inprocess import InProcessBus
from bridge.mit import codec as wire
from bridge.mit.codec import MitCodec
from core.metrics import compute_metrics
from tests.bridge.conftest import assert_traces_identical, run, run_direct


def iae(result) -> np.ndarray:
    trace = result.trace
    return np.array(list(compute_metrics(trace["t"], trace["q_true"] - trace["q_desired"],
                                         trace["tau"]).to_dict()["iae"].values()))


def test_the_paper_scenario_over_mit_drives_is_identical_to_the_direct_loop(paper, mit, config):
    expected = run_direct(paper, mit)
    with InProcessBus(paper, mit) as setup:
        assert setup.synchronous
        actual = run(paper, setup.master)
        report = setup.master.report()
    assert actual.trace.length == paper.n_steps == 5000
    assert_traces_identical(expected, actual)
    assert report["ignored_frames"] == {k: 0 for k in report["ignored_frames"]}
    # a command and a reply per joint and period; the last period's replies are not read
    assert report["measured_load"]["frames_per_s"] == (4 * paper.n_steps - 2) / paper.duration_s
    # the comparison sees the codec: neither the unquantized loop nor CiA 402's codec gives this trace
    for other in (run_direct(paper, None), run_direct(paper, config)):
        assert not np.array_equal(other.trace["q"], actual.trace["q"])
        assert not np.array_equal(other.trace["tau"], actual.trace["tau"])
    # and it tracks as the CiA 402 drives do
    assert np.all(np.abs(iae(actual) / iae(run_direct(paper, config)) - 1) < 0.01)


def test_noise_with_the_drives_in_their_own_thread_is_identical_too(paper_noise, mit):
    scenario = paper_noise.with_duration(1.0)
    expected = run_direct(scenario, mit)
    with InProcessBus(scenario, mit, synchronous=False) as setup:
        actual = run(scenario, setup.master)
    assert_traces_identical(expected, actual)
    assert not np.array_equal(actual.trace["q"], actual.trace["q_true"])  # the noise is there


def test_the_torque_limit_is_the_masters_clamp_never_exceeded_on_the_wire(paper, mit):
    limit = (20.0, 8.0)
    scenario = dataclasses.replace(paper.with_duration(0.5), torque_limit_nm=limit)
    expected = run_direct(scenario, mit)
    with InProcessBus(scenario, mit) as setup:
        sniffer = setup.open_peer()
        try:
            actual = run(scenario, setup.master)
            clamped = setup.master.clamped_commands
            applied = setup.master.applied()
            frames = []
            while (msg := sniffer.recv(0.0)) is not None:
                frames.append(msg)
        finally:
            sniffer.shutdown()
    assert_traces_identical(expected, actual)
    assert clamped == expected.clamped_commands > 0  # the limit bites
    codec = MitCodec(mit.joints)
    for j, joint in enumerate(mit.joints):
        commands = [wire.unpack_command(m.data) for m in frames
                    if m.arbitration_id == joint.can_id and bytes(m.data) not in wire.SPECIAL]
        assert len(commands) == scenario.n_steps
        torques = np.array([codec.torque_nm(j, c[4]) for c in commands])
        assert np.abs(torques).max() <= limit[j] and np.abs(torques).max() > limit[j] - 0.13
        assert all(c[2] == c[3] == 0 for c in commands)  # kp = kd = 0: the controller's torque alone
        assert applied[j] == torques[-1]  # what the master says the drives apply: the last period's on the wire
        replies = [wire.unpack_reply(m.data) for m in frames if m.arbitration_id == 0 and m.data[0] == joint.can_id]
        # the drive reports the torque it applies: tau_ff's field (after enter motor mode's zero, 2047)
        assert [r[3] for r in replies] == [2047] + [c[4] for c in commands]
