import math

import numpy as np
import pytest

from core.measurement import NOISE_BLOCK, Chain, GaussianNoise, Identity, Quantizer, measurement_from_spec
from core.spec import SpecError

Q = np.array([0.2, 2.1])
QDOT = np.array([0.0, -0.1])
DT = 1e-3  # s, control period of the sampling grid
HOLD = 0.01  # s, the paper's noise sample time


def noise_trace(stage, times, q=Q, qdot=QDOT):
    """Measured minus true state at each time: arrays (len(times), 2, n) with [:, 0] on q, [:, 1] on qdot."""
    out = []
    for t in times:
        q_meas, qdot_meas = stage(float(t), q, qdot)
        out.append([q_meas - q, qdot_meas - qdot])
    return np.array(out)


def grid(n_periods):
    """t = k·DT for k = 0 … n_periods, computed by multiplication."""
    return np.arange(n_periods + 1) * DT


def test_identity_passes_the_state_through():
    q_meas, qdot_meas = Identity()(0.3, Q, QDOT)
    np.testing.assert_array_equal(q_meas, Q)
    np.testing.assert_array_equal(qdot_meas, QDOT)


def test_noise_is_reproducible_for_a_seed_and_differs_for_another():
    times = grid(500)
    first = noise_trace(GaussianNoise(0.001, HOLD, seed=1), times)
    again = noise_trace(GaussianNoise(0.001, HOLD, seed=1), times)
    other = noise_trace(GaussianNoise(0.001, HOLD, seed=2), times)
    np.testing.assert_array_equal(first, again)
    assert np.all(first[:, 0] != other[:, 0])


def test_reset_restarts_the_same_sequence():
    stage = GaussianNoise(0.001, HOLD, seed=7)
    times = grid(300)
    first = noise_trace(stage, times)
    stage.reset()
    np.testing.assert_array_equal(noise_trace(stage, times), first)


def test_noise_depends_on_the_time_only_not_on_the_calling_order():
    """Values are drawn a block of hold periods at a time: jumping back and forth across blocks
    (as a run after a skipped period or a second stage would) gives what calls in order give."""
    hold_periods = np.arange(3 * NOISE_BLOCK + 7)
    times = hold_periods * HOLD
    in_order = noise_trace(GaussianNoise(0.001, HOLD, seed=3, on="both"), times)
    shuffled = np.random.default_rng(0).permutation(len(times))
    jumping = noise_trace(GaussianNoise(0.001, HOLD, seed=3, on="both"), times[shuffled])
    np.testing.assert_array_equal(jumping, in_order[shuffled])
    # and a block's values are not a neighbour's again
    per_block = in_order[: 3 * NOISE_BLOCK, 0, 0].reshape(3, NOISE_BLOCK)
    assert len({tuple(block) for block in per_block}) == 3


@pytest.mark.parametrize("accumulated", [False, True], ids=["t=k*dt", "t+=dt"])
def test_noise_value_changes_exactly_at_each_hold_boundary(accumulated):
    n_steps = 5000  # 5 s at 1 ms
    times = np.cumsum(np.full(n_steps, DT)) if accumulated else grid(n_steps)[1:]
    times = np.concatenate([[0.0], times])
    offsets = noise_trace(GaussianNoise(0.001, HOLD, seed=3), times)[:, 0]
    changes_at = np.flatnonzero(np.any(np.diff(offsets, axis=0) != 0, axis=1)) + 1
    steps_per_hold = round(HOLD / DT)
    np.testing.assert_array_equal(changes_at, np.arange(steps_per_hold, n_steps + 1, steps_per_hold))


def test_noise_has_zero_mean_and_the_requested_variance():
    variance = 0.001
    n_periods = 20_000
    samples = noise_trace(GaussianNoise(variance, HOLD, seed=11), np.arange(n_periods) * HOLD)[:, 0].ravel()
    n = samples.size
    # Sample variance of n normal draws has relative standard deviation sqrt(2/(n−1)) ≈ 0.5 %; allow 5σ.
    assert np.var(samples, ddof=1) == pytest.approx(variance, rel=5 * math.sqrt(2 / (n - 1)))
    assert abs(np.mean(samples)) < 5 * math.sqrt(variance / n)


def test_noise_is_independent_across_joints_and_channels():
    n_periods = 5000
    offsets = noise_trace(GaussianNoise(0.001, HOLD, seed=5, on="both"), np.arange(n_periods) * HOLD)
    q_joint0, q_joint1, qdot_joint0 = offsets[:, 0, 0], offsets[:, 0, 1], offsets[:, 1, 0]
    for a, b in ((q_joint0, q_joint1), (q_joint0, qdot_joint0)):
        assert abs(np.corrcoef(a, b)[0, 1]) < 5 / math.sqrt(n_periods)


def test_noise_touches_only_the_chosen_channel_and_joints():
    times = grid(100)
    on_q = noise_trace(GaussianNoise(0.001, HOLD, seed=1, on="q"), times)
    on_qdot = noise_trace(GaussianNoise(0.001, HOLD, seed=1, on="qdot"), times)
    on_both = noise_trace(GaussianNoise(0.001, HOLD, seed=1, on="both"), times)
    on_joint1 = noise_trace(GaussianNoise(0.001, HOLD, seed=1, joints=[1]), times)
    np.testing.assert_array_equal(on_q[:, 1], 0.0)
    np.testing.assert_array_equal(on_qdot[:, 0], 0.0)
    assert np.all(on_q[:, 0] != 0) and np.all(on_qdot[:, 1] != 0)
    np.testing.assert_array_equal(on_joint1[:, :, 0], 0.0)
    # Each (channel, joint) has its own stream: restricting the stage does not change the values drawn.
    np.testing.assert_array_equal(on_both[:, 0], on_q[:, 0])
    np.testing.assert_array_equal(on_both[:, 1], on_qdot[:, 1])
    np.testing.assert_array_equal(on_joint1[:, 0, 1], on_q[:, 0, 1])


@pytest.mark.parametrize(
    "kwargs",
    [
        {"variance_rad2": -0.1},
        {"hold_s": 0.0},
        {"seed": -1},
        {"seed": 1.5},
        {"on": "position"},
        {"joints": [0, 0]},
    ],
)
def test_noise_rejects_bad_parameters(kwargs):
    with pytest.raises(ValueError):
        GaussianNoise(**{"variance_rad2": 0.001, "hold_s": HOLD, "seed": 1, **kwargs})


def test_quantizer_rounds_to_the_nearest_step():
    q_meas, qdot_meas = Quantizer(0.01, 0.5)(0.0, [0.234, -0.236, 0.0049], [1.26, -0.74, 0.2])
    np.testing.assert_allclose(q_meas, [0.23, -0.24, 0.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(qdot_meas, [1.5, -0.5, 0.0], rtol=0, atol=1e-15)


def test_chain_applies_stages_in_order():
    noise = GaussianNoise(0.001, HOLD, seed=4)
    chain = Chain(GaussianNoise(0.001, HOLD, seed=4), Quantizer(0.01, 0.001))
    for t in grid(50):
        noisy_q, _ = noise(float(t), Q, QDOT)
        q_meas, qdot_meas = chain(float(t), Q, QDOT)
        np.testing.assert_allclose(q_meas, np.round(noisy_q / 0.01) * 0.01, rtol=0, atol=1e-15)
        np.testing.assert_allclose(qdot_meas, QDOT, rtol=0, atol=1e-15)


def test_chain_reset_resets_every_stage():
    chain = Chain(Identity(), GaussianNoise(0.001, HOLD, seed=9))
    first = noise_trace(chain, grid(100))
    chain.reset()
    np.testing.assert_array_equal(noise_trace(chain, grid(100)), first)


def test_spec_of_the_paper_noise_case():
    spec = {"noise": {"type": "gaussian", "variance": 0.001, "hold_s": 0.01, "seed": 1, "on": "q"}}
    times = grid(200)
    np.testing.assert_array_equal(
        noise_trace(measurement_from_spec(spec, 2), times), noise_trace(GaussianNoise(0.001, 0.01, seed=1), times)
    )


def test_spec_with_noise_and_quantizer_quantizes_the_noisy_state():
    spec = {
        "noise": {"type": "gaussian", "variance": 0.001, "hold_s": 0.01, "seed": 1, "on": "both", "joints": [1]},
        "quantizer": {"q_lsb_rad": 0.01, "qdot_lsb_rad_s": 0.02},
    }
    stage = measurement_from_spec(spec, 2)
    q_meas, qdot_meas = stage(0.0, Q, QDOT)
    np.testing.assert_allclose(q_meas / 0.01, np.round(q_meas / 0.01), rtol=0, atol=1e-9)
    np.testing.assert_allclose(qdot_meas / 0.02, np.round(qdot_meas / 0.02), rtol=0, atol=1e-9)
    assert q_meas[0] == pytest.approx(0.2, abs=1e-15)


def test_empty_spec_is_the_identity():
    q_meas, qdot_meas = measurement_from_spec({}, 2)(0.5, Q, QDOT)
    np.testing.assert_array_equal(q_meas, Q)
    np.testing.assert_array_equal(qdot_meas, QDOT)


NOISE = {"type": "gaussian", "variance": 0.001, "hold_s": 0.01, "seed": 1}


@pytest.mark.parametrize(
    "spec, key",
    [
        ({"noise": {**NOISE, "varianc": 0.001}}, "measurement.noise.varianc"),
        ({"noise": {**NOISE, "type": "uniform"}}, "measurement.noise.type"),
        ({"noise": {k: v for k, v in NOISE.items() if k != "seed"}}, "measurement.noise.seed"),
        ({"noise": {**NOISE, "seed": 1.0}}, "measurement.noise.seed"),
        ({"noise": {**NOISE, "variance": "0.001"}}, "measurement.noise.variance"),
        ({"noise": {**NOISE, "variance": -0.001}}, "measurement.noise.variance"),
        ({"noise": {**NOISE, "hold_s": 0}}, "measurement.noise.hold_s"),
        ({"noise": {**NOISE, "on": "positions"}}, "measurement.noise.on"),
        ({"noise": {**NOISE, "joints": [0, 2]}}, "measurement.noise.joints[1]"),
        ({"noise": {**NOISE, "joints": [1, 1]}}, "measurement.noise.joints"),
        ({"noise": {**NOISE, "joints": 1}}, "measurement.noise.joints"),
        ({"noise": 0.001}, "measurement.noise"),
        ({"quantizer": {"q_lsb_rad": 0.01}}, "measurement.quantizer.qdot_lsb_rad_s"),
        ({"filter": {}}, "measurement.filter"),
    ],
)
def test_spec_errors_name_the_key_path(spec, key):
    with pytest.raises(SpecError) as caught:
        measurement_from_spec(spec, 2)
    assert caught.value.key == key
