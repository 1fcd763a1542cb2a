"""The invariance analysis's numerical steps on hand-made cases: GPA, the distance-rank ρ and its permutation
test, kNN transfer accuracy and its chance level, PCA."""

from __future__ import annotations

import math

import numpy as np
import pytest
from egosim.analysis import methods
from scipy.stats import ortho_group


def test_gpa_removes_a_known_rotation_scale_and_translation():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(40, 5))
    rotation = ortho_group.rvs(5, random_state=2)
    y = 3.7 * x @ rotation + np.array([1.0, -2.0, 0.5, 4.0, 0.0])
    fit = methods.gpa([x, y])
    assert np.abs(fit.aligned[0] - fit.aligned[1]).max() < 1e-9
    assert fit.residual < 1e-15
    # the transforms found are the ones applied: x's scale is 3.7 × y's; y's rotation undoes `rotation`
    assert fit.scales[0] / fit.scales[1] == pytest.approx(3.7, rel=1e-9)
    assert np.allclose(rotation @ fit.rotations[1], fit.rotations[0], atol=1e-9)
    # before alignment the two differ
    assert np.abs((x - x.mean(0)) / np.linalg.norm(x - x.mean(0)) - (y - y.mean(0)) / np.linalg.norm(y - y.mean(0))).max() > 0.1


def test_gpa_mirrors_only_when_allowed():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(30, 3))
    mirrored = x * np.array([1.0, 1.0, -1.0])
    assert methods.gpa([x, mirrored], reflection=True).residual < 1e-15
    assert methods.gpa([x, mirrored], reflection=False).residual > 0.01


def test_gpa_of_three_noisy_copies_recovers_the_shape():
    rng = np.random.default_rng(4)
    shape = rng.normal(size=(50, 4))
    copies = [s * (shape + 0.05 * rng.normal(size=shape.shape)) @ ortho_group.rvs(4, random_state=i) + i
              for i, s in enumerate((1.0, 0.3, 12.0))]  # fmt: skip
    fit = methods.gpa(copies)
    unit = (shape - shape.mean(0)) / np.linalg.norm(shape - shape.mean(0))
    back = methods.gpa([unit, fit.consensus]).aligned
    assert np.abs(back[0] - back[1]).max() < 0.02
    assert sum(np.sum(a**2) for a in fit.aligned) == pytest.approx(3.0)  # Ten Berge's sizes keep Σ‖X‖² = m
    assert fit.residual < 0.02


def test_distance_spearman_ignores_similarity_transforms():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(25, 4))
    y = 0.2 * x @ ortho_group.rvs(4, random_state=6) - 3.0
    assert methods.spearman_distances(x, y) == pytest.approx(1.0)
    assert abs(methods.spearman_distances(x, rng.normal(size=(25, 4)))) < 0.2


def test_permutation_p_value_counts_ties_and_adds_one():
    assert methods.p_value(0.5, np.array([0.1, 0.6, 0.5, 0.2])) == pytest.approx(3 / 5)
    assert methods.p_value(0.9, np.zeros(999)) == pytest.approx(1 / 1000)
    assert methods.p_value(-1.0, np.zeros(9)) == pytest.approx(1.0)


def test_mantel_on_identical_spaces_is_rho_one_and_the_smallest_p():
    rng = np.random.default_rng(7)
    x = rng.normal(size=(30, 3))
    orders = methods.permutations(30, 99, np.random.default_rng(0))
    test = methods.mantel(x, x.copy(), orders)
    assert test.observed == pytest.approx(1.0)
    assert test.p_value == pytest.approx(1 / 100)
    assert abs(test.null_mean) < 0.05
    # a shuffled copy: the null's ρ for that order is exactly the observed one of the shuffled data
    order = orders[0]
    assert methods.spearman_distances(x, x[order]) == pytest.approx(test.null[0])


def test_circular_shuffles_are_rotations():
    orders = methods.permutations(10, 50, np.random.default_rng(1), "circular")
    for order in orders:
        shift = order[0]
        assert shift != 0 and list(order) == [(i + shift) % 10 for i in range(10)]


def test_knn_accuracy_on_a_hand_made_case():
    source = np.array([[0.0], [1.0], [2.0], [3.0]])
    target = np.array([[0.0], [1.0], [3.0], [2.0]])  # windows 2 and 3 swapped
    assert methods.knn_accuracy(source, target, k=1) == pytest.approx(0.5)
    # k = 2: window 3 hits; window 2's match (at 1) ties with window 1 (also at 1), and ties count against
    assert methods.knn_accuracy(source, target, k=2) == pytest.approx(0.75)
    assert methods.knn_accuracy(source, target, k=3) == pytest.approx(1.0)
    assert methods.knn_accuracy(source, target, k=1, tolerance=1) == pytest.approx(1.0)
    assert methods.knn_accuracy(source, source, k=1) == pytest.approx(1.0)
    # a tie with another window counts against the hit
    tied = np.array([[0.0], [0.0], [5.0], [9.0]])
    assert methods.knn_accuracy(tied, tied, k=1) == pytest.approx(0.5)


def test_knn_chance_is_exact():
    assert methods.knn_chance(10, 1, 0) == pytest.approx(0.1)
    assert methods.knn_chance(10, 2, 0) == pytest.approx(0.2)
    assert methods.knn_chance(5, 1, 1) == pytest.approx(13 / 25)  # allowed windows 2, 3, 3, 3, 2
    # against a Monte-Carlo of random rankings
    rng = np.random.default_rng(0)
    n, k, tol = 12, 3, 1
    hits = 0
    trials = 4000
    for _ in range(trials):
        i = rng.integers(n)
        top = rng.permutation(n)[:k]
        hits += bool(np.any(np.abs(top - i) <= tol))
    assert hits / trials == pytest.approx(methods.knn_chance(n, k, tol), abs=0.03)
    assert math.isclose(methods.knn_chance(3, 5, 0), 1.0)


def test_pca_is_sign_stable_and_pads_past_the_rank():
    rng = np.random.default_rng(8)
    x = rng.normal(size=(20, 3)) @ rng.normal(size=(3, 6))  # rank 3 in 6 columns
    fit = methods.pca(x, 5)
    assert fit.rank == 3 and fit.scores.shape == (20, 5)
    assert np.allclose(fit.scores[:, 3:], 0.0)
    assert np.allclose(methods.pca(-x, 5).scores, fit.scores)
    assert fit.explained.sum() == pytest.approx(1.0)
    # distances between windows are kept by the scores (all components)
    assert methods.spearman_distances(fit.scores, x) == pytest.approx(1.0)
