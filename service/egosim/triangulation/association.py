"""Several people in view: which detection of which camera is which person, frame by frame and over time.

Input: every person detection of every calibrated camera, in each frame, in the detector's per-frame order
(OpenPose's person slots are not identities; a camera's order changes from frame to frame). Output: for each
person one 3D track and, per frame and camera, which detection was that person's — or why a detection was
left out. Each frame goes through four steps:

1. **Tracks propose.** Every live track (seen in the last `max_gap_s`) is projected into each camera from its last
   3D pose; the cost of giving detection i to track n is the median keypoint distance between the projection
   and the detection, divided by the detection's size (bounding-box diagonal). Per camera the assignment is the optimal one
   (Hungarian) among pairs under `TRACK_GATE`.
2. **Geometry checks.** Each track's proposed views are triangulated together; while a view's median reprojection
   error exceeds its gate — `association_px`, or `ASSOCIATION_FRACTION` of the detection's size when that is
   larger — it is dropped (the worst first). Two views that disagree are both released.
   Dropped views are counted as identity conflicts: tracking and multi-view geometry disagreed about who is who.
3. **New people from geometry.** Detections no track holds are grouped by reprojection consistency alone: every
   pair of detections in two cameras is triangulated; a pair within the gate grows by the best-fitting
   detection of each further camera (within the gate), and the group with the most views (then the
   lowest error) is kept; repeat until no pair fits. A group must have the size of a person (`PERSON_EXTENT_M`). A group whose pose agrees (`LINK_GATE_M`) with a track that already has a 3D pose
   in this frame is more views of that person: merged in when they fit, else left out; other groups continue the nearest live track without a pose this
   frame (Hungarian on the median 3D keypoint distance, gate growing with the gap), else starts a new track.
4. **Leftovers.** A detection a track proposed but only one camera saw that person in is a *single view* (it cannot
   be triangulated); other unclaimed detections *matched no one* (false detections, or a person seen by one
   camera only); detections with fewer than `MIN_KEYPOINTS` confident keypoints are *too few keypoints*.

Tracks triangulated in fewer than `MIN_TRACK_FRAMES` frames (or `MIN_TRACK_S` seconds) are not people (ghosts, false detections that
happened to agree): their views are counted as *short track*. People are numbered by how many camera views they
were triangulated from, most first.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from egosim.triangulation.cameras import Camera
from egosim.triangulation.dlt import _solve

#: Confident keypoints (>= min_confidence) a detection needs to take part, and keypoints two views must share.
MIN_KEYPOINTS = 4
#: Median reprojection error (px) under which a view agrees with a 3D person (Pose2Sim associates at 20 px) ...
ASSOCIATION_PX = 20.0
#: ... or under this fraction of the person's projected size (bounding-box diagonal) when that is larger: a large,
#: near person carries its calibration's error in proportion (the Pose2Sim demo's cam03 is off by 35-45 px).
ASSOCIATION_FRACTION = 0.05
#: Track-to-detection cost (median keypoint distance / the detection's size) above which it is not the track's.
TRACK_GATE = 0.5
#: A second candidate within this factor of the best cost makes a track's proposal ambiguous.
AMBIGUITY_RATIO = 1.5
#: Median 3D keypoint distance (m) within which a new group continues a track, plus `LINK_SPEED_MS` per second of gap.
LINK_GATE_M = 0.3
LINK_SPEED_MS = 1.5
#: Seconds a track may go unseen and still be continued.
MAX_GAP_S = 1.0
#: Fewest triangulated frames of a person: MIN_TRACK_FRAMES, or MIN_TRACK_S seconds when that is more.
MIN_TRACK_FRAMES = 3
MIN_TRACK_S = 0.25
#: Extent (bounding-box diagonal, m) of a plausible 3D person: detections that triangulate to something smaller
#: or larger (near-degenerate rays, false detections that happen to agree) are not a person.
PERSON_EXTENT_M = (0.1, 3.0)

#: Per-detection outcomes (`Association.status`).
EMPTY, ASSIGNED, TOO_FEW_KEYPOINTS, UNMATCHED, SINGLE_VIEW, INCONSISTENT, SHORT_TRACK = range(7)
REASONS = {
    TOO_FEW_KEYPOINTS: "too_few_keypoints",
    UNMATCHED: "matched_no_one",
    SINGLE_VIEW: "single_view",
    INCONSISTENT: "inconsistent",
    SHORT_TRACK: "short_track",
}
#: What each reason means (the report's notes).
REASON_TEXT = {
    "too_few_keypoints": "fewer than {n} keypoints at the confidence threshold",
    "matched_no_one": "consistent with no other camera's detections (a false detection or a person one camera saw)",
    "single_view": "a tracked person whom no other camera saw in that frame (one view cannot be triangulated)",
    "inconsistent": "proposed by tracking but contradicted by the other cameras, and fit no one else",
    "short_track": "part of a 3D track seen in fewer than {m} frames (not a person)",
}


@dataclass
class Association:
    """Shapes: C cameras, T frames, P detection slots, N people (numbered by views, most first)."""

    assignment: np.ndarray  # (N, C, T) int: person n's detection slot in camera c at frame t, -1 = none
    status: np.ndarray  # (C, T, P) int8: EMPTY, ASSIGNED or a discard reason (REASONS)
    conflicts: np.ndarray  # (N, C, T) bool: a view tracking proposed for n that the other cameras rejected
    ambiguous: np.ndarray  # (N, C, T) bool: n's view had a rival within AMBIGUITY_RATIO of its cost
    merged: np.ndarray  # (N, T) bool: geometry found views of n that tracking had missed (merged in)
    settings: dict = field(default_factory=dict)

    @property
    def n_people(self) -> int:
        return int(self.assignment.shape[0])

    def discarded(self) -> dict[str, np.ndarray]:
        """Per reason, (C,) counts of detections left out."""
        return {name: (self.status == code).sum(axis=(1, 2)) for code, name in REASONS.items()}

    def assigned(self, n: int) -> np.ndarray:
        """(C, T) bool: camera views person n was associated (and triangulated) from; single views excluded."""
        slots = self.assignment[n]
        c, t = np.nonzero(slots >= 0)
        out = np.zeros(slots.shape, dtype=bool)
        out[c, t] = self.status[c, t, slots[c, t]] == ASSIGNED
        return out

    def detections(self) -> np.ndarray:
        """(C,) detections given per camera."""
        return (self.status != EMPTY).sum(axis=(1, 2))


@dataclass
class _Track:
    pose: np.ndarray  # (K, 3) last known position of each keypoint (NaN = never seen)
    last: int  # last frame with a 3D pose
    frames: int = 0  # frames with a 3D pose
    views: dict[int, dict[int, int]] = field(default_factory=dict)  # frame -> {camera: slot}
    conflicts: list[tuple[int, int]] = field(default_factory=list)  # (frame, camera)
    ambiguous: list[tuple[int, int]] = field(default_factory=list)
    merged: list[int] = field(default_factory=list)


class _Frame:
    """One frame's detections, undistorted once, with the fits shared by the steps."""

    def __init__(self, t, pixels, ideal, weights, cameras, projections, gate_px, min_kp):
        self.t, self.px, self.ideal, self.w = t, pixels, ideal, weights  # (C, P, K, 2), (C, P, K, 2), (C, P, K)
        self.cameras, self.projections, self.gate, self.min_kp = cameras, projections, gate_px, min_kp

    def fit(self, views: dict[int, int]) -> tuple[np.ndarray, dict[int, float]]:
        """3D pose from these views ({camera: slot}) and each view's `error` (inf when the views share fewer
        than `min_kp` keypoints)."""
        cams = sorted(views)
        ideal = np.stack([self.ideal[c, views[c]] for c in cams])  # (V, K, 2)
        w = np.stack([self.w[c, views[c]] for c in cams])  # (V, K)
        pose = _solve(np.nan_to_num(ideal), w, self.projections[cams])
        pose[(w > 0).sum(axis=0) < 2] = np.nan
        pose = _plausible(pose, self.min_kp)
        if pose is None:
            return np.full((w.shape[1], 3), np.nan), dict.fromkeys(cams, np.inf)
        return pose, {c: self.error(pose, c, views[c]) for c in cams}

    def error(self, pose: np.ndarray, c: int, slot: int) -> float:
        """Median pixel distance between detection `slot` of camera c and the projection of `pose`, in units of
        the gate (`association_px` or ASSOCIATION_FRACTION of the detection's size): <= 1 means they agree."""
        proj = self.cameras[c].project(pose)
        ok = np.isfinite(proj).all(-1) & (self.w[c, slot] > 0)
        if ok.sum() < self.min_kp:
            return np.inf
        gate = max(self.gate, ASSOCIATION_FRACTION * self.size(c, slot))
        return float(np.median(np.linalg.norm(proj[ok] - self.px[c, slot, ok], axis=-1))) / gate

    def size(self, c: int, slot: int) -> float:
        """Bounding-box diagonal (px) of a detection's confident keypoints."""
        xy = self.px[c, slot, self.w[c, slot] > 0]
        return float(np.linalg.norm(xy.max(0) - xy.min(0))) if len(xy) >= 2 else 0.0

    def check(self, views: dict[int, int]) -> tuple[dict[int, int], np.ndarray | None, list[int]]:
        """Drop views that disagree with the others (worst first) -> (kept views, pose or None, dropped cameras)."""
        views = dict(views)
        dropped: list[int] = []
        while len(views) >= 2:
            pose, errs = self.fit(views)
            worst = max(errs, key=errs.get)
            if errs[worst] <= 1.0:
                return views, pose, dropped
            if len(views) == 2:
                dropped += list(views)
                return {}, None, dropped
            dropped.append(worst)
            del views[worst]
        return views, None, dropped

    def grow(self, views: dict[int, int], pool: dict[int, list[int]]) -> tuple[dict[int, int], np.ndarray, float]:
        pose, _ = self.fit(views)
        for c, slots in pool.items():
            if c in views or not slots:
                continue
            errs = [self.error(pose, c, s) for s in slots]
            best = int(np.argmin(errs))
            if errs[best] <= 1.0:
                views[c] = slots[best]
        if len(views) > 2:
            pose, _ = self.fit(views)
        views, pose, _ = self.check(views)
        if pose is None:
            return {}, None, np.inf
        _, errs = self.fit(views)
        return views, pose, float(np.mean(list(errs.values())))

    def cluster(self, pool: dict[int, list[int]]) -> list[tuple[dict[int, int], np.ndarray]]:
        """Group unclaimed detections into people by reprojection consistency (step 3)."""
        pool = {c: list(s) for c, s in pool.items() if s}
        groups = []
        while sum(1 for s in pool.values() if s) >= 2:
            best, best_score = None, None
            for a, b in itertools.combinations(sorted(c for c, s in pool.items() if s), 2):
                for i in pool[a]:
                    for j in pool[b]:
                        _, errs = self.fit({a: i, b: j})
                        if max(errs.values()) > 1.0:
                            continue
                        views, pose, err = self.grow({a: i, b: j}, pool)
                        if pose is None:
                            continue
                        score = (len(views), -err)
                        if best_score is None or score > best_score:
                            best, best_score = (views, pose), score
            if best is None:
                break
            groups.append(best)
            for c, s in best[0].items():
                pool[c].remove(s)
        return groups


def associate(
    pixels: np.ndarray,
    confidence: np.ndarray,
    cameras: Sequence[Camera],
    fps: float,
    *,
    min_confidence: float = 0.3,
    association_px: float = ASSOCIATION_PX,
    max_gap_s: float = MAX_GAP_S,
    min_track_frames: int = MIN_TRACK_FRAMES,
    min_keypoints: int = MIN_KEYPOINTS,
) -> Association:
    """(C, T, P, K, 2) detections (NaN = missing) + (C, T, P, K) confidence -> who is who (module docstring)."""
    pixels = np.asarray(pixels, dtype=np.float64)
    conf = np.nan_to_num(np.asarray(confidence, dtype=np.float64), nan=0.0)
    n_cams, n_frames, n_slots, n_kp, _ = pixels.shape
    seen = np.isfinite(pixels).all(-1) & (conf >= min_confidence) & (conf > 0)
    weights = np.where(seen, conf, 0.0)
    present = (np.isfinite(pixels).all(-1) & (conf > 0)).any(-1)  # (C, T, P)
    usable = seen.sum(-1) >= min_keypoints
    ideal = np.stack([cam.undistort_pixels(np.nan_to_num(pixels[c])) for c, cam in enumerate(cameras)])
    projections = np.stack([cam.P for cam in cameras])
    max_gap = max(1, int(round(max_gap_s * fps)))

    status = np.where(present, UNMATCHED, EMPTY).astype(np.int8)
    status[present & ~usable] = TOO_FEW_KEYPOINTS
    tracks: list[_Track] = []
    for t in range(n_frames):
        frame = _Frame(t, pixels[:, t], ideal[:, t], weights[:, t], cameras, projections, association_px, min_keypoints)
        slots = {c: [int(s) for s in np.flatnonzero(usable[c, t])] for c in range(n_cams)}
        if not any(slots.values()):
            continue
        _step(frame, slots, tracks, t, max_gap, fps, status)

    min_track_frames = max(min_track_frames, int(round(MIN_TRACK_S * fps)))
    people = [tr for tr in tracks if tr.frames >= min_track_frames]
    for tr in tracks:
        if tr.frames < min_track_frames:
            for f, views in tr.views.items():
                for c, s in views.items():
                    status[c, f, s] = SHORT_TRACK
    people.sort(key=lambda tr: -sum(len(v) for v in tr.views.values() if len(v) >= 2))
    assignment = np.full((len(people), n_cams, n_frames), -1, dtype=np.int64)
    conflicts = np.zeros((len(people), n_cams, n_frames), dtype=bool)
    ambiguous = np.zeros_like(conflicts)
    merged = np.zeros((len(people), n_frames), dtype=bool)
    for n, tr in enumerate(people):
        for f, views in tr.views.items():
            for c, s in views.items():
                assignment[n, c, f] = s
        for f, c in tr.conflicts:
            conflicts[n, c, f] = True
        for f, c in tr.ambiguous:
            ambiguous[n, c, f] = True
        merged[n, tr.merged] = True
    settings = {"association_px": association_px, "max_gap_s": max_gap_s, "min_track_frames": min_track_frames,
                "min_keypoints": min_keypoints, "association_fraction": ASSOCIATION_FRACTION, "track_gate": TRACK_GATE, "link_gate_m": LINK_GATE_M}  # fmt: skip
    return Association(assignment, status, conflicts, ambiguous, merged, settings)


def _step(frame: _Frame, slots: dict[int, list[int]], tracks: list[_Track], t: int, max_gap: int, fps: float,
          status: np.ndarray) -> None:  # fmt: skip
    live = [n for n, tr in enumerate(tracks) if t - tr.last <= max_gap]
    proposals = _propose(frame, slots, tracks, live, t)  # step 1: {track: {camera: slot}}

    # step 2: multi-view geometry checks every proposal
    posed: dict[int, tuple[dict[int, int], np.ndarray]] = {}
    singles: dict[int, tuple[int, int]] = {}
    for n, views in proposals.items():
        kept, pose, dropped = frame.check(views)
        tracks[n].conflicts += [(t, c) for c in dropped]
        if pose is not None:
            posed[n] = (kept, pose)
        elif len(kept) == 1:
            singles[n] = next(iter(kept.items()))
    claimed = {(c, s) for views, _ in posed.values() for c, s in views.items()}
    pool = {c: [s for s in ss if (c, s) not in claimed] for c, ss in slots.items()}
    dropped_views = {(c, proposals[n][c]) for n in proposals for (f, c) in tracks[n].conflicts if f == t}

    # step 3: new groups from geometry alone, merged into / continuing / starting tracks
    groups = frame.cluster(pool)
    fresh = []
    for views, pose in groups:
        near = [n for n, (_, kept_pose) in posed.items() if _distance(kept_pose, pose) <= LINK_GATE_M]
        if near:  # more views of a person already placed in this frame (tracking missed them): merge, or drop
            target = min(near, key=lambda n: _distance(posed[n][1], pose))
            kept, _ = posed[target]
            extra = {c: v for c, v in views.items() if c not in kept}
            merged_views, merged_pose, _ = frame.check(kept | extra)
            if merged_pose is not None and len(merged_views) > len(kept):
                posed[target] = (merged_views, merged_pose)
                tracks[target].merged.append(t)
            continue
        fresh.append((views, pose))
    waiting = [n for n in live if n not in posed]
    linked = _link(fresh, tracks, waiting, t, fps)
    for g, (views, pose) in enumerate(fresh):
        n = linked.get(g)
        if n is None:
            tracks.append(_Track(pose=np.full_like(pose, np.nan), last=t))
            n = len(tracks) - 1
        posed[n] = (views, pose)

    used = set()
    for n, (views, pose) in posed.items():
        tr = tracks[n]
        tr.pose = np.where(np.isfinite(pose), pose, tr.pose)
        tr.last, tr.frames = t, tr.frames + 1
        tr.views[t] = dict(views)
        for c, s in views.items():
            status[c, t, s] = ASSIGNED
            used.add((c, s))
    # step 4: what is left
    for n, (c, s) in singles.items():
        if n not in posed and (c, s) not in used:
            tracks[n].views[t] = {c: s}
            status[c, t, s] = SINGLE_VIEW
            used.add((c, s))
    for c, s in dropped_views - used:
        status[c, t, s] = INCONSISTENT
    for n in list(proposals):
        tracks[n].ambiguous = [(f, c) for f, c in tracks[n].ambiguous
                               if f != t or tracks[n].views.get(t, {}).get(c) is not None]  # fmt: skip


def _propose(frame: _Frame, slots, tracks: list[_Track], live: list[int], t: int) -> dict[int, dict[int, int]]:
    proposals: dict[int, dict[int, int]] = {n: {} for n in live}
    if not live:
        return {}
    for c, ss in slots.items():
        if not ss:
            continue
        cost = np.full((len(live), len(ss)), np.inf)
        diagonal = _image_diagonal(frame.cameras[c])
        sizes = [float(np.clip(frame.size(c, s), 20.0, diagonal)) for s in ss]
        for r, n in enumerate(live):
            proj = frame.cameras[c].project(tracks[n].pose)
            ok = np.isfinite(proj).all(-1)
            if ok.sum() < frame.min_kp:
                continue
            for k, s in enumerate(ss):
                both = ok & (frame.w[c, s] > 0)
                if both.sum() >= frame.min_kp:
                    cost[r, k] = np.median(np.linalg.norm(proj[both] - frame.px[c, s, both], axis=-1)) / sizes[k]
        rows, cols = linear_sum_assignment(np.where(cost <= TRACK_GATE, cost, 1e6))  # pairs over the gate: none
        for r, k in zip(rows, cols, strict=True):
            if cost[r, k] > TRACK_GATE:
                continue
            n = live[r]
            proposals[n][c] = ss[k]
            rivals = np.concatenate([np.delete(cost[r], k), np.delete(cost[:, k], r)])
            if rivals.size and rivals.min() <= AMBIGUITY_RATIO * cost[r, k] + 1e-3:
                tracks[n].ambiguous.append((t, c))
    return {n: v for n, v in proposals.items() if v}


def _plausible(pose: np.ndarray, min_kp: int) -> np.ndarray | None:
    """The pose without keypoints farther than half of PERSON_EXTENT_M's upper end from its median point (one bad
    keypoint's rays nearly parallel put it metres away), or None when what is left is not the size of a person."""
    ok = np.isfinite(pose).all(-1)
    if ok.sum() < min_kp:
        return None
    centre = np.median(pose[ok], axis=0)
    near = ok & (np.linalg.norm(np.where(ok[:, None], pose, centre) - centre, axis=-1) <= PERSON_EXTENT_M[1] / 2)
    if near.sum() < max(min_kp, ok.sum() / 2):
        return None
    extent = float(np.linalg.norm(pose[near].max(0) - pose[near].min(0)))
    if not PERSON_EXTENT_M[0] <= extent <= PERSON_EXTENT_M[1]:
        return None
    return np.where(near[:, None], pose, np.nan)


def _image_diagonal(cam: Camera) -> float:
    return float(np.hypot(*cam.size)) if cam.size else 2 * float(np.hypot(cam.K[0, 2], cam.K[1, 2]))


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    both = np.isfinite(a).all(-1) & np.isfinite(b).all(-1)
    return float(np.median(np.linalg.norm(a[both] - b[both], axis=-1))) if both.sum() >= 3 else np.inf


def _link(groups, tracks: list[_Track], waiting: list[int], t: int, fps: float) -> dict[int, int]:
    """New groups -> live tracks without a pose this frame (Hungarian on 3D distance, gate grows with the gap)."""
    if not groups or not waiting:
        return {}
    cost = np.array([[_distance(tracks[n].pose, pose) for n in waiting] for _, pose in groups])
    gate = np.array([LINK_GATE_M + LINK_SPEED_MS * (t - tracks[n].last) / fps for n in waiting])
    rows, cols = linear_sum_assignment(np.where(cost <= gate[None], cost, 1e6))
    return {int(g): waiting[k] for g, k in zip(rows, cols, strict=True) if cost[g, k] <= gate[k]}
