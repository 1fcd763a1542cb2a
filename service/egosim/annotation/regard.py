"""Hand regard: the infant's own hand in its eyes' view (``/vision/hands`` from the embodiment).

A hand is regarded in a frame when it is in view and not hidden behind the body in `eyes` = "any" eye (the
default: one eye suffices, as with a hand at the side of the face) or "both"; bouts follow the touch rules
(gap bridging, minimum duration, `egosim.annotation.events.bouts`). Also the BabyBench 2025 hand-regard score
(steps with a hand in each eye's view / (4 × steps)), for comparability.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from egosim.annotation.episodes import REGARD, Episode
from egosim.annotation.events import bout_span, bouts, frame_seconds
from egosim.bodymap import HANDS

EYES = ("left", "right")


@dataclass(frozen=True)
class RegardOptions:
    min_duration_s: float = 0.28
    merge_gap_s: float = 0.12
    eyes: str = "any"  # "any" or "both"

    def __post_init__(self) -> None:
        if self.eyes not in ("any", "both"):
            raise ValueError(f"hand-regard eyes must be 'any' or 'both', not {self.eyes!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def seen(view: Mapping[str, Any] | None) -> bool:
    return bool(view and view.get("in_view") and not view.get("occluded"))


def regard_frames(messages: Sequence[Mapping[str, Any] | None], eyes: str = "any") -> dict[str, np.ndarray]:
    """Per hand, (T,) True where that hand is regarded; `messages[t]` is frame t's ``/vision/hands`` (or None)."""
    combine = any if eyes == "any" else all
    flags = {hand: np.zeros(len(messages), dtype=bool) for hand in HANDS}
    for t, message in enumerate(messages):
        views = (message or {}).get("eyes") or {}
        for hand in HANDS:
            flags[hand][t] = bool(views) and combine(seen((views.get(eye) or {}).get(hand)) for eye in EYES)
    return flags


def regard_episodes(frames: Mapping[str, np.ndarray], timestamps: np.ndarray, options: RegardOptions | None = None) -> list[Episode]:
    options = options or RegardOptions()
    times = np.asarray(timestamps, dtype=float)
    if len(times) == 0:
        return []
    frame_s = frame_seconds(times)
    episodes = []
    for hand in HANDS:
        for start, stop in bouts(frames[hand], frame_s, options.merge_gap_s, options.min_duration_s):
            episodes.append(Episode(hand, *bout_span(times, start, stop), (), REGARD, {"frames": stop - start}))
    return sorted(episodes, key=lambda e: (e.onset_s, e.limb))


def babybench_regard(messages: Sequence[Mapping[str, Any] | None]) -> float | None:
    """BabyBench 2025: Σ over frames of (hand, eye) pairs in view / (4 × frames)."""
    if not messages:
        return None
    hits = 0
    for message in messages:
        views = (message or {}).get("eyes") or {}
        hits += sum(seen((views.get(eye) or {}).get(hand)) for eye in EYES for hand in HANDS)
    return hits / (4 * len(messages))
