"""Fit the body's landmark layout to this infant's keypoints (what a scaled model in OpenSim gets from marker
registration): the shoulders' height relative to Neck, and the face and foot keypoint sites.

Keypoint conventions differ between trackers and models (where "Neck" sits relative to the shoulders, where an
ear or a heel point is), and no length in the calibration captures that. Both fits are medians over many frames,
so tracker noise averages out; offsets are capped so a bad session cannot deform the body.
"""

from __future__ import annotations

import mujoco
import numpy as np
from egosim.keypoints import INDEX

from egosim_emfant.model import InfantModel

#: Keypoints whose site is re-registered, with the rigid body each sits on.
REGISTERED = ("Nose", "REye", "LEye", "REar", "LEar", "RHeel", "LHeel", "RBigToe", "LBigToe", "RSmallToe",
              "LSmallToe")  # fmt: skip
MAX_OFFSET_M = 0.015
MIN_FRAMES = 10


def shoulder_drop(positions: np.ndarray, weights: np.ndarray, trunk_length: float) -> float:
    """Median distance (m) of the shoulder midpoint below Neck along the trunk axis MidHip→Neck."""
    n, mh, rs, ls = INDEX["Neck"], INDEX["MidHip"], INDEX["RShoulder"], INDEX["LShoulder"]
    ok = (weights[:, [n, mh, rs, ls]] > 0).all(axis=1)
    if ok.sum() < MIN_FRAMES:
        return 0.0
    p = positions[ok]
    axis = p[:, n] - p[:, mh]
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    mid = 0.5 * (p[:, rs] + p[:, ls])
    drop = float(np.median(np.sum((p[:, n] - mid) * axis, axis=1)))
    return float(np.clip(drop, -0.2 * trunk_length, 0.3 * trunk_length))


def site_offsets(
    im: InfantModel, qpos: np.ndarray, positions: np.ndarray, weights: np.ndarray
) -> dict[str, np.ndarray]:
    """Per registered keypoint: the median IK residual in its body's frame (m, capped), from a first IK pass."""
    m = im.model
    d = mujoco.MjData(m)
    local: dict[str, list[np.ndarray]] = {name: [] for name in REGISTERED}
    for q, target, w in zip(qpos, positions, weights):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for name in REGISTERED:
            k = INDEX[name]
            if w[k] <= 0:
                continue
            site = im.keypoint_site[k]
            body = m.site_bodyid[site]
            rot = d.xmat[body].reshape(3, 3)
            local[name].append((target[k] - d.site_xpos[site]) @ rot)
    out = {}
    for name, values in local.items():
        if len(values) < MIN_FRAMES:
            continue
        offset = np.median(np.array(values), axis=0)
        norm = float(np.linalg.norm(offset))
        if norm > MAX_OFFSET_M:
            offset *= MAX_OFFSET_M / norm
        out[name] = offset
    return out


def apply_offsets(im: InfantModel, offsets: dict[str, np.ndarray]) -> None:
    """Move the keypoint sites in place (MuJoCo reads `site_pos` at every kinematics call)."""
    for name, offset in offsets.items():
        im.model.site_pos[im.keypoint_site[INDEX[name]]] += offset
