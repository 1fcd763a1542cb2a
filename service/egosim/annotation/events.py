"""Per-frame contact state → touch episodes, and per-frame booleans → bouts (shared with hand regard).

Per limb: a frame is touching when some location comes within `onset_distance_m` of the limb (and presses with
at least `onset_force_n`) to start a bout, and keeps touching while it stays within `offset_distance_m` (and
presses with at least `offset_force_n`). The hysteresis is what makes detection hold on tracked motion: a hand
resting on the belly, retargeted from keypoints with millimetres of noise, hovers a few millimetres in and out
of the skin; one threshold would cut one touch into many. Contacts without a distance count as touching, bodies
without forces pass the force test. Gaps shorter than `merge_gap_s` are bridged (a hand lifting for a frame is
the same touch); a bout runs from its first to its last frame within the onset distance (the hysteresis holds it
together without lengthening it), and bouts shorter than `min_duration_s` are dropped (López et al.: touches
longer than 280 ms). Times follow TinyTouch: onset = the first touching frame, offset =
the first frame after it (duration = OFF − ON frames / fps).

The bout's path is the sequence of locations that carried the most force, one entry per stint (stints
shorter than `path_min_frames` are the hand crossing a zone border, not a move to it); its first entry is the
location the distributions count.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from egosim.annotation.contacts import FrameState
from egosim.annotation.episodes import TOUCH, Episode
from egosim.bodymap import LIMBS
from egosim.plugin import REPORTED_DISTANCE_M

#: Hysteresis on the limb–body distance (m): a bout starts within ONSET and lasts while within OFFSET.
ONSET_DISTANCE_M = 0.003
OFFSET_DISTANCE_M = 0.008


@dataclass(frozen=True)
class EventOptions:
    min_duration_s: float = 0.28
    merge_gap_s: float = 0.12
    onset_force_n: float = 0.0
    offset_force_n: float = 0.0
    path_min_frames: int = 2
    onset_distance_m: float = ONSET_DISTANCE_M
    offset_distance_m: float = OFFSET_DISTANCE_M

    def __post_init__(self) -> None:
        if self.min_duration_s < 0 or self.merge_gap_s < 0:
            raise ValueError("min_duration_s and merge_gap_s must be ≥ 0")
        if not 0 <= self.onset_distance_m <= self.offset_distance_m <= REPORTED_DISTANCE_M:
            raise ValueError(f"need 0 ≤ onset_distance_m ≤ offset_distance_m ≤ {REPORTED_DISTANCE_M} m (how far "
                             "embodiments report near contacts)")  # fmt: skip
        if self.offset_force_n > self.onset_force_n:
            raise ValueError("offset_force_n must not exceed onset_force_n (hysteresis keeps a bout on below the onset)")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def frame_seconds(timestamps: np.ndarray) -> float:
    """A session's frame interval (the median step; 1 s for a single frame)."""
    return float(np.median(np.diff(timestamps))) if len(timestamps) > 1 else 1.0


def recording_seconds(timestamps: Sequence[float] | np.ndarray) -> float:
    """A recording's length: first to last frame plus one frame (0 for fewer than two frames)."""
    times = np.asarray(timestamps, dtype=float)
    return float(times[-1] - times[0] + frame_seconds(times)) if len(times) > 1 else 0.0


def bout_span(timestamps: np.ndarray, start: int, stop: int) -> tuple[float, float]:
    """(onset, offset) seconds of frames [start, stop): the offset is the next frame's time, or one frame past
    the last (TinyTouch's OFF frame)."""
    offset = timestamps[stop] if stop < len(timestamps) else timestamps[-1] + frame_seconds(timestamps)
    return float(timestamps[start]), float(offset)


def bouts(active: np.ndarray, frame_s: float, merge_gap_s: float, min_duration_s: float) -> list[tuple[int, int]]:
    """(start, stop) frame ranges (stop exclusive) of True runs, gaps < `merge_gap_s` bridged, runs shorter than
    `min_duration_s` dropped."""
    flags = np.asarray(active, dtype=bool)
    if not flags.any():
        return []
    edges = np.diff(np.concatenate([[0], flags.astype(np.int8), [0]]))
    runs = list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist(), strict=True))
    gap_frames = merge_gap_s / frame_s
    merged = [runs[0]]
    for start, stop in runs[1:]:
        if start - merged[-1][1] < gap_frames - 1e-9:
            merged[-1] = (merged[-1][0], stop)
        else:
            merged.append((start, stop))
    return [(a, b) for a, b in merged if (b - a) * frame_s >= min_duration_s - 1e-9]


def _touching(states: Sequence[FrameState], limb: str, options: EventOptions) -> tuple[np.ndarray, np.ndarray]:
    """(held, close): frames one limb touches with the hysteresis, and frames it is within the onset distance."""
    held = np.zeros(len(states), dtype=bool)
    close = np.zeros(len(states), dtype=bool)
    on = False

    def within(cells, reach: float, push: float) -> bool:
        return any(c.get("distance", 0.0) <= reach + 1e-12 and (c["force"] is None or c["force"] >= push)
                   for c in cells.values())  # fmt: skip

    for t, state in enumerate(states):
        cells = state.get(limb) or {}
        # trimming is by distance only: a touch that lightens below the onset force is still a touch
        close[t] = within(cells, options.onset_distance_m, options.offset_force_n)
        starts = within(cells, options.onset_distance_m, options.onset_force_n)
        on = starts or (on and within(cells, options.offset_distance_m, options.offset_force_n))
        held[t] = on
    return held, close


def _trimmed(held: np.ndarray, close: np.ndarray, frame_s: float, options: EventOptions) -> list[tuple[int, int]]:
    """Bouts of `held`, each trimmed to its first and last frame within the onset reach (the hysteresis holds
    a touch together; it does not lengthen it), then the minimum duration."""
    out = []
    for start, stop in bouts(held, frame_s, options.merge_gap_s, 0.0):
        inside = np.flatnonzero(close[start:stop])
        if inside.size:
            a, b = start + int(inside[0]), start + int(inside[-1]) + 1
            if (b - a) * frame_s >= options.min_duration_s - 1e-9:
                out.append((a, b))
    return out


def _dominant(cells: dict[str, dict[str, Any]], reach: float) -> str | None:
    """The location pressed hardest, else the closest one, among those within `reach`."""
    near = {loc: c for loc, c in cells.items() if c.get("distance", 0.0) <= reach + 1e-12}
    if not near:
        return None
    return max(sorted(near), key=lambda loc: (near[loc]["force"] or 0.0, -near[loc].get("distance", 0.0)))


def _path(states: Sequence[FrameState], limb: str, start: int, stop: int, min_frames: int, reach: float) -> tuple[str, ...]:
    stints: list[list[Any]] = []  # [location, frames]
    for t in range(start, stop):
        loc = _dominant(states[t].get(limb) or {}, reach)
        if loc is None:
            continue
        if stints and stints[-1][0] == loc:
            stints[-1][1] += 1
        else:
            stints.append([loc, 1])
    kept = [s for s in stints if s[1] >= min_frames] or stints[:1]
    path: list[str] = []
    for loc, _ in kept:
        if not path or path[-1] != loc:
            path.append(loc)
    return tuple(path)


def touch_episodes(
    states: Sequence[FrameState], timestamps: np.ndarray, options: EventOptions | None = None
) -> list[Episode]:
    """Every limb's touch episodes in a session's per-frame contact states."""
    options = options or EventOptions()
    times = np.asarray(timestamps, dtype=float)
    if len(times) == 0:
        return []
    frame_s = frame_seconds(times)
    episodes = []
    for limb in LIMBS:
        for start, stop in _trimmed(*_touching(states, limb, options), frame_s, options):
            path = _path(states, limb, start, stop, options.path_min_frames, options.offset_distance_m)
            if not path:
                continue
            forces = [c["force"] for t in range(start, stop) for c in (states[t].get(limb) or {}).values()
                      if c["force"]]  # fmt: skip
            taxels = [c["taxels"] for t in range(start, stop) for c in (states[t].get(limb) or {}).values()]
            known_forces = [f for f in forces if f is not None]
            known_taxels = [n for n in taxels if n is not None]
            data = {"frames": stop - start}
            if known_forces:
                data["peak_force_n"] = round(max(known_forces), 6)
            if known_taxels:
                data["max_taxels"] = int(max(known_taxels))
            episodes.append(Episode(limb, *bout_span(times, start, stop), path, TOUCH, data))
    return sorted(episodes, key=lambda e: (e.onset_s, e.limb))
