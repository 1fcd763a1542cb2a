"""What a set of touch episodes says: per-hand distributions over regions and locations (CONTRACT §8: the
fraction of a hand's episodes whose *first* location lies in each region), rates per minute, durations."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from egosim.annotation.episodes import TOUCH, Coding, Episode
from egosim.bodymap import HANDS, LIMBS, LOCATIONS, REGIONS


def region_distribution(episodes: Sequence[Episode], limb: str) -> dict[str, float]:
    """All six regions, fractions of `limb`'s touch episodes by their first location (zeros when none)."""
    counts = dict.fromkeys(REGIONS, 0)
    mine = [e for e in episodes if e.kind == TOUCH and e.limb == limb]
    for e in mine:
        counts[e.region] += 1
    return {r: (c / len(mine) if mine else 0.0) for r, c in counts.items()}


def location_distribution(episodes: Sequence[Episode], limb: str) -> dict[str, float]:
    """Every location (28 front + back of head), fractions of `limb`'s touch episodes by first location."""
    counts = dict.fromkeys(LOCATIONS, 0)
    mine = [e for e in episodes if e.kind == TOUCH and e.limb == limb]
    for e in mine:
        counts[e.location] += 1
    return {loc: (c / len(mine) if mine else 0.0) for loc, c in counts.items()}


def distributions(coding: Coding, hands: Sequence[str] = HANDS) -> dict[str, dict[str, float]]:
    return {limb: region_distribution(coding.episodes, limb) for limb in hands}


def touch_summary(coding: Coding, duration_s: float | None = None) -> dict[str, Any]:
    """The report's ``self_touch`` object: episode counts, per-hand distributions, rates and durations."""
    duration = duration_s if duration_s is not None else coding.duration_s
    per_limb = {}
    for limb in LIMBS:
        mine = coding.touches(limb)
        lengths = sorted(e.duration_s for e in mine)
        per_limb[limb] = {
            "episodes": len(mine),
            "per_minute": round(60.0 * len(mine) / duration, 4) if duration else None,
            "seconds": round(sum(lengths), 4),
            "median_duration_s": round(lengths[len(lengths) // 2], 4) if lengths else None,
            "locations_per_episode": round(sum(len(e.locations) for e in mine) / len(mine), 3) if mine else None,
        }
    return {
        "episodes": coding.episode_counts(),
        "distribution": distributions(coding),
        "location_distribution": {
            limb: {k: round(v, 6) for k, v in location_distribution(coding.episodes, limb).items() if v}
            for limb in HANDS
        },
        "per_limb": per_limb,
    }


def regard_summary(coding: Coding) -> dict[str, Any]:
    """The report's ``hand_regard`` object: episodes and seconds, in all and per hand."""
    regards = coding.regards()
    return {
        "episodes": len(regards),
        "seconds": round(sum(e.duration_s for e in regards), 4),
        "per_hand": {
            limb: {"episodes": len(coding.regards(limb)), "seconds": round(sum(e.duration_s for e in coding.regards(limb)), 4)}
            for limb in HANDS
        },
    }
