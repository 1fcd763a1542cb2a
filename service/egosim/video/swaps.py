"""Left/right-swap repair per camera and frame, before triangulation.

2D estimators that see one view at a time (MediaPipe) sometimes label a person's left side as the right in one
camera for a run of frames (on the Pose2Sim demo, cam02 for ~30 frames). A swapped view pulls every paired keypoint
of the triangulation towards the mirror image. Repair, with no reference and no appearance model:

1. Keypoints are repaired in two groups that swap together: the upper body (shoulders, elbows, wrists, eyes,
   ears) and the legs (hips, knees, ankles, heels, toes); a detector can swap the legs alone. A group's
   triangulation depends on its own keypoints only, so each group is decided on its own. (The face on its own —
   two pairs, often half hidden — made noisy decisions: it goes with the arms.)
2. Per frame and group, every pattern of at most ⌊C/2⌋ swapped cameras is tried (C = cameras seeing the group);
   each pattern's cost is the mean, over the group's keypoints, of the multi-view reprojection error (weighted DLT
   over all cameras on undistorted pixels, no exclusion; each observation capped at `CAP_PX`). A pattern replaces "no swap" only when it lowers the
   cost by `MIN_GAIN` (relative) and `MIN_GAIN_PX` (absolute).
3. Swapping more than half the cameras is never tried: relabelling the majority would mirror the person. Two
   complementary patterns (C = 4: cam1+cam2 or cam3+cam4) fit equally well; the tie is broken by the body's
   handedness in 3D — the left shoulder (hip) must lie to the person's left, `(L − R) · (spine × facing) > 0`,
   with the facing direction Nose − Neck — then by fewer swaps, then by the previous frame's choice.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from egosim.keypoints import INDEX, mirror
from egosim.triangulation.dlt import triangulate_detailed

GROUPS: dict[str, tuple[str, ...]] = {
    "upper": ("RShoulder", "RElbow", "RWrist", "REye", "REar"),
    "legs": ("RHip", "RKnee", "RAnkle", "RHeel", "RBigToe", "RSmallToe"),
}
#: the pair whose 3D left-right direction tells the handedness of each group
HANDEDNESS_PAIR = {"upper": "RShoulder", "legs": "RHip"}
CAP_PX = 150.0
MIN_GAIN = 0.3
MIN_GAIN_PX = 4.0
#: patterns whose cost is within this factor of the best are ties (complements fit exactly alike)
TIE = 1.05


@dataclass
class SwapRepair:
    """What the repair did: `swapped[c, t, g]` = camera c's group g was relabelled in frame t."""

    swapped: np.ndarray  # (C, T, G) bool
    groups: tuple[str, ...]
    cost_before: np.ndarray  # (T, G) px, NaN where the group was not seen by 2 cameras
    cost_after: np.ndarray  # (T, G) px

    def frames_repaired(self) -> int:
        return int(self.swapped.any(axis=(0, 2)).sum())

    def per_camera(self, camera_names: Sequence[str]) -> dict[str, dict[str, int]]:
        return {name: {g: int(self.swapped[c, :, k].sum()) for k, g in enumerate(self.groups)}
                for c, name in enumerate(camera_names)}  # fmt: skip

    def to_dict(self, camera_names: Sequence[str]) -> dict:
        return {
            "frames_repaired": self.frames_repaired(),
            "camera_frames_repaired": int(self.swapped.any(axis=2).sum()),
            "per_camera": self.per_camera(camera_names),
            "frames": {name: [int(t) for t in np.flatnonzero(self.swapped[c].any(axis=1))]
                       for c, name in enumerate(camera_names)},  # fmt: skip
            "settings": {"min_gain": MIN_GAIN, "min_gain_px": MIN_GAIN_PX, "cap_px": CAP_PX,
                         "groups": {g: list(GROUPS[g]) + [mirror(n) for n in GROUPS[g]] for g in self.groups}},
        }


def _columns(group: str) -> tuple[list[int], list[int]]:
    right = [INDEX[n] for n in GROUPS[group]]
    return right, [INDEX[mirror(n)] for n in GROUPS[group]]


def swap_group(pixels: np.ndarray, confidence: np.ndarray, mask: np.ndarray, group: str) -> tuple[np.ndarray, np.ndarray]:
    """Copies with the group's left and right keypoints exchanged where `mask` (C, T) is set."""
    right, left = _columns(group)
    px, cf = pixels.copy(), confidence.copy()
    m = mask[..., None]
    px[:, :, right] = np.where(m[..., None], pixels[:, :, left], pixels[:, :, right])
    px[:, :, left] = np.where(m[..., None], pixels[:, :, right], pixels[:, :, left])
    cf[:, :, right] = np.where(m, confidence[:, :, left], confidence[:, :, right])
    cf[:, :, left] = np.where(m, confidence[:, :, right], confidence[:, :, left])
    return px, cf


def _ideal_all(pixels: np.ndarray, confidence: np.ndarray, cameras, min_confidence: float):
    """Undistorted pixels (C, T, K, 2) and DLT weights (C, T, K) (0 where unseen), computed once."""
    ideal = np.stack([cam.undistort_pixels(np.nan_to_num(pixels[c].reshape(-1, 2))).reshape(pixels[c].shape)
                      for c, cam in enumerate(cameras)])  # fmt: skip
    seen = np.isfinite(pixels).all(-1) & (confidence >= min_confidence) & (confidence > 0)
    return ideal, np.where(seen, confidence, 0.0)


def _cost_ideal(ideal, weights, projections, cols):
    """Per frame: mean over keypoints `cols` of the mean-over-cameras reprojection error in undistorted pixels
    (weighted DLT over every camera that saw the point, no exclusion; each observation capped at CAP_PX), and the
    points (T, k, 3). The 4x4 normal matrix's smallest eigenvector: a cost, where AᵀA's precision is plenty."""
    x = ideal[:, :, cols]  # (C, T, k, 2)
    w = weights[:, :, cols]  # (C, T, k)
    p = projections[:, None, None]  # (C, 1, 1, 3, 4)
    rows_u = (x[..., 0, None] * p[..., 2, :] - p[..., 0, :]) * w[..., None]
    rows_v = (x[..., 1, None] * p[..., 2, :] - p[..., 1, :]) * w[..., None]
    normal = np.einsum("ctki,ctkj->tkij", rows_u, rows_u) + np.einsum("ctki,ctkj->tkij", rows_v, rows_v)
    n_seen = (w > 0).sum(axis=0)  # (T, k)
    normal[n_seen < 2] = np.eye(4)
    h = np.linalg.eigh(normal)[1][..., 0]  # (T, k, 4)
    proj = np.einsum("cij,tkj->ctki", projections, h)
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = proj[..., :2] / proj[..., 2:]
        err = np.minimum(np.nan_to_num(np.linalg.norm(uv - x, axis=-1), nan=CAP_PX, posinf=CAP_PX), CAP_PX)
        err = np.where(w > 0, err, 0.0)
        per_kp = np.where(n_seen >= 2, err.sum(axis=0) / np.maximum(n_seen, 1), np.nan)
        finite = np.isfinite(per_kp)
        cost = np.where(finite.any(axis=1), np.where(finite, per_kp, 0.0).sum(axis=1) / np.maximum(finite.sum(axis=1), 1),
                        np.nan)  # fmt: skip
        points = h[..., :3] / h[..., 3:]
    points[n_seen < 2] = np.nan
    return cost, points


def _handedness(points: np.ndarray, anchors: np.ndarray, group: str) -> np.ndarray:
    """(T,) sign of (L − R) · (spine × facing) for the group's handedness pair; 0 where unknown."""
    r = [INDEX[n] for n in GROUPS[group]].index(INDEX[HANDEDNESS_PAIR[group]])
    half = len(GROUPS[group])
    right, left = points[:, r], points[:, half + r]
    nose, neck, midhip = anchors[:, 0], anchors[:, 1], anchors[:, 2]
    spine = neck - midhip
    facing = nose - neck
    spine_n = spine / np.linalg.norm(spine, axis=-1, keepdims=True)
    facing = facing - (facing * spine_n).sum(-1, keepdims=True) * spine_n
    side = np.cross(spine_n, facing)
    s = np.sign(((left - right) * side).sum(-1))
    return np.nan_to_num(s, nan=0.0)


def repair_swaps(pixels: np.ndarray, confidence: np.ndarray, cameras, *, min_confidence: float = 0.3,
                 groups: Sequence[str] = tuple(GROUPS)) -> tuple[np.ndarray, np.ndarray, SwapRepair]:  # fmt: skip
    """(C, T, K, 2) pixels + (C, T, K) confidence (BODY_25) -> repaired copies and what was swapped."""
    n_cams, n_frames = pixels.shape[:2]
    groups = tuple(groups)
    swapped = np.zeros((n_cams, n_frames, len(groups)), dtype=bool)
    before = np.full((n_frames, len(groups)), np.nan)
    after = np.full((n_frames, len(groups)), np.nan)
    # midline anchors for the handedness test (swap-invariant): Nose, Neck, MidHip
    anchor_cols = [INDEX["Nose"], INDEX["Neck"], INDEX["MidHip"]]
    anchors = triangulate_detailed(pixels[:, :, anchor_cols], confidence[:, :, anchor_cols], cameras,
                                   min_confidence=min_confidence).points3d  # fmt: skip
    px, cf = pixels.copy(), confidence.copy()
    patterns = [()] + [s for k in range(1, n_cams // 2 + 1) for s in itertools.combinations(range(n_cams), k)]
    ideal, weights = _ideal_all(pixels, confidence, cameras, min_confidence)
    projections = np.stack([cam.P for cam in cameras])
    for g, group in enumerate(groups):
        right, left = _columns(group)
        cols = right + left
        costs, hands = [], []
        for pattern in patterns:
            i2, w2 = ideal, weights
            if pattern:
                mask = np.zeros((n_cams, n_frames), dtype=bool)
                mask[list(pattern)] = True
                i2, w2 = swap_group(ideal, weights, mask, group)
            cost, pts = _cost_ideal(i2, w2, projections, cols)
            costs.append(cost)
            hands.append(_handedness(pts, anchors, group))
        costs_a = np.array(costs)  # (P, T)
        hands_a = np.array(hands)
        before[:, g] = costs_a[0]
        previous: tuple[int, ...] = ()
        for t in range(n_frames):
            col = costs_a[:, t]
            if not np.isfinite(col[0]):
                after[t, g] = col[0]
                previous = ()
                continue
            best = int(np.nanargmin(np.where(np.isfinite(col), col, np.inf)))
            choice = 0
            if col[best] < col[0] * (1 - MIN_GAIN) and col[0] - col[best] > MIN_GAIN_PX:
                ties = [i for i in range(len(patterns)) if np.isfinite(col[i]) and col[i] <= col[best] * TIE]
                ties.sort(key=lambda i: (-hands_a[i, t], len(patterns[i]), patterns[i] != previous, col[i]))
                choice = ties[0]
            after[t, g] = col[choice]
            previous = patterns[choice]
            if previous:
                swapped[list(previous), t, g] = True
        px, cf = swap_group(px, cf, swapped[:, :, g], group)
    return px, cf, SwapRepair(swapped, groups, before, after)
