import json
import math
import re

import numpy as np
import pytest

from core.metrics import JointMetrics, RunMetrics, compute_metrics, format_table, isv_caption, trace_metrics
from core.trace import Trace

DT = 1e-3  # s


def times(tf):
    return np.arange(round(tf / DT) + 1) * DT


def columns(*signals):
    return np.column_stack(signals)


def test_constant_error_integrates_by_hand():
    tf, c = 5.0, 0.3
    t = times(tf)
    e = columns(np.full(t.size, c), np.full(t.size, -2 * c))
    run = compute_metrics(t, e, np.zeros_like(e))
    # IAE = |c| tf, ITAE = |c| tf²/2; the trapezoid rule is exact for these integrands.
    assert run.joints[0].iae == pytest.approx(c * tf, rel=1e-12)
    assert run.joints[0].itae == pytest.approx(c * tf**2 / 2, rel=1e-12)
    assert run.joints[1].iae == pytest.approx(2 * c * tf, rel=1e-12)
    assert run.joints[1].itae == pytest.approx(2 * c * tf**2 / 2, rel=1e-12)
    assert run.joints[1].final_error_rad == pytest.approx(2 * c, rel=1e-12)


def test_sinusoidal_error_and_torque_integrate_by_hand():
    t = times(2 * math.pi)
    t = t * (2 * math.pi / t[-1])  # end exactly at 2π
    run = compute_metrics(t, columns(np.sin(t)), columns(3.0 * np.sin(t)))
    joint = run.joints[0]
    # ∫₀^2π |sin t| dt = 4; ∫₀^π t sin t dt = π, ∫_π^2π −t sin t dt = 3π (so ITAE = 4π);
    # ∫₀^2π 9 sin² t dt = 9π.
    assert joint.iae == pytest.approx(4.0, abs=1e-5)
    assert joint.itae == pytest.approx(4 * math.pi, abs=1e-5)
    assert joint.isv == pytest.approx(9 * math.pi, abs=1e-5)
    assert joint.peak_torque_nm == pytest.approx(3.0, abs=1e-5)
    assert joint.final_error_rad == pytest.approx(0.0, abs=1e-12)
    # A sinusoid's total variation is 4·amplitude per period.
    assert joint.chattering_nm_per_s == pytest.approx(4 * 3.0 / (2 * math.pi), rel=1e-6)


def test_square_wave_torque_total_variation_and_energy():
    tf, amplitude, steps_per_half_period = 1.0, 2.5, 100
    k = np.arange(round(tf / DT) + 1)
    tau = amplitude * (-1.0) ** (k // steps_per_half_period)  # switches at k = 100, 200, …, 1000
    run = compute_metrics(k * DT, np.zeros((k.size, 1)), columns(tau))
    switches = 10
    assert run.joints[0].chattering_nm_per_s == pytest.approx(switches * 2 * amplitude / tf, rel=1e-12)
    assert run.joints[0].isv == pytest.approx(amplitude**2 * tf, rel=1e-12)
    assert run.joints[0].peak_torque_nm == amplitude


def test_rms_error_over_the_last_window():
    t = times(10.0)
    # |e| = 3 in the first half, 0.5 (alternating sign) from t = 5 s on.
    e = np.where(t < 5.0, 3.0, 0.5 * (-1.0) ** np.arange(t.size))
    run = compute_metrics(t, columns(e, 2 * e), np.zeros((t.size, 2)), rms_window_s=2.0)
    assert run.joints[0].rms_error_rad == pytest.approx(0.5, rel=1e-12)
    assert run.joints[1].rms_error_rad == pytest.approx(1.0, rel=1e-12)
    assert compute_metrics(t, columns(e), np.zeros((t.size, 1))).joints[0].rms_error_rad is None


def test_to_dict_is_keyed_by_metric_then_joint_and_json_ready():
    t = times(1.0)
    run = compute_metrics(t, columns(np.full(t.size, 0.1), np.full(t.size, 0.2)), np.ones((t.size, 2)))
    as_dict = json.loads(json.dumps(run.to_dict()))
    assert as_dict["iae"] == {"joint1": pytest.approx(0.1), "joint2": pytest.approx(0.2)}
    assert as_dict["isv"]["joint2"] == pytest.approx(1.0)
    assert "rms_error_rad" not in as_dict
    assert all(type(v) is float for metric in as_dict.values() for v in metric.values())


@pytest.mark.parametrize(
    "t, e, tau",
    [
        (np.array([0.0, 1.0, 1.0]), np.zeros((3, 1)), np.zeros((3, 1))),
        (np.array([0.0, 1.0]), np.zeros((3, 1)), np.zeros((3, 1))),
        (np.array([0.0, 1.0]), np.zeros(2), np.zeros(2)),
        (np.array([0.0, 1.0]), np.zeros((2, 2)), np.zeros((2, 1))),
        (np.array([0.0]), np.zeros((1, 1)), np.zeros((1, 1))),
    ],
)
def test_rejects_inconsistent_inputs(t, e, tau):
    with pytest.raises(ValueError):
        compute_metrics(t, e, tau)


def joint(iae, itae, isv):
    return JointMetrics(iae, itae, isv, peak_torque_nm=0.0, final_error_rad=0.0, chattering_nm_per_s=0.0)


def test_format_table_lays_out_rows_per_controller_and_columns_per_index_and_joint():
    table = format_table(
        {
            "Proposed controller": RunMetrics((joint(0.125, 0.25, 1000.5), joint(0.0625, 0.5, 2000.25))),
            "Boukattaya et al. [22]": RunMetrics((joint(1.5, 2.5, 3.5), joint(4.5, 5.5, 6.5))),
        }
    )
    lines = table.splitlines()
    assert len(lines) == 5
    header, joints, proposed, boukattaya, caption = lines
    assert caption == "ISV: ∫ τ² dt of the commanded torque (tau)"  # no applied torque given
    assert header.index("IAE") < header.index("ITAE") < header.index("ISV")
    assert joints.split()[0] == "Joints"
    assert joints.count("Joint 1") == 3 and joints.count("Joint 2") == 3
    assert proposed.startswith("Proposed controller")
    assert proposed.split()[2:] == ["0.125", "0.0625", "0.25", "0.5", "1000.5", "2000.2"]
    assert boukattaya.split()[4:] == ["1.5", "4.5", "2.5", "5.5", "3.5", "6.5"]
    # Values are right-aligned under their joint labels.
    label_ends = [match.end() for match in re.finditer(r"Joint \d", joints)]
    for row, name in ((proposed, "Proposed controller"), (boukattaya, "Boukattaya et al. [22]")):
        value_ends = [len(name) + match.end() for match in re.finditer(r"\S+", row[len(name) :])]
        assert value_ends == label_ends


def test_format_table_rejects_mixed_joint_counts():
    with pytest.raises(ValueError):
        format_table({"a": RunMetrics((joint(1, 1, 1),)), "b": RunMetrics((joint(1, 1, 1), joint(1, 1, 1)))})


def test_isv_is_of_the_applied_torque_where_it_is_given_peak_and_chattering_of_the_command():
    t = times(1.0)
    commanded = columns(np.full(t.size, 4.0), np.full(t.size, 1.0))
    applied = np.minimum(commanded, 2.0)  # a drive's clamp at 2 N m
    run = compute_metrics(t, np.zeros_like(commanded), commanded, tau_applied_nm=applied)
    assert [joint.isv for joint in run.joints] == pytest.approx([4.0, 1.0], rel=1e-12)  # ∫ 2² dt, ∫ 1² dt
    assert run.joints[0].peak_torque_nm == 4.0
    assert run.isv_signal == "tau_applied" and compute_metrics(t, applied, applied).isv_signal == "tau"
    with pytest.raises(ValueError, match="tau_applied must have shape"):
        compute_metrics(t, commanded, commanded, tau_applied_nm=applied[:-1])


def test_trace_metrics_take_the_applied_torque_and_the_true_state_where_the_trace_has_them():
    t = times(0.1)
    trace = Trace(t.size)
    for k, tk in enumerate(t):
        trace.record(k, {"t": tk, "q": np.array([0.5]), "q_desired": np.array([0.0]), "tau": np.array([3.0]),
                         "q_true": np.array([0.25]), "tau_applied": np.array([1.0])})
    run = trace_metrics(trace)
    assert run.isv_signal == "tau_applied" and run.joints[0].isv == pytest.approx(0.1, rel=1e-12)
    assert run.joints[0].iae == pytest.approx(0.025, rel=1e-12)  # of q_true
    both = {"a": run, "b": RunMetrics(run.joints)}
    assert isv_caption({"a": run}) == "ISV: ∫ τ² dt of the torque the actuators applied (tau_applied)"
    assert isv_caption(both) == ("ISV: ∫ τ² dt of a: the torque the actuators applied (tau_applied); "
                                 "b: the commanded torque (tau)")
