"""World axes: egosim sessions are z up, calibration worlds need not be.

Rule: the up axis of the calibration world is, in order of precedence, (1) `up_axis=` given by the caller
(CLI `--up-axis`), (2) `up_axis` declared in the calibration file, (3) detected from the cameras: the mean,
over cameras, of the world direction of each camera's image "up" (-y of the camera frame), snapped to the
nearest world axis (±x, ±y, ±z). Cameras filming people are mounted roughly upright, so this works for
Pose2Sim, Anipose-on-a-wall-board and mocap-room calibrations; when the cameras disagree (mean shorter than
0.5, e.g. overhead cameras) detection gives up and keeps z up, saying so in the notes.
The world is then rotated by a proper rotation that takes the up axis to +z (y up -> (x, y, z) = (z', x', y'),
the inverse of Pose2Sim's zup2yup), so handedness is kept.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from egosim.errors import InputError

AXES = {"x": 0, "y": 1, "z": 2}
#: Agreement below which camera image-up directions are too scattered to name an up axis.
MIN_AGREEMENT = 0.5

# Proper rotations taking each signed axis to +z (rows = new x, y, z in old coordinates).
_TO_Z_UP: dict[str, np.ndarray] = {
    "z": np.eye(3),
    "-z": np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]]),
    "y": np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]]),
    "-y": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
    "x": np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]]),
    "-x": np.array([[0.0, -1, 0], [0, 0, 1], [-1, 0, 0]]),
}


def parse_axis(value: Any) -> str:
    """'y', '+Y', 'Y-up', '-z' -> canonical 'y', '-z'."""
    text = str(value).strip().lower().replace("-up", "").replace("_up", "").replace(" up", "").replace("+", "")
    if text not in _TO_Z_UP:
        raise InputError(f"up axis {value!r} unknown; use one of x, y, z, -x, -y, -z")
    return text


def rotation_to_z_up(up_axis: str) -> np.ndarray:
    """(3, 3) rotation taking world coordinates with `up_axis` up to coordinates with z up."""
    return _TO_Z_UP[parse_axis(up_axis)].copy()


def detect_up_axis(rotations: list[np.ndarray]) -> tuple[str | None, float]:
    """Up axis suggested by world->camera rotations, and the agreement (0..1) behind it; None if unclear."""
    image_up = np.array([-np.asarray(r)[1, :] for r in rotations])  # camera -y axis, in world coordinates
    mean = image_up.mean(axis=0)
    axis = int(np.argmax(np.abs(mean)))
    agreement = float(abs(mean[axis]))
    if agreement < MIN_AGREEMENT:
        return None, agreement
    return ("" if mean[axis] > 0 else "-") + "xyz"[axis], agreement
