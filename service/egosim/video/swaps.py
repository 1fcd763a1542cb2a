"""Left/right-swap repair per camera and frame, before triangulation.

2D estimators that see one view at a time (MediaPipe) sometimes label a person's left side as the right in one
camera for a run of frames (on the Pose2Sim demo, cam02 for ~30 frames). A swapped view pulls every paired keypoint
of the triangulation towards the mirror image. Repair, with no reference and no appearance model:

1. Keypoints are repaired in two groups that swap together: the upper body (shoulders, elbows, wrists, eyes,
   ears) and the legs (hips, knees, ankles, heels, toes); a detector can swap the legs alone. A group's
   triangulation depends on its own keypoints only, so each group is decided on its own. (The face on its own —
   two pairs, often half hidden — made noisy decisions: it goes with the arms.)
2. Per frame and group, every pattern of at most ⌊C/2⌋ swapped cameras is tried (C = cameras seeing the group);
   each pattern's cost is the mean, over the group's keypoints, of the multi-view reprojection error (DLT over all
   cameras, no exclusion; each observation capped at `CAP_PX`). A pattern replaces "no swap" only when it lowers the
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


def _cost(pixels, confidence, cameras, cols, min_confidence):
    """Per frame: mean over the keypoints `cols` of the mean-over-cameras reprojection error (no exclusion)."""
    tri = triangulate_detailed(pixels[:, :, cols], confidence[:, :, cols], cameras, min_confidence=min_confidence,
                               max_reprojection_px=1e12)  # fmt: skip
    err = np.where(tri.observed, np.minimum(np.nan_to_num(tri.camera_errors, nan=CAP_PX, posinf=CAP_PX), CAP_PX), 0.0)
    n = tri.observed.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        per_kp = np.where(n >= 2, err.sum(axis=0) / np.maximum(n, 1), np.nan)  # (T, k)
        cost = np.nanmean(np.where(np.isfinite(per_kp), per_kp, np.nan), axis=1) if per_kp.size else per_kp
    return cost, tri.points3d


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
    for g, group in enumerate(groups):
        right, left = _columns(group)
        cols = right + left
        costs, hands = [], []
        for pattern in patterns:
            mask = np.zeros((n_cams, n_frames), dtype=bool)
            mask[list(pattern)] = True
            p2, c2 = swap_group(pixels, confidence, mask, group) if pattern else (pixels, confidence)
            cost, pts = _cost(p2, c2, cameras, cols, min_confidence)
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
