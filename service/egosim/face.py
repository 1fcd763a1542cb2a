"""The face's landmark geometry of one person: where the nose and the eyes sit relative to the ears.

Eye, ear and nose keypoints are rigid on the head, but where they sit differs from person to person (and
between an infant's and an adult's head), so an embodiment that puts them where the age tables say misses
them by centimetres. `measure_face` reads the template from the data in a frame that the landmarks define
themselves, so no head pose is needed:

* origin: the midpoint of the ears;
* y: from the right ear to the left ear (left is +y, as in the embodiments' head frames);
* x (forward): the direction to the nose, made perpendicular to y;
* z = x × y (up).

In that frame the nose is at (`nose_forward`, 0, 0), the eyes at (`eye_forward`, ±eye_distance/2, `eye_up`)
(left and right averaged, mirrored) and the ears at (0, ±ear_distance/2, 0). Each value is the
confidence-weighted median over the frames that see all five landmarks.
"""

from __future__ import annotations

import numpy as np

from egosim.stats import weighted_median

#: The five landmarks the template needs in a frame.
FACE_KEYPOINTS = ("Nose", "REye", "LEye", "REar", "LEar")
#: Template keys (m).
FACE_FIELDS = ("nose_forward", "eye_forward", "eye_up")


def face_coordinates(nose: np.ndarray, r_eye: np.ndarray, l_eye: np.ndarray, r_ear: np.ndarray, l_ear: np.ndarray):
    """Per frame (arrays of shape (T, 3)): (nose_forward, eye_forward, eye_up), each (T,), in the ears' frame.
    Frames whose ears coincide or whose nose lies on the ear axis give NaN."""
    origin = (r_ear + l_ear) / 2
    y = l_ear - r_ear
    y_norm = np.linalg.norm(y, axis=-1, keepdims=True)
    y = np.divide(y, y_norm, out=np.full_like(y, np.nan), where=y_norm > 1e-9)
    v = nose - origin
    x = v - np.sum(v * y, axis=-1, keepdims=True) * y
    x_norm = np.linalg.norm(x, axis=-1, keepdims=True)
    x = np.divide(x, x_norm, out=np.full_like(x, np.nan), where=x_norm > 1e-9)
    z = np.cross(x, y)
    eyes = [(e - origin) for e in (r_eye, l_eye)]
    eye_forward = np.mean([np.sum(e * x, axis=-1) for e in eyes], axis=0)
    eye_up = np.mean([np.sum(e * z, axis=-1) for e in eyes], axis=0)
    return np.sum(v * x, axis=-1), eye_forward, eye_up


def measure_face(positions: np.ndarray, confidence: np.ndarray, valid: np.ndarray, names, needed: int):
    """The person's face template {field: m} from (T, K, 3) positions, or {} when fewer than `needed` frames
    see all of FACE_KEYPOINTS. Also returns the frames used."""
    if not all(n in names for n in FACE_KEYPOINTS):
        return {}, 0
    idx = [list(names).index(n) for n in FACE_KEYPOINTS]
    ok = valid[:, idx].all(axis=1)
    if ok.sum() < needed:
        return {}, 0
    points = [positions[ok, i] for i in idx]
    coords = face_coordinates(*points)
    weights = confidence[ok][:, idx].min(axis=1).astype(float)
    good = np.isfinite(np.stack(coords)).all(axis=0)
    if good.sum() < needed:
        return {}, 0
    return {name: weighted_median(c[good], weights[good]) for name, c in zip(FACE_FIELDS, coords)}, int(good.sum())
