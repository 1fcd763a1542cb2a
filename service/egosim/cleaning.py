"""Session cleaning: short-gap filling, zero-phase low-pass filtering, outlier flags.

Order matters: outliers are flagged (and removed) first, then short gaps are filled, then the filter runs on
each contiguous stretch of valid samples (filtering across a long gap would invent motion).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import butter, sosfiltfilt

from egosim.errors import InputError
from egosim.keypoints import BONES
from egosim.session import Session

#: Frames of interpolated values filled gaps carry: lower than any measured confidence so metrics can skip them.
FILLED_CONFIDENCE = 0.05


@dataclass
class CleaningOptions:
    max_gap_seconds: float = 0.2  # gaps up to this long are filled by cubic interpolation
    cutoff_hz: float | None = None  # None: no low-pass; infants' limb motion sits well below 6 Hz
    filter_order: int = 4
    outlier_speed_mps: float = 5.0  # faster than any infant limb: a tracking jump
    outlier_bone_ratio: float = 0.35  # bone length this far (relative) from its median: a swap or glitch


@dataclass
class CleaningReport:
    filled: int = 0
    outliers: int = 0
    filtered: bool = False
    outlier_frames: list[int] = field(default_factory=list)

    def to_dict(self) -> dict[str, object]:
        return {
            "filled_samples": self.filled,
            "outlier_samples": self.outliers,
            "filtered": self.filtered,
            "outlier_frames": len(self.outlier_frames),
        }


def flag_outliers(session: Session, options: CleaningOptions) -> np.ndarray:
    """(T, K) mask of samples that jump implausibly fast or break a bone's length."""
    pos = session.positions
    flags = np.zeros(pos.shape[:2], dtype=bool)
    if session.n_frames >= 3:
        step = np.linalg.norm(np.diff(pos, axis=0), axis=-1) * session.fps  # (T-1, K) m/s
        fast = np.nan_to_num(step, nan=0.0) > options.outlier_speed_mps
        # A single bad sample makes the step into it and out of it both fast.
        flags[1:-1] |= fast[:-1] & fast[1:]
    name_index = {n: i for i, n in enumerate(session.names)}
    for a, b in BONES:
        if a not in name_index or b not in name_index:
            continue
        ia, ib = name_index[a], name_index[b]
        length = np.linalg.norm(pos[:, ia] - pos[:, ib], axis=-1)
        ok = np.isfinite(length)
        if ok.sum() < 10:
            continue
        median = np.median(length[ok])
        bad = ok & (np.abs(length - median) > options.outlier_bone_ratio * max(median, 1e-6))
        # Blame the child end: parents (trunk) are tracked more reliably than extremities.
        flags[bad, ib] = True
    return flags


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of each run of True."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return list(zip(edges[::2], edges[1::2], strict=True))


def fill_gaps(positions: np.ndarray, confidence: np.ndarray, max_gap: int) -> int:
    """Fill interior gaps of at most `max_gap` frames in place (cubic where 4+ neighbours, else linear)."""
    from scipy.interpolate import CubicSpline

    filled = 0
    t_all = np.arange(positions.shape[0])
    for k in range(positions.shape[1]):
        valid = np.isfinite(positions[:, k]).all(axis=-1)
        if valid.sum() < 2:
            continue
        for start, stop in _runs(~valid):
            if start == 0 or stop == len(valid) or stop - start > max_gap:
                continue
            lo, hi = max(0, start - 3), min(len(valid), stop + 3)
            support = t_all[lo:hi][valid[lo:hi]]
            gap = t_all[start:stop]
            if len(support) >= 4:
                positions[gap, k] = CubicSpline(support, positions[support, k], axis=0)(gap)
            else:
                for d in range(3):
                    positions[gap, k, d] = np.interp(gap, support, positions[support, k, d])
            confidence[gap, k] = FILLED_CONFIDENCE
            filled += len(gap)
    return filled


def bridged_track(positions: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """(T, 3) track of one keypoint with its unseen frames linearly interpolated (held at the ends), for filters
    and spectra that need every frame; needs at least one seen frame."""
    frames = np.arange(len(positions))
    return np.stack([np.interp(frames, frames[seen], positions[seen, a]) for a in range(3)], axis=1)


def smooth_each_track(positions: np.ndarray, valid: np.ndarray, smooth) -> np.ndarray:
    """Apply smooth(filled (T, 3), k) to each keypoint track whose gaps are bridged linearly for the filter only;
    frames that were missing stay NaN. Tracks with fewer than two valid frames stay as they are."""
    out = np.where(valid[..., None], positions, np.nan)
    for k in range(positions.shape[1]):
        ok = valid[:, k]
        if ok.sum() < 2:
            continue
        out[:, k] = np.where(ok[:, None], smooth(bridged_track(positions[:, k], ok), k), np.nan)
    return out


def lowpass_tracks(
    positions: np.ndarray, valid: np.ndarray, fps: float, cutoff_hz: float | None, order: int = 4
) -> np.ndarray:
    """(T, K, 3) positions low-passed per keypoint (Butterworth run forwards and backwards: flat passband).

    Gaps are bridged by linear interpolation for the filter only: frames that were missing stay NaN. A cutoff
    at or above Nyquist, 0 or None returns the input (NaN where missing) unchanged.
    """
    out = np.where(valid[..., None], positions, np.nan)
    if cutoff_hz is None or cutoff_hz <= 0 or cutoff_hz >= 0.5 * fps or positions.shape[0] < 16:
        return out
    sos = butter(order, cutoff_hz, fs=fps, output="sos")
    return smooth_each_track(positions, valid, lambda filled, _k: sosfiltfilt(sos, filled, axis=0))


def lowpass(positions: np.ndarray, fps: float, cutoff_hz: float, order: int = 4) -> None:
    """Zero-phase Butterworth low-pass (forward-backward) over each valid stretch, in place."""
    if not (0 < cutoff_hz < fps / 2):
        raise InputError(f"low-pass cut-off {cutoff_hz} Hz must lie between 0 and half the frame rate ({fps / 2:g} Hz)")
    sos = butter(order, cutoff_hz, btype="low", fs=fps, output="sos")
    padlen = 3 * (2 * len(sos) + 1)
    for k in range(positions.shape[1]):
        valid = np.isfinite(positions[:, k]).all(axis=-1)
        for start, stop in _runs(valid):
            if stop - start > padlen:
                positions[start:stop, k] = sosfiltfilt(sos, positions[start:stop, k], axis=0)


def clean(session: Session, options: CleaningOptions | None = None) -> tuple[Session, CleaningReport]:
    """A cleaned copy of `session` and what was done to it."""
    options = options or CleaningOptions()
    out = session.slice(None, None)
    report = CleaningReport()
    flags = flag_outliers(out, options)
    report.outliers = int(flags.sum())
    report.outlier_frames = np.flatnonzero(flags.any(axis=1)).tolist()
    out.positions[flags] = np.nan
    out.confidence[flags] = 0.0
    max_gap = int(round(options.max_gap_seconds * out.fps))
    if max_gap > 0:
        report.filled = fill_gaps(out.positions, out.confidence, max_gap)
    if options.cutoff_hz:
        lowpass(out.positions, out.fps, options.cutoff_hz, options.filter_order)
        report.filtered = True
    out.notes.append(f"cleaned: {report.outliers} outlier samples removed, {report.filled} gap samples filled"
                     + (f", low-pass {options.cutoff_hz:g} Hz" if options.cutoff_hz else ""))
    return out, report
