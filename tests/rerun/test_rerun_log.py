"""The .rrd of a run, read back with rerun-sdk's reader: the logged values are the trace's own, sample
for sample, on sim_time; the arm, the events, the wall-clock series and the blueprint are in the file."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from core.events import Event
from sofntsm.rerun_log import log_comparison, log_run, write_comparison_rrd, write_run_rrd
from controller.two_link import TwoLinkArm
from core.trace import Trace
from tests.rerun.rrd import blueprint_views, entity_paths, entity_rows, scalar_series, static_components

DT = 1e-3  # s
N = 700
LOAD_STEP = 300  # m2_actual changes at this sample
ARM = TwoLinkArm(m1=0.5, m2=1.5, l1=1.0, l2=0.85, J1=5.0, J2=5.0)


def synthetic_trace(seed: int, n: int = N, **fixed: np.ndarray) -> Trace:
    """A trace shaped like the loop's (per-period records), with random values: nothing a logger could
    reproduce except by copying them. fixed: signals given row by row instead."""
    rng = np.random.default_rng(seed)
    trace = Trace(n)
    for k in range(n):
        values = {
            "t": k * DT,
            "q": rng.normal(size=2), "q_desired": rng.normal(size=2), "q_true": rng.normal(size=2),
            "qdot": rng.normal(size=2), "qdot_desired": rng.normal(size=2),
            "tau": rng.normal(scale=30, size=2), "tau_d": rng.normal(size=2),
            "e": rng.normal(size=2), "edot": rng.normal(size=2),
            "s": rng.normal(size=2), "sigma": rng.normal(size=2), "v_hat": rng.uniform(size=3),
            "qddot_est": rng.normal(size=2), "qddot_true": rng.normal(size=2),
            "m2_actual": 1.5 if k < LOAD_STEP else 2.0,
            "lambda": rng.normal(size=2),  # a controller internal no figure names
        }
        values.update({name: rows[k] for name, rows in fixed.items()})
        trace.record(k, values)
    return trace


def expected_ns(t_s: np.ndarray) -> np.ndarray:
    return np.rint(np.asarray(t_s) * 1e9).astype(np.int64)


@pytest.fixture(scope="module")
def trace():
    return synthetic_trace(seed=1)


@pytest.fixture(scope="module")
def rrd(trace, tmp_path_factory):
    events = [Event(0.1234, "deadline miss: period 123 late by 0.4 ms", "warning"), Event(0.65, "safe stop: drive 2 fault", "error"),
              Event(float(trace["t"][LOAD_STEP]), "load change: m2 1.5 kg -> 2 kg")]
    path = tmp_path_factory.mktemp("run") / "trace.rrd"
    written = log_run(trace, events, to=path, scenario="synthetic", controller="sofntsm", arm=ARM.joint_positions)
    assert written == path
    return path


@pytest.mark.parametrize("entity, signal, column", [
    ("/q/1", "q", 0), ("/q_desired/2", "q_desired", 1), ("/tau/2", "tau", 1), ("/s/1", "s", 0),
    ("/sigma/2", "sigma", 1), ("/v_hat/0", "v_hat", 0), ("/v_hat/2", "v_hat", 2), ("/tau_d/1", "tau_d", 0),
    ("/qddot_est/2", "qddot_est", 1), ("/qddot_true/2", "qddot_true", 1), ("/lambda/1", "lambda", 0),
])
def test_logged_values_are_the_trace_sample_for_sample(rrd, trace, entity, signal, column):
    t_ns, values = scalar_series(rrd, entity)
    np.testing.assert_array_equal(t_ns, expected_ns(trace["t"]))
    np.testing.assert_array_equal(values, trace[signal][:, column])


def test_a_scalar_signal_is_one_entity(rrd, trace):
    t_ns, values = scalar_series(rrd, "/m2_actual")
    np.testing.assert_array_equal(t_ns, expected_ns(trace["t"]))
    np.testing.assert_array_equal(values, trace["m2_actual"])


def test_sim_time_lands_on_whole_nanoseconds(tmp_path):
    # 0.003 * 1e9 is 2999999.9999999995 in floating point: truncating would log 2999999 ns.
    t = np.array([0.0, 0.001, 0.002, 0.003, 0.007, 1.001])
    trace = {"t": t, "tau": np.zeros((t.size, 2))}
    log_run(trace, to=tmp_path / "t.rrd")
    t_ns, _ = scalar_series(tmp_path / "t.rrd", "/tau/1")
    assert t_ns.tolist() == [0, 1_000_000, 2_000_000, 3_000_000, 7_000_000, 1_001_000_000]


def test_series_carry_names_and_the_reference_is_drawn_grey(rrd):
    actual = static_components(rrd, "/q/1")
    desired = static_components(rrd, "/q_desired/1")
    assert actual["SeriesLines:names"] == ["q1 (rad)"]
    assert desired["SeriesLines:names"] == ["q_desired1 (rad)"]
    assert actual["SeriesLines:colors"] != desired["SeriesLines:colors"]


def test_events_and_the_load_change_are_text_logs_at_their_time(rrd, trace):
    rows = entity_rows(rrd, "/events")
    load_t = trace["t"][LOAD_STEP]
    assert rows["sim_time"] == expected_ns([0.1234, load_t, 0.65]).tolist()
    texts = [text[0] for text in rows["TextLog:text"]]
    assert texts[0] == "deadline miss: period 123 late by 0.4 ms"
    assert texts[1] == "load change: m2 1.5 kg -> 2 kg"
    assert texts[2] == "safe stop: drive 2 fault"
    assert [level[0] for level in rows["TextLog:level"]] == ["WARN", "INFO", "ERROR"]


def test_events_are_the_runs_own_none_derived_from_the_trace(tmp_path, trace):
    log_run(trace, [], to=tmp_path / "r.rrd")  # the trace's m2 changes at LOAD_STEP: no event made of it
    assert not entity_rows(tmp_path / "r.rrd", "/events")


def test_the_arm_is_drawn_per_sample_from_forward_kinematics(tmp_path):
    l1, l2 = ARM.l1, ARM.l2
    poses = np.array([[0.0, 0.0], [math.pi / 2, 0.0], [0.0, math.pi / 2], [math.pi, -math.pi / 2]])
    # Planar arm, q1 from the x-axis, q2 relative; the 2-D view's y points down, so y is stored negated.
    elbows = [(l1, 0.0), (0.0, -l1), (l1, 0.0), (-l1, 0.0)]
    tips = [(l1 + l2, 0.0), (0.0, -(l1 + l2)), (l1, -l2), (-l1, -l2)]
    desired = np.zeros_like(poses)
    trace = synthetic_trace(seed=2, n=len(poses), q_true=poses, q_desired=desired)
    log_run(trace, to=tmp_path / "arm.rrd", arm=ARM.joint_positions)

    actual = entity_rows(tmp_path / "arm.rrd", "/arm/actual")
    assert actual["sim_time"] == expected_ns(trace["t"]).tolist()
    for k, strips in enumerate(actual["LineStrips2D:strips"]):
        assert len(strips) == 1
        np.testing.assert_allclose(strips[0], [(0.0, 0.0), elbows[k], tips[k]], atol=1e-6)
    ghost = entity_rows(tmp_path / "arm.rrd", "/arm/desired")
    for strips in ghost["LineStrips2D:strips"]:
        np.testing.assert_allclose(strips[0], [(0.0, 0.0), (l1, 0.0), (l1 + l2, 0.0)], atol=1e-6)
    # The ghost is fainter: a lower alpha (the low byte of rerun's packed RGBA).
    alpha = {name: static_components(tmp_path / "arm.rrd", f"/arm/{name}")["LineStrips2D:colors"][0] & 0xFF
             for name in ("actual", "desired")}
    assert alpha["desired"] < alpha["actual"]


def test_no_arm_without_a_model(tmp_path, trace):
    log_run(trace, to=tmp_path / "r.rrd")
    assert not any(path.startswith("/arm") for path in entity_paths(tmp_path / "r.rrd"))


def test_wall_clock_series_go_on_the_wall_time_timeline(tmp_path, trace):
    rng = np.random.default_rng(3)
    wall_t = np.cumsum(rng.uniform(0.9e-3, 1.1e-3, size=50))
    jitter = rng.normal(scale=1e-5, size=50)
    latency = rng.uniform(size=(50, 2))
    log_run(trace, to=tmp_path / "rt.rrd",
            wall_series={"period_jitter_s": (wall_t, jitter), "frame_latency_s": (wall_t, latency)})
    t_ns, values = scalar_series(tmp_path / "rt.rrd", "/realtime/period_jitter_s", timeline="wall_time")
    np.testing.assert_array_equal(t_ns, expected_ns(wall_t))
    np.testing.assert_array_equal(values, jitter)
    _, second = scalar_series(tmp_path / "rt.rrd", "/realtime/frame_latency_s/2", timeline="wall_time")
    np.testing.assert_array_equal(second, latency[:, 1])
    names = {view["name"] for view in blueprint_views(tmp_path / "rt.rrd")}
    assert "period_jitter_s" in names


def test_the_blueprint_lays_out_the_papers_figures(rrd):
    views = blueprint_views(rrd)
    by_name = {view["name"]: view for view in views}
    fig3 = by_name["Fig. 3 Position tracking, joint 1"]
    assert fig3["class"] == "TimeSeries"
    assert {"/q/1", "/q_desired/1"} <= set(fig3["contents"])
    assert "/q/2" not in fig3["contents"]
    for name, entity in [("Fig. 5 Position tracking errors, joint 2", "/e/2"),
                         ("Fig. 6 Control torques, joint 2", "/tau/2"),
                         ("Fig. 7 Sliding surfaces s, joint 1", "/s/1"), ("Fig. 8 Adaptive parameters", "/v_hat/0"),
                         ("Acceleration estimate vs true, joint 1", "/qddot_est/1")]:
        assert entity in by_name[name]["contents"], name
    classes = {view["class"] for view in views}
    assert {"2D", "TextLog"} <= classes


def test_a_failed_recording_leaves_no_file(tmp_path):
    bad = {"t": np.arange(3) * DT, "q": np.zeros((2, 2))}  # a signal shorter than the time signal
    with pytest.raises(ValueError, match="q"):
        log_run(bad, to=tmp_path / "bad.rrd")
    assert list(tmp_path.iterdir()) == []


def test_comparison_records_each_controller_beside_the_others(tmp_path):
    traces = {"sofntsm": synthetic_trace(seed=4), "mobayen": synthetic_trace(seed=5)}
    load = [Event(float(traces["sofntsm"]["t"][LOAD_STEP]), "load change: m2 1.5 kg -> 2 kg")]
    path = log_comparison({name: (trace, load) for name, trace in traces.items()}, tmp_path / "compare.rrd",
                          scenario="synthetic", arm=ARM.joint_positions)
    for name, trace in traces.items():
        t_ns, q1 = scalar_series(path, f"/{name}/q/1")
        np.testing.assert_array_equal(t_ns, expected_ns(trace["t"]))
        np.testing.assert_array_equal(q1, trace["q"][:, 0])
        _, tau2 = scalar_series(path, f"/{name}/tau/2")
        np.testing.assert_array_equal(tau2, trace["tau"][:, 1])
        assert entity_rows(path, f"/{name}/events")["TextLog:text"] == [["load change: m2 1.5 kg -> 2 kg"]]
        assert static_components(path, f"/{name}/q/1")["SeriesLines:names"] == [f"{name} q1 (rad)"]
        # The reference is the scenario's, not the controller's: named alike under every controller.
        assert static_components(path, f"/{name}/q_desired/1")["SeriesLines:names"] == ["q_desired1 (rad)"]
    by_name = {view["name"]: view for view in blueprint_views(path)}
    fig12 = set(by_name["Fig. 12 Position tracking, joint 1"]["contents"])
    assert {"/sofntsm/q/1", "/mobayen/q/1", "/sofntsm/q_desired/1"} <= fig12
    assert {"/sofntsm/tau/2", "/mobayen/tau/2"} <= set(by_name["Fig. 14 Control torques, joint 2"]["contents"])
    arm = next(view for view in by_name.values() if view["class"] == "2D")
    assert {"/sofntsm/arm/actual", "/mobayen/arm/actual"} <= set(arm["contents"])


def test_a_real_run_of_the_paper_scenario(tmp_path, fmu3):
    from sofntsm.run import run_direct
    from core.scenario import load_scenario

    from tests.rerun.rrd import RrdReader

    scenario = load_scenario("scenarios/paper.toml").with_duration(2.05)  # through the load change at 2 s
    runs = {name: run_direct(scenario, name) for name in ("sofntsm", "mobayen")}
    path = write_run_rrd(runs["sofntsm"], tmp_path)
    trace = runs["sofntsm"].result.trace
    for entity, signal, column in [("/tau/2", "tau", 1), ("/s/1", "s", 0), ("/v_hat/0", "v_hat", 0), ("/q/1", "q", 0)]:
        t_ns, values = scalar_series(path, entity)
        np.testing.assert_array_equal(t_ns, expected_ns(trace["t"]))
        np.testing.assert_array_equal(values, trace[signal][:, column])
    assert [text[0] for text in entity_rows(path, "/events")["TextLog:text"]] == ["load change: m2 1.5 kg -> 2 kg"]
    assert RrdReader(path).blueprints()

    compare = write_comparison_rrd(runs, tmp_path / "compare.rrd")
    for name, run in runs.items():
        _, tau1 = scalar_series(compare, f"/{name}/tau/1")
        np.testing.assert_array_equal(tau1, run.result.trace["tau"][:, 0])
    _, gamma = scalar_series(compare, "/mobayen/gamma_hat/1")  # a controller's own signal, logged generically
    np.testing.assert_array_equal(gamma, runs["mobayen"].result.trace["gamma_hat"][:, 0])


SIX_JOINT_URDF = Path(__file__).resolve().parents[2] / "controller" / "models" / "six_joint_arm.urdf"


def six_joint_trace(n: int = 40) -> Trace:
    rng = np.random.default_rng(7)
    trace = Trace(n)
    for k in range(n):
        trace.record(k, {"t": k * DT, "q": rng.normal(size=6), "q_desired": rng.normal(size=6),
                         "q_true": rng.uniform(-math.pi, math.pi, 6), "tau": rng.normal(size=6),
                         "e": rng.normal(size=6), "s": rng.normal(size=6), "v_hat": rng.uniform(size=3)})
    return trace


def test_six_joints_get_six_panels_and_a_spatial_arm_at_pinocchios_placements(tmp_path):
    pin = pytest.importorskip("pinocchio", reason="pinocchio not importable: pip install sofntsm-hil[urdf]")
    from controller.urdf_model import UrdfModel

    trace = six_joint_trace()
    path = log_run(trace, to=tmp_path / "six.rrd", arm=UrdfModel(SIX_JOINT_URDF).joint_positions)
    names = [view["name"] for view in blueprint_views(path)]
    for figure in ("Fig. 3 Position tracking", "Fig. 5 Position tracking errors", "Fig. 6 Control torques",
                   "Fig. 7 Sliding surfaces s"):
        assert sorted(name for name in names if name.startswith(figure + ", joint")) == \
            [f"{figure}, joint {j}" for j in range(1, 7)]
    assert "3D" in {view["class"] for view in blueprint_views(path)}
    _, tau6 = scalar_series(path, "/tau/6")
    np.testing.assert_array_equal(tau6, trace["tau"][:, 5])

    model = pin.buildModelFromUrdf(str(SIX_JOINT_URDF))
    data = model.createData()
    actual = entity_rows(path, "/arm/actual")
    assert actual["sim_time"] == expected_ns(trace["t"]).tolist()
    for q, strips in zip(trace["q_true"], actual["LineStrips3D:strips"]):
        pin.forwardKinematics(model, data, q)
        joints = [data.oMi[j].translation for j in range(1, 7)]
        assert len(strips) == 1 and len(strips[0]) == 7
        np.testing.assert_allclose(strips[0][:6], joints, atol=1e-6)  # float32 in the file


def test_arm_points_of_the_wrong_length_are_refused(tmp_path, trace):
    with pytest.raises(ValueError, match="actual arm has points of shape"):
        log_run(trace, to=tmp_path / "r.rrd", arm={"actual": np.zeros((3, 3, 3))})
    assert list(tmp_path.iterdir()) == []
