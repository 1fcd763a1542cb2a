"""The target smoothers: the banded penalised least-squares solve, its frequency response, confidence weighting
and missing keypoints."""

from __future__ import annotations

import numpy as np
import pytest
from egosim_mimo.filtering import (
    MAX_PENALTY,
    lowpass_targets,
    penalised_smooth,
    penalty_for_cutoff,
    smooth_targets,
)

FPS = 30.0


def dense_solution(values: np.ndarray, weights: np.ndarray, lam: float, order: int) -> np.ndarray:
    d = np.diff(np.eye(len(values)), order, axis=0)
    return np.linalg.solve(np.diag(weights) + lam * d.T @ d, weights[:, None] * values)


@pytest.mark.parametrize("order", [2, 3, 4])
def test_banded_solve_matches_the_dense_normal_equations(order):
    rng = np.random.default_rng(order)
    values = rng.standard_normal((150, 3))
    weights = rng.uniform(0.01, 1.0, 150)
    lam = penalty_for_cutoff(4.0, FPS, order)
    got = penalised_smooth(values, weights, lam, order)
    np.testing.assert_allclose(got, dense_solution(values, weights, lam, order), atol=1e-9)


def test_polynomials_below_the_penalty_order_pass_unchanged_whatever_the_weights():
    t = np.linspace(-1, 1, 300)
    cubic = np.stack([1 + 2 * t - t**2 + 0.5 * t**3, t**3, np.ones_like(t)], axis=1)
    weights = np.random.default_rng(0).uniform(0.001, 1.0, len(t))
    np.testing.assert_allclose(penalised_smooth(cubic, weights, 50.0, order=4), cubic, atol=1e-8)


@pytest.mark.parametrize(("freq", "gain"), [(0.5, 1.0), (5.0, 0.5), (12.0, 0.0)])
def test_unit_weight_gain_is_one_half_at_the_cutoff_like_a_butterworth_run_both_ways(freq, gain):
    n = 3000
    t = np.arange(n) / FPS
    positions = np.zeros((n, 1, 3))
    positions[:, 0, 0] = np.sin(2 * np.pi * freq * t)
    valid = np.ones((n, 1), dtype=bool)
    out = smooth_targets(positions, valid, np.ones((n, 1)), FPS, cutoff_hz=5.0)
    middle = slice(500, -500)  # away from the ends
    signal = positions[middle, 0, 0]

    def amplitude(x: np.ndarray) -> float:
        return float(x[middle, 0, 0] @ signal / (signal @ signal))

    assert amplitude(out) == pytest.approx(gain, abs=0.02)
    assert amplitude(out) == pytest.approx(amplitude(lowpass_targets(positions, valid, FPS, 5.0)), abs=0.03)


def test_confident_frames_pin_the_trajectory_and_uncertain_ones_are_smoothed_more():
    rng = np.random.default_rng(3)
    n = 1500
    t = np.arange(n) / FPS
    truth = np.stack([0.05 * np.sin(2 * np.pi * 0.7 * t), 0.03 * np.cos(2 * np.pi * 0.4 * t), 0.01 * t], axis=1)
    # every fifth frame is a bad, low-confidence detection (a tracker's confidence falls with its error)
    bad = np.zeros(n, dtype=bool)
    bad[::5] = True
    noise = np.where(bad[:, None], 0.02, 0.001) * rng.standard_normal((n, 3))
    positions = (truth + noise)[:, None, :]
    confidence = np.where(bad, 0.3, 1.0)[:, None]
    valid = np.ones((n, 1), dtype=bool)

    def error(power: float) -> float:
        out = smooth_targets(positions, valid, confidence, FPS, 5.0, confidence_power=power)
        return float(np.linalg.norm(out[:, 0] - truth, axis=1).mean())

    assert error(4.0) < 0.5 * error(0.0)


def test_missing_frames_stay_missing_and_gaps_do_not_disturb_their_neighbours():
    n = 600
    t = np.arange(n) / FPS
    positions = np.zeros((n, 3, 3))
    positions[..., 0] = np.sin(2 * np.pi * 0.5 * t)[:, None]
    valid = np.ones((n, 3), dtype=bool)
    valid[200:220, 0] = False  # a tracker's dropout (1-20 frames)
    valid[:, 1] = False  # never seen
    valid[5, 2] = False
    valid[300:550, 2] = False  # a long gap
    positions[~valid] = np.nan
    out = smooth_targets(positions, valid, np.where(valid, 0.9, 0.0), FPS, 5.0)
    assert np.isnan(out[~valid]).all()
    assert np.isfinite(out[valid]).all()
    # the penalty bridges the dropout smoothly; the Butterworth's linear fill bends the frames around it
    near = np.abs(out[valid[:, 0], 0] - positions[valid[:, 0], 0]).max()
    bridged = lowpass_targets(positions, valid, FPS, 5.0)
    assert near < 3e-3 and near < np.abs(bridged[valid[:, 0], 0] - positions[valid[:, 0], 0]).max() / 3
    np.testing.assert_allclose(out[valid[:, 2], 2], positions[valid[:, 2], 2], atol=1e-2)


def test_cutoff_off_or_above_nyquist_returns_the_input():
    rng = np.random.default_rng(1)
    positions = rng.standard_normal((100, 2, 3))
    valid = rng.random((100, 2)) > 0.1
    for cutoff in (0.0, 15.0, 40.0):
        out = smooth_targets(positions, valid, np.ones((100, 2)), FPS, cutoff)
        np.testing.assert_array_equal(out[valid], positions[valid])
        assert np.isnan(out[~valid]).all()


def test_cutoffs_far_below_the_frame_rate_fall_back_to_the_butterworth():
    fps, cutoff = 240.0, 1.0
    assert penalty_for_cutoff(cutoff, fps) > MAX_PENALTY
    rng = np.random.default_rng(2)
    positions = rng.standard_normal((800, 1, 3))
    valid = np.ones((800, 1), dtype=bool)
    out = smooth_targets(positions, valid, np.ones((800, 1)), fps, cutoff)
    np.testing.assert_allclose(out, lowpass_targets(positions, valid, fps, cutoff))
