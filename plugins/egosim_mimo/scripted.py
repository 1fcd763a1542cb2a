"""Scripted self-touch: a SYNTHETIC session whose touches and hand regards are known (the ground truth).

Our MIMo-like infant (6 months, MIMo's joint set) lies supine on a floor at z = 0 in the relaxed posture of
`egosim_mimo.synthetic`, with mild background motion, and follows `SCRIPT`: each hand touches its own belly,
chest, thigh, knee, cheek and foot (the legs lifted), the other hand, and across the midline the other side of
the belly; one touch slides from the belly up to the chest; some last less than 280 ms; each hand is raised
into the eyes' view (hand regard); the left foot rubs the right shin.

How a touch is made: the limb's joints (shoulder and elbow, or hip and knee) blend from the background posture
to a touch posture along a quadratic Bézier in joint space (minimum jerk in time) whose control point hovers
over the target, so the hand arrives along the surface normal. The touch posture is an IK solution placing a
point of the hand (`_parts`) a little inside a point of the target (`_spots`), corrected every frame so the
hand's deepest point is INSIDE_M in, whichever part of the hand that is; the blend is timed so that it crosses
the surface half a frame before the scripted onset and, going back, half a frame before the offset. Then,
every frame, `ScriptedResolver` (`egosim_mimo.contacts.ContactResolver`) brings the scripted pair into light
touch (`TOUCH_DEPTH_M` of overlap: the hand rests on the body, not in it) and keeps every other pair of body
parts GAP_M apart. Hand regard is the same blend towards a point in front of the eyes.

`measure` checks the result with MuJoCo's collision detection (the geometry the replay sees), the plugin's
body map (`egosim_mimo.bodymap`) and the eye cameras (`egosim.annotation.view.hand_in_view`, a ray for
occlusion); the truth coding is written from what it measures, and `verify` compares that with the script.

Unobserved joints (wrists, mitten fingers: no BODY_25 keypoint sees them) stay at the model's rest angles,
so a retargeting of the keypoints can reproduce the hands' geometry. Noise: `egosim_mimo.synthetic`'s tracker
noise model with a fixed seed.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from egosim.annotation.episodes import REGARD, TOUCH, Coding
from egosim.annotation.episodes import Episode as CodedEpisode
from egosim.annotation.view import hand_in_view
from egosim.calibration import BodyCalibration
from egosim.keypoints import BODY_25
from egosim.session import Session, Subject
from scipy.signal import butter, sosfiltfilt

from egosim_mimo.bodymap import LIMBS as LIMB_BODIES
from egosim_mimo.bodymap import mimo_body_map
from egosim_mimo.contacts import TOUCH_DEPTH_M, TOUCH_TOLERANCE_M, ContactResolver
from egosim_mimo.geometry import lowest_point
from egosim_mimo.ik import KeypointIK
from egosim_mimo.model import build_model
from egosim_mimo.synthetic import POSTURE_DEG, SUPINE_QUAT, TRUNK_BODIES, NoiseModel, add_noise, band_limited

FPS = 25.0  # TinyTouch's rate
N_FRAMES = 1500  # 60 s
AGE_MONTHS = 6.0
SEED = 0
STEM = "scripted_touch"
#: The bundled files (service/egosim/samples): noisy and clean keypoints, the model's pose behind the clean
#: ones (so the truth can be re-checked without regenerating), the truth as a plain coding CSV.
FILES = {
    "noisy": f"{STEM}.npz",
    "clean": f"{STEM}_clean.npz",
    "pose": f"{STEM}_pose.npz",
    "truth": f"{STEM}_truth.csv",
    "tinytouch": f"{STEM}_truth_tinytouch_export.csv",
}
#: How closely the clean motion is reproduced from its seed on another CPU (every keypoint, every frame, m), as
#: for the random sample (`egosim_mimo.synthetic.REPRODUCIBLE_M`): the motion is a continuous function of its
#: floating-point input (IK with a fixed number of steps, the contact QP, timing by bisection, convex collisions
#: to CCD_TOLERANCE_M); tests/plugins/mimo/test_scripted.py perturbs it and switches floating-point paths.
REPRODUCIBLE_M = 1e-6
CCD_TOLERANCE_M = 1e-10
NOTE = ("SYNTHETIC: MIMo-like model driven through a scripted sequence of self-touches and hand regards (ground "
        "truth in scripted_touch_truth.csv); not a recording of a real infant")  # fmt: skip


# -- the script --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Bout:
    """One scripted bout of one limb: a touch of `path` (locations in the order reached) or, with an empty
    path, hand regard. Times in seconds on the frame grid; offset exclusive."""

    limb: str
    onset_s: float
    offset_s: float
    path: tuple[str, ...] = ()

    @property
    def kind(self) -> str:
        return "touch" if self.path else "hand_regard"

    @property
    def duration_s(self) -> float:
        return self.offset_s - self.onset_s

    def frames(self, fps: float = FPS) -> tuple[int, int]:
        return round(self.onset_s * fps), round(self.offset_s * fps)


def _b(limb: str, onset: float, offset: float, *path: str) -> Bout:
    return Bout(limb, onset, offset, tuple(path))


#: The script. Mutual contacts are listed on both limbs, as TinyTouch codes them (hands clasped: LH on 7R and
#: RH on 7L; a hand holding its foot: the foot touches the hand too). Gaps between a limb's bouts ≥ 0.6 s.
SCRIPT: tuple[Bout, ...] = (
    # right hand
    _b("RH", 1.60, 3.20, "5R"),
    _b("RH", 4.40, 5.60, "6R"),
    _b("RH", 7.00, 9.00),  # hand regard
    _b("RH", 10.40, 10.60, "4R"),  # 200 ms
    _b("RH", 12.00, 13.20, "3R"),
    _b("RH", 15.00, 16.20, "5L"),  # across the midline
    _b("RH", 19.00, 21.00, "7L"),  # hands clasped
    _b("RH", 23.00, 25.00, "13R"),
    _b("RH", 27.00, 29.40, "1R"),  # holding its foot
    _b("RH", 32.00, 32.16, "3R"),  # 160 ms
    _b("RH", 34.00, 35.20),  # hand regard
    _b("RH", 37.00, 37.24, "6R"),  # 240 ms
    _b("RH", 39.20, 40.40, "4R"),
    _b("RH", 44.00, 46.00, "13R"),
    _b("RH", 49.00, 50.00, "7L"),  # hands clasped
    _b("RH", 53.00, 55.60, "5R"),
    # left hand
    _b("LH", 2.40, 3.60, "6L"),
    _b("LH", 5.00, 7.40, "5L", "6L"),  # slides from the belly up to the chest
    _b("LH", 9.00, 10.20, "4L"),
    _b("LH", 11.40, 11.60, "3L"),  # 200 ms
    _b("LH", 12.60, 13.80, "13L"),
    _b("LH", 16.80, 18.20),  # hand regard
    _b("LH", 19.00, 21.00, "7R"),  # hands clasped
    _b("LH", 27.20, 28.80, "1L"),  # holding its foot
    _b("LH", 31.00, 31.24, "5L"),  # 240 ms
    _b("LH", 33.00, 34.40, "3L"),
    _b("LH", 36.00, 37.80, "5L"),
    _b("LH", 38.80, 40.40),  # hand regard
    _b("LH", 45.00, 45.20, "6L"),  # 200 ms
    _b("LH", 49.00, 50.00, "7R"),  # hands clasped
    _b("LH", 52.00, 53.60, "13L"),
    _b("LH", 56.00, 57.00, "4L"),
    # feet: held by the hands (mutual), and the left foot rubbing the right shin
    _b("RF", 27.00, 29.40, "7R"),
    _b("LF", 27.20, 28.80, "7L"),
    _b("LF", 46.00, 47.60, "2R"),
    _b("LF", 58.00, 58.20, "2R"),  # 200 ms
)


# -- where touches land ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Spot:
    """A point of a body's surface: where the ray from `offset + 0.3 m · direction` back along `direction` meets
    `geom` (both in the frame of the geom's body, relative to the geom's centre)."""

    geom: str
    direction: tuple[float, float, float]
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: the part of the touching limb that is brought onto it (see `_parts`)
    part: str = "tip"


def _spots(cal: BodyCalibration) -> dict[str, Spot]:
    """Per location, where touches of it land. Body frames: trunk and head x front, y left, z up; legs z up the
    leg (the thigh and shank capsules run along -z), x front; feet x to the toes, z dorsal."""
    spots: dict[str, Spot] = {}
    for side, s in (("L", 1.0), ("R", -1.0)):
        prefix = "left_" if side == "L" else "right_"
        spots[f"5{side}"] = Spot("cb", (1.0, 0.0, 0.0), (0.0, 0.02 * s, 0.0))
        spots[f"6{side}"] = Spot("ub2", (1.0, 0.0, 0.0), (0.0, 0.02 * s, 0.0))
        spots[f"4{side}"] = Spot(f"{prefix}thigh", (1.0, 0.6 * s, 0.0), (0.0, 0.0, 0.3 * cal.thigh))
        spots[f"3{side}"] = Spot(f"{prefix}thigh", (1.0, 0.3 * s, 0.0), (0.0, 0.0, -0.32 * cal.thigh))
        spots[f"2{side}"] = Spot(f"{prefix}ankle", (0.3, -s, 0.0), part="sole")  # the inner side of the shin
        spots[f"1{side}"] = Spot(f"{prefix}sole", (0.0, s, 0.2), part="mitten")  # the outer edge of the foot
        spots[f"13{side}"] = Spot("head", (0.55, 0.75 * s, -0.3), part="mitten")  # the cheek
    return spots


def _parts(limb: str) -> dict[str, Spot]:
    """Points of the touching limb that are brought onto the spots (the same kind of surface point)."""
    side = "left_" if limb[0] == "L" else "right_"
    if limb[1] == "F":
        return {"sole": Spot(f"{side}sole", (0.0, -1.0 if limb[0] == "L" else 1.0, 0.0))}  # the foot's inner edge
    palmar = 1.0 if limb[0] == "L" else -1.0  # the mitten fingers curl towards -y (right) / +y (left)
    return {
        "tip": Spot(f"{side}tip", (0.0, 0.0, 1.0)),  # the fingertips
        "mitten": Spot(f"{side}mitten", (0.0, palmar, 0.0)),  # the fingers' palmar side
    }


#: The joints a limb's IK moves (wrists, fingers and ankles keep their background angles).
LIMB_JOINTS = {
    limb: tuple(f"{'left' if limb[0] == 'L' else 'right'}_{j}" for j in joints)
    for limb, joints in (
        *((h, ("shoulder_horizontal", "shoulder_ad_ab", "shoulder_rotation", "elbow")) for h in ("LH", "RH")),
        *((f, ("hip1", "hip2", "hip3", "knee")) for f in ("LF", "RF")),
    )
}
#: Bodies that carry each location number (prefixed by the side for limbs; trunk and head sides are halves):
#: the scripted touch of a location may rest on any of them (the body map also gives the lower half of the
#: upper body to the belly; no belly spot lies there).
LOCATION_BODIES = {
    "1": ("foot", "toes"), "2": ("lower_leg",), "3": ("upper_leg", "lower_leg"), "4": ("upper_leg",),
    "5": ("hip", "lower_body"), "6": ("upper_body", "chest"), "7": ("hand", "fingers"), "13": ("head",),
}  # fmt: skip


def _frame(m: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray]:
    """A geom's position and rotation in its body's frame."""
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.geom_quat[g])
    return m.geom_pos[g].copy(), rot.reshape(3, 3)


def _normal(kind: int, size: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Outward surface normal of a primitive at a point on it (geom frame)."""
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        n = p.copy()
    elif kind in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
        n = p - np.array([0.0, 0.0, np.clip(p[2], -size[1], size[1])])
    else:  # box: the face the point lies on
        i = int(np.argmax(np.abs(p) / size[:3]))
        n = np.zeros(3)
        n[i] = np.sign(p[i])
    return n / np.linalg.norm(n)


class Scene:
    """The model, a `KeypointIK` carrying its pose, and the geometry the script refers to."""

    def __init__(self, age_months: float = AGE_MONTHS) -> None:
        self.cal = BodyCalibration.for_age(age_months)
        self.body = build_model(self.cal, floor_height=0.0, joint_set="mimo")
        self.m = self.body.compile()
        # convex collisions (GJK/EPA: the fingertip cylinders, `mj_geomDistance`) to 0.1 nm instead of 1 µm: the
        # touch-depth correction feeds on them, and at the default a last-bit difference in the input moved the
        # motion by micrometres (the contact states are the same either way)
        self.m.opt.ccd_tolerance = CCD_TOLERANCE_M
        self.m.opt.ccd_iterations = 200
        self.ik = KeypointIK(self.m, self.body)
        self.d = self.ik.d
        m = self.m
        self.names = [n.removeprefix("robot:") for n in self.ik.ind_names]
        self.col = {n: i for i, n in enumerate(self.names)}
        self.dof = m.jnt_dofadr[self.ik.hinge_ids[self.ik.ind_hinge]]
        self.bid = {m.body(b).name: b for b in range(m.nbody)}
        self.limb_cols = {limb: np.array([self.col[j] for j in joints]) for limb, joints in LIMB_JOINTS.items()}
        self.limb_bodies = {limb: tuple(self.bid[b] for b in bodies) for limb, bodies in LIMB_BODIES.items()}
        self.spots = {loc: self._spot(spot) for loc, spot in _spots(self.cal).items()}
        self.spot_part = {loc: spot.part for loc, spot in _spots(self.cal).items()}
        self.parts = {limb: {k: self._spot(p) for k, p in _parts(limb).items()} for limb in LIMB_BODIES}
        self.body_map = mimo_body_map(m)
        # the hand's centre as the replay's /vision/hands takes it (the mean of its geoms' centres), in the hand's
        # frame at the fingers' rest angle (they stay there); the palm's half-diagonal as its radius
        self.hand_centre = {h: self._hand_centre(h) for h in ("LH", "RH")}
        self.hand_radius = {h: float(np.linalg.norm(m.geom_size[m.geom(f"{p}palm").id][:2]))
                            for h, p in (("LH", "left_"), ("RH", "right_"))}  # fmt: skip
        self.cameras = (m.camera("eye_left").id, m.camera("eye_right").id)
        self.fovy = float(m.cam_fovy[self.cameras[0]])
        self._jacp = np.zeros((3, m.nv))

    # -- geometry ------------------------------------------------------------------------------------------
    def _spot(self, spot: Spot) -> tuple[int, np.ndarray, np.ndarray]:
        """(body, point, outward normal) of a spot, in the body's frame."""
        m = self.m
        g = m.geom(spot.geom).id
        pos, rot = _frame(m, g)
        direction = np.asarray(spot.direction, float) / np.linalg.norm(spot.direction)
        start = pos + np.asarray(spot.offset, float) + 0.3 * direction
        hit = mujoco.mju_rayGeom(pos, rot.ravel(), m.geom_size[g], start, -direction, int(m.geom_type[g]))
        if hit < 0:
            raise ValueError(f"spot on {spot.geom} misses the geom")
        point = start - hit * direction
        normal = rot @ _normal(int(m.geom_type[g]), m.geom_size[g], rot.T @ (point - pos))
        return int(m.geom_bodyid[g]), point, normal

    def _hand_centre(self, hand: str) -> np.ndarray:
        self.pose(np.zeros(3), np.array([1.0, 0, 0, 0]), self.ik.rest)
        hand_body = self.limb_bodies[hand][0]
        centre = self.d.geom_xpos[self.geoms(self.limb_bodies[hand])].mean(axis=0)
        return self.d.xmat[hand_body].reshape(3, 3).T @ (centre - self.d.xpos[hand_body])

    def pose(self, root_pos: np.ndarray, root_quat: np.ndarray, q: np.ndarray) -> None:
        ik = self.ik
        ik.root_pos, ik.root_quat, ik.q = np.asarray(root_pos, float), np.asarray(root_quat, float), q.copy()
        ik._kinematics()

    def world(self, body: int, point: np.ndarray, normal: np.ndarray | None = None):
        rot = self.d.xmat[body].reshape(3, 3)
        p = self.d.xpos[body] + rot @ point
        return p if normal is None else (p, rot @ normal)

    def hand_centre_world(self, hand: str) -> np.ndarray:
        return self.world(self.limb_bodies[hand][0], self.hand_centre[hand])

    def locate(self, body: int, point: np.ndarray) -> str | None:
        """The location of a world point on a body at the current pose, by the plugin's body map."""
        local = self.d.xmat[body].reshape(3, 3).T @ (np.asarray(point) - self.d.xpos[body])
        return self.body_map.locate(self.m.body(body).name, local)

    # -- a limb's IK ---------------------------------------------------------------------------------------
    def reach(
        self,
        q: np.ndarray,
        cols: np.ndarray,
        part: tuple[int, np.ndarray],
        target: np.ndarray,
        q_ref: np.ndarray,
        root: np.ndarray,
        iterations: int = 8,
    ) -> np.ndarray:
        """`q` with the joints `cols` moved so the point `part` (body, point in its frame) lies on `target`, the
        least way from `q_ref` (POSTURE_WEIGHT): a fixed number of damped Gauss-Newton steps from `q`, so the
        result is a continuous function of the inputs (no convergence test decides it)."""
        m, d = self.m, self.d
        body, point = part
        q = q.copy()
        dof = self.dof[cols]
        eye = np.eye(len(cols))
        for _ in range(iterations):
            self.pose(root[:3], root[3:], q)
            p = self.world(body, point)
            mujoco.mj_comPos(m, d)
            mujoco.mj_jac(m, d, self._jacp, None, p, body)
            jac = self._jacp[:, dof]
            h = jac.T @ jac + POSTURE_WEIGHT * eye
            g = jac.T @ (target - p) - POSTURE_WEIGHT * (q[cols] - q_ref[cols])
            step = np.linalg.solve(h, g)
            step *= min(1.0, IK_MAX_STEP / max(float(np.abs(step).max()), 1e-12))
            q[cols] = np.clip(q[cols] + step, self.ik.lower[cols], self.ik.upper[cols])
        self.pose(root[:3], root[3:], q)
        return q

    def distance(self, geoms_a: Iterable[int], geoms_b: Iterable[int]) -> float:
        """Smallest signed distance between two sets of geoms at the current pose (m; < 0: overlapping)."""
        best = np.inf
        for ga in geoms_a:
            for gb in geoms_b:
                best = min(best, mujoco.mj_geomDistance(self.m, self.d, ga, gb, 0.2, None))
        return float(best)

    def geoms(self, bodies: Iterable[int]) -> list[int]:
        wanted = set(bodies)
        return [g for g in range(self.m.ngeom) if int(self.m.geom_bodyid[g]) in wanted]

    def location_bodies(self, location: str) -> tuple[int, ...]:
        number, side = location[:-1], location[-1]
        prefix = "left_" if side == "L" else "right_"
        limb_part = number in ("1", "2", "3", "4", "7")
        return tuple(self.bid[prefix + b if limb_part else b] for b in LOCATION_BODIES[number])

    def view_ratio(self, point: np.ndarray) -> float:
        """How far off the eyes' image centre a point is, the nearer eye: max(|u|, |v|) over the half image
        size (≤ 1: inside the picture), after `mj_camlight`."""
        focal = 1.0 / math.tan(math.radians(self.fovy) / 2)
        best = np.inf
        for cam in self.cameras:
            local = self.d.cam_xmat[cam].reshape(3, 3).T @ (point - self.d.cam_xpos[cam])
            depth = -local[2]
            best = min(best, focal * max(abs(local[0]), abs(local[1])) / depth if depth > 1e-6 else np.inf)
        return float(best)


#: Limb IK: step cap (rad) and the pull towards the bout's key posture (m² per rad²: 1 rad costs as much as 3 mm).
IK_MAX_STEP = 0.15
POSTURE_WEIGHT = 1e-5


class ScriptedResolver(ContactResolver):
    """`ContactResolver` for the script: body pairs in `may_touch` may overlap as a light touch does (without
    being pulled into it), and their contacts that involve a cylinder (the mittens' fingertips) are measured on
    the cylinder itself (`mj_geomDistance`), not on its capsule stand-in: the capsule's round ends reach 8 mm
    past the fingertip and would "touch" where the replay's collision detection sees nothing. (MuJoCo's own
    cylinder contacts are unreliable once geoms have a margin, which the look-ahead needs; every other pair
    keeps the conservative capsule, so a gap it keeps is a gap.)"""

    def __init__(self, ik: KeypointIK, may_touch: frozenset[tuple[int, int]], **kwargs) -> None:
        self.may_touch = may_touch
        super().__init__(ik, **kwargs)
        self._fromto = np.zeros(6)

    def _allowance(self, b1: int, b2: int) -> float | None:
        value = super()._allowance(b1, b2)
        if value is not None and (min(b1, b2), max(b1, b2)) in self.may_touch:
            return TOUCH_DEPTH_M + TOUCH_TOLERANCE_M
        return value

    def _collide(self, reach: float = 0.0) -> None:
        super()._collide(reach)
        m, d = self.ik.m, self.ik.d
        if not self.may_touch or d.ncon == 0:
            return
        con = d.contact
        bodies1, bodies2 = m.geom_bodyid[con.geom1], m.geom_bodyid[con.geom2]
        cylinder = self._cylinders[con.geom1] | self._cylinders[con.geom2]
        for i in np.flatnonzero(cylinder):
            b1, b2 = int(bodies1[i]), int(bodies2[i])
            if (min(b1, b2), max(b1, b2)) not in self.may_touch:
                continue
            g1, g2 = int(con.geom1[i]), int(con.geom2[i])
            dist = mujoco.mj_geomDistance(m, d, g1, g2, 0.1, self._fromto)
            between = self._fromto[3:] - self._fromto[:3]
            length = float(np.linalg.norm(between))
            if length > 1e-9:  # the normal points from geom1 to geom2, as the capsule's does (the witness points
                # of an overlap can come in either order)
                con.frame[i, :3] = np.copysign(1.0, between @ con.frame[i, :3]) * between / length
            con.dist[i] = dist
            con.pos[i] = (self._fromto[:3] + self._fromto[3:]) / 2


# -- background motion -------------------------------------------------------------------------------------
#: Background motion: standard deviation (deg) of each joint's band-limited motion (0.05–BAND_HZ), pelvis
#: roll/tilt (deg) and drift (m). Mild, so the limbs stay clear of the body and the hands out of the eyes' view
#: between the scripted bouts.
BACKGROUND_DEG = {"trunk": 2.0, "head": 3.0, "arm": 5.0, "leg": 5.0, "foot": 5.0}
BACKGROUND_BAND_HZ = 0.8
PELVIS_DEG = 2.0
DRIFT_M = 0.005
#: Postures taken around bouts that need them (blended in and out over SUPPORT_RAMP_S, SUPPORT_LEAD_S before and
#: after), per location touched ("{side}": the touched side): the leg lifted while a hand holds its foot (infants
#: raise their legs to grab their feet: hip flexed 125°), brought in towards the midline while the other foot
#: rubs its shin, and the head turned 25° away from the hand touching its cheek, which turns the cheek up to it
#: (left side's angles; the right side's mirror the joints about the midline).
SUPPORT_DEG = {
    "1": {"{side}_hip1": -125, "{side}_hip2": -25, "{side}_hip3": 0, "{side}_knee": -25, "{side}_foot1": 0},
    "2": {"{side}_hip2": -5, "{side}_hip3": 0},
    "13": {"head_swivel": -25, "head_tilt": 10},
}
#: Midline joints whose angle changes sign in the mirror image (axes along x or z: see joints.mirrored_axis).
MIRRORED = ("head_swivel", "head_tilt_side", "hip_lean1", "hip_rot1", "chest_lean", "chest_rot")
SUPPORT_LEAD_S = {"1": 0.8, "2": 0.8, "13": 0.8}
SUPPORT_RAMP_S = {"1": 1.2, "2": 0.8, "13": 0.8}


def background_motion(scene: Scene, n: int, fps: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(n, n_independent) joint angles and (n, 7) root poses: the relaxed supine posture with mild random
    motion; unobserved joints (wrists, fingers) held at rest."""
    ik = scene.ik
    half = (ik.upper - ik.lower) / 2
    mid = (ik.upper + ik.lower) / 2
    spread = {kind: np.radians(deg) for kind, deg in BACKGROUND_DEG.items()}
    q = np.empty((n, len(scene.names)))
    for j, name in enumerate(scene.names):
        base = name.removeprefix("left_").removeprefix("right_")
        rest = np.radians(POSTURE_DEG[base]) if base in POSTURE_DEG else ik.rest[j]
        if ik.unobserved[j]:
            q[:, j] = rest
            continue
        if base in ("hip_lean1", "hip_rot1", "hip_bend1", "chest_lean", "chest_rot"):
            kind = "trunk"
        elif base.startswith("head"):
            kind = "head"
        elif base.startswith(("shoulder", "elbow")):
            kind = "arm"
        elif base.startswith(("foot", "toes")):
            kind = "foot"
        else:
            kind = "leg"
        x = rest + spread[kind] * band_limited(rng, n, fps, 0.05, BACKGROUND_BAND_HZ)
        inner = 0.95 * half[j]  # soft clip inside the range, as the synthetic sample does
        q[:, j] = mid[j] + inner * np.tanh((x - mid[j]) / inner)
    roll = np.radians(PELVIS_DEG) * band_limited(rng, n, fps, 0.05, 0.3)
    tilt = np.radians(PELVIS_DEG) * band_limited(rng, n, fps, 0.05, 0.3)
    drift = DRIFT_M * np.stack([band_limited(rng, n, fps, 0.02, 0.2) for _ in range(2)], axis=1)
    roots = np.zeros((n, 7))
    trunk = [scene.bid[b] for b in TRUNK_BODIES]
    for t in range(n):
        tweak = np.zeros(4)
        mujoco.mju_euler2Quat(tweak, np.array([roll[t], tilt[t], 0.0]), "xyz")
        mujoco.mju_mulQuat(roots[t, 3:], SUPINE_QUAT, tweak)
        scene.pose(np.zeros(3), roots[t, 3:], q[t])
        roots[t, 2] = -lowest_point(scene.m, scene.d, trunk)
    sos = butter(2, 0.5, fs=fps, output="sos")
    roots[:, 2] = sosfiltfilt(sos, roots[:, 2]) - 0.002  # the back rests 2 mm into the mattress
    roots[:, :2] = drift
    return q, roots


def minimum_jerk(x: np.ndarray | float) -> np.ndarray:
    s = np.clip(x, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


def _minimum_jerk_inverse(y: float) -> float:
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if minimum_jerk(mid) < y else (lo, mid)
    return (lo + hi) / 2


def _window(t: np.ndarray, start: float, stop: float, ramp: float) -> np.ndarray:
    """0 → 1 over [start, start + ramp], 1, 1 → 0 over [stop − ramp, stop] (minimum jerk)."""
    return np.minimum(minimum_jerk((t - start) / ramp), minimum_jerk((stop - t) / ramp))


def support(scene: Scene, q: np.ndarray, script: Sequence[Bout], fps: float) -> np.ndarray:
    """Blend in the postures the scripted bouts need (SUPPORT_DEG)."""
    q = q.copy()
    t = np.arange(len(q)) / fps
    for number, posture in SUPPORT_DEG.items():
        lead, ramp = SUPPORT_LEAD_S[number] + SUPPORT_RAMP_S[number], SUPPORT_RAMP_S[number]
        for side in ("L", "R"):
            # a hand holding the foot (not the foot's mutual entry), any limb on the shin or the cheek
            bouts = [b for b in script if b.path[:1] == (f"{number}{side}",) and (number != "1" or b.limb[1] == "H")]
            if not bouts:
                continue
            w = np.zeros(len(q))
            for b in bouts:
                w = np.maximum(w, _window(t, b.onset_s - lead, b.offset_s + lead, ramp))
            for joint, deg in posture.items():
                name = joint.format(side="left" if side == "L" else "right")
                value = -deg if side == "R" and name in MIRRORED else deg
                j = scene.col[name]
                q[:, j] += w * (np.radians(value) - q[:, j])
    return q


# -- planning the reaches ----------------------------------------------------------------------------------
#: Key postures (degrees of LIMB_JOINTS, left side; the right side's axes are mirrored, so the same angles
#: serve it) the limb IK starts from and is drawn towards for each kind of target: they pick the natural one of
#: an arm's solutions (the hand reaches the cheek with the elbow across the chest, not round the back of the
#: head). Found once by a search over the joint ranges for poses that touch the spot and keep every other part
#: of the body clear. "x": the other side of the trunk (across the midline); "regard": above the face.
KEY_DEG = {
    "5": (22, 40, 63, -106), "5x": (54, 32, 52, -96), "6": (27, 40, 39, -143), "6x": (54, 32, 40, -130),
    "4": (-16, 41, 64, -75), "3": (1, 41, 38, -92), "13": (55, 30, -47, -144), "1": (74, 65, -18, -4),
    "7": (85, 19, -53, -75), "regard": (76, 75, -12, -69), "2": (-73, 17, 17, -82),
}  # fmt: skip
#: The touch target lies this far inside the body: the limb crosses the surface moving (an infant's hand lands
#: on the body) and the resolver holds it on the surface.
INSIDE_M = 0.003
#: Largest depth offset (m) of a touch target along its normal, rounds of its correction when planning, and how
#: far out the hover posture is.
DEPTH_M = 0.03
HOVER_M = 0.03
PLAN_ROUNDS = 5
#: Durations of the minimum-jerk reach towards a target and away from it (shortened where bouts follow closely).
APPROACH_S = 0.6
#: Clasped hands meet this far in front of the chest (upper_body frame, from its origin).
CLASP_POINT = (0.16, 0.0, 0.04)
#: The hand in view: its centre this far along the eyes' line of sight, towards its own side and the feet (m).
REGARD_DISTANCE, REGARD_SIDE, REGARD_FEETWARD = 0.13, 0.012, 0.03


@dataclass(eq=False)
class Reach:
    """How one bout moves its limb: a blend from the background posture (weight 0) to a touch posture
    (weight 1: the IK solution on the target), crossing the surface (or the edge of the picture) between
    frames. `weight` is per frame."""

    limb: str
    bout: Bout
    kind: str  # "touch", "clasp" or "regard"
    cols: np.ndarray
    key: np.ndarray  # (n_independent,) key posture in the limb's columns, zeros elsewhere
    part: tuple[int, np.ndarray]
    weight: np.ndarray = field(default_factory=lambda: np.zeros(0))
    crossing: tuple[float, float] = (1.0, 1.0)  # blend weights at the onset and at the offset
    span: tuple[int, int] = (0, 0)  # frames with weight > 0
    group: list[Reach] = field(default_factory=list)  # the reaches moving together (a clasp's two hands)
    offset: float = 0.0  # the depth offset planned for the onset
    limb_geoms: list[int] = field(default_factory=list)
    touched_geoms: list[int] = field(default_factory=list)

    def target(self, scene: Scene, frame: int, fps: float) -> tuple[np.ndarray, np.ndarray]:
        """Where the part goes at this frame and the direction out of the target (world, from the current
        kinematics): a spot's point and normal, between two spots while sliding."""
        if self.kind == "regard":
            head = scene.bid["head"]
            rot = scene.d.xmat[head].reshape(3, 3)
            eyes = (scene.d.xpos[scene.bid["left_eye"]] + scene.d.xpos[scene.bid["right_eye"]]) / 2
            side = 1.0 if self.limb == "LH" else -1.0
            return eyes + rot @ np.array([REGARD_DISTANCE, side * REGARD_SIDE, -REGARD_FEETWARD]), rot[:, 0]
        if self.kind == "clasp":  # out of the other hand: towards this hand's side
            chest = scene.bid["upper_body"]
            side = 1.0 if self.limb == "LH" else -1.0
            return scene.world(chest, np.array(CLASP_POINT)), side * scene.d.xmat[chest].reshape(3, 3)[:, 1]
        spots = [scene.world(*scene.spots[loc]) for loc in self.bout.path]
        if len(spots) == 1:
            return spots[0]
        u = self.slide(frame, fps)
        normal = (1 - u) * spots[0][1] + u * spots[1][1]
        return (1 - u) * spots[0][0] + u * spots[1][0], normal / np.linalg.norm(normal)

    def slide(self, frame: int, fps: float) -> float:
        """Progress of a sliding touch from its first spot to its second: over the middle half of the bout."""
        on, off = self.bout.onset_s, self.bout.offset_s
        return float(minimum_jerk((frame / fps - on - 0.25 * (off - on)) / (0.5 * (off - on))))

    def spot_body(self, scene: Scene, frame: int, fps: float) -> int:
        path = self.bout.path
        return scene.spots[path[0] if len(path) == 1 or self.slide(frame, fps) < 0.5 else path[1]][0]


def _key(scene: Scene, limb: str, name: str) -> np.ndarray:
    key = np.zeros(len(scene.names))
    key[scene.limb_cols[limb]] = np.radians(KEY_DEG[name])
    return key


def _reaches(scene: Scene, script: Sequence[Bout]) -> list[Reach]:
    """The bouts that move a limb (a foot held by a hand only follows from the hand's bout)."""
    out = []
    for bout in script:
        limb = bout.limb
        if limb in ("LF", "RF") and bout.path and bout.path[0].startswith("7"):
            continue  # passive: the hand holds this foot
        if not bout.path:
            kind, key = "regard", "regard"
            part = (scene.limb_bodies[limb][0], scene.hand_centre[limb])
        else:
            number, side = bout.path[0][:-1], bout.path[0][-1]
            kind = "clasp" if number == "7" else "touch"
            key = number + ("x" if number in ("5", "6") and side != limb[0] else "")
            spot_part = "mitten" if kind == "clasp" else scene.spot_part[bout.path[0]]
            body, point, _ = scene.parts[limb][spot_part]
            part = (body, point)
        reach = Reach(limb, bout, kind, scene.limb_cols[limb], _key(scene, limb, key), part)
        reach.limb_geoms = scene.geoms(scene.limb_bodies[limb])
        if kind == "clasp":  # the other hand
            reach.touched_geoms = scene.geoms(scene.limb_bodies["RH" if limb == "LH" else "LH"])
        elif kind == "touch":  # all its locations
            reach.touched_geoms = scene.geoms(b for loc in bout.path for b in scene.location_bodies(loc))
        out.append(reach)
    return out


@dataclass
class Postures:
    """A reach's postures at a frame: on the target (`touch`, its depth offset) and hovering over it (`hover`,
    HOVER_M out along the normal: the Bézier control point that makes the last stretch of the approach run
    along the normal, so the hand lands where it is aimed)."""

    touch: np.ndarray
    hover: np.ndarray
    offset: float = 0.0


def _touch_round(
    scene: Scene,
    group: Sequence[Reach],
    q_bg: np.ndarray,
    root: np.ndarray,
    frame: int,
    fps: float,
    starts: Sequence[Postures],
    iterations: int = 8,
) -> list[Postures]:
    """One round of the postures of a group of reaches (a clasp's two hands together) at a frame: the IK of each
    part onto its target moved out by its depth offset along the normal (and HOVER_M farther for the hover),
    then the offsets corrected so the limb overlaps its target by INSIDE_M (at its deepest point, whichever part
    of the hand that is: the parts are points, the hands are boxes)."""
    scene.pose(root[:3], root[3:], q_bg)
    targets = [r.target(scene, frame, fps) for r in group]
    out = []
    for r, (point, normal), start in zip(group, targets, starts, strict=True):
        begin, ref = q_bg.copy(), q_bg.copy()
        ref[r.cols] = r.key[r.cols]
        begin[r.cols] = start.hover[r.cols]
        hover = scene.reach(begin, r.cols, r.part, point + (start.offset + HOVER_M) * normal, ref, root, iterations)
        begin[r.cols] = start.touch[r.cols]
        touch = scene.reach(begin, r.cols, r.part, point + start.offset * normal, ref, root, iterations)
        out.append(Postures(touch, hover, start.offset))
    if group[0].kind == "regard":
        return out
    scene.pose(root[:3], root[3:], _blend(q_bg, group, out, 1.0))
    share = 1.0 / len(group)  # both clasping hands move out
    for r, post in zip(group, out, strict=True):
        error = -INSIDE_M - scene.distance(r.limb_geoms, r.touched_geoms)
        post.offset = float(np.clip(post.offset + share * error, -DEPTH_M, DEPTH_M))
    return out


def _touch_poses(
    scene: Scene, group: Sequence[Reach], q_bg: np.ndarray, root: np.ndarray, frame: int, fps: float
) -> list[Postures]:
    """The postures of a group at a frame, from their key postures (planning)."""
    posts = [Postures(r.key, r.key) for r in group]
    for i in range(PLAN_ROUNDS):
        posts = _touch_round(scene, group, q_bg, root, frame, fps, posts, 40 if i == 0 else 10)
    offsets = [p.offset for p in posts]
    posts = _touch_round(scene, group, q_bg, root, frame, fps, posts, 10)
    for p, offset in zip(posts, offsets, strict=True):  # the postures belong to the offsets they were solved for
        p.offset = offset
    return posts


def _crossing(
    scene: Scene, group: Sequence[Reach], q_bg: np.ndarray, root: np.ndarray, frame: int, fps: float
) -> tuple[float, list[float]]:
    """(The blend weight at which the limb(s) meet the target (touch) or enter the picture (regard) at a frame,
    the postures there): the largest sign change of the clearance along the blend, by bisection."""
    poses = _touch_poses(scene, group, q_bg, root, frame, fps)
    first = group[0]
    if first.kind == "regard":
        part_body, centre = first.part

        def f(w: float) -> float:  # > 0 while in view
            scene.pose(root[:3], root[3:], _blend(q_bg, group, poses, w))
            mujoco.mj_camlight(scene.m, scene.d)
            return 1.0 - scene.view_ratio(scene.world(part_body, centre))

    else:

        def f(w: float) -> float:  # > 0 while touching
            scene.pose(root[:3], root[3:], _blend(q_bg, group, poses, w))
            return -scene.distance(first.limb_geoms, first.touched_geoms)

    if f(1.0) <= 0:
        raise ValueError(f"{first.limb} at {frame / fps:.2f} s: the scripted pose does not reach its target")
    hi = 1.0
    for w in np.linspace(1.0, 0.0, 51)[1:]:
        if f(w) <= 0:
            lo = w
            break
        hi = w
    else:
        raise ValueError(f"{first.limb} at {frame / fps:.2f} s: its rest posture already touches the target")
    for _ in range(30):
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if f(mid) > 0 else (mid, hi)
    return (lo + hi) / 2, poses


def _blend(q_bg: np.ndarray, reaches: Sequence[Reach], posts: Sequence[Postures], w: float) -> np.ndarray:
    """The posture at blend weight w: a quadratic Bézier from the background (0) over the hover (control point)
    to the touch (1); regard goes straight."""
    q = q_bg.copy()
    for r, post in zip(reaches, posts, strict=True):
        c = r.cols
        if r.kind == "regard":
            q[c] += w * (post.touch[c] - q_bg[c])
        else:
            q[c] += 2 * w * (1 - w) * (post.hover[c] - q_bg[c]) + w * w * (post.touch[c] - q_bg[c])
    return q


def plan(scene: Scene, script: Sequence[Bout], q_bg: np.ndarray, roots: np.ndarray, fps: float) -> list[Reach]:
    """Per moving bout its blend weight over the frames: minimum-jerk reach and return, timed so that the limb
    crosses the target's surface (or the picture's edge) half a frame before the onset and the offset."""
    reaches = _reaches(scene, script)
    n = len(q_bg)
    t = np.arange(n) / fps
    grouped: dict[object, list[Reach]] = {}  # a clasp moves both hands together
    for r in reaches:
        grouped.setdefault(("clasp", r.bout.onset_s) if r.kind == "clasp" else r, []).append(r)
    groups = list(grouped.values())
    timing = {}
    for group in groups:
        k_on, k_off = group[0].bout.frames(fps)
        w_on, posts = _crossing(scene, group, q_bg[k_on], roots[k_on], k_on, fps)
        w_off, _ = _crossing(scene, group, q_bg[k_off], roots[k_off], k_off, fps)
        for r, post in zip(group, posts, strict=True):
            r.crossing = (w_on, w_off)
            r.group, r.offset = group, post.offset
            timing[r] = [APPROACH_S, APPROACH_S]
    # shorten the movements where a limb's next bout follows too closely to return to the background posture
    by_limb: dict[str, list[Reach]] = {}
    for r in reaches:
        by_limb.setdefault(r.limb, []).append(r)
    for mine in by_limb.values():
        mine.sort(key=lambda r: r.bout.onset_s)
        for a, b in zip(mine, mine[1:], strict=False):
            away = (1 - _minimum_jerk_inverse(1 - a.crossing[1])) * timing[a][1]
            towards = _minimum_jerk_inverse(b.crossing[0]) * timing[b][0]
            gap = b.bout.onset_s - a.bout.offset_s
            if away + towards > gap:
                scale = gap / (away + towards)
                timing[a][1] *= scale
                timing[b][0] *= scale
    for r in reaches:  # the approach crosses w_on at (k_on − ½)/fps, the return crosses w_off at (k_off − ½)/fps
        t_on = (r.bout.frames(fps)[0] - 0.5) / fps
        t_off = (r.bout.frames(fps)[1] - 0.5) / fps
        ta, tw = timing[r]
        start = t_on - _minimum_jerk_inverse(r.crossing[0]) * ta
        back = t_off - _minimum_jerk_inverse(1 - r.crossing[1]) * tw
        r.weight = np.minimum(minimum_jerk((t - start) / ta), 1 - minimum_jerk((t - back) / tw))
        active = np.flatnonzero(r.weight > 0)
        r.span = (int(active[0]), int(active[-1]))
    return reaches


# -- the motion --------------------------------------------------------------------------------------------
#: Every pair of body parts outside the script keeps this gap; a scripted pair farther apart than TOUCH_REACH_M
#: is not pulled into touch (it never is: the reach crosses the surface on time); floor contacts of the limbs
#: may go FLOOR_SLACK_M deep (the trunk rests on the floor).
GAP_M = 4e-3
TOUCH_REACH_M = 0.02
FLOOR_SLACK_M = 3e-3
#: Fraction of a frame's contact correction carried into the next frame's start: a hand held on the body starts
#: each frame near where it rested the frame before, never deep inside it (deep overlaps have no reliable
#: contact normal: the projection could push the hand through the body instead of out).
CARRY_DECAY = 0.9


def _pairs(scene: Scene, reaches: Sequence[Reach], frame: int, fps: float):
    """(pulled, may touch): the body pairs the script brings into light touch at a frame, and those allowed to."""
    pulled, may = set(), set()
    for r in reaches:
        k_on, k_off = r.bout.frames(fps)
        if r.kind == "regard" or not k_on <= frame < k_off:
            continue
        mine = scene.limb_bodies[r.limb]
        if r.kind == "clasp":
            other = scene.limb_bodies["RH" if r.limb == "LH" else "LH"]
            pulled.add(tuple(sorted((mine[1], other[1]))))
        else:
            other = tuple(b for loc in r.bout.path for b in scene.location_bodies(loc))
            pulled.add(tuple(sorted((r.part[0], r.spot_body(scene, frame, fps)))))
        may.update(tuple(sorted((a, b))) for a in mine for b in other)
    return frozenset(pulled), frozenset(may)


def scripted_motion(
    script: Sequence[Bout] = SCRIPT,
    seed: int = SEED,
    n_frames: int = N_FRAMES,
    fps: float = FPS,
    age_months: float = AGE_MONTHS,
    stop: int | None = None,
) -> tuple[Scene, np.ndarray, np.ndarray, list[Reach]]:
    """The clean motion: (scene, (T, n_independent) joint angles, (T, 7) root poses, the planned reaches).
    `stop` ends it early (the first `stop` frames are the same as in the whole motion: every frame depends only
    on the ones before it, the background and the plan)."""
    scene = Scene(age_months)
    ik = scene.ik
    q_bg, roots = background_motion(scene, n_frames, fps, np.random.default_rng(seed))
    q_bg = support(scene, q_bg, script, fps)
    reaches = plan(scene, script, q_bg, roots, fps)
    stop = n_frames if stop is None else stop
    q_out = np.empty((stop, q_bg.shape[1]))
    warm: dict[Reach, Postures] = {}  # per reach: its postures at the frame before
    resolvers: dict[frozenset, ScriptedResolver] = {}
    carry = np.zeros(q_bg.shape[1])
    for t in range(stop):
        root = roots[t]
        q = q_bg[t].copy()
        for group in {id(r.group): r.group for r in reaches if r.span[0] <= t <= r.span[1]}.values():
            starts = [warm.get(r) or Postures(r.key, r.key, r.offset) for r in group]
            posts = _touch_round(scene, group, q_bg[t], root, t, fps, starts)
            for r, post in zip(group, posts, strict=True):
                warm[r] = post
                q[r.cols] = _blend(q_bg[t], [r], [post], float(r.weight[t]))[r.cols]
        pulled, may = _pairs(scene, reaches, t, fps)
        if may not in resolvers:
            resolvers[may] = ScriptedResolver(ik, may, allowed_overlap=-GAP_M, floor_overlap=FLOOR_SLACK_M)
        ik.root_pos, ik.root_quat = root[:3].copy(), root[3:].copy()
        ik.q = np.clip(q + CARRY_DECAY * carry, ik.lower, ik.upper)
        resolvers[may].resolve(pulled, TOUCH_REACH_M)
        q_out[t] = ik.q
        carry = ik.q - q
    return scene, q_out, roots[:stop], reaches


def keypoints_of(scene: Scene, q: np.ndarray, roots: np.ndarray) -> np.ndarray:
    out = np.empty((len(q), len(BODY_25), 3))
    for t in range(len(q)):
        scene.ik.set_state(roots[t, :3], roots[t, 3:], scene.ik.coupling @ q[t])
        out[t] = scene.ik.sites()
    return out


# -- measuring the truth ----------------------------------------------------------------------------------
#: The eye cameras' picture (the replay's defaults: vision_width/height 64, vision_fov_deg 60 = the model's fovy).
EYE_PIXELS = 64


@dataclass
class Measured:
    """What a motion does, frame by frame: per limb the locations it touches (in the order of the frame's
    contacts), per hand whether its centre is in an eye's picture and not hidden (either eye, and both), and
    contacts between body parts that involve no touching limb's hand or foot (there should be none)."""

    touches: dict[str, list[tuple[str, ...]]]
    regard: dict[str, np.ndarray]
    regard_both: dict[str, np.ndarray]
    other_contacts: list[tuple[int, str, str]]
    worst_overlap_m: float


def measure(scene: Scene, q: np.ndarray, roots: np.ndarray) -> Measured:
    """MuJoCo's collision detection as the replay runs it (no margin, cylinders as cylinders), each contact's
    point on each body's surface labelled by the body map (as ``/touch/contacts`` does), and the eye cameras."""
    m, d = scene.m, scene.d
    limb_of = {b: limb for limb, bodies in scene.limb_bodies.items() for b in bodies}
    touches: dict[str, list[tuple[str, ...]]] = {limb: [] for limb in LIMB_BODIES}
    regard = {h: np.zeros(len(q), dtype=bool) for h in ("LH", "RH")}
    regard_both = {h: np.zeros(len(q), dtype=bool) for h in ("LH", "RH")}
    others: list[tuple[int, str, str]] = []
    worst = 0.0
    geomid = np.zeros(1, dtype=np.int32)
    for t in range(len(q)):
        scene.pose(roots[t, :3], roots[t, 3:], q[t])
        mujoco.mj_collision(m, d)
        found: dict[str, list[str]] = {limb: [] for limb in LIMB_BODIES}
        for i in range(d.ncon):
            c = d.contact[i]
            bodies = (int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2]))
            if 0 in bodies or c.dist >= 0:  # the floor is not touch
                continue
            worst = max(worst, -float(c.dist))
            if not any(b in limb_of for b in bodies):
                others.append((t, m.body(bodies[0]).name, m.body(bodies[1]).name))
            for side, sign in ((0, -1.0), (1, 1.0)):  # geom1's surface lies along +normal from the midpoint
                limb, other = limb_of.get(bodies[side]), bodies[1 - side]
                if limb is None:
                    continue
                point = c.pos + sign * c.frame[:3] * c.dist / 2
                location = scene.locate(other, point)
                if location is not None and location not in found[limb]:
                    found[limb].append(location)
        for limb in LIMB_BODIES:
            touches[limb].append(tuple(found[limb]))
        mujoco.mj_camlight(m, d)
        for hand in ("LH", "RH"):
            centre = d.geom_xpos[scene.geoms(scene.limb_bodies[hand])].mean(axis=0)
            seen = []
            for cam in scene.cameras:
                eye, rot = d.cam_xpos[cam], d.cam_xmat[cam].reshape(3, 3)
                visible = bool(
                    hand_in_view(eye, rot, scene.fovy, EYE_PIXELS, EYE_PIXELS, centre, scene.hand_radius[hand])[
                        "in_view"
                    ]
                )
                if visible:  # the first thing on the eye → hand ray must be the hand
                    mujoco.mj_ray(m, d, eye, centre - eye, None, 1, int(m.cam_bodyid[cam]), geomid)
                    visible = geomid[0] < 0 or int(m.geom_bodyid[geomid[0]]) in scene.limb_bodies[hand]
                seen.append(visible)
            regard[hand][t], regard_both[hand][t] = any(seen), all(seen)
    return Measured(touches, regard, regard_both, others, worst)


@dataclass(frozen=True)
class Episode:
    """A measured episode in frames (offset exclusive); `path`: locations in the order reached, empty for hand
    regard."""

    limb: str
    onset: int
    offset: int
    path: tuple[str, ...] = ()


def episodes(measured: Measured) -> list[Episode]:
    """Touch episodes (runs of frames with contact, locations in the order first reached) and hand-regard
    episodes (runs of frames with the hand in either eye's view) of a measured motion."""
    out = []
    for limb, frames in measured.touches.items():
        start, path = None, []
        for t, locs in enumerate([*frames, ()]):
            if locs and start is None:
                start, path = t, []
            if locs:
                path.extend(x for x in locs if x not in path)
            elif start is not None:
                out.append(Episode(limb, start, t, tuple(path)))
                start = None
    for hand, seen in measured.regard.items():
        edges = np.flatnonzero(np.diff(np.concatenate([[0], seen.astype(int), [0]])))
        out.extend(Episode(hand, int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True))
    return sorted(out, key=lambda e: (e.onset, e.limb, e.path))


def truth_coding(measured_episodes: Sequence[Episode], fps: float = FPS, n_frames: int = N_FRAMES) -> Coding:
    """The measured episodes as a coding (seconds on the frame grid: onset = first frame, offset = the frame
    after the last, as TinyTouch counts)."""
    coded = [
        CodedEpisode(e.limb, round(e.onset / fps, 6), round(e.offset / fps, 6), e.path, TOUCH if e.path else REGARD)
        for e in measured_episodes
    ]
    return Coding(coded, fps=fps, duration_s=n_frames / fps, source="manual", format="plain-csv",
                  meta={"ground_truth": "scripted synthetic session, measured on the clean motion"})  # fmt: skip


def verify(measured: Measured, script: Sequence[Bout] = SCRIPT, fps: float = FPS) -> dict[str, Any]:
    """Script against measurement: per scripted bout the measured episode of that limb that overlaps it most
    (its frames and path), measured episodes that match no bout, contacts outside the touching limbs, whether
    the two eyes agree. ``ok``: every bout found within ±1 frame with its path, nothing else."""
    found = episodes(measured)
    rows, used = [], set()
    for b in script:
        on, off = b.frames(fps)
        candidates = [(min(off, e.offset) - max(on, e.onset), i) for i, e in enumerate(found)
                      if e.limb == b.limb and bool(e.path) == bool(b.path) and i not in used]  # fmt: skip
        overlap, best = max(candidates, default=(0, None))
        e = found[best] if best is not None and overlap > 0 else None
        if e is not None:
            used.add(best)
        rows.append({
            "limb": b.limb, "kind": b.kind, "path": list(b.path), "scripted": [on, off],
            "measured": [e.onset, e.offset] if e else None, "measured_path": list(e.path) if e else None,
            "ok": bool(e) and abs(e.onset - on) <= 1 and abs(e.offset - off) <= 1 and e.path == b.path,
        })  # fmt: skip
    extra = [{"limb": e.limb, "frames": [e.onset, e.offset], "path": list(e.path)}
             for i, e in enumerate(found) if i not in used]  # fmt: skip
    eyes = {h: int((measured.regard[h] != measured.regard_both[h]).sum()) for h in measured.regard}
    return {
        "ok": all(r["ok"] for r in rows) and not extra and not measured.other_contacts,
        "bouts": rows,
        "unscripted": extra,
        "other_contacts": len(measured.other_contacts),
        "frames_one_eye_only": eyes,
        "worst_overlap_mm": round(measured.worst_overlap_m * 1e3, 4),
    }


# -- the sessions and the files ----------------------------------------------------------------------------
@dataclass
class ScriptedSample:
    noisy: Session
    clean: Session
    q: np.ndarray  # (T, n_independent) joint angles of the clean motion
    roots: np.ndarray  # (T, 7)
    truth: Coding
    report: dict[str, Any]
    scene: Scene


def script_json(script: Sequence[Bout]) -> list[dict[str, Any]]:
    return [{"limb": b.limb, "onset_s": b.onset_s, "offset_s": b.offset_s, "path": list(b.path)} for b in script]


def scripted_sample(
    seed: int = SEED, noise: NoiseModel | None = None, script: Sequence[Bout] = SCRIPT
) -> ScriptedSample:
    """The whole sample from its seed: sessions (noisy, clean), the clean motion, its measured truth and the
    check of that truth against the script."""
    noise = noise or NoiseModel()
    scene, q, roots, _ = scripted_motion(script, seed)
    clean = keypoints_of(scene, q, roots)
    measured = measure(scene, q, roots)
    truth = truth_coding(episodes(measured))
    report = verify(measured, script)
    noisy, conf = add_noise(clean, np.random.default_rng(seed + 1), noise)
    provenance = {
        "generator": "egosim_mimo.scripted.scripted_sample",
        "seed": seed,
        "age_months": AGE_MONTHS,
        "joint_set": "mimo",
        "noise": noise.__dict__,
        "script": script_json(script),
        "truth": FILES["truth"],
    }
    subject = Subject(age_months=AGE_MONTHS, id=f"scripted-touch-{seed}")
    sessions = [
        Session(
            positions=p,
            confidence=c,
            fps=FPS,
            source_format="synthetic",
            subject=subject,
            provenance={**provenance, "kind": kind},
            notes=[NOTE],
        )  # fmt: skip
        for p, c, kind in (
            (noisy, conf, "noisy keypoints"),
            (clean, np.ones(clean.shape[:2], np.float32), "clean ground truth"),
        )
    ]
    return ScriptedSample(sessions[0], sessions[1], q, roots, truth, report, scene)


def save_pose(sample: ScriptedSample, path: str | Path) -> None:
    """The clean motion's model pose: independent joint angles (the names in `joints`), root poses and times."""
    meta = {"format": "egosim-mimo-scripted-pose-v1", "age_months": AGE_MONTHS, "joint_set": "mimo",
            "fps": FPS, "generator": "egosim_mimo.scripted"}  # fmt: skip
    np.savez_compressed(path, q=sample.q, roots=sample.roots, joints=np.array(sample.scene.names),
                        timestamps=sample.clean.timestamps, meta=np.array(json.dumps(meta)))  # fmt: skip


def load_pose(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(q, roots) of a pose file written by `save_pose`."""
    with np.load(path, allow_pickle=False) as data:
        return data["q"], data["roots"]


def write_samples(out: str | Path, seed: int = SEED) -> ScriptedSample:
    """Write the bundled files into `out` (see FILES); refuses to write a truth the verification rejects."""
    from egosim.coding import write_plain_csv, write_tinytouch
    from egosim.session import save_session

    out = Path(out)
    sample = scripted_sample(seed)
    if not sample.report["ok"]:
        raise RuntimeError(f"the scripted motion does not do what the script says: {json.dumps(sample.report)}")
    save_session(sample.noisy, out / FILES["noisy"])
    save_session(sample.clean, out / FILES["clean"])
    save_pose(sample, out / FILES["pose"])
    write_plain_csv(sample.truth, out / FILES["truth"])
    write_tinytouch(sample.truth, out / FILES["tinytouch"], fps=FPS, n_frames=N_FRAMES)
    return sample


def main(argv: list[str] | None = None) -> None:
    """Write the bundled scripted self-touch sample: python -m egosim_mimo.scripted OUT_DIR [--seed N]."""
    import argparse
    import time

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("out", type=Path)
    parser.add_argument("--seed", type=int, default=SEED)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    sample = write_samples(args.out, args.seed)
    touches, regards = len(sample.truth.touches()), len(sample.truth.regards())
    print(json.dumps({"seconds": round(time.perf_counter() - start, 1), "touch_episodes": touches,
                      "hand_regard_episodes": regards, "worst_overlap_mm": sample.report["worst_overlap_mm"],
                      "bouts_off_script": [r for r in sample.report["bouts"] if r["measured"] != r["scripted"]]}))  # fmt: skip


if __name__ == "__main__":
    main()
