"""MIMo's surface labelled with the canonical touch locations (egosim.bodymap, CONTRACT §8).

Measured on the compiled model in its rest pose (standing: world x front, y left, z up), so the cuts scale with
the infant. Limb segments are cut along their bone (body origin → child origin): thigh proximal 60 % = 4
(hip/upper thigh), the rest and the proximal 30 % of the shank = 3 (knee), the shank's rest = 2; upper arm
proximal 75 % = 10, its distal quarter and the forearm's proximal quarter = 9 (elbow), the forearm's rest = 8;
hand and fingers 7; foot and toes 1 (mom-for-mimo's mapping, touch-coding.md §1.2). Trunk: the pelvis, the
lower body and the lower half of the upper body are the belly (5), the rest the chest (6), each side by the
midline. Head (one sphere): ears at the sides, the back of the head behind the ears' front edge (13B below the
eye line, 17B above), mouth/chin below the nose, the face below the eye line, and the top/forehead above it.
"""

from __future__ import annotations

import mujoco
import numpy as np
from egosim.bodymap import BodyMap, Bound, SurfaceLabel

LIMBS = {
    "LH": ("left_hand", "left_fingers"),
    "RH": ("right_hand", "right_fingers"),
    "LF": ("left_foot", "left_toes"),
    "RF": ("right_foot", "right_toes"),
}
#: (body, child, [(location number, fraction of the bone where this part ends), ...]) per side.
SEGMENTS = (
    ("upper_leg", "lower_leg", (("4", 0.6), ("3", None))),
    ("lower_leg", "foot", (("3", 0.3), ("2", None))),
    ("upper_arm", "lower_arm", (("10", 0.75), ("9", None))),
    ("lower_arm", "hand", (("9", 0.25), ("8", None))),
)
WHOLE = (("hand", "7"), ("fingers", "7"), ("foot", "1"), ("toes", "1"))
BELLY = ("hip", "lower_body")
CHEST = ("chest",)
SIDE = {"left": "L", "right": "R"}


def _frames(m: mujoco.MjModel) -> mujoco.MjData:
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    return d


def _world_in_body(d: mujoco.MjData, body: int, vector: np.ndarray) -> tuple[float, float, float]:
    local = d.xmat[body].reshape(3, 3).T @ vector
    return tuple(float(v) for v in local)


def _sided(name: str, location: str, left_axis, bounds=()) -> list[SurfaceLabel]:
    """Left half (along `left_axis` ≥ 0) gets `location`L, the rest `location`R."""
    return [
        SurfaceLabel(name, f"{location}L", (*bounds, Bound(left_axis, 0.0))),
        SurfaceLabel(name, f"{location}R", tuple(bounds)),
    ]


def mimo_body_map(m: mujoco.MjModel) -> BodyMap:
    d = _frames(m)
    labels: list[SurfaceLabel] = []
    left = np.array([0.0, 1.0, 0.0])
    front = np.array([1.0, 0.0, 0.0])
    up = np.array([0.0, 0.0, 1.0])
    for side, s in SIDE.items():
        for part, child, pieces in SEGMENTS:
            child_body = m.body(f"{side}_{child}").id
            bone = np.asarray(m.body_pos[child_body], dtype=float)  # child origin in this body's frame
            length = float(np.linalg.norm(bone))
            axis = tuple(float(v) for v in bone / length)
            lower = -np.inf
            for number, end in pieces:
                upper = np.inf if end is None else end * length
                labels.append(SurfaceLabel(f"{side}_{part}", f"{number}{s}", (Bound(axis, lower, upper),)))
                lower = upper
        for part, number in WHOLE:
            labels.append(SurfaceLabel(f"{side}_{part}", f"{number}{s}"))
    for name in BELLY:
        labels += _sided(name, "5", _world_in_body(d, m.body(name).id, left))
    upper_body = m.body("upper_body").id
    labels += _sided("upper_body", "5", _world_in_body(d, upper_body, left), (Bound(_world_in_body(d, upper_body, up), upper=0.0),))
    labels += _sided("upper_body", "6", _world_in_body(d, upper_body, left))
    for name in CHEST:
        labels += _sided(name, "6", _world_in_body(d, m.body(name).id, left))
    labels += _head_labels(m, d, left, front, up)
    return BodyMap(tuple(labels), LIMBS)


def _head_labels(m, d, left, front, up) -> list[SurfaceLabel]:
    head = m.body("head").id
    sphere = next(g for g in range(m.ngeom) if m.geom_bodyid[g] == head and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE)
    r = float(m.geom_size[sphere][0])
    centre = np.asarray(m.geom_pos[sphere], dtype=float)  # head frame
    x, y, z = (_world_in_body(d, head, v) for v in (front, left, up))
    cx, cz = float(np.dot(x, centre)), float(np.dot(z, centre))
    ez = float(np.mean([np.dot(z, m.body_pos[m.body(e).id]) for e in ("left_eye", "right_eye")]))  # eye line
    ear = (Bound(x, cx - 0.3 * r, cx + 0.3 * r), Bound(z, cz - 0.45 * r, ez + 0.1 * r))
    mouth_top = cz - 0.4 * r  # about a third of the way from the nose to the chin
    labels = [
        SurfaceLabel("head", "16L", (*ear, Bound(y, 0.75 * r))),
        SurfaceLabel("head", "16R", (*ear, Bound(y, upper=-0.75 * r))),
    ]
    back = Bound(x, upper=cx - 0.3 * r)
    labels += _sided("head", "17B", y, (back, Bound(z, ez)))
    labels += _sided("head", "13B", y, (back,))
    labels += _sided("head", "11", y, (Bound(z, upper=mouth_top), Bound(x, cx)))
    labels += _sided("head", "13", y, (Bound(z, upper=ez),))
    labels += _sided("head", "17", y)
    for eye, s in (("left_eye", "L"), ("right_eye", "R")):
        labels.append(SurfaceLabel(eye, f"17{s}"))
    return labels


def limb_body_ids(m: mujoco.MjModel) -> list[int]:
    """The ids of the bodies that make up MIMo's touching limbs (hands with fingers, feet with toes)."""
    return [m.body(name).id for names in mimo_body_map(m).limbs.values() for name in names]
