"""One job's annotation: the embodiment's ``/touch/contacts`` and ``/vision/hands`` messages → labelled per-frame
state, touch and hand-regard episodes, the report's ``annotations`` object and the ``/annotations/…`` topics."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from egosim.annotation.contacts import FrameState, contact_states, frame_index, state_message
from egosim.annotation.episodes import Coding, Episode
from egosim.annotation.events import EventOptions, frame_seconds, recording_seconds, touch_episodes
from egosim.annotation.regard import RegardOptions, babybench_regard, regard_episodes, regard_frames
from egosim.annotation.summary import regard_summary, touch_summary
from egosim.annotation.topics import CONTACT_STATE_TOPIC, REGARD_EVENTS_TOPIC, REGARD_STATE_TOPIC, TOUCH_EVENTS_TOPIC
from egosim.bodymap import HANDS, LOCATIONS, BodyMap


@dataclass(frozen=True)
class AnnotationOptions:
    touch: EventOptions = field(default_factory=EventOptions)
    regard: RegardOptions = field(default_factory=RegardOptions)

    @classmethod
    def with_min_duration(cls, min_duration_s: float) -> AnnotationOptions:
        return cls(EventOptions(min_duration_s=min_duration_s), RegardOptions(min_duration_s=min_duration_s))

    def to_dict(self) -> dict[str, Any]:
        return {"touch": self.touch.to_dict(), "hand_regard": self.regard.to_dict()}


@dataclass
class Annotations:
    """A session's detected annotation: per-frame state and the episodes (a `Coding` with source "detected")."""

    timestamps: np.ndarray
    states: list[FrameState] | None  # None: the embodiment reported no contacts
    regarded: dict[str, np.ndarray] | None  # per hand, per frame; None: no hand views
    coding: Coding
    options: AnnotationOptions
    babybench: dict[str, float | None]

    def report(self) -> dict[str, Any]:
        duration = self.coding.duration_s
        return {
            "self_touch": touch_summary(self.coding, duration) if self.states is not None else None,
            "hand_regard": regard_summary(self.coding) if self.regarded is not None else None,
            "episodes": [e.to_dict() for e in self.coding.episodes],
            "babybench": self.babybench,
            "options": self.options.to_dict(),
            "duration_s": duration,
        }

    def write(self, sink) -> None:
        """The ``/annotations/…`` topics: per-frame state and one message per episode at its onset."""
        for t, ts in enumerate(self.timestamps):
            t_ns = int(round(float(ts) * 1e9))
            if self.states is not None:
                sink.write_json(CONTACT_STATE_TOPIC, t_ns, state_message(self.states[t]), "egosim.ContactState")
            if self.regarded is not None:
                sink.write_json(REGARD_STATE_TOPIC, t_ns, {h: bool(self.regarded[h][t]) for h in HANDS}, "egosim.RegardState")
        for e in self.coding.episodes:
            topic = TOUCH_EVENTS_TOPIC if e.kind == "self_touch" else REGARD_EVENTS_TOPIC
            sink.write_json(topic, int(round(e.onset_s * 1e9)), e.to_dict(), "egosim.Episode")


def babybench_touch(episodes: Sequence[Episode]) -> float | None:
    """BabyBench 2025's self-touch score on the canonical map: distinct locations each hand touched / (2 × all)."""
    touched = {hand: {loc for e in episodes if e.limb == hand and e.kind == "self_touch" for loc in e.locations} for hand in HANDS}
    return sum(len(v) for v in touched.values()) / (len(HANDS) * len(LOCATIONS))


def from_states(
    timestamps: np.ndarray,
    states: list[FrameState] | None,
    regarded: dict[str, np.ndarray] | None,
    options: AnnotationOptions | None = None,
    regard_score: float | None = None,
) -> Annotations:
    options = options or AnnotationOptions()
    times = np.asarray(timestamps, dtype=float)
    episodes: list[Episode] = []
    if states is not None:
        episodes += touch_episodes(states, times, options.touch)
    if regarded is not None:
        episodes += regard_episodes(regarded, times, options.regard)
    episodes.sort(key=lambda e: (e.onset_s, e.kind, e.limb))
    fps = 1.0 / frame_seconds(times) if len(times) > 1 else None
    coding = Coding(episodes, fps=fps, duration_s=recording_seconds(times), source="detected", format="egosim")
    babybench = {"self_touch": babybench_touch(episodes) if states is not None else None, "hand_regard": regard_score}
    return Annotations(times, states, regarded, coding, options, babybench)


def annotate_streams(
    timestamps: np.ndarray,
    body_map: BodyMap | None,
    contact_messages: Sequence[tuple[int, Mapping[str, Any]]] | None,
    hand_messages: Sequence[tuple[int, Mapping[str, Any]]] | None,
    options: AnnotationOptions | None = None,
) -> Annotations | None:
    """A job's annotation from the plugin's messages, or None when it wrote neither stream."""
    times = np.asarray(timestamps, dtype=float)
    states = contact_states(contact_messages, body_map, times) if body_map is not None and contact_messages else None
    regarded, score = None, None
    if hand_messages:
        per_frame: list[Mapping[str, Any] | None] = [None] * len(times)
        for index, (_, message) in zip(frame_index(times, hand_messages), hand_messages, strict=True):
            per_frame[index] = message
        opts = options or AnnotationOptions()
        regarded = regard_frames(per_frame, opts.regard.eyes)
        score = babybench_regard(per_frame)
    if states is None and regarded is None:
        return None
    return from_states(times, states, regarded, options, score)
