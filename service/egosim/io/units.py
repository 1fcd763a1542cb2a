"""Length units and axis conventions: everything leaves the importers in metres with z up.

Units: a file that names its unit (TRC `Units`, C3D `POINT:UNITS`, a CSV `units` option) is trusted. Otherwise
`guess_unit` looks at the body's size: the median over frames of the bounding-box diagonal of the visible
keypoints. A human (infant to adult) spans roughly 0.3-2.5 m, so a diagonal under 5 reads as metres, under 400
as centimetres, and anything larger as millimetres.

Axes: `to_z_up(points, up)` rotates so that the named up axis becomes +z with a proper rotation (handedness
kept). For Y-up data this is the cyclic permutation (x, y, z) -> (z, x, y), the inverse of Pose2Sim's `zup2yup`,
so a Pose2Sim TRC lands exactly in the frame of its calibration. A negative up axis (`-y`, image-like data)
is first turned right side up by a 180-degree rotation about the next axis.
"""

from __future__ import annotations

import numpy as np

from egosim.errors import InputError

#: Metres per unit.
UNIT_SCALE: dict[str, float] = {
    "m": 1.0, "meter": 1.0, "meters": 1.0, "metre": 1.0, "metres": 1.0,
    "cm": 0.01, "centimeter": 0.01, "centimeters": 0.01, "centimetre": 0.01, "centimetres": 0.01,
    "mm": 0.001, "millimeter": 0.001, "millimeters": 0.001, "millimetre": 0.001, "millimetres": 0.001,
    "in": 0.0254, "inch": 0.0254, "inches": 0.0254,
    "dm": 0.1,
}  # fmt: skip
AXES = ("x", "y", "z")


def unit_scale(unit: str) -> float:
    """Metres per `unit`; an unknown unit is a user error naming the accepted ones."""
    key = str(unit).strip().lower()
    if key not in UNIT_SCALE:
        raise InputError(f"unknown length unit {unit!r}; use one of m, cm, mm, in (option units=...)")
    return UNIT_SCALE[key]


def guess_unit(points: np.ndarray) -> str:
    """'m', 'cm' or 'mm' from the size of the body in (T, K, 3) `points` (see the module docstring)."""
    pts = np.asarray(points, dtype=np.float64)
    with np.errstate(all="ignore"):
        finite = np.isfinite(pts).all(axis=-1)
        lo = np.where(finite[..., None], pts, np.inf).min(axis=1)
        hi = np.where(finite[..., None], pts, -np.inf).max(axis=1)
        diag = np.linalg.norm(hi - lo, axis=-1)
    diag = diag[np.isfinite(diag) & (finite.sum(axis=1) >= 2)]
    if diag.size == 0:
        return "m"
    size = float(np.median(diag))
    if size < 5.0:
        return "m"
    if size < 400.0:
        return "cm"
    return "mm"


def parse_axis(axis: str) -> tuple[int, float]:
    """'y' / '+y' / '-z' -> (axis index, sign)."""
    text = str(axis).strip().lower()
    sign = -1.0 if text.startswith("-") else 1.0
    name = text.lstrip("+-")
    if name not in AXES:
        raise InputError(f"unknown up axis {axis!r}; use x, y, z, -x, -y or -z (option up_axis=...)")
    return AXES.index(name), sign


def to_z_up(points: np.ndarray, up: str) -> np.ndarray:
    """Rotate (..., 3) `points` so that axis `up` becomes +z (proper rotation; NaN stays NaN)."""
    index, sign = parse_axis(up)
    pts = np.asarray(points, dtype=np.float64)
    signs = np.ones(3)
    if sign < 0:  # 180 degrees about the next axis flips the up axis and the one after it
        signs[index] = signs[(index + 2) % 3] = -1.0
    # Cyclic permutation that puts `index` last: x-up -> (y, z, x); y-up -> (z, x, y); z-up unchanged.
    order = [(index + 1) % 3, (index + 2) % 3, index]
    out = np.empty(pts.shape, dtype=np.float64)  # the one copy (a session's worth of memory, #19)
    for j, source in enumerate(order):
        np.multiply(pts[..., source], signs[source], out=out[..., j])
    return out


def from_z_up(points: np.ndarray, up: str) -> np.ndarray:
    """Inverse of `to_z_up` (used when writing a file in a Y-up convention)."""
    index, sign = parse_axis(up)
    pts = np.asarray(points, dtype=np.float64)
    out = np.empty_like(pts)
    out[..., [(index + 1) % 3, (index + 2) % 3, index]] = pts
    if sign < 0:
        out[..., index] *= -1.0
        out[..., (index + 2) % 3] *= -1.0
    return out
