"""The numerical steps of the invariance analysis, each testable alone (docs/analysis.md §3–§5): PCA, Generalized
Procrustes Analysis with similarity transforms, the distance-rank Spearman ρ with its permutation test, and the
k-nearest-neighbour transfer accuracy with its chance level."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


# -- PCA -----------------------------------------------------------------------------------------------------
@dataclass
class PCA:
    scores: np.ndarray  # (n, k_max): window coordinates on the first k_max components (zero past the rank)
    explained: np.ndarray  # (k_max,) share of the variance per component
    rank: int


def pca(matrix: np.ndarray, k_max: int) -> PCA:
    """Principal components of the windows (rows), centred. Component signs are fixed (the window with the
    largest |score| scores positive) so the output does not depend on the LAPACK build; dimensions past the
    data's rank are zero columns (they change no distance and no Procrustes fit)."""
    x = np.asarray(matrix, dtype=float)
    x = x - x.mean(axis=0) if x.size else x
    n = x.shape[0]
    scores = np.zeros((n, k_max))
    explained = np.zeros(k_max)
    if x.size == 0:
        return PCA(scores, explained, 0)
    u, s, _ = np.linalg.svd(x, full_matrices=False)
    tol = max(x.shape) * np.finfo(float).eps * (s[0] if s.size else 0.0)
    rank = int((s > tol).sum())
    k = min(k_max, rank)
    u, s = u[:, :k], s[:k]
    flip = np.sign(u[np.argmax(np.abs(u), axis=0), np.arange(k)])
    flip[flip == 0] = 1.0
    scores[:, :k] = u * flip * s
    total = float((np.asarray(matrix, dtype=float).var(axis=0) * n).sum()) or 1.0
    explained[:k] = s**2 / total
    return PCA(scores, explained, rank)


# -- Generalized Procrustes Analysis ---------------------------------------------------------------------------
@dataclass
class GPAResult:
    aligned: list[np.ndarray]  # each embodiment's windows in the common frame (consensus has unit size)
    consensus: np.ndarray
    scales: np.ndarray  # the similarity transform's scale per embodiment (input units → common frame)
    rotations: list[np.ndarray]  # orthogonal K × K per embodiment (x_centred @ R × scale = aligned)
    residual: float  # Σ_m ‖aligned_m − consensus‖², of Σ_m ‖aligned_m‖² = number of embodiments
    iterations: int


def _rotation(source: np.ndarray, target: np.ndarray, reflection: bool) -> np.ndarray:
    """The orthogonal R minimising ‖source R − target‖ (Schönemann 1966); proper rotations only when
    `reflection` is False."""
    u, _, vt = np.linalg.svd(source.T @ target)
    if not reflection and np.linalg.det(u @ vt) < 0:
        u[:, -1] *= -1
    return u @ vt


def gpa(configurations: Sequence[np.ndarray], *, reflection: bool = True, max_iter: int = 500,
        tol: float = 1e-8) -> GPAResult:  # fmt: skip
    """Gower's (1975) GPA with similarity transforms: each configuration is centred (translation) and scaled to
    unit size; then, in turn, each is rotated onto the sum of the others (Gower's sequential update, which
    converges in tens of sweeps where rotating all onto the last mean needs hundreds), and Ten Berge's (1977)
    optimal scales are set (sizes keep Σ‖X_m‖² = m), until the residual Σ‖X_m − mean‖² changes by less than
    `tol`. Deterministic: the first configuration starts as it is."""
    xs = [np.asarray(c, dtype=float) for c in configurations]
    m = len(xs)
    centred = [x - x.mean(axis=0) for x in xs]
    norms = np.array([np.linalg.norm(x) for x in centred])
    if (norms <= 0).any():
        raise ValueError("a configuration has no spread (all windows identical)")
    unit = [x / nrm for x, nrm in zip(centred, norms, strict=True)]
    rotations = [np.eye(x.shape[1]) for x in unit]
    sizes = np.ones(m)
    aligned = [x.copy() for x in unit]
    total = np.sum(aligned, axis=0)
    previous, residual, iterations = math.inf, math.inf, 0
    while iterations < max_iter:
        iterations += 1
        for i in range(m):
            others = total - aligned[i]
            rotations[i] = _rotation(unit[i], others, reflection)
            new = sizes[i] * (unit[i] @ rotations[i])
            total += new - aligned[i]
            aligned[i] = new
        # Ten Berge: sizes a_m maximising Σ_{l≠m} a_l a_m ⟨X_l, X_m⟩ subject to Σ a_m² = m: the top eigenvector
        rotated = [u @ r for u, r in zip(unit, rotations, strict=True)]
        flat = np.stack([r.ravel() for r in rotated])
        _, vectors = np.linalg.eigh(flat @ flat.T)
        top = vectors[:, -1] * (np.sign(vectors[:, -1].sum()) or 1.0)
        sizes = np.sqrt(m) * np.clip(top, 0.0, None) if m > 1 else np.ones(1)
        aligned = [r * s for r, s in zip(rotated, sizes, strict=True)]
        total = np.sum(aligned, axis=0)
        consensus = total / m
        residual = float(sum(np.sum((a - consensus) ** 2) for a in aligned))
        if abs(previous - residual) <= tol:
            break
        previous = residual
    return GPAResult(aligned, total / m, sizes / norms, rotations, residual, iterations)


# -- Spearman ρ between distance structures ----------------------------------------------------------------------
def distance_ranks(points: np.ndarray) -> np.ndarray:
    """Average ranks of the condensed pairwise Euclidean distances (upper triangle, row-major), centred."""
    from scipy.spatial.distance import pdist
    from scipy.stats import rankdata

    ranks = rankdata(pdist(np.asarray(points, dtype=float)))
    return ranks - ranks.mean()


def spearman(a_ranks: np.ndarray, b_ranks: np.ndarray) -> float:
    """Pearson correlation of centred rank vectors = Spearman ρ (ties at average ranks); 0 when one is flat."""
    denom = math.sqrt(float(a_ranks @ a_ranks) * float(b_ranks @ b_ranks))
    return float(a_ranks @ b_ranks) / denom if denom > 0 else 0.0


def spearman_distances(a: np.ndarray, b: np.ndarray) -> float:
    """ρ between the windows' pairwise-distance matrices of two latent spaces (upper triangles)."""
    return spearman(distance_ranks(a), distance_ranks(b))


def spearman_coordinates(a: np.ndarray, b: np.ndarray) -> float:
    """The alternative: mean over the aligned dimensions of Spearman ρ between the same coordinate in both
    spaces (depends on the alignment; flat dimensions are left out)."""
    from scipy.stats import spearmanr

    values = []
    for j in range(a.shape[1]):
        if np.ptp(a[:, j]) > 0 and np.ptp(b[:, j]) > 0:
            values.append(float(spearmanr(a[:, j], b[:, j]).statistic))
    return float(np.mean(values)) if values else 0.0


def _square(condensed: np.ndarray, n: int) -> np.ndarray:
    from scipy.spatial.distance import squareform

    return squareform(condensed, checks=False)


def permutations(n: int, count: int, rng: np.random.Generator, how: str = "windows") -> np.ndarray:
    """(count, n) window orders: uniform shuffles ("windows"), or random non-zero circular shifts ("circular",
    which keep neighbouring windows together: a stricter null for overlapping, autocorrelated windows)."""
    if how == "circular":
        shifts = rng.integers(1, max(n, 2), size=count)
        return (np.arange(n)[None, :] + shifts[:, None]) % n
    return np.vstack([rng.permutation(n) for _ in range(count)]) if count else np.zeros((0, n), dtype=int)


@dataclass
class PermutationTest:
    observed: float
    null: np.ndarray  # ρ for each shuffle
    p_value: float  # (b + 1) / (n + 1), b = shuffles with ρ ≥ observed (one-sided)

    @property
    def null_mean(self) -> float:
        return float(self.null.mean())


def p_value(observed: float, null: np.ndarray) -> float:
    """One-sided permutation p-value (b + 1) / (n + 1), b = null values ≥ observed (Phipson & Smyth 2010)."""
    null = np.asarray(null, dtype=float)
    b = int(np.sum(null >= observed - 1e-12))
    return (b + 1) / (len(null) + 1)


def mantel(a: np.ndarray, b: np.ndarray, orders: np.ndarray) -> PermutationTest:
    """ρ between two latent spaces' distance ranks, and ρ after shuffling the windows of `b` (rows and columns
    of its distance matrix together) for each order in `orders`. Shuffling the windows and rerunning PCA and GPA
    would give the same numbers: both are equivariant to the window order, and ρ of distances ignores
    similarity transforms."""
    n = a.shape[0]
    ra, rb = distance_ranks(a), distance_ranks(b)
    observed = spearman(ra, rb)
    sa, sb = _square(ra, n), _square(rb, n)
    denom = math.sqrt(float(ra @ ra) * float(rb @ rb))
    null = np.empty(len(orders))
    for i, order in enumerate(orders):
        # Σ_{i<j} = half the full symmetric sum (diagonals are zero)
        null[i] = 0.5 * float(np.sum(sa * sb[np.ix_(order, order)])) / denom if denom > 0 else 0.0
    return PermutationTest(observed, null, p_value(observed, null))


# -- kNN transfer ----------------------------------------------------------------------------------------------
def knn_accuracy(source: np.ndarray, target: np.ndarray, k: int = 1, tolerance: int = 0) -> float:
    """Share of windows i whose counterpart in `target` (window i, or one within `tolerance` windows of it) is
    among the k nearest target windows of source window i. Ties count against: a hit needs fewer than k other
    windows at most as far as the nearest allowed one."""
    return knn_both(source, target, k, tolerance)[0]


def knn_both(a: np.ndarray, b: np.ndarray, k: int = 1, tolerance: int = 0) -> tuple[float, float]:
    """(`knn_accuracy(a, b)`, `knn_accuracy(b, a)`) from one distance matrix."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n = a.shape[0]
    sq = np.maximum((a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * (a @ b.T), 0.0)
    if tolerance == 0:  # the allowed window is the same one: compare with the diagonal (the common case, fast)
        slack = np.diag(sq) + 1e-12 * (1.0 + np.diag(sq))
        rows = (sq <= slack[:, None]).sum(axis=1) - 1
        cols = (sq <= slack[None, :]).sum(axis=0) - 1
        return float(np.mean(rows < k)), float(np.mean(cols < k))
    idx = np.arange(n)
    allowed = np.abs(idx[:, None] - idx[None, :]) <= tolerance
    out = []
    for d in (sq, sq.T):
        nearest = np.where(allowed, d, np.inf).min(axis=1, keepdims=True)
        closer = ((d <= nearest + 1e-12 * (1.0 + nearest)) & ~allowed).sum(axis=1)
        out.append(float(np.mean(closer < k)))
    return out[0], out[1]


def knn_chance(n: int, k: int = 1, tolerance: int = 0) -> float:
    """Expected accuracy for a random ranking: window i hits when one of its s_i allowed windows is among k of n
    (1 − C(n − s_i, k) / C(n, k)), averaged over i."""
    k = min(k, n)
    total = 0.0
    for i in range(n):
        s = min(i, tolerance) + min(n - 1 - i, tolerance) + 1
        total += 1.0 - (math.comb(n - s, k) / math.comb(n, k) if n - s >= k else 0.0)
    return total / n
