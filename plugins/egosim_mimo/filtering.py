"""Smoothing of keypoint targets before IK, tolerant of missing keypoints.

`smooth_targets` (the default) is a confidence-weighted penalised least-squares smoother (Whittaker–Henderson):
per keypoint it minimises  sum_t w_t |x_t - y_t|^2 + lam * sum_t |D^d x_t|^2  with D^d the d-th difference,
so a confident detection pins the trajectory and an uncertain one is mostly replaced by its neighbours. The
system is banded (bandwidth d), so each keypoint costs one O(T) banded Cholesky solve for all three axes.
`lowpass_targets` (`egosim.cleaning.lowpass_tracks`) is the earlier fixed zero-phase Butterworth low-pass, kept
for comparison (bench) and as the fallback below.
"""

from __future__ import annotations

from math import comb

import numpy as np
from egosim.cleaning import lowpass_tracks as lowpass_targets  # re-exported
from egosim.cleaning import smooth_each_track
from scipy.linalg import solveh_banded

#: Order of the difference penalty: 4 gives a roll-off close to the 4th-order Butterworth run both ways
#: (1 / (1 + (f / fc)^8) for unit weights); 2 and 3 let more noise through (docs/benchmarks/mimo.md).
PENALTY_ORDER = 4
#: Data weight = confidence ** CONFIDENCE_POWER, tuned once on synthetic seeds 1–3 (flat between 3 and 6).
CONFIDENCE_POWER = 4.0
#: Smallest data weight: missing frames get it too (on the linear interpolation across the gap), so long gaps
#: and uncertain stretches keep the banded system well conditioned (condition number ~ 256 lam / WEIGHT_FLOOR).
WEIGHT_FLOOR = 1e-3
#: Above this penalty (cutoffs far below the frame rate: < 0.64 Hz at 30 fps, < 2.5 Hz at 120 fps) the system
#: is too ill-conditioned for float64, and `smooth_targets` falls back to `lowpass_targets`.
MAX_PENALTY = 1e7


def penalty_for_cutoff(cutoff_hz: float, fps: float, order: int = PENALTY_ORDER) -> float:
    """The penalty weight whose unit-weight smoother halves a sinusoid at cutoff_hz, as a Butterworth low-pass
    run forwards and backwards does: with unit weights (and away from the ends) the gain at f is
    1 / (1 + lam * (2 sin(pi f / fps))^(2 order))."""
    return float((2.0 * np.sin(np.pi * cutoff_hz / fps)) ** (-2 * order))


def _difference_bands(n: int, order: int, lam: float) -> np.ndarray:
    """lam * D^T D in the upper banded storage that solveh_banded takes ((order + 1, n))."""
    c = np.array([(-1) ** (order - i) * comb(order, i) for i in range(order + 1)], dtype=float)
    rows = n - order  # rows of D; row j touches columns j..j+order
    bands = np.zeros((order + 1, n))
    for k in range(order + 1):  # k-th superdiagonal: sum over rows of D of c[a] * c[a + k]
        diagonal = np.zeros(n - k)
        for a in range(order + 1 - k):
            diagonal[a : a + rows] += c[a] * c[a + k]
        bands[order - k, k:] = lam * diagonal
    return bands


def penalised_smooth(values: np.ndarray, weights: np.ndarray, lam: float, order: int = PENALTY_ORDER) -> np.ndarray:
    """(T, C) values smoothed jointly with (T,) positive data weights (non-finite values count as 0).

    The system's condition number is about 256 lam / min(weights): keep that well below 1e16."""
    values = np.where(np.isfinite(values), values, 0.0)
    bands = _difference_bands(len(values), order, lam)
    bands[order] += weights
    return solveh_banded(bands, weights[:, None] * values, check_finite=False)


def smooth_targets(
    positions: np.ndarray,
    valid: np.ndarray,
    confidence: np.ndarray,
    fps: float,
    cutoff_hz: float,
    confidence_power: float = CONFIDENCE_POWER,
    order: int = PENALTY_ORDER,
) -> np.ndarray:
    """(T, K, 3) positions smoothed per keypoint, each frame weighted by confidence ** confidence_power.

    cutoff_hz is where the gain is 1/2 (as for `lowpass_targets`) while the detector is fully confident; less
    confident stretches are smoothed more. Frames that were missing stay NaN, so the IK still treats them as missing. A cutoff at
    or above Nyquist, or 0, returns the input unchanged."""
    out = np.where(valid[..., None], positions, np.nan)
    n = positions.shape[0]
    if cutoff_hz <= 0 or cutoff_hz >= 0.5 * fps or n <= 2 * order:
        return out
    lam = penalty_for_cutoff(cutoff_hz, fps, order)
    if lam > MAX_PENALTY:
        return lowpass_targets(positions, valid, fps, cutoff_hz)
    weights = np.clip(np.where(valid, np.clip(confidence, 0.0, 1.0), 0.0) ** confidence_power, WEIGHT_FLOOR, None)
    return smooth_each_track(positions, valid, lambda filled, k: penalised_smooth(filled, weights[:, k], lam, order))
