"""Behaviour annotation for the infant (CONTRACT §8): its body map, and the per-frame contact and hand-view
messages the replay writes on ``/touch/contacts`` and ``/vision/hands``.

The body map cuts each of the 17 segments into TinyTouch's numbered locations with half-spaces in the segment's
own frame. Every body frame is aligned with the world in the reference pose (x forward, y the infant's left,
z up) and the limbs hang along −z from their proximal joint, so distances along a limb are −z and the side is
the sign of y. All cuts are fractions of this body's own lengths (`geometry.build_layout`), so they scale with
the infant.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import Any

import mujoco
import numpy as np
from egosim.annotation.view import hand_in_view
from egosim.bodymap import BodyMap, Bound, SurfaceLabel
from egosim.plugin import REPORTED_DISTANCE_M

from egosim_emfant.geometry import Layout

X, Y, Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
ALONG = (0.0, 0.0, -1.0)  # distance from a limb's proximal joint towards its distal end
#: Where the numbered zones meet along each limb, as a fraction of the segment's length from its proximal joint:
#: TinyTouch's masks (touch-coding.md §1.2, centroids 2 → 3 → 4 and 8 → 9 → 10 along the leg and arm) put the
#: elbow zone over the distal 30 % of the upper arm and the proximal 30 % of the forearm, the knee zone over the
#: distal 40 % of the thigh and the proximal 35 % of the shank.
ELBOW_ON_UPPER_ARM = 0.7
ELBOW_ON_FOREARM = 0.3
KNEE_ON_THIGH = 0.6
KNEE_ON_SHANK = 0.35
#: The ear zone around the ear landmark, in head radii (an infant's pinna is ~3.5–4 cm tall at 6 months), and
#: how far in from the landmark the lateral cut sits (fraction of the landmark's lateral offset).
EAR_HALF_HEIGHT = 0.3
EAR_HALF_WIDTH = 0.25
EAR_DEPTH = 0.85
#: Mouth and chin start this fraction of the eye-to-nose-tip height below the nose tip (the nose's base).
MOUTH_BELOW_NOSE = 0.25
ENVIRONMENT = "floor"  # what the contact stream calls the floor and the mattress (annotation leaves it out)
EYES = (("left", "l_eye"), ("right", "r_eye"))
HANDS = (("LH", "l_hand"), ("RH", "r_hand"))
#: Groups of solid geoms for the occlusion ray: the muscles' wrapping geoms (group 3) are not surfaces.
SOLID_GROUPS = np.array([1, 1, 1, 0, 0, 0], dtype=np.uint8)


def _sided(location: str, bounds: tuple[Bound, ...] = ()) -> list[tuple[str, tuple[Bound, ...]]]:
    """The left (y ≥ 0) then the right piece of one numbered location."""
    return [(location + "L", (*bounds, Bound(Y, lower=0.0))), (location + "R", bounds)]


def _length(layout: Layout, child: str) -> float:
    """A segment's length: how far its child's joint sits from its own origin."""
    return float(np.linalg.norm(layout.segments[child].pos))


def body_map(layout: Layout) -> BodyMap:
    """EMFANT's 17 segments labelled with the 28 front locations and the back of the head."""
    pieces: list[tuple[str, str, tuple[Bound, ...]]] = []

    def add(body: str, labels: list[tuple[str, tuple[Bound, ...]]]) -> None:
        pieces.extend((body, loc, bounds) for loc, bounds in labels)

    # trunk: the lumbar joint splits nothing, the thoracic joint (0.55 of the trunk) is where belly meets chest
    add("pelvis", _sided("5"))
    add("abdomen", _sided("5"))
    add("thorax", _sided("6"))
    # the short infant neck lies under the chin in front and under the back of the head behind
    add("neck", _sided("11", (Bound(X, lower=0.0),)) + _sided("13B"))
    add("head", _head_labels(layout))
    for side, letter in (("l", "L"), ("r", "R")):
        s = side + "_"
        ua, fa = _length(layout, s + "forearm"), _length(layout, s + "hand")
        th, sh = _length(layout, s + "shank"), _length(layout, s + "foot")
        add(s + "upper_arm", [("9" + letter, (Bound(ALONG, lower=ELBOW_ON_UPPER_ARM * ua),)), ("10" + letter, ())])
        add(s + "forearm", [("9" + letter, (Bound(ALONG, upper=ELBOW_ON_FOREARM * fa),)), ("8" + letter, ())])
        add(s + "hand", [("7" + letter, ())])
        add(s + "thigh", [("3" + letter, (Bound(ALONG, lower=KNEE_ON_THIGH * th),)), ("4" + letter, ())])
        add(s + "shank", [("3" + letter, (Bound(ALONG, upper=KNEE_ON_SHANK * sh),)), ("2" + letter, ())])
        add(s + "foot", [("1" + letter, ())])
    labels = tuple(SurfaceLabel(body, loc, bounds) for body, loc, bounds in pieces)
    limbs = {"LH": ("l_hand",), "RH": ("r_hand",), "LF": ("l_foot",), "RF": ("r_foot",)}
    return BodyMap(labels, limbs)


def _head_labels(layout: Layout) -> list[tuple[str, tuple[Bound, ...]]]:
    """Ears first, then the back of the head (behind the ears' coronal plane), then the face: above the eye
    line 17, the mouth and chin 11 (below the nose, between the pupils' verticals, where the mouth corners
    are), the rest 13. Design landmark positions, not the registered sites, so the map does not move with
    the data's keypoint conventions."""
    head = layout.segments["head"]
    radius = head.geoms[0].size[0]
    ear_x, ear_y, ear_z = head.sites["kp_LEar"]
    eye_x, eye_y, eye_z = head.sites["kp_LEye"]
    nose_z = head.sites["kp_Nose"][2]
    mouth_z = nose_z - MOUTH_BELOW_NOSE * (eye_z - nose_z)
    ear_box = (Bound(X, ear_x - EAR_HALF_WIDTH * radius, ear_x + EAR_HALF_WIDTH * radius),
               Bound(Z, ear_z - EAR_HALF_HEIGHT * radius, ear_z + EAR_HALF_HEIGHT * radius))  # fmt: skip
    back = Bound(X, upper=ear_x)
    above = Bound(Z, lower=eye_z)
    below_mouth = Bound(Z, upper=mouth_z)
    return [
        ("16L", (*ear_box, Bound(Y, lower=EAR_DEPTH * ear_y))),
        ("16R", (*ear_box, Bound(Y, upper=-EAR_DEPTH * ear_y))),
        *_sided("17B", (back, above)),
        *_sided("13B", (back,)),
        *_sided("17", (above,)),
        ("11L", (below_mouth, Bound(Y, 0.0, eye_y))),
        ("11R", (below_mouth, Bound(Y, -eye_y, 0.0))),
        *_sided("13"),
    ]


# -- /touch/contacts --------------------------------------------------------------------------------------
class ContactMessages:
    """Per-frame `/touch/contacts` messages from the contact table the tracker logged (`tracking.contact_table`:
    geom1, geom2, position, normal geom1 → geom2, distance, normal force), vectorised over the contacts."""

    def __init__(self, m: mujoco.MjModel) -> None:
        self.m = m
        # the near pass: a copy of the model that finds contacts out to the annotation's reach (forces stay the
        # tracker's; what it adds are the gaps a hand hovering on the skin leaves, egosim.annotation.events)
        self._near_m = copy.deepcopy(m)
        self._near_m.geom_margin[:] = REPORTED_DISTANCE_M
        self._near_d = mujoco.MjData(self._near_m)
        env = np.array([b == 0 or int(m.body_mocapid[b]) >= 0 for b in range(m.nbody)])
        self.names = np.array([ENVIRONMENT if env[b] else m.body(b).name for b in range(m.nbody)], dtype=object)
        self._moving_env = np.flatnonzero(env[1:]) + 1  # the mattress (mocap): reported in world coordinates too
        self._side = np.array([-1.0, 1.0])[None, :, None]

    def near(self, d: mujoco.MjData) -> np.ndarray:
        """Contact rows (as `collision_table`) of the surfaces that are apart but within the reach at `d`'s pose."""
        nd = self._near_d
        nd.qpos[:], nd.mocap_pos[:], nd.mocap_quat[:] = d.qpos, d.mocap_pos, d.mocap_quat
        mujoco.mj_kinematics(self._near_m, nd)
        table = collision_table(self._near_m, nd)
        return table[table[:, 8] > 0]

    def message(
        self, d: mujoco.MjData, table: np.ndarray, taxels: np.ndarray | None = None, near: np.ndarray | None = None
    ) -> dict[str, Any]:
        """`d` holds the kinematics of the table's instant; `taxels` (ncon, 2) active receptors per contact and
        body, −1 for a body without skin (`Skin.touch(counts=…)`), None without a skin; `near`: rows of surfaces
        within reach but apart (`near`), reported with force 0."""
        if near is not None and len(near):
            near = near.copy()
            near[:, 9] = 0.0
            extra = self.message(d, near)["contacts"]
        else:
            extra = []
        n = len(table)
        if n == 0:
            return {"contacts": extra}
        bodies = self.m.geom_bodyid[table[:, :2].astype(np.int64)]  # (n, 2)
        # each body's own surface point: MuJoCo's contact point sits midway between the two surfaces
        world = table[:, None, 2:5] + self._side * (table[:, 5:8] * (table[:, 8:9] / 2))[:, None, :]  # (n, 2, 3)
        xpos, xmat = d.xpos, d.xmat
        if self._moving_env.size:
            xpos, xmat = xpos.copy(), xmat.copy()
            xpos[self._moving_env], xmat[self._moving_env] = 0.0, np.eye(3).ravel()
        local = np.einsum("nkj,nkji->nki", world - xpos[bodies], xmat[bodies].reshape(n, 2, 3, 3))  # R^T (p − x)
        force = np.round(table[:, 9], 5)
        forces = force.tolist() if not np.isnan(force).any() else [None if f != f else f for f in force.tolist()]
        if taxels is None:
            counts: list[Any] = [[None, None]] * n
        else:
            counts = [[None if c < 0 else c for c in pair] for pair in taxels.tolist()]
        distances = np.round(table[:, 8], 6).tolist()
        return {"contacts": [{"bodies": b, "points": p, "force": f, "taxels": c, "distance": g}
                             for b, p, f, c, g in zip(self.names[bodies].tolist(), np.round(local, 6).tolist(), forces,
                                                      counts, distances)] + extra}  # fmt: skip


def collision_table(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """The contact table from a collision pass at `d`'s pose, force NaN (unknown): for recordings made without
    logged contacts (skin off). `d` must hold the kinematics."""
    mujoco.mj_collision(m, d)
    n = d.ncon
    out = np.full((n, 10), np.nan)
    if n:
        c = d.contact
        out[:, 0:2] = c.geom[:n]
        out[:, 2:5] = c.pos[:n]
        out[:, 5:8] = c.frame[:n, :3]
        out[:, 8] = c.dist[:n]
    return out


# -- /vision/hands ----------------------------------------------------------------------------------------
class HandViews:
    """Where the hands are in each eye's picture, from the kinematics alone (no rendering): a sphere with the
    palm's area at the hand box's centre, projected by the eye's pinhole camera, and one `mj_ray` per eye and
    hand for occlusion (the head carrying the eyes is left out of the ray)."""

    def __init__(self, m: mujoco.MjModel, width: int, height: int) -> None:
        self.m = m
        self.width, self.height = int(width), int(height)
        self.eyes = [(name, m.camera(cam).id, float(m.cam_fovy[m.camera(cam).id])) for name, cam in EYES]
        self.head = m.body("head").id
        self.hands = []
        for limb, body in HANDS:
            bid = m.body(body).id
            geom = next(g for g in range(m.ngeom) if m.geom_bodyid[g] == bid and m.geom_contype[g] != 0)
            half = m.geom_size[geom]
            # box half-sizes: width, thickness, length; the disc of the palm's area stands in for the hand
            radius = math.sqrt(4.0 * half[0] * half[2] / math.pi)
            self.hands.append((limb, geom, {bid}, radius))  # the set: a hand with fingers would list them too
        self._hit = np.zeros(1, dtype=np.int32)

    @staticmethod
    def available(m: mujoco.MjModel) -> bool:
        names = {m.camera(i).name for i in range(m.ncam)}
        return all(cam in names for _, cam in EYES)

    def message(self, d: mujoco.MjData) -> dict[str, Any]:
        """`d` must hold the kinematics; the cameras are placed here (`mj_camlight`, cheap for fixed cameras)."""
        m = self.m
        mujoco.mj_camlight(m, d)
        geom_xpos, body_of = d.geom_xpos, m.geom_bodyid
        eyes: dict[str, Mapping[str, Any]] = {}
        for eye, cam, fovy in self.eyes:
            pos, rot = d.cam_xpos[cam], d.cam_xmat[cam].reshape(3, 3)
            views = {}
            # one mj_ray per hand: mj_multiRay prepares every geom first and costs ~6x more for two rays
            for limb, geom, members, radius in self.hands:
                centre = geom_xpos[geom]
                view = hand_in_view(pos, rot, fovy, self.width, self.height, centre, radius)
                hit = mujoco.mj_ray(m, d, pos, centre - pos, SOLID_GROUPS, 1, self.head, self._hit)
                first = int(self._hit[0])
                view["occluded"] = hit >= 0 and first >= 0 and int(body_of[first]) not in members
                views[limb] = view
            eyes[eye] = views
        return {"eyes": eyes}
