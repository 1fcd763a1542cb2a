"""The canonical body map of behaviour annotation (CONTRACT §8): TinyTouch's numbered locations, six regions,
four touching limbs, and the declarative labels an embodiment puts on its own geometry.

Light on purpose (standard library only): the plugin contract (`egosim.plugin`) re-exports `BodyMap` and
`SurfaceLabel`, and the API lists plugins without importing numpy or a simulator.

Locations are ``<number><side>``: numbers 1–11, 13, 16, 17 on each anatomical side ``L``/``R`` (28, the seed
paper's "14 per side") plus the back of the head, ``13B<side>``/``17B<side>`` (lower/upper half). The contract
also names the back of the head side-less as ``13B``/``17B``; `canonical_location` accepts both.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

SIDES = ("L", "R")
#: TinyTouch's numbered template (shared/reference/touch-coding.md §1.2): number → body location in words.
NUMBERS: dict[str, str] = {
    "1": "foot",
    "2": "lower leg",
    "3": "knee",
    "4": "hip / upper thigh",
    "5": "belly",
    "6": "chest",
    "7": "hand",
    "8": "forearm",
    "9": "elbow",
    "10": "upper arm",
    "11": "mouth / chin",
    "13": "face below the eyes",
    "16": "ear",
    "17": "top of head / forehead",
}
BACK_NUMBERS: dict[str, str] = {"13B": "back of head, lower half", "17B": "back of head, upper half"}
#: The 28 front locations, 14 per side.
FRONT_LOCATIONS: tuple[str, ...] = tuple(f"{n}{s}" for s in SIDES for n in NUMBERS)
#: The back of the head, per side (TinyTouch's 13RB/13LB/17RB/17LB).
BACK_LOCATIONS: tuple[str, ...] = tuple(f"{n}{s}" for s in SIDES for n in BACK_NUMBERS)
LOCATIONS: tuple[str, ...] = FRONT_LOCATIONS + BACK_LOCATIONS

REGIONS: tuple[str, ...] = ("head", "torso", "left_arm", "right_arm", "left_leg", "right_leg")
_HEAD = {"11", "13", "16", "17", "13B", "17B"}
_TORSO = {"5", "6"}
_ARM = {"7", "8", "9", "10"}
_LEG = {"1", "2", "3", "4"}

#: Touching limbs: hands and feet (TinyTouch's leg limbs LL/RL are feet here).
LIMBS: tuple[str, ...] = ("LH", "RH", "LF", "RF")
HANDS: tuple[str, ...] = ("LH", "RH")
LIMB_ALIASES = {"LL": "LF", "RL": "RF"}
#: Each limb's own location (a hand is location 7 of its side, a foot location 1).
LIMB_LOCATION = {"LH": "7L", "RH": "7R", "LF": "1L", "RF": "1R"}


def split_location(location: str) -> tuple[str, str]:
    """'13BL' → ('13B', 'L'); '5R' → ('5', 'R'). Raises ValueError for anything else."""
    number, side = location[:-1], location[-1:]
    if side not in SIDES or (number not in NUMBERS and number not in BACK_NUMBERS):
        raise ValueError(f"unknown body location {location!r}; locations are <number><L|R> with numbers "
                         f"{', '.join([*NUMBERS, *BACK_NUMBERS])}")
    return number, side


def canonical_location(name: str) -> str:
    """A location in the canonical spelling: '5l' → '5L', '13LB' → '13BL', '13B' → '13BL' (back of head is
    side-less in some codings; it is filed under the left side so it still counts as head)."""
    text = name.strip().upper()
    if text in ("13B", "17B"):
        return text + "L"
    if len(text) >= 3 and text.endswith("B") and text[-2] in SIDES:  # TinyTouch's 13LB, 17RB
        text = text[:-2] + "B" + text[-2]
    split_location(text)
    return text


def region_of(location: str) -> str:
    """The six-region map (touch-coding.md §1.2): head, torso, left/right arm, left/right leg."""
    number, side = split_location(location)
    if number in _HEAD:
        return "head"
    if number in _TORSO:
        return "torso"
    limb = "arm" if number in _ARM else "leg"
    return f"{'left' if side == 'L' else 'right'}_{limb}"


def limb_name(name: str) -> str:
    """'LL' → 'LF' (TinyTouch's legs are feet here); refuses anything that is not a touching limb."""
    limb = LIMB_ALIASES.get(name.strip().upper(), name.strip().upper())
    if limb not in LIMBS:
        raise ValueError(f"unknown touching limb {name!r}; limbs are {', '.join(LIMBS)} (LL/RL mean LF/RF)")
    return limb


@dataclass(frozen=True)
class Bound:
    """Points whose coordinate along `axis` (a direction in the body's own frame) lies in [lower, upper)."""

    axis: tuple[float, float, float]
    lower: float = -math.inf
    upper: float = math.inf

    def holds(self, point: Sequence[float]) -> bool:
        value = sum(a * p for a, p in zip(self.axis, point, strict=True))
        return self.lower <= value < self.upper


@dataclass(frozen=True)
class SurfaceLabel:
    """One piece of an embodiment's surface: a body (link) of its model, optionally cut by half-spaces in
    that body's frame, carries one location. A body can have several labels (a lower leg: distal part 2,
    proximal part 3); the first whose bounds hold wins, so end each body with an unbounded label."""

    body: str
    location: str
    bounds: tuple[Bound, ...] = ()

    def __post_init__(self) -> None:
        split_location(self.location)


@dataclass(frozen=True)
class BodyMap:
    """How an embodiment's geometry maps onto the canonical locations, and which of its bodies touch.

    `limbs`: touching limb → the bodies that make it up (a hand and its fingers). `labels`: every labelled
    surface piece; bodies carry no location when unlabelled (they are ignored by annotation)."""

    labels: tuple[SurfaceLabel, ...]
    limbs: Mapping[str, tuple[str, ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for limb in self.limbs:
            limb_name(limb)
            if limb != limb_name(limb):
                raise ValueError(f"body map limbs use {LIMBS}, not {limb!r}")

    def bodies(self) -> set[str]:
        return {label.body for label in self.labels}

    def locate(self, body: str, point: Sequence[float]) -> str | None:
        """The location of a point given in `body`'s frame, or None when that body carries no label there."""
        for label in self._by_body().get(body, ()):
            if all(bound.holds(point) for bound in label.bounds):
                return label.location
        return None

    def limb_of(self, body: str) -> str | None:
        for limb, members in self.limbs.items():
            if body in members:
                return limb
        return None

    def missing_locations(self) -> list[str]:
        """Front locations no label names (the conformance suite wants none)."""
        named = {label.location for label in self.labels}
        return [loc for loc in FRONT_LOCATIONS if loc not in named]

    def to_dict(self) -> dict:
        return {
            "limbs": {k: list(v) for k, v in self.limbs.items()},
            "labels": [
                {"body": s.body, "location": s.location,
                 "bounds": [{"axis": list(b.axis), "lower": _finite(b.lower), "upper": _finite(b.upper)} for b in s.bounds]}
                for s in self.labels
            ],
        }  # fmt: skip

    @classmethod
    def from_dict(cls, data: Mapping) -> BodyMap:
        labels = tuple(
            SurfaceLabel(
                item["body"],
                item["location"],
                tuple(
                    Bound(tuple(b["axis"]), _infinite(b.get("lower"), -math.inf), _infinite(b.get("upper"), math.inf))
                    for b in item.get("bounds", ())
                ),
            )
            for item in data["labels"]
        )
        return cls(labels, {k: tuple(v) for k, v in data.get("limbs", {}).items()})

    def _by_body(self) -> dict[str, list[SurfaceLabel]]:
        cache = self.__dict__.get("_cache")
        if cache is None:
            cache = {}
            for label in self.labels:
                cache.setdefault(label.body, []).append(label)
            object.__setattr__(self, "_cache", cache)
        return cache


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _infinite(value: float | None, default: float) -> float:
    return default if value is None else float(value)
