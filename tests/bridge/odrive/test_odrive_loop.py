"""The paper scenario over virtual ODrive axes: lockstep identical to the direct loop with the same
codec, the torque limit on the wire, the CLI run beside the CiA 402 one, and real time."""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from bridge.inprocess import InProcessBus, virtual_bus_hardware
from bridge.odrive import cansimple as cs
from sofntsm.cli import EXIT_OK, build_parser, dispatch
from sofntsm.run import run_on_bus
from tests.bridge.conftest import SCENARIOS, assert_traces_identical, run, run_direct
from tests.bridge.odrive.conftest import ODRIVE_FILE, drain, with_timing


def test_paper_scenario_over_odrive_is_identical_to_the_direct_loop(paper, odrive):
    expected = run_direct(paper, odrive)
    with InProcessBus(paper, odrive) as setup:
        actual = run(paper, setup.master)
        report = setup.master.report()
        setup.master.close()
        drives = setup.drives.report
        states = setup.drives.states()
    assert actual.trace.length == paper.n_steps == 5000
    assert_traces_identical(expected, actual)
    assert report["ignored_frames"] == {k: 0 for k in report["ignored_frames"]}
    assert drives.periods == 4999 and drives.replies_sent == 2 * 5000 and drives.faults == []
    assert states == [cs.AXIS_STATE_IDLE] * 2  # stop(): IDLE
    unquantized = run_direct(paper.with_duration(0.2), None)  # float32 is seen: the equality is not vacuous
    assert not np.array_equal(unquantized.trace["q"], actual.trace["q"][:200])
    assert not np.array_equal(unquantized.trace["tau"], actual.trace["tau"][:200])


def test_noise_with_the_drives_in_their_own_thread_is_identical_too(paper_noise, odrive):
    scenario = paper_noise.with_duration(1.0)
    expected = run_direct(scenario, odrive)
    with InProcessBus(scenario, odrive, synchronous=False) as setup:
        actual = run(scenario, setup.master)
    assert_traces_identical(expected, actual)
    assert not np.array_equal(actual.trace["q"], actual.trace["q_true"])


def test_no_torque_over_the_limit_reaches_the_wire(paper, odrive):
    scenario = dataclasses.replace(paper.with_duration(0.5), torque_limit_nm=(20.0, 8.0))
    expected = run_direct(scenario, odrive)
    with InProcessBus(scenario, odrive) as setup:
        listener = setup.open_peer()
        try:
            actual = run(scenario, setup.master)
            applied, codec = setup.master.applied(), setup.master.codec
            frames = drain(listener)
        finally:
            listener.shutdown()
        clamped_by_drive = setup.drives.report.clamped
    assert_traces_identical(expected, actual)
    torque_ids = {cs.arbitration_id(j.node_id, cs.SET_INPUT_TORQUE): i for i, j in enumerate(odrive.joints)}
    motor = np.array([[cs.SET_INPUT_TORQUE_PAYLOAD.unpack(m.data)[0] for m in frames
                       if m.arbitration_id == i][:scenario.n_steps] for i in torque_ids])
    joint = np.abs(motor.T * 50.0)
    assert joint.shape == (scenario.n_steps, 2)
    assert np.all(joint <= [20.0, 8.0]) and np.any(joint[:, 0] > 19.9) and np.any(joint[:, 1] > 7.9)
    assert expected.clamped_commands > 0 and clamped_by_drive == [0, 0]  # the master's clamp came first
    # applied(): the torque of the last period as the axes apply it, the controller's clamped
    last = codec.torque_from_wire(codec.limit_torque(codec.torque_to_wire(actual.trace["tau"][-1]))[0])
    assert np.array_equal(applied, last) and np.all(np.abs(applied) <= [20.0, 8.0])


def test_the_cli_runs_the_paper_over_odrive_within_1_percent_of_cia402(paper, tmp_path, capsys):
    out = tmp_path / "run"
    args = build_parser().parse_args(["run", str(SCENARIOS / "paper.toml"), "--drives", str(ODRIVE_FILE),
                                      "--out", str(out), "--rerun", "none"])
    assert dispatch(args) == EXIT_OK, capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["safe_stop"] is None and metrics["clamped_commands"] == 0, metrics["safe_stop"]
    assert metrics["bus"]["configured_load"]["frames_per_s"] == 6000
    cia402_run = run_on_bus(paper, paper.controller)  # the default drive file: CiA 402
    assert cia402_run.result.safe_stop is None, cia402_run.result.safe_stop
    cia402 = cia402_run.metrics.to_dict()
    for joint, iae in cia402["iae"].items():
        assert abs(metrics["metrics"]["iae"][joint] - iae) <= 0.01 * iae, joint


def test_the_paper_controllers_are_not_clipped(paper, odrive):
    """The drive file's limits (200 N m at each joint) are above what each of the three commands."""
    for controller in ("sofntsm", "boukattaya", "mobayen"):
        assert run_direct(paper, odrive, controller=controller).clamped_commands == 0, controller


def test_real_time_over_the_virtual_bus(paper, odrive):
    scenario = paper.with_duration(0.3)
    # a shared 2-core machine stalls Python threads for tens of ms now and then: wide time-outs
    tolerant = with_timing(odrive, heartbeat_timeout_ms=2000, watchdog_timeout_ms=2000)
    with InProcessBus(scenario, tolerant, mode="realtime") as setup:
        result = run(scenario, setup.master)
        report = setup.master.report()
    assert result.safe_stop is None and result.trace.length == scenario.n_steps
    timing = report["timing"]
    assert report["mode"] == "realtime" and report["periods"] == scenario.n_steps
    # paced by the wall clock at 1 kHz: never ahead of it; behind it only when this loaded machine
    # could not keep up, and then the slots lost are reported
    assert timing["sync_period"]["p50_us"] >= 900
    assert timing["sync_period"]["p50_us"] <= 1100 or timing["skipped_periods"] > 0
    assert 0 <= timing["sync_to_tpdos"]["p50_us"] <= timing["sync_to_tpdos"]["max_us"]
    assert report["measured_load"]["per"] == "wall-clock second"
    # the own requests `virtual` hands back in real time are told from the replies
    assert report["ignored_frames"]["own_echo"] > 0
    assert {k: v for k, v in report["ignored_frames"].items() if k != "own_echo"} == \
        {k: 0 for k in report["ignored_frames"] if k != "own_echo"}
    t = result.trace["t"]
    assert np.allclose(t, np.arange(scenario.n_steps) * 1e-3, rtol=0, atol=1e-12)


def test_the_virtual_bus_hardware_takes_the_odrive_file(paper, odrive):
    with virtual_bus_hardware(paper.with_duration(0.05), odrive) as master:
        assert type(master).__name__ == "OdriveMaster"
        assert run(paper.with_duration(0.05), master).trace.length == 50
