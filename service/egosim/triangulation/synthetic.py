"""Synthetic camera rigs with known geometry, for tests, benchmarks and examples."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from egosim.triangulation.cameras import Camera

#: A moderate barrel lens (k1, k2, p1, p2, k3), the size of a typical webcam's.
TYPICAL_DISTORTION = (-0.12, 0.03, 0.001, -0.0005, 0.004)


def ring_rig(
    n: int = 4, radius: float = 3.0, height: float = 1.5, distortion: Sequence[float] = TYPICAL_DISTORTION,
    seed: int = 0, target: Sequence[float] = (0.0, 0.0, 0.8),
) -> list[Camera]:  # fmt: skip
    """`n` cameras spread on a circle around the origin (z up), aimed at `target`, each with its own lens."""
    rng = np.random.default_rng(seed)
    cams = []
    for i in range(n):
        angle = 2 * np.pi * i / n + rng.uniform(-0.2, 0.2)
        pos = [radius * np.cos(angle), radius * np.sin(angle), height + rng.uniform(-0.3, 0.3)]
        dist = np.asarray(distortion, dtype=np.float64) * rng.uniform(0.7, 1.3, size=len(distortion))
        cams.append(Camera.looking_at(f"cam{i + 1:02d}", pos, target, focal_px=1100.0 + 100.0 * i,
                                      size=(1280, 960), distortion=dist))  # fmt: skip
    return cams


def project_all(cameras: Sequence[Camera], points: np.ndarray) -> np.ndarray:
    """(T, K, 3) world points -> (C, T, K, 2) distorted pixels."""
    return np.stack([cam.project(points) for cam in cameras])
