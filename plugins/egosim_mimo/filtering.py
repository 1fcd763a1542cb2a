"""Zero-phase low-pass of keypoint targets before IK, tolerant of missing keypoints."""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, sosfiltfilt


def lowpass_targets(
    positions: np.ndarray, valid: np.ndarray, fps: float, cutoff_hz: float, order: int = 4
) -> np.ndarray:
    """(T, K, 3) positions low-passed per keypoint (Butterworth run forwards and backwards: flat passband).

    Gaps are bridged by linear interpolation for the filter only: frames that were missing stay NaN, so the
    IK still treats them as missing. A cutoff at or above Nyquist, or 0, returns the input unchanged.
    """
    out = np.where(valid[..., None], positions, np.nan)
    n = positions.shape[0]
    if cutoff_hz <= 0 or cutoff_hz >= 0.5 * fps or n < 16:
        return out
    sos = butter(order, cutoff_hz, fs=fps, output="sos")
    frames = np.arange(n)
    for k in range(positions.shape[1]):
        ok = valid[:, k]
        if ok.sum() < 2:
            continue
        filled = np.stack([np.interp(frames, frames[ok], positions[ok, k, a]) for a in range(3)], axis=1)
        out[:, k] = np.where(ok[:, None], sosfiltfilt(sos, filled, axis=0), np.nan)
    return out
