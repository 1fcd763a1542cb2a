"""Behaviour annotation's math on hand-made cases: the body map, contacts → events, comparison metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from egosim.annotation.compare import cohen_kappa, compare, jensen_shannon, match_events, total_variation
from egosim.annotation.contacts import label_contacts
from egosim.annotation.detect import annotate_streams
from egosim.annotation.episodes import REGARD, Coding, Episode
from egosim.annotation.events import EventOptions, bouts, touch_episodes
from egosim.annotation.regard import babybench_regard, regard_frames
from egosim.annotation.summary import region_distribution
from egosim.bodymap import (
    FRONT_LOCATIONS,
    LOCATIONS,
    REGIONS,
    BodyMap,
    Bound,
    SurfaceLabel,
    canonical_location,
    limb_name,
    region_of,
)

FPS = 25.0


def test_the_canonical_map_has_28_front_locations_and_six_regions():
    assert len(FRONT_LOCATIONS) == 28 and len(LOCATIONS) == 32
    assert {region_of(x) for x in LOCATIONS} == set(REGIONS)
    assert region_of("5L") == "torso" and region_of("7R") == "right_arm" and region_of("3L") == "left_leg"
    assert region_of("13BR") == "head" and region_of("16L") == "head"
    assert canonical_location("13lb") == "13BL" and canonical_location("13B") == "13BL" and canonical_location(" 6r") == "6R"
    assert limb_name("LL") == "LF" and limb_name("rh") == "RH"
    for bad in ("12L", "5", "5X", "BOX1"):
        with pytest.raises(ValueError):
            canonical_location(bad)
    with pytest.raises(ValueError):
        limb_name("LA")


def _toy_map() -> BodyMap:
    shank_axis = (0.0, 0.0, -1.0)
    return BodyMap(
        (
            SurfaceLabel("trunk", "5L", (Bound((0, 1, 0), 0.0),)),
            SurfaceLabel("trunk", "5R"),
            SurfaceLabel("l_shank", "3L", (Bound(shank_axis, upper=0.03),)),
            SurfaceLabel("l_shank", "2L"),
            SurfaceLabel("l_forearm", "8L"),
            SurfaceLabel("l_hand", "7L"),
            SurfaceLabel("r_hand", "7R"),
        ),
        {"LH": ("l_hand",), "RH": ("r_hand",), "LF": ("l_foot",)},
    )


def test_first_matching_label_wins_and_bounds_are_half_open():
    bm = _toy_map()
    assert bm.locate("trunk", (0.1, 0.02, 0.0)) == "5L"
    assert bm.locate("trunk", (0.1, -0.02, 0.0)) == "5R"
    assert bm.locate("trunk", (0.1, 0.0, 0.0)) == "5L"  # lower bound inclusive
    assert bm.locate("l_shank", (0, 0, -0.01)) == "3L" and bm.locate("l_shank", (0, 0, -0.03)) == "2L"
    assert bm.locate("floor", (0, 0, 0)) is None
    assert BodyMap.from_dict(bm.to_dict()) == bm
    assert "1L" in bm.missing_locations() and "5L" not in bm.missing_locations()


def _contact(a, pa, b, pb, force=1.0, taxels=(2, 3)):
    return {"bodies": [a, b], "points": [list(pa), list(pb)], "force": force, "taxels": list(taxels)}


def test_contacts_label_the_touched_location_for_the_touching_limb():
    bm = _toy_map()
    state = label_contacts({"contacts": [_contact("l_hand", (0, 0, 0), "trunk", (0.05, -0.01, 0))]}, bm)
    assert state == {"LH": {"5R": {"force": 1.0, "taxels": 3, "distance": 0.0}}}
    # hand on hand counts for both hands; floor and the hand's own forearm do not count
    mutual = label_contacts({"contacts": [_contact("l_hand", (0, 0, 0), "r_hand", (0, 0, 0), 0.5)]}, bm)
    assert set(mutual) == {"LH", "RH"} and "7R" in mutual["LH"] and "7L" in mutual["RH"]
    assert label_contacts({"contacts": [_contact("l_hand", (0, 0, 0), "floor", (0, 0, 0))]}, bm) == {}
    assert label_contacts({"contacts": [_contact("l_forearm", (0, 0, 0), "l_hand", (0, 0, 0))]}, bm) == {}


def test_bouts_bridge_short_gaps_and_drop_short_runs():
    frame = 1 / FPS
    active = np.zeros(100, dtype=bool)
    active[10:20] = True  # 0.40 s
    active[22:30] = True  # 2-frame gap (0.08 s) < 0.12 s: one bout 10..30
    active[50:56] = True  # 0.24 s < 0.28 s: dropped
    active[70:77] = True  # exactly 7 frames = 0.28 s: kept
    assert bouts(active, frame, 0.12, 0.28) == [(10, 30), (70, 77)]
    assert bouts(active, frame, 0.0, 0.0) == [(10, 20), (22, 30), (50, 56), (70, 77)]


def _states(n, spans):
    """spans: (limb, location, start, stop, force) → per-frame contact states."""
    states = [{} for _ in range(n)]
    for limb, loc, a, b, force in spans:
        for t in range(a, b):
            states[t].setdefault(limb, {})[loc] = {"force": force, "taxels": 4}
    return states


def test_touch_episodes_times_paths_and_hysteresis():
    times = np.arange(200) / FPS
    states = _states(200, [("LH", "5L", 10, 30, 1.0), ("LH", "6L", 30, 45, 1.0), ("LH", "4L", 45, 46, 2.0),
                           ("RH", "13R", 100, 103, 1.0)])  # fmt: skip
    episodes = touch_episodes(states, times)
    assert len(episodes) == 1  # RH's 3 frames are under 280 ms
    e = episodes[0]
    assert (e.limb, e.locations, e.region) == ("LH", ("5L", "6L"), "torso")  # the 1-frame 4L is a border crossing
    assert e.onset_s == pytest.approx(10 / FPS) and e.offset_s == pytest.approx(46 / FPS)
    assert e.data["peak_force_n"] == 2.0
    # hysteresis: starts at ≥ 1 N, stays on down to 0.2 N, ends below
    forces = [0.5] * 5 + [1.2] * 5 + [0.3] * 10 + [0.1] * 5
    wavering = [{"LH": {"5L": {"force": f, "taxels": None}}} for f in forces]
    hyst = touch_episodes(wavering, np.arange(len(forces)) / FPS, EventOptions(0.0, 0.0, 1.0, 0.2))
    assert [(round(e.onset_s * FPS), round(e.offset_s * FPS)) for e in hyst] == [(5, 20)]
    with pytest.raises(ValueError):
        EventOptions(offset_force_n=2.0, onset_force_n=1.0)


def test_distance_hysteresis_holds_a_hovering_hand():
    """A hand tracked with noise hovers in and out of the skin: within 3 mm starts a touch, within 8 mm keeps it,
    and the touch lasts from the first to the last frame within 3 mm."""
    distances = [0.02] * 5 + [0.002] * 5 + [0.006, -0.001, 0.007, 0.005] * 3 + [0.009] * 3 + [0.004] * 5
    states = [{"LH": {"5L": {"force": 0.0 if d > 0 else 1.0, "taxels": None, "distance": d}}} if d < 0.01 else {}
              for d in distances]  # fmt: skip
    times = np.arange(len(distances)) / FPS
    (held,) = touch_episodes(states, times, EventOptions(merge_gap_s=0.0))
    # held through the 5–7 mm frames, ends at the last overlap (frame 19); the 4 mm tail after 9 mm is apart
    assert (round(held.onset_s * FPS), round(held.offset_s * FPS)) == (5, 20)
    strict = touch_episodes(states, times, EventOptions(merge_gap_s=0.0, min_duration_s=0.0, onset_distance_m=0.0,
                                                        offset_distance_m=0.0))  # fmt: skip
    assert len(strict) == 3  # only the overlapping frames, one by one
    with pytest.raises(ValueError):
        EventOptions(onset_distance_m=0.005, offset_distance_m=0.004)


def test_distances_and_kappa_on_known_values():
    p = {"head": 0.5, "torso": 0.5}
    q = {"head": 0.5, "torso": 0.25, "left_leg": 0.25}
    assert total_variation(p, q) == pytest.approx(0.25)
    assert jensen_shannon(p, p) == pytest.approx(0.0)
    assert jensen_shannon({"head": 1.0}, {"torso": 1.0}) == pytest.approx(1.0)
    # kappa: 2x2 table [[20, 5], [10, 15]] → po 0.7, pe 0.5 → 0.4
    a = ["x"] * 25 + ["y"] * 25
    b = ["x"] * 20 + ["y"] * 5 + ["x"] * 10 + ["y"] * 15
    assert cohen_kappa(a, b) == pytest.approx(0.4)
    assert cohen_kappa(a, a) == pytest.approx(1.0)


def _episode(limb, on, off, *locs, kind="self_touch"):
    return Episode(limb, on, off, tuple(locs), kind)


def test_event_matching_is_one_to_one_within_the_onset_tolerance():
    detected = [_episode("LH", 1.0, 2.0, "5L"), _episode("LH", 1.1, 1.8, "6L"), _episode("RH", 5.0, 6.0, "5R")]
    coded = [_episode("LH", 1.05, 2.0, "5L"), _episode("RH", 7.0, 8.0, "5R")]
    pairs = match_events(detected, coded, 0.5)
    assert [(d.onset_s, c.onset_s) for d, c in pairs] == [(1.0, 1.05)]


def test_a_detection_of_a_too_short_coded_touch_is_neither_a_hit_nor_a_false_alarm():
    coded = Coding([_episode("LH", 2.0, 3.0, "5L"), _episode("LH", 6.0, 6.2, "3L")], fps=FPS, duration_s=20.0)
    # the 0.2 s touch was found but came out 0.32 s long; the 9 s one was never coded
    detected = Coding([_episode("LH", 2.0, 3.0, "5L"), _episode("LH", 5.96, 6.28, "3L"), _episode("LH", 9.0, 9.5, "3L")],
                      fps=FPS, duration_s=20.0)  # fmt: skip
    result = compare(detected, coded)
    events = result["events"]["LH"]
    assert result["episodes"]["borderline"] == 1
    assert (events["matched"], events["detected"], events["coded"]) == (1, 2, 1)
    assert events["precision"] == 0.5 and events["recall"] == 1.0
    assert result["distribution"]["detected"]["LH"]["left_leg"] == 0.5  # the 9 s touch; the borderline one is out
    assert compare(Coding(detected.episodes[:2], fps=FPS, duration_s=20.0), coded)["event_f1"]["LH"] == 1.0


def test_compare_scores_and_finds_a_clock_offset():
    coded = Coding([_episode("LH", 2.0, 3.0, "5L"), _episode("LH", 6.0, 7.5, "3L"), _episode("RH", 4.0, 5.0, "13R"),
                    _episode("RH", 9.0, 9.2, "5R"), _episode("LH", 11.0, 13.0, kind=REGARD)],
                   fps=FPS, duration_s=20.0)  # fmt: skip
    same = compare(coded, coded)
    assert same["total_variation"] == {"LH": 0.0, "RH": 0.0}
    assert same["event_f1"]["all"] == 1.0 and same["kappa"]["all"] == pytest.approx(1.0)
    assert same["hand_regard"]["event_f1"]["LH"] == 1.0
    assert same["episodes"]["coded"]["RH"] == 1  # the 0.2 s touch falls under the 280 ms rule
    late = Coding([e.shifted(0.8) for e in coded.episodes], fps=FPS, duration_s=20.0)
    shifted = compare(late, coded, onset_tolerance_s=0.5)
    assert shifted["event_f1"]["all"] == 0.0  # 0.8 s late is beyond the tolerance ...
    assert shifted["offset"]["best_s"] == pytest.approx(0.8)  # ... and the offset search finds the clock shift
    assert shifted["offset"]["event_f1_at_best"]["all"] == 1.0
    wrong_place = Coding([Episode(e.limb, e.onset_s, e.offset_s, ("5R",) if e.kind == "self_touch" else (), e.kind)
                          for e in coded.episodes], fps=FPS, duration_s=20.0)  # fmt: skip
    moved = compare(wrong_place, coded)
    # LH: 5L → 5R stays in the torso, 3L → 5R leaves the left leg
    assert moved["events"]["LH"]["f1"] == 1.0 and moved["events"]["LH"]["located_f1"] == 0.5
    assert moved["total_variation"]["LH"] == pytest.approx(0.5)
    assert moved["difference"]["LH"]["torso"] == pytest.approx(0.5)


def test_distribution_counts_first_locations():
    episodes = [_episode("LH", 0, 1, "5L", "3L"), _episode("LH", 2, 3, "3L"), _episode("RH", 0, 1, "7L")]
    d = region_distribution(episodes, "LH")
    assert d == {"head": 0.0, "torso": 0.5, "left_arm": 0.0, "right_arm": 0.0, "left_leg": 0.5, "right_leg": 0.0}
    assert math.isclose(sum(region_distribution(episodes, "RH").values()), 1.0)
    assert sum(region_distribution(episodes, "LF").values()) == 0.0


def test_hand_regard_from_views():
    seen = {"in_view": True, "occluded": False, "distance_m": 0.2, "area_px": 50.0}
    hidden = {**seen, "occluded": True}
    messages = [
        {"eyes": {"left": {"LH": seen, "RH": hidden}, "right": {"LH": hidden, "RH": hidden}}},
        {"eyes": {"left": {"LH": seen}, "right": {"LH": seen}}},
        None,
    ]
    any_eye = regard_frames(messages, "any")
    both = regard_frames(messages, "both")
    assert any_eye["LH"].tolist() == [True, True, False] and any_eye["RH"].tolist() == [False, False, False]
    assert both["LH"].tolist() == [False, True, False]
    assert babybench_regard(messages) == pytest.approx(3 / 12)


def test_annotate_streams_end_to_end_on_messages():
    bm = _toy_map()
    times = np.arange(100) / FPS
    contacts = [(int(t * 1e9), {"contacts": [_contact("l_hand", (0, 0, 0), "l_shank", (0, 0, -0.05))] if 20 <= i < 40 else []})
                for i, t in enumerate(times)]  # fmt: skip
    result = annotate_streams(times, bm, contacts, None)
    assert result is not None and result.regarded is None
    (episode,) = result.coding.touches()
    assert (episode.limb, episode.location) == ("LH", "2L") and episode.duration_s == pytest.approx(0.8)
    report = result.report()
    assert report["self_touch"]["distribution"]["LH"]["left_leg"] == 1.0
    assert report["self_touch"]["per_limb"]["LH"]["per_minute"] == pytest.approx(15.0)
    assert annotate_streams(times, bm, [], None) is None
