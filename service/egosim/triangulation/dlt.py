"""Confidence-weighted DLT triangulation with per-keypoint camera exclusion, vectorised over frames and keypoints.

For every (frame, keypoint) each camera that saw it with confidence >= `min_confidence` contributes the two
rows `w * (u * P[2] - P[0])` and `w * (v * P[2] - P[1])` (u, v undistorted pixels, w its confidence, P = K[R|t]);
the 3D point is the right singular vector of the smallest singular value. Its reprojection error is the mean
pixel distance, over the cameras used, between the observed (distorted) keypoint and the projection of the
3D point through the full lens model.
While that error exceeds `max_reprojection_px` and more than `min_cameras` cameras remain, the camera whose
removal lowers the error most is dropped (a leave-one-out search, so one bad view cannot hide by dragging
the point towards itself). A point still above the threshold is rejected (NaN), as Pose2Sim does.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from egosim.errors import InputError
from egosim.triangulation.cameras import Camera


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
    for _ in range(max(0, n_cams - min_cameras)):
        bad = np.flatnonzero((mean_err > threshold) & (used.sum(axis=0) > min_cameras))
        if bad.size == 0:
            break
        points[bad], used[:, bad], cam_err[:, bad], mean_err[bad] = _drop_worst_camera(
            ideal[:, bad], flat_w[:, bad], flat_px[:, bad], used[:, bad], projections, cameras,
            (points[bad], cam_err[:, bad], mean_err[bad]),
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
        raise InputError(f"{pixels.shape[0]} camera views but {len(cameras)} calibrated cameras; give one calibration per view")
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


def _drop_worst_camera(ideal, weights, observed_px, used, projections, cameras, current):
    """For each point drop the one used camera whose removal gives the lowest mean reprojection error
    (points for which no removal gives a finite error keep `current` = (points, camera errors, mean error))."""
    n_cams, n = used.shape
    best_points, best_cam_err, best_err = (np.array(a, dtype=np.float64) for a in current)
    best_err = np.full(n, np.inf)
    best_cam = np.full(n, -1)
    for c in range(n_cams):
        trial = used.copy()
        trial[c] = False
        candidates = used[c]
        pts = _solve(ideal, weights * trial, projections)
        errs = _camera_errors(pts, observed_px, cameras)
        mean = _mean_error(errs, trial)
        better = candidates & (np.nan_to_num(mean, nan=np.inf) < best_err)
        best_err[better] = mean[better]
        best_cam[better] = c
        best_points[better] = pts[better]
        best_cam_err[:, better] = errs[:, better]
    new_used = used.copy()
    dropped = best_cam >= 0
    new_used[best_cam[dropped], np.flatnonzero(dropped)] = False
    best_err[~dropped] = np.asarray(current[2], dtype=np.float64)[~dropped]
    return best_points, new_used, best_cam_err, best_err
