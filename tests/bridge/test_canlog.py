"""A run's candump log decodes with the project's DBC to the values that were sent."""

from __future__ import annotations

import re

import can
import cantools
import numpy as np

from bridge.cia402.codec import Cia402Codec
from bridge.cia402.dbc import SHIPPED_DBC, database_for
from bridge.inprocess import InProcessBus
from tests.bridge.conftest import run

# candump -L: "(timestamp) channel id#data", python-can adds the direction (R/T) as candump -x does
CANDUMP_LINE = re.compile(r"^\(\d+\.\d{6}\) \S+ [0-9A-F]{3}#(R|[0-9A-F]*)( [RT])?$")


def test_the_shipped_dbc_is_the_one_of_the_shipped_configuration(config):
    assert SHIPPED_DBC.read_bytes() == database_for(config).as_dbc_string().encode()


def test_the_dbc_follows_the_pdo_layout(config, monkeypatch):
    """Another mapping (velocity before position in TPDO1) moves the signals: the DBC is read from
    the PDO maps, not written beside them."""
    from bridge.cia402 import profile

    monkeypatch.setattr(profile, "TPDO_LAYOUT", {1: (profile.VELOCITY_ACTUAL, profile.POSITION_ACTUAL),
                                                 2: (profile.STATUSWORD, profile.TORQUE_ACTUAL)})
    tpdo1 = database_for(config).get_message_by_name("TPDO1_elbow")
    assert tpdo1.frame_id == 0x182 and tpdo1.length == 8
    assert {s.name: s.start for s in tpdo1.signals} == {"elbow_velocity_actual": 0, "elbow_position_actual": 32}
    shipped = cantools.database.load_file(SHIPPED_DBC).get_message_by_name("TPDO1_elbow")
    assert {s.name: s.start for s in shipped.signals} == {"elbow_position_actual": 0, "elbow_velocity_actual": 32}


def test_log_decodes_with_the_dbc_to_the_values_sent(paper, config, tmp_path):
    scenario = paper.with_duration(0.2)
    log = tmp_path / "run.log"
    with InProcessBus(scenario, config, can_log=log) as setup:
        result = run(scenario, setup.master)
    lines = log.read_text().splitlines()
    assert lines and all(CANDUMP_LINE.match(line) for line in lines), lines[:3]

    db = cantools.database.load_file(SHIPPED_DBC)
    frames = list(can.LogReader(str(log)))  # python-can reads candump .log back
    decoded: dict[str, list[dict]] = {}
    raw: dict[str, list[dict]] = {}
    for msg in frames:
        if msg.arbitration_id not in {m.frame_id for m in db.messages} or msg.is_error_frame:
            continue
        message = db.get_message_by_frame_id(msg.arbitration_id)
        decoded.setdefault(message.name, []).append(message.decode(msg.data))
        raw.setdefault(message.name, []).append(message.decode(msg.data, scaling=False))
    n = result.trace.length
    assert len(decoded["SYNC"]) == n

    q, tau = result.trace["q"], result.trace["tau"]
    # what the master decoded (the trace's q) is what the drives sent: counts, direction included
    assert [f["shoulder_position_actual"] for f in raw["TPDO1_shoulder"]] == np.rint(q[:, 0] * 1e5).astype(int).tolist()
    assert [f["elbow_position_actual"] for f in raw["TPDO1_elbow"]] == np.rint(-q[:, 1] * 1e5).astype(int).tolist()
    assert np.allclose([f["elbow_position_actual"] for f in decoded["TPDO1_elbow"]], q[:, 1], rtol=0, atol=1e-12)
    assert np.allclose([f["shoulder_velocity_actual"] for f in decoded["TPDO1_shoulder"]], result.trace["qdot"][:, 0],
                       rtol=0, atol=1e-12)
    # what the controller commanded is on the wire: per mille, then the safe state at the end
    wire = np.array([Cia402Codec(config.joints).torque_to_wire(t) for t in tau])
    for j, name in enumerate(("shoulder", "elbow")):
        commands = raw[f"RPDO1_{name}"]
        assert [f[f"{name}_target_torque"] for f in commands[:n]] == wire[:, j].tolist()
        assert {f[f"{name}_controlword"] for f in commands[:n]} == {0x0F}
        assert commands[n:] == [{f"{name}_controlword": 0x07, f"{name}_target_torque": 0}]
        states = {f[f"{name}_statusword"] & 0x6F for f in raw[f"TPDO2_{name}"]}
        assert states == {0x27}  # operation enabled in every period
        heartbeats = [str(f[f"{name}_nmt_state"]) for f in decoded[f"HEARTBEAT_{name}"]]
        assert heartbeats[0] == "boot_up" and "pre_operational" in heartbeats  # the drives' boot
