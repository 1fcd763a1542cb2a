"""Landmarks on one rigid body part, laid out to reproduce the distances measured between them.

Keypoint conventions differ between trackers (a foot's "big toe" is the tip of the toe for OpenPose, a marker
on the shoe over the first metatarsal head for a marker set), so an embodiment's default layout of a rigid
part's landmarks is only a starting point. `fit_layout` moves them the least it can (from the default) while
matching every measured distance between them: the distances fix the shape, the default fixes what distances
cannot (which way the shape faces).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

#: Weight of the pull towards the default layout, relative to the distances: it costs a distance about
#: PRIOR_WEIGHT² × the displacement (≈ 0.03 µm per 3 cm moved), and still fixes the layout's orientation.
PRIOR_WEIGHT = 1e-3


def fit_layout(
    default: Mapping[str, Iterable[float]],
    distances: Mapping[tuple[str, str], float],
    fixed: Iterable[str] = (),
) -> dict[str, np.ndarray]:
    """Positions (3,) per landmark of `default` (m, in the part's frame) that meet `distances` between pairs of
    them, closest to `default`; `fixed` landmarks (a joint centre) do not move. Pairs naming a landmark not in
    `default` are ignored."""
    from scipy.optimize import least_squares

    names = list(default)
    start = {n: np.asarray(default[n], dtype=float) for n in names}
    pinned = set(fixed)
    free = [n for n in names if n not in pinned]
    pairs = [(a, b, d) for (a, b), d in distances.items() if a in start and b in start and a != b]
    if not free or not pairs:
        return start
    x0 = np.concatenate([start[n] for n in free])

    def unpack(x: np.ndarray) -> dict[str, np.ndarray]:
        out = dict(start)
        out.update({n: x[3 * i : 3 * i + 3] for i, n in enumerate(free)})
        return out

    def residuals(x: np.ndarray) -> np.ndarray:
        p = unpack(x)
        fit = [np.linalg.norm(p[a] - p[b]) - d for a, b, d in pairs]
        return np.concatenate([fit, PRIOR_WEIGHT * (x - x0)])

    solved = least_squares(residuals, x0, method="lm", xtol=1e-12, ftol=1e-12)
    return unpack(solved.x)
