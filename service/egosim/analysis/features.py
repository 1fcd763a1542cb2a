"""Window-wise features (docs/analysis.md §2): the windows shared by every embodiment, each series aggregated per
window, and the blocks z-scored and Frobenius-normalised before they are concatenated."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from egosim.analysis.reader import ResultStreams, Series
from egosim.errors import InputError

#: A series is used when it has frames in at least this share of the windows (sparser ones are left out rather
#: than dropping most windows: e.g. an image written once for a preview).
MIN_COVERAGE = 0.5


@dataclass
class WindowGrid:
    starts_ns: np.ndarray  # (n,) int64: window i covers [starts_ns[i], starts_ns[i] + length_ns)
    length_ns: int
    hop_ns: int
    start_ns: int  # the span every embodiment covers
    end_ns: int

    def to_dict(self) -> dict[str, Any]:
        return {"length_s": self.length_ns / 1e9, "hop_s": self.hop_ns / 1e9, "start_s": self.start_ns / 1e9,
                "end_s": self.end_ns / 1e9, "candidates": int(len(self.starts_ns))}  # fmt: skip


def window_grid(streams: Sequence[ResultStreams], window_s: float, hop_s: float) -> WindowGrid:
    """Windows over the time every embodiment covers (the same session replayed on each has the same timestamps;
    a job with a few frames more or less only shortens the common span)."""
    start = max(s.start_ns for s in streams)
    end = min(s.end_ns for s in streams)
    length, hop = int(round(window_s * 1e9)), max(1, int(round(hop_s * 1e9)))
    if end - start < length:
        spans = ", ".join(f"{s.embodiment} {s.start_ns / 1e9:.2f}–{s.end_ns / 1e9:.2f} s" for s in streams)
        raise InputError(f"the result folders share {max(end - start, 0) / 1e9:.2f} s of streams ({spans}), less than "
                         f"one {window_s:g} s window: compare jobs of the same session (same --frames) or pass a "
                         "shorter window_s")  # fmt: skip
    # a few nanoseconds of slack: timestamps are rounded to ns by each plugin
    count = (end - start - length + 1000) // hop + 1
    starts = start + hop * np.arange(count, dtype=np.int64)
    return WindowGrid(starts, length, hop, start, end)


def aggregate(series: Series, grid: WindowGrid) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(features (n, d), frames per window (n,), column names) of one series. "mean" series: the window's mean
    (missing values left out); "touch" series: per column the dwell fraction and the number of entries (frames
    where the hand arrives at the location, i.e. touching there and not in the frame before)."""
    t = series.times_ns
    lo = np.searchsorted(t, grid.starts_ns, side="left")
    hi = np.searchsorted(t, grid.starts_ns + grid.length_ns, side="left")
    frames = hi - lo

    def window_sums(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        finite = np.isfinite(values)
        total = np.vstack([np.zeros(values.shape[1]), np.cumsum(np.where(finite, values, 0.0), axis=0)])
        count = np.vstack([np.zeros(values.shape[1]), np.cumsum(finite, axis=0)])
        return total[hi] - total[lo], count[hi] - count[lo]

    sums, counts = window_sums(series.values)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    if series.kind != "touch":
        return means, frames, list(series.columns)
    on = np.nan_to_num(series.values) > 0.5
    entries = on & ~np.vstack([np.zeros((1, on.shape[1]), dtype=bool), on[:-1]])
    entry_sums, _ = window_sums(entries.astype(float))
    entry_sums = np.where(frames[:, None] > 0, entry_sums, np.nan)
    columns = [f"dwell:{c}" for c in series.columns] + [f"entries:{c}" for c in series.columns]
    return np.hstack([means, entry_sums]), frames, columns


@dataclass
class Block:
    """One series' window features for one embodiment."""

    series: str
    modality: str
    values: np.ndarray  # (n_windows, d)
    columns: list[str]
    frames: np.ndarray  # frames per window


@dataclass
class EmbodimentFeatures:
    embodiment: str
    blocks: list[Block]
    notes: list[str] = field(default_factory=list)


def embodiment_blocks(streams: ResultStreams, grid: WindowGrid, modalities: Sequence[str]) -> EmbodimentFeatures:
    blocks, notes = [], list(streams.notes)
    for s in streams.series:
        if s.modality not in modalities:
            continue
        values, frames, columns = aggregate(s, grid)
        coverage = float(np.mean(frames > 0)) if len(frames) else 0.0
        if coverage < MIN_COVERAGE:
            notes.append(f"{s.name}: frames in only {coverage:.0%} of the windows; left out")
            continue
        blocks.append(Block(s.name, s.modality, values, columns, frames))
    return EmbodimentFeatures(streams.embodiment, blocks, notes)


def valid_windows(features: Sequence[EmbodimentFeatures], n: int) -> np.ndarray:
    """Windows where every used series of every embodiment has frames."""
    ok = np.ones(n, dtype=bool)
    for f in features:
        for b in f.blocks:
            ok &= b.frames > 0
    return ok


def normalise(blocks: Sequence[Block], rows: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
    """Each block (one series) z-scored per column over the windows `rows` (constant columns dropped, a missing
    window value filled with the column mean), divided by its Frobenius norm, and every modality's blocks by
    √(number of its blocks), so each modality weighs the same whatever its size; then concatenated."""
    parts: dict[str, list[np.ndarray]] = {}
    info: dict[str, Any] = {}
    for b in blocks:
        values = b.values[rows]
        keep = np.isfinite(values).any(axis=0)
        values = values[:, keep]
        if values.size:
            means = np.nanmean(values, axis=0)
            values = np.where(np.isfinite(values), values, means)
            std = values.std(axis=0)
            varying = std > 1e-10 * (1.0 + np.abs(means))
            z = (values[:, varying] - means[varying]) / std[varying]
        else:
            z = values
        norm = float(np.linalg.norm(z))
        entry = info.setdefault(b.modality, {"series": {}, "features": 0})
        entry["series"][b.series] = {"columns": len(b.columns), "varying": int(z.shape[1])}
        if norm > 0:
            parts.setdefault(b.modality, []).append(z / norm)
            entry["features"] += int(z.shape[1])
    out = []
    for modality in sorted(parts):
        out += [z / np.sqrt(len(parts[modality])) for z in parts[modality]]
    for modality, entry in info.items():
        entry["informative"] = modality in parts
    matrix = np.hstack(out) if out else np.zeros((int(rows.sum()) if rows.dtype == bool else len(rows), 0))
    return matrix, info
