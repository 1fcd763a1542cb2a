"""Fit the body's landmark layout to this infant's keypoints (what a scaled model in OpenSim gets from marker
registration): the shoulders' height relative to Neck, the Neck, face and foot keypoint sites, and where the
shoulder joints sit on the thorax.

Keypoint conventions differ between trackers and models (where "Neck" sits relative to the shoulders, where an
ear or a heel point is), and no length in the calibration captures that. Both fits are medians over many frames,
so tracker noise averages out; offsets are capped so a bad session cannot deform the body.
"""

from __future__ import annotations

import mujoco
import numpy as np
from egosim.keypoints import INDEX

from egosim_emfant.model import InfantModel

#: Keypoints whose site is re-registered, with the rigid body each sits on. Neck: trackers and marker sets put it
#: anywhere from the shoulder midpoint to C7, in front of or above the model's (bvh-freebvh: 13 mm forward and 11 mm
#: up of the thorax site, in every frame).
REGISTERED = ("Neck", "Nose", "REye", "LEye", "REar", "LEar", "RHeel", "LHeel", "RBigToe", "LBigToe", "RSmallToe",
              "LSmallToe")  # fmt: skip
#: Keypoints that are a joint centre: the joint itself (its body's origin) moves in its parent's frame, so the
#: keypoint stays on the joint (a shoulder keypoint behind the model's, bvh-freebvh 10–11 mm, cannot be reached
#: otherwise: the girdle only elevates). Key: keypoint -> the body it is the origin of.
JOINT_CENTRES = {"RShoulder": "r_upper_arm", "LShoulder": "l_upper_arm"}
#: The largest offset at an infant's size (m); a bigger body may move its landmarks further in proportion
#: (`site_offsets`' `size_factor`: an adult at 2× a 2-year-old's lengths 30 mm; bvh-freebvh's eyes wanted more than
#: 15 mm, and its head sat on its flexion limit in every frame to reach them).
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
    im: InfantModel, qpos: np.ndarray, positions: np.ndarray, weights: np.ndarray, size_factor: float = 1.0
) -> dict[str, np.ndarray]:
    """Per registered keypoint: the median IK residual in its body's frame (m, capped at MAX_OFFSET_M ×
    `size_factor`, the body's size relative to the age's), from a first IK pass; joint centres in their
    parent's frame."""
    cap = MAX_OFFSET_M * max(1.0, float(size_factor))
    m = im.model
    d = mujoco.MjData(m)
    names = (*REGISTERED, *JOINT_CENTRES)
    local: dict[str, list[np.ndarray]] = {name: [] for name in names}
    for q, target, w in zip(qpos, positions, weights):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for name in names:
            k = INDEX[name]
            if w[k] <= 0:
                continue
            site = im.keypoint_site[k]
            body = m.site_bodyid[site]
            frame = m.body_parentid[body] if name in JOINT_CENTRES else body  # a joint moves in its parent
            rot = d.xmat[frame].reshape(3, 3)
            local[name].append((target[k] - d.site_xpos[site]) @ rot)
    out = {}
    for name, values in local.items():
        if len(values) < MIN_FRAMES:
            continue
        offset = np.median(np.array(values), axis=0)
        norm = float(np.linalg.norm(offset))
        if norm > cap:
            offset *= cap / norm
        out[name] = offset
    return out


def capped_sum(a: dict[str, np.ndarray], b: dict[str, np.ndarray], size_factor: float = 1.0) -> dict[str, np.ndarray]:
    """Offsets `a` + `b` per landmark, each capped as in `site_offsets` (registration passes add up)."""
    cap = MAX_OFFSET_M * max(1.0, float(size_factor))
    out = {}
    for name in {*a, *b}:
        total = np.asarray(a.get(name, 0.0), dtype=np.float64) + np.asarray(b.get(name, 0.0), dtype=np.float64)
        norm = float(np.linalg.norm(total))
        out[name] = total * (cap / norm) if norm > cap else total
    return out


def apply_offsets(im: InfantModel, offsets: dict[str, np.ndarray]) -> None:
    """Move the keypoint sites, and the joint centres of JOINT_CENTRES, in place (MuJoCo reads `site_pos`,
    `body_pos` and `jnt_pos` at every kinematics call). A joint centre moves its body in the parent's frame
    (body frames are aligned with the parent's in the reference pose); joints of that body that pivot elsewhere
    (the girdle at the sternoclavicular joint) stay where they were on the parent."""
    m = im.model
    for name, offset in offsets.items():
        if name not in JOINT_CENTRES:
            m.site_pos[im.keypoint_site[INDEX[name]]] += offset
            continue
        body = m.body(JOINT_CENTRES[name]).id
        m.body_pos[body] += offset
        for j in range(m.body_jntadr[body], m.body_jntadr[body] + m.body_jntnum[body]):
            if np.any(m.jnt_pos[j] != 0.0):
                m.jnt_pos[j] -= offset
