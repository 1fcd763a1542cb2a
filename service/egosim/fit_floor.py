"""The fit floor: how much of a retargeting residual the data's own noise explains, per keypoint.

A user needs to tell "my keypoints are noisy" from "the body cannot do this". No rigid body follows (a) jitter
faster than the motion (what `egosim.spectrum` calls noise) nor (b) body parts that change size from frame to
frame (a forearm 2 cm longer in one frame than the next). Per keypoint:

* `noise_mm`: mean distance between the keypoint and its own track low-passed at the session's noise cutoff
  (the jitter a good fit leaves out);
* `rigid_mm`: on that low-passed track, half the RMS change in length, against their median, of the rigid
  distances it belongs to (limb bones, the pelvis, the foot, the head), averaged over frames: a rigid fit
  that splits each change between the two ends misses each end by about that much;
* `floor_mm` = √(noise² + rigid²), `model_mm` = residual − floor (≥ 0), and `limited_by`: "model" where the
  residual exceeds the floor by more than MODEL_MARGIN_MM, else "data".

The floor is an estimate that errs on the side of blaming the model: motion the rigid parts cannot follow that
is not in these rigid distances (a shoulder that shrugs) counts as the model's.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from egosim.cleaning import lowpass_tracks
from egosim.spectrum import noise_cutoff_hz

#: A keypoint is limited by the model when its residual exceeds its floor by more than this (mm): #11's
#: tolerance for noisy captures.
MODEL_MARGIN_MM = 2.0

#: Distances fixed in a real body (one rigid part between the two keypoints), per side where paired.
_SIDED = (
    ("Shoulder", "Elbow"), ("Elbow", "Wrist"), ("Hip", "Knee"), ("Knee", "Ankle"),
    ("Ankle", "Heel"), ("Ankle", "BigToe"), ("Ankle", "SmallToe"), ("Heel", "BigToe"), ("Heel", "SmallToe"),
    ("BigToe", "SmallToe"),
)  # fmt: skip
_HEAD = ("Nose", "REye", "LEye", "REar", "LEar")
RIGID_PAIRS: tuple[tuple[str, str], ...] = (
    *((s + a, s + b) for s in "RL" for a, b in _SIDED),
    ("RHip", "LHip"), ("MidHip", "RHip"), ("MidHip", "LHip"),
    *((a, b) for i, a in enumerate(_HEAD) for b in _HEAD[i + 1 :]),
)  # fmt: skip


def fit_floor(
    positions: np.ndarray,
    valid: np.ndarray,
    fps: float,
    names: Sequence[str],
    residual_mm: Mapping[str, float],
) -> dict[str, Any]:
    """The report's `fit_floor` for (T, K, 3) input positions (m), their validity and the per-keypoint
    residuals (mm) of a fit; keypoints without a residual are left out."""
    estimate = noise_cutoff_hz(positions, valid, fps)
    smooth = lowpass_tracks(positions, valid, fps, estimate.cutoff_hz)
    index = {n: i for i, n in enumerate(names)}
    deviation_sq = np.zeros(positions.shape[:2])  # per frame and keypoint: sum of squared length changes
    count = np.zeros(positions.shape[:2])
    for a, b in RIGID_PAIRS:
        if a not in index or b not in index:
            continue
        ia, ib = index[a], index[b]
        length = np.linalg.norm(smooth[:, ia] - smooth[:, ib], axis=-1)
        seen = np.isfinite(length)
        if seen.sum() < 2:
            continue
        change = np.where(seen, length - np.median(length[seen]), 0.0) ** 2
        for i in (ia, ib):
            deviation_sq[:, i] += change
            count[:, i] += seen
    per_keypoint: dict[str, dict[str, Any]] = {}
    for name, residual in residual_mm.items():
        k = index.get(name)
        if k is None or not valid[:, k].any():
            continue
        ok = valid[:, k]
        noise = float(np.nanmean(np.linalg.norm(positions[ok, k] - smooth[ok, k], axis=-1))) * 1000
        has = ok & (count[:, k] > 0)
        rigid = float(np.mean(0.5 * np.sqrt(deviation_sq[has, k] / count[has, k]))) * 1000 if has.any() else 0.0
        floor = float(np.hypot(noise, rigid))
        model = max(float(residual) - floor, 0.0)
        per_keypoint[name] = {
            "residual_mm": round(float(residual), 3),
            "noise_mm": round(noise, 3),
            "rigid_mm": round(rigid, 3),
            "floor_mm": round(floor, 3),
            "model_mm": round(model, 3),
            "limited_by": "model" if model > MODEL_MARGIN_MM else "data",
        }
    floors = [v["floor_mm"] for v in per_keypoint.values()]
    models = [v["model_mm"] for v in per_keypoint.values()]
    return {
        "floor_mm": round(float(np.mean(floors)), 3) if floors else None,
        "above_floor_mm": round(float(np.mean(models)), 3) if models else None,
        "model_limited": sorted(n for n, v in per_keypoint.items() if v["limited_by"] == "model"),
        "noise_cutoff_hz": None if estimate.cutoff_hz is None else round(estimate.cutoff_hz, 3),
        "margin_mm": MODEL_MARGIN_MM,
        "per_keypoint": per_keypoint,
    }
