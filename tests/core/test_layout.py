"""`egosim.layout.fit_layout`: landmarks moved the least that meets measured distances."""

import itertools

import numpy as np
import pytest
from egosim.layout import fit_layout

DEFAULT = {
    "Ankle": (0.0, 0.0, 0.0),
    "Heel": (-0.02, 0.0, -0.05),
    "BigToe": (0.12, 0.02, -0.05),
    "Toe2": (0.1, -0.03, -0.05),
}


def distances(points):
    return {
        (a, b): float(np.linalg.norm(np.subtract(points[a], points[b]))) for a, b in itertools.combinations(points, 2)
    }


def test_no_measurement_keeps_the_default():
    out = fit_layout(DEFAULT, {})
    for name, p in DEFAULT.items():
        np.testing.assert_array_equal(out[name], p)


def test_a_whole_shape_is_met_exactly_and_faces_like_the_default():
    # another person's foot: shorter, wider, its toe points higher
    other = {
        "Ankle": (0.0, 0.0, 0.0),
        "Heel": (-0.03, 0.0, -0.045),
        "BigToe": (0.09, 0.03, -0.03),
        "Toe2": (0.07, -0.04, -0.04),
    }
    out = fit_layout(DEFAULT, distances(other), fixed=("Ankle",))
    for (a, b), d in distances(other).items():
        assert np.linalg.norm(out[a] - out[b]) == pytest.approx(d, abs=1e-6), (a, b)
    np.testing.assert_array_equal(out["Ankle"], (0.0, 0.0, 0.0))
    assert out["BigToe"][0] > 0.05 and out["Heel"][0] < 0  # still forwards and backwards


def test_one_measured_distance_moves_only_what_it_must():
    out = fit_layout(DEFAULT, {("Ankle", "BigToe"): 0.10}, fixed=("Ankle",))
    assert np.linalg.norm(out["BigToe"]) == pytest.approx(0.10, abs=1e-6)
    for name in ("Heel", "Toe2"):
        np.testing.assert_allclose(out[name], DEFAULT[name], atol=1e-9)
    unmoved = fit_layout(DEFAULT, {("Ankle", "Unknown"): 0.3})
    np.testing.assert_array_equal(unmoved["BigToe"], DEFAULT["BigToe"])


def test_inconsistent_distances_are_met_as_well_as_they_can_be():
    bad = {("Ankle", "Heel"): 0.05, ("Heel", "BigToe"): 0.05, ("Ankle", "BigToe"): 0.2}  # breaks the triangle
    out = fit_layout(DEFAULT, bad, fixed=("Ankle",))
    assert all(np.isfinite(p).all() for p in out.values())
    # least squares: heel on the line, 2 (x/2 - 0.05)² + (x - 0.2)² least at x = 1/6
    assert np.linalg.norm(out["BigToe"]) == pytest.approx(1 / 6, abs=1e-4)
