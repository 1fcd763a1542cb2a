"""Several people per frame -> one tracked subject.

Detections come per frame in no particular order (OpenPose's person slots are not identities). We link them
into tracks frame to frame: the cost of giving detection j to track i is the median distance over the
keypoints both see, divided by the track's size (bounding-box diagonal), and the assignment is the optimal
one (Hungarian) among pairs under `MAX_COST`; a track may skip up to `MAX_GAP` frames. Then one track is chosen:
- `"auto"` (default): the most-seen track (largest sum of keypoint confidence over the session);
- `"largest"` / `"smallest"`: the biggest / smallest median size among the tracks seen in at least half as
  many frames as the most-seen one (e.g. caregiver vs child in the same video);
- an integer n: the n-th track ranked by how much it is seen (0 = the "auto" choice).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from egosim.errors import InputError

MAX_COST = 0.5  # median keypoint distance / body size above which a detection is another person
MAX_GAP = 15  # frames a track may go unseen and still be continued


@dataclass
class Track:
    frames: list[int]
    detections: list[int]
    last_pose: np.ndarray  # (K, D)
    last_frame: int
    size: float


def _size(pose: np.ndarray) -> float:
    ok = np.isfinite(pose).all(axis=-1)
    if ok.sum() < 2:
        return float("nan")
    pts = pose[ok]
    return float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))


def _cost(track: Track, pose: np.ndarray) -> float:
    both = np.isfinite(track.last_pose).all(-1) & np.isfinite(pose).all(-1)
    if not both.any():
        return np.inf
    dist = float(np.median(np.linalg.norm(track.last_pose[both] - pose[both], axis=-1)))
    scale = track.size if np.isfinite(track.size) and track.size > 0 else max(_size(pose), 1e-9)
    return dist / scale


def select_subject(
    people: np.ndarray, confidence: np.ndarray, subject: str | int = "auto"
) -> tuple[np.ndarray, np.ndarray, str]:
    """(T, P, K, D) detections (NaN = missing) -> the chosen subject's (T, K, D), (T, K) and a note saying which."""
    people = np.asarray(people, dtype=np.float64)
    confidence = np.nan_to_num(np.asarray(confidence, dtype=np.float64), nan=0.0)
    t, p, k, d = people.shape
    valid = np.isfinite(people).all(-1) & (confidence > 0)
    people = np.where(valid[..., None], people, np.nan)
    present = valid.any(axis=-1)  # (T, P)
    if not present.any():
        raise InputError("no person is detected in any frame: the file holds no usable keypoints")
    if _single_slot(present):  # at most one detection per frame: nothing to choose
        rows, pick = np.arange(t), np.argmax(present, axis=1)
        out_conf = np.where(valid[rows, pick], confidence[rows, pick], 0.0)
        return people[rows, pick], out_conf, "subject: at most one person per frame, no selection needed"

    tracks: list[Track] = []
    for f in range(t):
        dets = np.flatnonzero(present[f])
        if dets.size == 0:
            continue
        alive = [i for i, tr in enumerate(tracks) if f - tr.last_frame <= MAX_GAP]
        assigned: dict[int, int] = {}
        if alive:
            cost = np.array([[_cost(tracks[i], people[f, j]) for j in dets] for i in alive])
            big = np.where(np.isfinite(cost), cost, 1e6)
            rows, cols = linear_sum_assignment(big)
            for r, c in zip(rows, cols, strict=True):
                if cost[r, c] <= MAX_COST:
                    assigned[int(dets[c])] = alive[r]
        for j in dets:
            pose = people[f, j]
            if int(j) in assigned:
                tr = tracks[assigned[int(j)]]
                tr.frames.append(f)
                tr.detections.append(int(j))
                tr.last_pose = np.where(np.isfinite(pose), pose, tr.last_pose)
                tr.last_frame = f
                s = _size(pose)
                tr.size = s if not np.isfinite(tr.size) else 0.8 * tr.size + 0.2 * (s if np.isfinite(s) else tr.size)
            else:
                tracks.append(Track([f], [int(j)], pose.copy(), f, _size(pose)))
    if not tracks:
        raise InputError("no person is detected in any frame: the file holds no usable keypoints")

    seen = np.array([confidence[tr.frames, tr.detections].sum() for tr in tracks])
    order = list(np.argsort(-seen, kind="stable"))
    sizes = np.array([np.nanmedian([_size(people[f, j]) for f, j in zip(tr.frames, tr.detections, strict=True)])
                      if tr.frames else np.nan for tr in tracks])  # fmt: skip
    chosen, how = _choose(tracks, order, sizes, subject)
    tr = tracks[chosen]
    out = np.full((t, k, d), np.nan)
    out_conf = np.zeros((t, k))
    out[tr.frames] = people[tr.frames, tr.detections]
    out_conf[tr.frames] = confidence[tr.frames, tr.detections]
    out_conf[~np.isfinite(out).all(-1)] = 0.0
    note = (
        f"subject: track {order.index(chosen)} of {len(tracks)} person tracks ({how}; seen in {len(tr.frames)}/{t} "
        f"frames, median size {sizes[chosen]:.3g}); choose another with subject=largest|smallest|N"
    )
    return out, out_conf, note


def _single_slot(present: np.ndarray) -> bool:
    return bool((present.sum(axis=1) <= 1).all())


def _choose(tracks: list[Track], order: list[int], sizes: np.ndarray, subject: str | int) -> tuple[int, str]:
    if isinstance(subject, int | np.integer) or (isinstance(subject, str) and subject.strip().lstrip("-").isdigit()):
        n = int(subject)
        if not 0 <= n < len(order):
            raise InputError(f"subject={n} but only {len(order)} person tracks were found; use 0..{len(order) - 1}")
        return int(order[n]), f"track {n} by request"
    mode = str(subject).strip().lower()
    if mode in ("auto", "longest", "most-seen", "default"):
        return int(order[0]), "the most-seen person"
    if mode in ("largest", "smallest"):
        most = max(len(tr.frames) for tr in tracks)
        cands = [i for i in order if len(tracks[i].frames) >= 0.5 * most and np.isfinite(sizes[i])]
        if not cands:
            return int(order[0]), "the most-seen person"
        pick = max(cands, key=lambda i: sizes[i]) if mode == "largest" else min(cands, key=lambda i: sizes[i])
        return int(pick), f"the {mode} of {len(cands)} persons seen in most frames"
    raise InputError(f"unknown subject choice {subject!r}; use auto, largest, smallest or a track number")
