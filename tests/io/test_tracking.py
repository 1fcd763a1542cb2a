"""Subject selection over several people per frame: identities survive slot swaps and gaps."""

from __future__ import annotations

import numpy as np
import pytest
from egosim.errors import InputError
from egosim.io.tracking import select_subject


def _person(center, size, t, k=25):
    rng = np.random.default_rng(int(center[0]))
    shape = rng.uniform(-0.5, 0.5, (k, 2)) * size
    drift = np.linspace(0, 20, t)[:, None, None]
    return center + shape[None] + drift


def test_tracks_follow_people_when_slots_swap():
    t = 60
    adult, child = _person(np.array([100.0, 100.0]), 400, t), _person(np.array([600.0, 300.0]), 150, t)
    people = np.stack([adult, child], axis=1)
    people[::2] = people[::2, ::-1]  # OpenPose slots are not identities: swap every other frame
    conf = np.ones(people.shape[:3])
    small, _, note = select_subject(people, conf, "smallest")
    np.testing.assert_allclose(small, child)
    big, _, _ = select_subject(people, conf, "largest")
    np.testing.assert_allclose(big, adult)
    assert "smallest" in note and "2 person tracks" in note


def test_auto_picks_the_most_seen_person_and_ignores_spurious_detections():
    t = 40
    main = _person(np.array([300.0, 300.0]), 300, t)
    ghost = np.full_like(main, np.nan)
    ghost[5:8] = _person(np.array([900.0, 900.0]), 50, 3)
    people = np.stack([ghost, main], axis=1)
    conf = np.where(np.isfinite(people).all(-1), 0.8, 0.0)
    out, c, _ = select_subject(people, conf)
    np.testing.assert_allclose(out, main)
    assert (c > 0).all()


def test_gaps_stay_missing_and_track_continues():
    t = 30
    a = _person(np.array([100.0, 100.0]), 200, t)
    b = _person(np.array([700.0, 700.0]), 200, t)
    a[10:14] = np.nan
    people = np.stack([a, b], axis=1)
    conf = np.where(np.isfinite(people).all(-1), 1.0, 0.0)
    conf[:, 0] *= 1.0
    conf[:, 1] *= 0.5
    out, c, _ = select_subject(people, conf, "auto")
    assert np.isnan(out[10:14]).all() and (c[10:14] == 0).all()
    np.testing.assert_allclose(out[14:], a[14:])


def test_bad_choices():
    people = np.stack([_person(np.array([0.0, 0.0]), 100, 5), _person(np.array([900.0, 0.0]), 100, 5)], axis=1)
    conf = np.ones(people.shape[:3])
    with pytest.raises(InputError, match="only 2 person tracks"):
        select_subject(people, conf, 7)
    with pytest.raises(InputError, match="unknown subject"):
        select_subject(people, conf, "tallest")
    with pytest.raises(InputError, match="no person"):
        select_subject(np.full((3, 2, 25, 2), np.nan), np.zeros((3, 2, 25)))
