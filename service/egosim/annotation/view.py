"""Is a hand in an eye's picture? Pinhole projection of a sphere standing in for the hand, for every
embodiment with eye cameras (the simulator answers occlusion: is the first thing on the eye → hand ray the hand).

Camera convention (MuJoCo and OpenGL): the camera looks along its −z axis, +x is image right, +y image up;
`fovy_deg` is the vertical field of view of a `width` × `height` image.
"""

from __future__ import annotations

import math

import numpy as np


def hand_in_view(
    eye_position: np.ndarray,
    eye_rotation: np.ndarray,
    fovy_deg: float,
    width: int,
    height: int,
    hand_centre: np.ndarray,
    hand_radius_m: float,
) -> dict[str, float | bool]:
    """``in_view`` (the hand's centre projects inside the image, in front of the eye), ``distance_m`` and
    ``area_px`` (the projected disc, at most the whole image, 0 when out of view; an estimate, not a rendered
    count)."""
    local = np.asarray(eye_rotation, dtype=float).T @ (np.asarray(hand_centre, dtype=float) - eye_position)
    distance = float(np.linalg.norm(local))
    depth = -float(local[2])
    focal = 0.5 * height / math.tan(math.radians(fovy_deg) / 2)
    if depth <= 1e-6:
        return {"in_view": False, "distance_m": round(distance, 6), "area_px": 0.0}
    u = focal * local[0] / depth
    v = focal * local[1] / depth
    inside = abs(u) <= width / 2 and abs(v) <= height / 2
    radius_px = focal * hand_radius_m / depth
    return {
        "in_view": bool(inside),
        "distance_m": round(distance, 6),
        # a hand at the eye covers at most the whole picture
        "area_px": round(min(math.pi * radius_px**2, float(width * height)), 3) if inside else 0.0,
    }
