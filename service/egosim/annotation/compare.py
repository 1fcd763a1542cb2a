"""Detected vs coded (CONTRACT §8): how far apart the two per-hand distributions are, whether the same touches
were found, and whether the frames agree.

* distributions: total variation ½Σ|p − q| and Jensen–Shannon divergence (base 2, 0…1) per hand, at the level of
  the six regions and of the locations, and the per-cell differences (detected − coded: the seed paper's
  "left hand → left leg 13 % vs 9 %");
* events: per limb, detected and coded episodes are paired one to one (closest onsets first) when their onsets
  differ by at most `onset_tolerance_s`; precision, recall, F1, and "located" F1 that also needs the same first
  region; the same for hand regard. A detection left over that pairs with a coded touch *shorter* than the
  minimum ("borderline") is neither a hit nor a false alarm, and is left out of the distributions too: the
  touch is real and was found, only its length fell on the other side of the 280 ms line (one frame at 25 fps
  decides that), and counting it on one side only would compare the threshold, not the touches;
* frames: Cohen's κ of the per-frame label (the region being touched, or none) per limb and pooled;
* clocks: video and session clocks differ, so the coded times are shifted by every whole frame within
  ±`max_offset_s` and the shift with the best pooled κ is reported (metrics at zero shift and at the best).

Both sides get the same ≥ `min_duration_s` rule first (TinyTouch codes every touch, the paper counts > 280 ms).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from egosim.annotation.episodes import Coding, Episode
from egosim.annotation.summary import location_distribution, region_distribution
from egosim.bodymap import HANDS, LIMBS, REGIONS

DEFAULT_ONSET_TOLERANCE_S = 0.5
DEFAULT_MAX_OFFSET_S = 2.0
NONE = "none"


def total_variation(p: dict[str, float], q: dict[str, float]) -> float:
    return 0.5 * sum(abs(p.get(k, 0.0) - q.get(k, 0.0)) for k in set(p) | set(q))


def jensen_shannon(p: dict[str, float], q: dict[str, float]) -> float:
    """Base-2 Jensen–Shannon divergence (0 = same, 1 = disjoint)."""
    keys = sorted(set(p) | set(q))
    a = np.array([p.get(k, 0.0) for k in keys])
    b = np.array([q.get(k, 0.0) for k in keys])
    m = 0.5 * (a + b)

    def kl(x: np.ndarray) -> float:
        mask = x > 0
        return float(np.sum(x[mask] * np.log2(x[mask] / m[mask])))

    return 0.5 * kl(a) + 0.5 * kl(b)


def _distances(detected: list[Episode], coded: list[Episode], limb: str, level) -> tuple[float | None, float | None]:
    """(TV, JS) for one hand; 0 when neither side has an episode, 1 when only one side has."""
    n_det = sum(e.limb == limb for e in detected)
    n_cod = sum(e.limb == limb for e in coded)
    if not n_det and not n_cod:
        return 0.0, 0.0
    if not n_det or not n_cod:
        return 1.0, 1.0
    p, q = level(detected, limb), level(coded, limb)
    return total_variation(p, q), jensen_shannon(p, q)


def match_events(
    detected: Sequence[Episode], coded: Sequence[Episode], tolerance_s: float
) -> list[tuple[Episode, Episode]]:
    """One-to-one pairs of the same limb whose onsets differ by ≤ `tolerance_s`, closest first."""
    candidates = sorted(
        (abs(d.onset_s - c.onset_s), i, j)
        for i, d in enumerate(detected)
        for j, c in enumerate(coded)
        if d.limb == c.limb and abs(d.onset_s - c.onset_s) <= tolerance_s + 1e-9
    )
    used_d, used_c, pairs = set(), set(), []
    for _, i, j in candidates:
        if i not in used_d and j not in used_c:
            used_d.add(i)
            used_c.add(j)
            pairs.append((detected[i], coded[j]))
    return pairs


def _scores(tp: int, n_detected: int, n_coded: int) -> dict[str, float | None]:
    precision = tp / n_detected if n_detected else None
    recall = tp / n_coded if n_coded else None
    if not n_detected and not n_coded:
        f1 = 1.0
    else:
        f1 = 2 * tp / (n_detected + n_coded)
    return {"precision": precision, "recall": recall, "f1": f1}


def borderline(
    detected: Sequence[Episode], coded: Sequence[Episode], short: Sequence[Episode], tolerance_s: float
) -> list[Episode]:
    """Detections that pair with no counted coded episode but with a coded one too short to count (`short`)."""
    paired = {id(d) for d, _ in match_events(detected, coded, tolerance_s)}
    return [d for d, _ in match_events([d for d in detected if id(d) not in paired], short, tolerance_s)]


def event_scores(
    detected: list[Episode], coded: list[Episode], limbs: Sequence[str], tolerance_s: float
) -> dict[str, Any]:
    per: dict[str, Any] = {}
    for limb in [*limbs, "all"]:
        d = [e for e in detected if limb == "all" or e.limb == limb]
        c = [e for e in coded if limb == "all" or e.limb == limb]
        pairs = match_events(d, c, tolerance_s)
        located = sum(a.region == b.region for a, b in pairs)
        errors = sorted(abs(a.onset_s - b.onset_s) for a, b in pairs)
        per[limb] = {
            "detected": len(d),
            "coded": len(c),
            "matched": len(pairs),
            **_scores(len(pairs), len(d), len(c)),
            "located_f1": _scores(located, len(d), len(c))["f1"],
            "median_onset_error_s": errors[len(errors) // 2] if errors else None,
        }
    return per


def cohen_kappa(a: Sequence, b: Sequence) -> float | None:
    """Cohen's κ of two equally long label sequences (any hashable labels)."""
    if len(a) == 0:
        return None
    labels = {k: i for i, k in enumerate(sorted(set(map(str, a)) | set(map(str, b))))}
    return _kappa_codes(np.array([labels[str(x)] for x in a]), np.array([labels[str(y)] for y in b]), len(labels))


def _kappa_codes(a: np.ndarray, b: np.ndarray, n_labels: int) -> float | None:
    if a.size == 0:
        return None
    table = np.bincount(a * n_labels + b, minlength=n_labels * n_labels).reshape(n_labels, n_labels)
    n = float(a.size)
    observed = np.trace(table) / n
    expected = float((table.sum(0) * table.sum(1)).sum() / n**2)
    if expected >= 1.0 - 1e-12:
        return 1.0 if observed >= 1.0 - 1e-12 else 0.0
    return float((observed - expected) / (1.0 - expected))


#: Frame labels: 0 = nothing, then the regions, then hand regard.
LABELS = (NONE, *REGIONS, "regard")


def frame_labels(episodes: Sequence[Episode], limb: str, n_frames: int, frame_s: float) -> np.ndarray:
    """Per frame of a grid starting at 0: the code (`LABELS`) of the region `limb` touches there (by first
    location), of hand regard, or 0."""
    labels = np.zeros(n_frames, dtype=np.int64)
    for e in episodes:
        if e.limb != limb:
            continue
        code = LABELS.index(e.region or "regard")
        a = max(0, int(math.floor(e.onset_s / frame_s + 0.5)))
        b = min(n_frames, int(math.floor(e.offset_s / frame_s + 0.5)))
        labels[a:b] = code
    return labels


def _kappas(detected, coded, limbs, n_frames, frame_s) -> dict[str, float | None]:
    out: dict[str, float | None] = {}
    n = len(LABELS)
    pooled_a, pooled_b = [], []
    for k, limb in enumerate(limbs):
        a = frame_labels(detected, limb, n_frames, frame_s)
        b = frame_labels(coded, limb, n_frames, frame_s)
        out[limb] = _kappa_codes(a, b, n)
        pooled_a.append(a + k * n)  # pooled: each limb's labels are their own categories
        pooled_b.append(b + k * n)
    out["all"] = _kappa_codes(np.concatenate(pooled_a), np.concatenate(pooled_b), n * len(limbs))
    return out


def _shift(episodes: list[Episode], seconds: float) -> list[Episode]:
    return [e.shifted(seconds) for e in episodes] if seconds else episodes


def compare(
    detected: Coding,
    coded: Coding,
    *,
    min_duration_s: float = 0.28,
    onset_tolerance_s: float = DEFAULT_ONSET_TOLERANCE_S,
    max_offset_s: float = DEFAULT_MAX_OFFSET_S,
    duration_s: float | None = None,
) -> dict[str, Any]:
    """The comparison object of report.json / `egosim annotate` (JSON-able)."""
    det = detected.longer_than(min_duration_s)
    cod = coded.longer_than(min_duration_s)
    frame_s = 1.0 / (coded.fps or detected.fps or 25.0)
    length = duration_s or max(
        [detected.duration_s or 0.0, coded.duration_s or 0.0, *(e.offset_s for e in det.episodes + cod.episodes)]
    )
    n_frames = max(1, int(math.ceil(length / frame_s)))

    # detections of coded touches that fell under the minimum: out of the event scores and the distributions
    short = [e for e in coded.touches() if e.duration_s < min_duration_s - 1e-9]
    dropped = {id(e) for e in borderline(det.touches(), cod.touches(), short, onset_tolerance_s)}
    touches_d = [e for e in det.touches() if id(e) not in dropped]

    def scores(coded_episodes: list[Episode]) -> dict[str, Any]:
        touches_c = [e for e in coded_episodes if e.kind == "self_touch"]
        regards_c = [e for e in coded_episodes if e.kind == "hand_regard"]
        return {
            "events": event_scores(touches_d, touches_c, LIMBS, onset_tolerance_s),
            "kappa": _kappas(det.touches(), touches_c, LIMBS, n_frames, frame_s),
            # hand regard is compared only where it was coded (TinyTouch and Datavyu files do not code it)
            "hand_regard_events": event_scores(det.regards(), regards_c, HANDS, onset_tolerance_s) if regards_c else None,
            "hand_regard_kappa": _kappas(det.regards(), regards_c, HANDS, n_frames, frame_s) if regards_c else None,
        }  # fmt: skip

    at_zero = scores(cod.episodes)
    best_s, best_kappa = 0.0, at_zero["kappa"]["all"]
    steps = int(round(max_offset_s / frame_s))
    touches_c = cod.touches()
    if steps and touches_c:
        for k in range(-steps, steps + 1):
            shifted = _shift(touches_c, k * frame_s)
            kappa = _kappas(det.touches(), shifted, LIMBS, n_frames, frame_s)["all"]
            if kappa is not None and (best_kappa is None or kappa > best_kappa + 1e-12):
                best_s, best_kappa = k * frame_s, kappa
    aligned = scores(_shift(cod.episodes, best_s)) if best_s else at_zero

    distributions = {
        "detected": {h: region_distribution(touches_d, h) for h in HANDS},
        "coded": {h: region_distribution(cod.episodes, h) for h in HANDS},
    }
    tv, js, tv_loc = {}, {}, {}
    for hand in HANDS:
        tv[hand], js[hand] = _distances(touches_d, cod.touches(), hand, region_distribution)
        tv_loc[hand], _ = _distances(touches_d, cod.touches(), hand, location_distribution)
    difference = {h: {r: distributions["detected"][h][r] - distributions["coded"][h][r] for r in REGIONS} for h in HANDS}
    regard = at_zero["hand_regard_events"]
    return {
        "min_duration_s": min_duration_s,
        "onset_tolerance_s": onset_tolerance_s,
        "episodes": {"detected": det.episode_counts(), "coded": cod.episode_counts(), "borderline": len(dropped),
                     "detected_hand_regard": len(det.regards()), "coded_hand_regard": len(cod.regards())},
        "total_variation": tv,
        "jensen_shannon": js,
        "location_total_variation": tv_loc,
        "distribution": distributions,
        "difference": difference,
        "event_f1": {limb: s["f1"] for limb, s in at_zero["events"].items()},
        "events": at_zero["events"],
        "kappa": at_zero["kappa"],
        "hand_regard": {
            "event_f1": {h: s["f1"] for h, s in regard.items()} if regard else None,
            "events": regard,
            "kappa": at_zero["hand_regard_kappa"],
        },
        "offset": {
            "best_s": round(best_s, 6),
            "searched_s": max_offset_s,
            "kappa_at_best": best_kappa,
            "event_f1_at_best": {limb: s["f1"] for limb, s in aligned["events"].items()},
        },
        "frame_s": frame_s,
    }  # fmt: skip
