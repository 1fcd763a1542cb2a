"""Confidence-weighted DLT triangulation with per-keypoint camera exclusion, vectorised over frames and keypoints.

For every (frame, keypoint) each camera that saw it with confidence >= `min_confidence` contributes the two
rows `w * (u * P[2] - P[0])` and `w * (v * P[2] - P[1])` (u, v undistorted pixels, w its confidence, P = K[R|t]);
the 3D point is the right singular vector of the smallest singular value. Its reprojection error is the mean
pixel distance, over the cameras used, between the observed (distorted) keypoint and the projection of the
3D point through the full lens model.
While that error exceeds `max_reprojection_px` and at least `min_cameras` cameras would remain, one more camera
is switched off: every subset with that many cameras off is tried and the one with the lowest error kept (as
Pose2Sim does; judging cameras by what their removal does, not by their own residual, stops one bad view from
hiding by dragging the point towards itself). Rigs with many cameras fall back to dropping one camera at a time
once the subsets of a level exceed `MAX_SUBSETS_PER_LEVEL`. A point still above the threshold with the fewest
cameras is rejected (NaN), as Pose2Sim does.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from egosim.errors import InputError
from egosim.triangulation.cameras import Camera

#: Camera subsets tried per exclusion level before falling back to dropping one camera at a time.
MAX_SUBSETS_PER_LEVEL = 64


@dataclass
class Triangulation:
    """Everything `triangulate_detailed` found. Shapes: T frames, K keypoints, C cameras."""

    points3d: np.ndarray  # (T, K, 3) world units of the cameras; NaN where not triangulated
    errors: np.ndarray  # (T, K) mean reprojection error in px over the cameras used; NaN where not triangulated
    camera_errors: np.ndarray  # (C, T, K) px, for every camera that saw the point (used or excluded)
    used: np.ndarray  # (C, T, K) bool: the camera contributed to the final point
    observed: np.ndarray  # (C, T, K) bool: the camera saw the point with enough confidence
    confidence: np.ndarray  # (T, K) mean confidence of the cameras used; 0 where not triangulated
    rejected: np.ndarray  # (T, K) bool: triangulated but above the error threshold even with the fewest cameras


def triangulate(
    points2d: np.ndarray,
    confidence: np.ndarray,
    cameras: Sequence[Camera],
    *,
    min_confidence: float = 0.3,
    max_reprojection_px: float = 15.0,
    min_cameras: int = 2,
) -> tuple[np.ndarray, np.ndarray]:
    """(C, T, K, 2) pixels + (C, T, K) confidence -> ((T, K, 3) points, (T, K) reprojection errors in px)."""
    result = triangulate_detailed(
        points2d, confidence, cameras,
        min_confidence=min_confidence, max_reprojection_px=max_reprojection_px, min_cameras=min_cameras,
    )  # fmt: skip
    return result.points3d, result.errors


def triangulate_detailed(
    points2d: np.ndarray,
    confidence: np.ndarray,
    cameras: Sequence[Camera],
    *,
    min_confidence: float = 0.3,
    max_reprojection_px: float = 15.0,
    min_cameras: int = 2,
) -> Triangulation:
    pixels, weights = _check_inputs(points2d, confidence, cameras, min_cameras)
    n_cams, n_frames, n_kp = weights.shape
    flat_px = pixels.reshape(n_cams, -1, 2)
    flat_w = weights.reshape(n_cams, -1).astype(np.float64)
    observed = np.isfinite(flat_px).all(axis=-1) & (flat_w >= min_confidence) & (flat_w > 0)
    flat_w = np.where(observed, flat_w, 0.0)
    ideal = np.stack([cam.undistort_pixels(np.nan_to_num(flat_px[c])) for c, cam in enumerate(cameras)])
    projections = np.stack([cam.P for cam in cameras])  # (C, 3, 4)

    used = observed.copy()
    points = _solve(ideal, flat_w * used, projections)
    cam_err = _camera_errors(points, flat_px, cameras)
    mean_err = _mean_error(cam_err, used)

    threshold = float(max_reprojection_px)
    for n_off in range(1, n_cams - min_cameras + 1):
        bad = np.flatnonzero((mean_err > threshold) & (observed.sum(axis=0) - n_off >= min_cameras))
        if bad.size == 0:
            break
        points[bad], used[:, bad], cam_err[:, bad], mean_err[bad] = _best_subset(
            n_off, ideal[:, bad], flat_w[:, bad], flat_px[:, bad], observed[:, bad], projections, cameras,
            (points[bad], used[:, bad], cam_err[:, bad], mean_err[bad]), min_cameras,
        )  # fmt: skip

    enough = used.sum(axis=0) >= min_cameras
    rejected = enough & ~(mean_err <= threshold)
    good = enough & ~rejected
    points[~good] = np.nan
    mean_err = np.where(good, mean_err, np.nan)
    used &= good[None]
    n_used = used.sum(axis=0)
    conf3d = np.where(good, (flat_w * used).sum(axis=0) / np.maximum(n_used, 1), 0.0)
    cam_err = np.where(observed, cam_err, np.nan)

    shape = (n_frames, n_kp)
    return Triangulation(
        points3d=points.reshape(*shape, 3),
        errors=mean_err.reshape(shape),
        camera_errors=cam_err.reshape(n_cams, *shape),
        used=used.reshape(n_cams, *shape),
        observed=observed.reshape(n_cams, *shape),
        confidence=conf3d.reshape(shape).astype(np.float32),
        rejected=rejected.reshape(shape),
    )


def _check_inputs(points2d, confidence, cameras, min_cameras: int) -> tuple[np.ndarray, np.ndarray]:
    pixels = np.asarray(points2d, dtype=np.float64)
    weights = np.asarray(confidence, dtype=np.float64)
    if pixels.ndim != 4 or pixels.shape[-1] != 2:
        raise InputError(f"2D keypoints must have shape (cameras, frames, keypoints, 2), got {pixels.shape}")
    if weights.shape != pixels.shape[:3]:
        raise InputError(f"confidence shape {weights.shape} does not match 2D keypoints {pixels.shape[:3]}")
    if len(cameras) != pixels.shape[0]:
        raise InputError(
            f"{pixels.shape[0]} camera views but {len(cameras)} calibrated cameras; give one calibration per view"
        )
    if min_cameras < 2:
        raise InputError(f"min_cameras must be at least 2, got {min_cameras}")
    if pixels.shape[0] < min_cameras:
        raise InputError(f"triangulation needs at least {min_cameras} cameras, got {pixels.shape[0]}")
    return pixels, np.nan_to_num(weights, nan=0.0, posinf=0.0, neginf=0.0)


def _solve(ideal: np.ndarray, weights: np.ndarray, projections: np.ndarray) -> np.ndarray:
    """Weighted DLT for many points at once: ideal (C, N, 2), weights (C, N) -> (N, 3); NaN if < 2 views."""
    rows_u = ideal[..., 0, None] * projections[:, None, 2] - projections[:, None, 0]  # (C, N, 4)
    rows_v = ideal[..., 1, None] * projections[:, None, 2] - projections[:, None, 1]
    a = np.concatenate([rows_u * weights[..., None], rows_v * weights[..., None]], axis=0)  # (2C, N, 4)
    a = np.moveaxis(a, 1, 0)  # (N, 2C, 4)
    # The smallest right singular vector of A is the smallest eigenvector of the 4x4 AᵀA, but the SVD of A
    # keeps full double precision (AᵀA squares the condition number).
    _, _, vt = np.linalg.svd(a, full_matrices=False)
    homogeneous = vt[:, -1, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        points = homogeneous[:, :3] / homogeneous[:, 3:4]
    points[(weights > 0).sum(axis=0) < 2] = np.nan
    return points


def _camera_errors(points: np.ndarray, observed_px: np.ndarray, cameras: Sequence[Camera]) -> np.ndarray:
    """(C, N) pixel distance between each camera's observation and the reprojected point (inf behind it)."""
    errors = np.stack([np.linalg.norm(cam.project(points) - observed_px[c], axis=-1) for c, cam in enumerate(cameras)])
    return np.where(np.isnan(errors) & np.isfinite(points).all(axis=-1)[None], np.inf, errors)


def _mean_error(cam_err: np.ndarray, used: np.ndarray) -> np.ndarray:
    n_used = used.sum(axis=0)
    with np.errstate(invalid="ignore"):
        total = np.where(used, cam_err, 0.0).sum(axis=0)
        return np.where(n_used > 0, total / np.maximum(n_used, 1), np.nan)


def _exclusion_sets(n_cams: int, n_off: int) -> list[tuple[int, ...]]:
    """Which cameras to switch off at one level: every combination while there are few, else one more
    camera at a time (greedy), so the cost stays bounded for large rigs."""
    if math.comb(n_cams, n_off) <= MAX_SUBSETS_PER_LEVEL:
        return list(itertools.combinations(range(n_cams), n_off))
    return [(c,) for c in range(n_cams)]


def _best_subset(n_off, ideal, weights, observed_px, observed, projections, cameras, current, min_cameras):
    """Re-triangulate points from the camera subsets with `n_off` cameras switched off and keep, per point,
    the subset with the lowest mean reprojection error. `current` = (points, used, camera errors, mean error)
    of the previous level; beyond `MAX_SUBSETS_PER_LEVEL` subsets the previous level's cameras are the start
    and one more is dropped (greedy)."""
    n_cams, n = observed.shape
    greedy = math.comb(n_cams, n_off) > MAX_SUBSETS_PER_LEVEL
    start = current[1] if greedy else observed
    best_points, best_used, best_cam_err = (np.array(a) for a in current[:3])
    best_err = np.full(n, np.inf)
    for off in _exclusion_sets(n_cams, n_off):
        trial = start.copy()
        trial[list(off)] = False
        pts = _solve(ideal, weights * trial, projections)
        errs = _camera_errors(pts, observed_px, cameras)
        mean = np.nan_to_num(_mean_error(errs, trial), nan=np.inf)
        better = (trial.sum(axis=0) >= min_cameras) & (mean < best_err)
        best_err[better] = mean[better]
        best_points[better] = pts[better]
        best_used[:, better] = trial[:, better]
        best_cam_err[:, better] = errs[:, better]
    unchanged = ~np.isfinite(best_err)
    best_err[unchanged] = np.asarray(current[3])[unchanged]
    return best_points, best_used, best_cam_err, best_err
