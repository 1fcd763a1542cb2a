"""Small robust statistics shared by the calibration steps."""

from __future__ import annotations

import numpy as np


def weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    """The value at which half of the total weight lies on either side (interpolated at an exact half); equal
    weights when they sum to nothing (every frame of zero confidence)."""
    order = np.argsort(values)
    v, w = values[order], weights[order]
    if w.sum() <= 0:
        w = np.ones(len(v))
    cum = np.cumsum(w)
    half = cum[-1] / 2
    i = int(np.searchsorted(cum, half))
    if np.isclose(cum[i], half) and i + 1 < len(v):
        return float((v[i] + v[i + 1]) / 2)
    return float(v[i])
