"""`egosim.spectrum.noise_cutoff_hz` on hand-made signals: known noise, known motion band."""

import numpy as np
import pytest
from egosim.spectrum import MIN_FRAMES, noise_cutoff_hz

FPS = 30.0


def motion(n: int, fps: float = FPS, top_hz: float = 2.0, seed: int = 0) -> np.ndarray:
    """(n, 4, 3) keypoints (m) moving by ±5 cm with sinusoids between 0.3 Hz and top_hz."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fps
    out = np.zeros((n, 4, 3))
    for f in np.linspace(0.3, top_hz, 6):
        out += 0.05 / 6 * np.sin(2 * np.pi * f * t[:, None, None] + rng.uniform(0, 2 * np.pi, (4, 3))[None])
    return out


def with_noise(x: np.ndarray, sigma_m: float, seed: int = 1) -> np.ndarray:
    return x + np.random.default_rng(seed).normal(0.0, sigma_m, x.shape)


def estimate(x: np.ndarray, fps: float = FPS):
    return noise_cutoff_hz(x, np.ones(x.shape[:2], dtype=bool), fps)


@pytest.mark.parametrize("sigma_mm", [1.0, 3.0, 10.0])
def test_white_noise_level_is_measured(sigma_mm):
    est = estimate(with_noise(motion(900), sigma_mm / 1000))
    assert est.noise_mm == pytest.approx(sigma_mm, rel=0.15)
    assert est.keypoints == 4


def test_cutoff_sits_above_the_motion_and_falls_as_noise_rises():
    clean_band = motion(900, top_hz=2.0)
    cutoffs = [estimate(with_noise(clean_band, s / 1000)).cutoff_hz for s in (0.3, 3.0, 30.0)]
    assert cutoffs[0] > cutoffs[1] > cutoffs[2]
    assert cutoffs[1] > 2.0  # the motion itself (≤ 2 Hz) is kept where it stands above the noise


def test_broadband_motion_without_noise_is_barely_smoothed():
    # motion with power up to 12 Hz at 30 fps: nothing to call noise below it
    est = estimate(with_noise(motion(900, top_hz=12.0), 1e-5))
    assert est.cutoff_hz > 11.0


def test_short_or_unseen_sessions_give_no_cutoff():
    assert estimate(with_noise(motion(MIN_FRAMES - 1), 0.003)).cutoff_hz is None
    x = with_noise(motion(300), 0.003)
    valid = np.zeros(x.shape[:2], dtype=bool)
    valid[::2] = True  # every keypoint seen in half the frames only
    est = noise_cutoff_hz(x, valid, FPS)
    assert est.cutoff_hz is None and est.keypoints == 0


def test_gaps_are_bridged_not_counted_as_noise():
    x = with_noise(motion(900), 0.002)
    valid = np.ones(x.shape[:2], dtype=bool)
    valid[100:120, 0] = False
    x[100:120, 0] = np.nan
    full, gapped = estimate(with_noise(motion(900), 0.002)), noise_cutoff_hz(x, valid, FPS)
    assert gapped.noise_mm == pytest.approx(full.noise_mm, rel=0.1)
    assert gapped.cutoff_hz == pytest.approx(full.cutoff_hz, rel=0.15)
