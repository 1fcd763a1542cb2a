"""The records annotation works on: an `Episode` is one bout (a touch or a hand regard) of one limb, a `Coding`
is a set of episodes from one source (detected by a job, imported from an expert's file, or reviewed)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from egosim.bodymap import HANDS, LIMBS, canonical_location, limb_name, region_of

TOUCH = "self_touch"
REGARD = "hand_regard"
KINDS = (TOUCH, REGARD)
SOURCES = ("detected", "manual", "reviewed")


@dataclass(frozen=True)
class Episode:
    """One bout. `onset_s`/`offset_s`: session seconds (offset exclusive: duration = offset − onset, as TinyTouch
    counts OFF − ON frames). `locations`: the touched locations in the order the limb reached them (a hand
    sliding from belly to chest: ("5L", "6L")); empty for hand regard."""

    limb: str
    onset_s: float
    offset_s: float
    locations: tuple[str, ...] = ()
    kind: str = TOUCH
    #: e.g. peak force (N), taxels, touch type ("t"/"c" in Datavyu), looked-at flag; JSON-able
    data: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "limb", limb_name(self.limb))
        object.__setattr__(self, "locations", tuple(canonical_location(x) for x in self.locations))
        if self.kind not in KINDS:
            raise ValueError(f"episode kind {self.kind!r}; kinds are {KINDS}")
        if self.kind == TOUCH and not self.locations:
            raise ValueError(f"a {self.limb} touch episode at {self.onset_s:.3f} s has no location")
        if self.kind == REGARD and self.limb not in HANDS:
            raise ValueError(f"hand regard is of a hand (LH/RH), not {self.limb}")
        if not self.offset_s >= self.onset_s:
            raise ValueError(f"{self.limb} episode ends ({self.offset_s:.3f} s) before it starts ({self.onset_s:.3f} s)")

    @property
    def duration_s(self) -> float:
        return self.offset_s - self.onset_s

    @property
    def location(self) -> str | None:
        """The first location touched (the contract's distributions count this one)."""
        return self.locations[0] if self.locations else None

    @property
    def region(self) -> str | None:
        return region_of(self.locations[0]) if self.locations else None

    def shifted(self, seconds: float) -> Episode:
        return replace(self, onset_s=self.onset_s + seconds, offset_s=self.offset_s + seconds)

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "limb": self.limb,
            "onset_s": round(self.onset_s, 6),
            "offset_s": round(self.offset_s, 6),
            "duration_s": round(self.duration_s, 6),
            "locations": list(self.locations),
            "location": self.location,
            "region": self.region,
            **({"data": dict(self.data)} if self.data else {}),
        }

    @classmethod
    def from_dict(cls, item: Mapping[str, Any]) -> Episode:
        return cls(
            limb=item["limb"],
            onset_s=float(item["onset_s"]),
            offset_s=float(item["offset_s"]),
            locations=tuple(item.get("locations") or ()),
            kind=item.get("kind", TOUCH),
            data=dict(item.get("data") or {}),
        )


@dataclass
class Coding:
    """Episodes from one source. `fps`: the frame rate the times were coded at (None when they are in
    seconds, e.g. a plain CSV without one); `duration_s`: the length of the coded recording when known."""

    episodes: list[Episode]
    fps: float | None = None
    duration_s: float | None = None
    source: str = "manual"  # one of SOURCES
    format: str = ""  # e.g. "tinytouch-7", "tinytouch-5", "datavyu", "plain-csv", "egosim"
    files: tuple[str, ...] = ()
    #: what the file said about itself: program version, template, left/right convention, …
    meta: dict[str, Any] = field(default_factory=dict)

    def touches(self, limb: str | None = None) -> list[Episode]:
        return [e for e in self.episodes if e.kind == TOUCH and (limb is None or e.limb == limb)]

    def regards(self, limb: str | None = None) -> list[Episode]:
        return [e for e in self.episodes if e.kind == REGARD and (limb is None or e.limb == limb)]

    def longer_than(self, min_duration_s: float) -> Coding:
        """Touch episodes of at least `min_duration_s` (the ≥ 280 ms rule); hand regard is kept as is."""
        kept = [e for e in self.episodes if e.kind != TOUCH or e.duration_s >= min_duration_s - 1e-9]
        return replace(self, episodes=kept)

    def episode_counts(self) -> dict[str, int]:
        return {limb: len(self.touches(limb)) for limb in LIMBS}

    def to_dict(self) -> dict[str, Any]:
        return {
            "source": self.source,
            "format": self.format,
            "fps": self.fps,
            "duration_s": self.duration_s,
            "files": list(self.files),
            "meta": self.meta,
            "episodes": [e.to_dict() for e in sorted(self.episodes, key=_order)],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Coding:
        return cls(
            episodes=[Episode.from_dict(e) for e in data.get("episodes", ())],
            fps=data.get("fps"),
            duration_s=data.get("duration_s"),
            source=data.get("source", "manual"),
            format=data.get("format", "egosim"),
            files=tuple(data.get("files", ())),
            meta=dict(data.get("meta") or {}),
        )


def _order(e: Episode) -> tuple:
    return (e.onset_s, e.kind, e.limb)


def merged(codings: Iterable[Coding]) -> Coding:
    """Several files of one recording (TinyTouch's per-limb CSVs) as one coding."""
    codings = list(codings)
    if not codings:
        raise ValueError("no codings to merge")
    rates = {c.fps for c in codings if c.fps is not None}
    if len(rates) > 1:
        raise ValueError(f"the files disagree on the frame rate ({sorted(rates)} fps); pass one recording's files")
    durations = [c.duration_s for c in codings if c.duration_s is not None]
    first = codings[0]
    return Coding(
        episodes=sorted((e for c in codings for e in c.episodes), key=_order),
        fps=next(iter(rates), None),
        duration_s=max(durations) if durations else None,
        source=first.source,
        format="+".join(dict.fromkeys(c.format for c in codings)),
        files=tuple(f for c in codings for f in c.files),
        meta={k: v for c in codings for k, v in c.meta.items()},
    )
