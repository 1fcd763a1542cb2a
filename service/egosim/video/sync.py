"""Frame synchronisation of several cameras: per-camera offsets (given or detected), then every camera's frames
put on the reference camera's timeline by their presentation times.

Offsets: `offset_c` (seconds) = how much later on its own clock camera c shows the same instant as the reference
camera, i.e. camera c's frame at time τ + offset_c (from its first frame) matches the reference frame at τ. A
camera that started recording 3 frames before the reference at 60 fps has offset +0.05 s (`--offset cam02=3`).

Detection of a constant offset from the data (`detect_offset`), on points that do not change when the estimator
swaps left and right (the nose and the midpoint of every left/right pair): with three or more cameras, the points
are triangulated from the *other* cameras (as recorded, or at their given offsets) and projected into this one;
for each candidate shift of whole frames within ± `max_offset_s`, the cost is the median distance between the
projections and this camera's shifted detections after removing their median difference (a miscalibrated camera
sees everything displaced by about the same amount; on the Pose2Sim demo cam03, 35-45 px off, would otherwise
"prefer" a shift of 3-6 frames depending on the reference). With two cameras, the two are triangulated together
and the cost is their median reprojection error (every `COARSE` frames, then every frame around the best). A moving person makes the
right shift clearly the best; the shift is applied only when its error is below `ACCEPT` × the error as recorded
and it is not at the edge of the search. Otherwise the offset is left as it was ("undetermined": a still person,
too little overlap, or an offset beyond the search).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from egosim.keypoints import INDEX
from egosim.triangulation.dlt import triangulate_detailed

PAIRS = [("RShoulder", "LShoulder"), ("RElbow", "LElbow"), ("RWrist", "LWrist"), ("RHip", "LHip"),
         ("RKnee", "LKnee"), ("RAnkle", "LAnkle"), ("RHeel", "LHeel"), ("RBigToe", "LBigToe")]  # fmt: skip
ACCEPT = 0.8
COARSE = 3
MIN_FRAMES = 10


@dataclass
class SyncResult:
    offsets_s: list[float]
    offsets_frames: list[float]
    how: list[str]  # "reference" | "given" | "detected" | "undetermined" | "none"
    costs: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self, camera_names) -> dict[str, Any]:
        return {name: {"offset_frames": round(self.offsets_frames[c], 3), "offset_s": round(self.offsets_s[c], 6),
                       "how": self.how[c], **self.costs[c]} for c, name in enumerate(camera_names)}  # fmt: skip


def invariant_points(pixels: np.ndarray, confidence: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(..., K, 2) BODY_25 -> (..., 1 + len(PAIRS), 2): the nose and the midpoints of the left/right pairs."""
    pts = [pixels[..., INDEX["Nose"], :]]
    conf = [confidence[..., INDEX["Nose"]]]
    for r, left in PAIRS:
        pts.append(0.5 * (pixels[..., INDEX[r], :] + pixels[..., INDEX[left], :]))
        conf.append(np.minimum(confidence[..., INDEX[r]], confidence[..., INDEX[left]]))
    return np.stack(pts, axis=-2), np.stack(conf, axis=-1)


def resample(pixels: np.ndarray, confidence: np.ndarray, times: np.ndarray, grid: np.ndarray, fps: float,
             offset_s: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """One camera's (T, K, 2) frames at times `times` (from its first frame) onto `grid`: the nearest frame within
    half a frame interval of `grid + offset_s`, else missing."""
    want = grid + offset_s
    j = np.clip(np.searchsorted(times, want), 1, len(times) - 1) if len(times) > 1 else np.zeros(len(grid), int)
    if len(times) > 1:
        j = np.where(np.abs(times[j - 1] - want) <= np.abs(times[j] - want), j - 1, j)
    ok = np.abs(times[j] - want) <= 0.5 / fps + 1e-6
    px = np.where(ok[:, None, None], pixels[j], np.nan)
    cf = np.where(ok[:, None], confidence[j], 0.0)
    return px, cf


def _ideal(cam, pixels: np.ndarray) -> np.ndarray:
    """Undistorted ("ideal") pixels of (..., 2) observations, NaN kept."""
    flat = pixels.reshape(-1, 2)
    out = cam.undistort_pixels(np.nan_to_num(flat)).reshape(pixels.shape)
    return np.where(np.isfinite(pixels), out, np.nan)


def two_view_errors(ideal0: np.ndarray, ideal1: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """(N, 2) ideal pixels in two cameras with projections P (3, 4) -> (N,) mean reprojection error (ideal px) of
    their DLT point; NaN where either is missing."""
    ok = np.isfinite(ideal0).all(-1) & np.isfinite(ideal1).all(-1)
    a0, a1 = ideal0[ok], ideal1[ok]
    rows = np.stack([a0[:, :1] * p0[2] - p0[0], a0[:, 1:] * p0[2] - p0[1],
                     a1[:, :1] * p1[2] - p1[0], a1[:, 1:] * p1[2] - p1[1]], axis=1)  # fmt: skip
    out = np.full(len(ideal0), np.nan)
    if not len(rows):
        return out
    # the 4x4 normal matrix's smallest eigenvector (a cost, not an output: AᵀA's precision is plenty, and a batched
    # eigh is ~10x faster than the SVD)
    normal = np.einsum("nij,nik->njk", rows, rows)
    x = np.linalg.eigh(normal)[1][:, :, 0]
    err = []
    for p, a in ((p0, a0), (p1, a1)):
        proj = x @ p.T
        with np.errstate(divide="ignore", invalid="ignore"):
            err.append(np.linalg.norm(proj[:, :2] / proj[:, 2:] - a, axis=-1))
    out[ok] = 0.5 * (err[0] + err[1])
    return out


def detect_offset(ref_px, ref_cf, ref_times, px, cf, times, fps, ref_cam, cam, start_s: float, max_offset_s: float,
                  min_confidence: float, others=None) -> tuple[float, str, dict[str, Any]]:  # fmt: skip
    """The constant offset (seconds) of one camera, see the module docstring. With `others` = (pixels (C', T, K, 2),
    confidence, cameras) of at least two other cameras on the reference timeline, the invariant points are
    triangulated from them and projected into this camera; else (two cameras) this camera and the reference are
    triangulated together."""
    inv_px, inv_cf = invariant_points(px, cf)
    n_max = int(round(max_offset_s * fps))
    costs: dict[int, float] = {}
    if others is not None:
        o_px, o_cf, o_cams = others
        o_inv, o_c = invariant_points(o_px, o_cf)
        points = triangulate_detailed(o_inv, o_c, o_cams, min_confidence=min_confidence,
                                      max_reprojection_px=1e12).points3d  # fmt: skip
        projected = cam.project(points.reshape(-1, 3)).reshape(points.shape[:-1] + (2,))
        observed = np.where((inv_cf >= min_confidence)[..., None], inv_px, np.nan)

        def measure(p):
            residual = projected - p
            ok = np.isfinite(residual).all(-1)
            if ok.any(axis=1).sum() < MIN_FRAMES:
                return np.nan
            residual = residual[ok]
            # a miscalibrated camera sees everything shifted by about the same amount: remove that bias, keep
            # what moves with the person (a time offset)
            return float(np.median(np.linalg.norm(residual - np.median(residual, axis=0), axis=-1)))
    else:
        ref_inv, ref_c = invariant_points(ref_px, ref_cf)
        ref_ideal = np.where((ref_c >= min_confidence)[..., None], _ideal(ref_cam, ref_inv), np.nan)
        observed = np.where((inv_cf >= min_confidence)[..., None], _ideal(cam, inv_px), np.nan)

        def measure(p):
            both = np.isfinite(p).all(-1) & np.isfinite(ref_ideal).all(-1)
            if both.any(axis=1).sum() < MIN_FRAMES:
                return np.nan
            return float(np.nanmedian(two_view_errors(ref_ideal[both], p[both], ref_cam.P, cam.P)))

    def cost(k: int) -> float:
        if k not in costs:
            p, _ = resample(observed, inv_cf, times, ref_times, fps, start_s + k / fps)
            costs[k] = measure(p)
        return costs[k]

    # coarse (every COARSE frames), then every frame around the best
    for k in range(-n_max, n_max + 1, COARSE):
        cost(k)
    cost(0)
    finite = {k: c for k, c in costs.items() if np.isfinite(c)}
    if finite:
        centre = min(finite, key=finite.get)
        for k in range(max(-n_max, centre - COARSE + 1), min(n_max, centre + COARSE - 1) + 1):
            cost(k)
    finite = {k: c for k, c in costs.items() if np.isfinite(c)}
    details: dict[str, Any] = {"cost_at_start_px": _r(costs[0]), "searched_frames": [int(-n_max), int(n_max)]}
    if not finite:
        return start_s, "undetermined", details | {"why": "too few frames seen by both cameras"}
    best = min(finite, key=finite.get)
    details |= {"cost_at_best_px": _r(finite[best]), "best_shift_frames": int(best),
                "costs_px": {int(k): _r(c) for k, c in sorted(finite.items()) if abs(k - best) <= 3}}  # fmt: skip
    if best == 0:
        return start_s, "detected", details
    at_start = costs[0]
    if abs(best) >= n_max:
        return start_s, "undetermined", details | {"why": "the best shift is at the edge of the search (raise --max-offset-s)"}
    if np.isfinite(at_start) and finite[best] >= ACCEPT * at_start:
        return start_s, "undetermined", details | {"why": f"no shift fits clearly better than {start_s * fps:+.0f} "
                                                   f"frames (error {finite[best]:.2f} vs {at_start:.2f} px; a still person?)"}  # fmt: skip
    return start_s + best / fps, "detected", details


def _r(x: float) -> float | None:
    return round(float(x), 3) if np.isfinite(x) else None
