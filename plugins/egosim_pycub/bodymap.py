"""iCub's links labelled with TinyTouch's numbered locations (CONTRACT §8), for self-touch annotation.

Every bound is a half-space in the link's own URDF frame (PyBullet's link frame: `getLinkState(...)[4:6]`, not
the inertial frame). The numbers are landmarks measured once on pyCub's `full.urdf` at the zero pose: joint
centres as `kinematics` finds them (axis intersections) and the visual meshes' extents in the link frame (see
`tests/plugins/pycub/test_annotation_streams.py`, which re-measures them). Measuring them at run time would cost
0.4 s of OBJ parsing for the 15 cut links (1.5 s for all 83 visual meshes) per robot, for numbers that never
change, so they are constants here.

iCub's links are coarser than an infant's locations, so some links are cut:
* elbow (9): the 30 % of the upper arm and of the forearm next to the elbow centre; knee (3): 40 % of the thigh
  and of the shank next to the knee centre; belly (5) below, chest (6) above 60 % of the hip → shoulder height.
  The fractions are read off the TinyTouch template's masks (touch-coding.md §1.2, bounding boxes along the limb);
* the head is one link: front vs back of head at the coronal plane through the ear keypoints, top of head /
  forehead (17) vs face (13) at the eye line, mouth/chin (11) a perioral box under the nose, the ear (16) a 6 cm
  box on each side around the ear keypoint, left vs right at the head's midplane;
* midline links (pelvis, waist, chest, neck, head) are split left/right at the robot's sagittal plane.
The robot has no ear or mouth geometry of its own, the chest link carries the backpack (its back is labelled 5/6
like its front: TinyTouch has no back-of-trunk location) and the neck, which TinyTouch does not name, is labelled
mouth/chin (11): it sits right under the chin and is mostly hidden by the head and chest covers.
"""

from __future__ import annotations

import math

from egosim.bodymap import BodyMap, Bound, SurfaceLabel

SIDES = (("l", "L"), ("r", "R"))
FINGERS = tuple(f"{f}_{k}" for f in ("thumb", "index", "middle", "ring", "little") for k in range(4))
#: links that make up each touching limb (the wrist-pitch piece between forearm and palm counts as hand)
LIMB_LINKS: dict[str, tuple[str, ...]] = {
    **{f"{S}H": (f"{s}_hand", f"{s}_wrist_1", *(f"{s}_hand_{f}" for f in FINGERS)) for s, S in SIDES},
    **{f"{S}F": (f"{s}_foot", f"{s}_ankle_2", f"{s}_ankle_1") for s, S in SIDES},
}
#: hand centre and stand-in sphere radius for hand regard: halfway from the wrist to the mean fingertip
HAND_TIPS = ("index_tip", "middle_tip", "ring_tip", "little_tip")
HAND_RADIUS_M = 0.05  # a disc of this radius has the area of the open hand seen palm-on (14 cm x 6 cm)

INF = math.inf
X, Y, Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
NEG = {X: (-1.0, 0.0, 0.0), Y: (0.0, -1.0, 0.0), Z: (0.0, 0.0, -1.0)}

# Landmarks in link frames (metres, zero pose), see the module docstring.
UPPER_ARM_ELBOW_Z = 0.079  # {s}_upper_arm: z points down the arm; shoulder centre at z = -0.080
UPPER_ARM_LENGTH = 0.159
FOREARM_ELBOW_X = 0.037  # r_forearm: x points up the arm (l_forearm: down), elbow at ±0.037, wrist at ∓0.103
FOREARM_LENGTH = 0.143
THIGH_KNEE_Z = -0.146  # {s}_upper_leg: z up; hip centre at z = 0.089
THIGH_LENGTH = 0.235
SHANK_LENGTH = 0.200  # {s}_lower_leg: z up; knee centre at its origin, ankle at z = -0.200
CHEST_HIP_Y, CHEST_SHOULDER_Y = -0.202, 0.093  # chest: x left, y up, z front
HIP_CENTRE_Y = 0.070  # root_link (x back, y right, z up): |y| of the hip centres (at z = -0.120)
PELVIS_SIDE_Z = (-0.080, -0.020)  # root_link: its cover is widest (|y| up to 0.111) between these heights
HEAD_EYE_Y = 0.105  # head: x left, y up, z front; eye centres at x = ±0.034, y = 0.105, z = 0.046
HEAD_MOUTH_Y = 0.055  # 2.3 cm under the nose keypoint (y = 0.078, z = 0.074); the chin is at y ≈ 0.026
HEAD_EAR = (0.072, 0.098, -0.011)  # |x|, y, z of the ear keypoints; the head is ±0.075 wide there
TORSO_1_MIDLINE_X = 0.027  # torso_1's origin sits 2.7 cm right of the midline (its x points left)
NECK_1_MIDLINE_X = 0.014

ELBOW_SHARE, KNEE_SHARE, CHEST_FROM_HIP = 0.30, 0.40, 0.60


def _b(axis: tuple[float, float, float], lower: float = -INF, upper: float = INF) -> Bound:
    return Bound(axis, lower, upper)


def _side_split(body: str, number: str, left_axis: tuple[float, float, float], midline: float = 0.0,
                bounds: tuple[Bound, ...] = ()) -> list[SurfaceLabel]:  # fmt: skip
    """`number` on the robot's left where the coordinate along `left_axis` is ≥ midline, else on its right."""
    return [
        SurfaceLabel(body, f"{number}L", (*bounds, _b(left_axis, lower=midline))),
        SurfaceLabel(body, f"{number}R", bounds),
    ]


def _limb(s: str, S: str) -> list[SurfaceLabel]:
    up_forearm = X if s == "r" else NEG[X]  # the forearm frames are mirrored; everything else is not
    elbow_up = UPPER_ARM_ELBOW_Z - ELBOW_SHARE * UPPER_ARM_LENGTH
    elbow_fore = FOREARM_ELBOW_X - ELBOW_SHARE * FOREARM_LENGTH  # along up_forearm
    knee_thigh = THIGH_KNEE_Z + KNEE_SHARE * THIGH_LENGTH
    knee_shank = -KNEE_SHARE * SHANK_LENGTH
    labels = [SurfaceLabel(f"{s}_shoulder_{k}", f"10{S}") for k in (1, 2, 3)]
    labels += [
        SurfaceLabel(f"{s}_upper_arm", f"9{S}", (_b(Z, lower=elbow_up),)),
        SurfaceLabel(f"{s}_upper_arm", f"10{S}"),
        SurfaceLabel(f"{s}_elbow_1", f"9{S}"),
        SurfaceLabel(f"{s}_forearm", f"9{S}", (_b(up_forearm, lower=elbow_fore),)),
        SurfaceLabel(f"{s}_forearm", f"8{S}"),
    ]
    labels += [SurfaceLabel(link, f"7{S}") for link in LIMB_LINKS[f"{S}H"]]
    labels += [SurfaceLabel(f"{s}_hip_{k}", f"4{S}") for k in (1, 2, 3)]
    labels += [
        SurfaceLabel(f"{s}_upper_leg", f"3{S}", (_b(Z, upper=knee_thigh),)),
        SurfaceLabel(f"{s}_upper_leg", f"4{S}"),
        SurfaceLabel(f"{s}_lower_leg", f"3{S}", (_b(Z, lower=knee_shank),)),
        SurfaceLabel(f"{s}_lower_leg", f"2{S}"),
    ]
    labels += [SurfaceLabel(link, f"1{S}") for link in LIMB_LINKS[f"{S}F"]]
    return labels


def _head() -> list[SurfaceLabel]:
    ear_x, ear_y, ear_z = HEAD_EAR
    back = _b(Z, upper=ear_z)
    ear_box = (_b(Y, ear_y - 0.03, ear_y + 0.03), _b(Z, ear_z - 0.03, ear_z + 0.03))
    above_eyes = _b(Y, lower=HEAD_EYE_Y)
    return [
        SurfaceLabel("head", "16L", (*ear_box, _b(X, lower=ear_x - 0.017))),
        SurfaceLabel("head", "16R", (*ear_box, _b(X, upper=-(ear_x - 0.017)))),
        *_side_split("head", "17B", X, bounds=(back, above_eyes)),
        *_side_split("head", "13B", X, bounds=(back,)),
        *_side_split("head", "17", X, bounds=(above_eyes,)),
        SurfaceLabel("head", "11L", (_b(Y, upper=HEAD_MOUTH_Y), _b(X, 0.0, 0.035))),
        SurfaceLabel("head", "11R", (_b(Y, upper=HEAD_MOUTH_Y), _b(X, -0.035, 0.0))),
        *_side_split("head", "13", X),
    ]


def icub_body_map() -> BodyMap:
    """The body map of pyCub's `full.urdf` (link names as PyBullet and the URDF name them)."""
    belly_top = CHEST_HIP_Y + CHEST_FROM_HIP * (CHEST_SHOULDER_Y - CHEST_HIP_Y)
    # The pelvis cover's sides outside the hip centres, in the lower half of its widest band, are "hip" (4).
    hip_side = _b(Z, upper=sum(PELVIS_SIDE_Z) / 2)
    labels = [
        SurfaceLabel("root_link", "4L", (hip_side, _b(Y, upper=-HIP_CENTRE_Y))),
        SurfaceLabel("root_link", "4R", (hip_side, _b(Y, lower=HIP_CENTRE_Y))),
        *_side_split("root_link", "5", NEG[Y]),
        *_side_split("torso_1", "5", X, TORSO_1_MIDLINE_X),
        *_side_split("torso_2", "5", X),
        *_side_split("chest", "5", X, bounds=(_b(Y, upper=belly_top),)),
        *_side_split("chest", "6", X),
        *_side_split("neck_1", "11", X, NECK_1_MIDLINE_X),
        *_side_split("neck_2", "11", X),
        *_head(),
        *(SurfaceLabel(f"{s}_{part}", f"17{S}") for s, S in SIDES for part in ("eye", "eye_pupil")),
    ]
    for s, S in SIDES:
        labels += _limb(s, S)
    return BodyMap(tuple(labels), dict(LIMB_LINKS))
