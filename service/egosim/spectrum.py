"""How much of a keypoint session is motion and how much is noise, from its spectrum.

A smoother that halves a sinusoid at its cutoff (egosim's smoothers all do) is the Wiener filter's gain of 1/2
exactly where the motion's spectral density falls to the noise's. `noise_cutoff_hz` finds that frequency:
the noise floor is the median power in the top 40% of the band (motion has little power there), and the
cutoff is where the total power falls through twice that floor for the last time before the noise takes over
(the cutoff of least expected error for an ideal low-pass, so a gap between bands of motion does not stop it). On motion-capture
skeletons (noise ≈ 0.1 mm) this lands near Nyquist, so they are barely smoothed; on markerless keypoints (noise
of centimetres) a few hertz. Measured on the real captures in `../shared` (docs/benchmarks/real-data.md),
where a fixed 3 Hz joint low-pass cost 2–4× the fit error of rigid captures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from egosim.cleaning import bridged_track

#: The option value by which a smoother asks for this session's noise cutoff (MIMo's smoothers, EMFANT's
#: reference low-pass).
AUTO = "auto"
#: Fewer frames than this cannot tell noise from motion (a 2 s window at 30 fps): no cutoff is proposed.
MIN_FRAMES = 64
#: Keypoints seen in fewer frames than this fraction are left out of the estimate (too many gaps to bridge).
MIN_COVERAGE = 0.8
#: The noise floor is the median power above this fraction of Nyquist.
FLOOR_BAND = 0.6
#: Welch window (s): long enough to resolve 0.5 Hz.
WINDOW_S = 2.0


@dataclass(frozen=True)
class NoiseEstimate:
    #: where motion falls to the noise (Hz); None: too short, nothing to judge, or motion up to Nyquist
    cutoff_hz: float | None
    noise_mm: float  # per-axis standard deviation of white noise with the measured floor (mm)
    keypoints: int  # keypoints the estimate used


def noise_cutoff_hz(positions: np.ndarray, valid: np.ndarray, fps: float) -> NoiseEstimate:
    """Estimate from (T, K, 3) positions (m) and their (T, K) validity at `fps` frames per second."""
    from scipy.signal import welch

    n = positions.shape[0]
    tracks = []
    for k in range(positions.shape[1]):
        ok = valid[:, k] & np.isfinite(positions[:, k]).all(axis=-1)
        if ok.sum() < max(MIN_COVERAGE * n, 2):
            continue
        tracks.append(bridged_track(positions[:, k], ok))
    if n < MIN_FRAMES or not tracks:
        return NoiseEstimate(None, float("nan"), len(tracks))
    signals = np.concatenate(tracks, axis=1)
    window = int(min(n, max(MIN_FRAMES, round(WINDOW_S * fps))))
    freqs, power = welch(signals, fs=fps, nperseg=window, axis=0, detrend="linear")
    power = power.mean(axis=1)
    nyquist = fps / 2
    floor = float(np.median(power[freqs > FLOOR_BAND * nyquist]))
    noise_mm = float(np.sqrt(floor * nyquist)) * 1000
    # an ideal low-pass at f leaves the noise below f and loses the motion above it; its expected error is
    # least where the sum of (power - 2 floor) up to f is largest (past the last band where motion stands out)
    gain = np.cumsum(power[1:] - 2 * floor)
    i = int(np.argmax(gain)) + 1  # last bin kept
    if i + 1 >= len(freqs):
        return NoiseEstimate(None, noise_mm, len(tracks))
    # interpolate in log power between the bin kept and the next, so the cutoff moves smoothly with the data
    hi, lo = np.log(max(power[i], 2 * floor)), np.log(min(power[i + 1], 2 * floor))
    t = (hi - np.log(2 * floor)) / (hi - lo) if hi > lo else 0.5
    cutoff = float(freqs[i] + t * (freqs[i + 1] - freqs[i]))
    return NoiseEstimate(cutoff, noise_mm, len(tracks))
