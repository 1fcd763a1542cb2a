"""MJCF generator: a MIMo-like infant (primitives, mitten hands and feet) resized to a `BodyCalibration`.

Layout follows MIMo (shared/reference/mimo.md §1): root body `hip` with a free joint, trunk chain
lower_body → upper_body → chest, head on upper_body, arms on the chest, legs on the hip, z up, +x forward,
+y left. Our own choices, made so the calibration is reproduced exactly in the default (all-zero) pose:

* every hinge sits at its body origin, and the BODY_25 sites of joints (shoulder, elbow, wrist, hip, knee,
  ankle) sit there too, so segment lengths are body offsets;
* MidHip is the root origin, hips at ±hip_width/2; Neck (midpoint of the shoulders) sits trunk_length above
  MidHip with the shoulders at ±shoulder_width/2;
* the head joint height is solved so that |Nose − Neck| = neck_to_nose; eyes and ears are ±distance/2 in y;
* heel and toes are placed so that |Ankle − Heel| = heel_height and |Heel − BigToe| = foot_length, and the
  foot's other landmark distances the data shows (`foot_layout`).

Widths and radii come from the calibration's age-typical values; trunk capsules keep MIMo's proportions.
Densities are MIMo's three groups (≈1065 limbs/head/pelvis, ≈920 upper trunk/hands, ≈780–830 feet).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from egosim.keypoints import BODY_25
from egosim.layout import fit_layout

from egosim_mimo import joints as J

if TYPE_CHECKING:
    import mujoco
    from egosim.calibration import BodyCalibration

#: MIMo's 18-month reference numbers (m) our trunk proportions are taken from (relative to MidHip).
MIMO_TRUNK_LENGTH = 0.267  # MidHip → shoulder midpoint
MIMO_SHOULDER_WIDTH = 0.21
MIMO_HIP_WIDTH = 0.102
MIMO_LIMB_SUM = 0.267 + 0.1076 + 0.135 + 0.177  # trunk + upper arm + thigh + shank: the strength scale
DENSITY = {"core": 1065.0, "upper": 920.0, "hand": 920.0, "foot": 830.0, "toes": 780.0, "eye": 1052.0}
SKIN = "0.95 0.78 0.66 1"
SITE_GROUP = 4  # keypoint sites are hidden from the eye cameras (default site groups shown: 0-2)
SENSOR_SITES = ("vestibular",)
#: Fraction of the half shoulder width the clavicle spans, from the sternoclavicular joint to the shoulder
#: keypoint (adult clavicle ≈ 15 cm against a ≈ 19 cm half biacromial breadth; our estimate for infants too).
CLAVICLE_SPAN = 0.8


def f(*values: float) -> str:
    return " ".join(f"{v:.10g}" for v in values)


@dataclass
class BodyModel:
    """The generated MJCF and what the rest of the plugin needs to know about it."""

    xml: str
    keypoint_sites: tuple[str, ...] = tuple(f"kp:{n}" for n in BODY_25)
    joint_names: list[str] = field(default_factory=list)  # hinges in model order
    slaved: dict[str, tuple[str, float]] = field(default_factory=dict)  # slave -> (master, coef)
    touch_spacing: dict[str, float] = field(default_factory=dict)  # body -> sensor spacing (m)
    eye_joints: dict[str, tuple[str, str, str]] = field(default_factory=dict)
    #: joints that refine a pose MIMo's own joints already find (the extended set's girdle and upper trunk): a
    #: cold start holds them at rest first, then frees them
    secondary: tuple[str, ...] = ()

    def compile(self) -> mujoco.MjModel:
        import mujoco

        return mujoco.MjModel.from_xml_string(self.xml)


class _Xml:
    """Tiny indented MJCF writer."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.depth = 0

    def add(self, text: str) -> None:
        self.lines.append("  " * self.depth + text)

    def open(self, text: str) -> None:
        self.add(text)
        self.depth += 1

    def close(self, tag: str) -> None:
        self.depth -= 1
        self.add(f"</{tag}>")

    def text(self) -> str:
        return "\n".join(self.lines) + "\n"


#: MIMo's touch spacings (m) per body kind (shared/reference/mimo.md §3.1).
TOUCH_SPACING = {
    "hip": 0.025, "lower_body": 0.025, "upper_body": 0.030, "chest": 0.030, "head": 0.013, "eye": 1.0,
    "upper_arm": 0.024, "lower_arm": 0.024, "hand": 0.007, "fingers": 0.002,
    "upper_leg": 0.027, "lower_leg": 0.038, "foot": 0.015, "toes": 0.010,
}  # fmt: skip


def face_sites(
    face: dict[str, float], ears: tuple[float, float], default_nose: tuple[float, float]
) -> tuple[tuple[float, float], tuple[float, float]]:
    """(x, z) in the head frame of the nose and of the eyes for a face template: measured from the midpoint of
    the ears (`ears`, x and z), forward along the direction to MIMo's own nose, so the head keeps its
    orientation and only the landmarks' layout becomes this person's."""
    ex, ez = ears
    fx, fz = default_nose[0] - ex, default_nose[1] - ez
    norm = math.hypot(fx, fz)
    fx, fz = fx / norm, fz / norm
    ux, uz = -fz, fx  # up: forward × left
    nose = (ex + face["nose_forward"] * fx, ez + face["nose_forward"] * fz)
    eyes = (ex + face["eye_forward"] * fx + face["eye_up"] * ux, ez + face["eye_forward"] * fz + face["eye_up"] * uz)
    return nose, eyes


def foot_layout(cal: BodyCalibration) -> dict[str, tuple[float, float, float]]:
    """The right foot's landmarks in its body frame (ankle at the origin, x forward, +y medial, z up): MIMo's
    mitten foot (heel behind and below the ankle at heel_height, big toe at foot_length from the heel, both on
    the sole), moved the least that meets the distances this person's data shows (`cal.foot`, egosim.layout)."""
    hh, fl, fw = cal.heel_height, cal.foot_length, cal.foot_width
    heel_x = 0.35 * hh
    heel_z = math.sqrt(hh**2 - heel_x**2)
    big_y = 0.25 * fw
    default = {
        "Ankle": (0.0, 0.0, 0.0),
        "Heel": (-heel_x, 0.0, -heel_z),
        "BigToe": (-heel_x + math.sqrt(fl**2 - big_y**2), big_y, -heel_z),
        "SmallToe": (-heel_x + 0.85 * fl, -0.3 * fw, -heel_z),
    }
    if not cal.foot:
        return default
    measured = {tuple(pair.split("-")): d for pair, d in cal.foot.items()}
    fitted = fit_layout(default, measured, fixed=("Ankle",))
    return {name: (float(p[0]), float(p[1]), float(p[2])) for name, p in fitted.items()}


def build_model(
    cal: BodyCalibration,
    *,
    floor_height: float | None = None,
    offscreen: tuple[int, int] = (640, 480),
    fovy_deg: float = 60.0,
    neck_above_shoulders: float = 0.0,
    joint_set: str = "extended",
    body_mass_kg: float | None = None,
    world: tuple[str, str] | None = None,
) -> BodyModel:
    """The MJCF of an infant with `cal`'s sizes; `floor_height` adds a floor plane at that z; `joint_set` is
    "extended" (MIMo's joints, the upper trunk freed from the lower and a shoulder girdle) or "mimo"
    (`joints.joint_set`).

    `neck_above_shoulders` (m) puts the Neck site that far above the shoulder line (trackers differ: OpenPose's
    Neck is near the shoulder midpoint, marker sets put it at C7); |MidHip − Neck| stays `trunk_length`.
    `world`: the (asset, worldbody) MJCF of the scene the eyes see (`egosim.world.mjcf_fragments`); with one,
    the floor plane still collides but is not drawn (the world draws the mattress).
    """
    neck_lift = neck_above_shoulders
    specs = J.joint_set(joint_set)
    by_body = _by_body(specs)
    L = cal.trunk_length - neck_lift  # MidHip to the shoulder line
    s_h = L / MIMO_TRUNK_LENGTH  # trunk height scale
    s_w = cal.shoulder_width / MIMO_SHOULDER_WIDTH
    s_hip = cal.hip_width / MIMO_HIP_WIDTH
    s_r = math.sqrt(s_h * s_w)  # trunk depth scale
    r_head = cal.head_radius
    sw2, hw2 = cal.shoulder_width / 2, cal.hip_width / 2
    strength = ((L + cal.upper_arm + cal.thigh + cal.shank) / MIMO_LIMB_SUM) ** 3

    # Trunk capsules (axis along y): keep clear of the hanging arms and of the thighs.
    arm_clear = max(sw2 - cal.upper_arm_radius - 0.004, 0.3 * sw2)

    def trunk_capsule(radius: float, half: float, scale_w: float) -> tuple[float, float]:
        r = radius * s_r
        hl = min(half * scale_w, max(arm_clear - r, 0.001))
        return min(r, arm_clear * 0.9), hl

    z_lower, z_upper, z_chest = 0.311 * L, 0.652 * L, 0.989 * L
    z_shoulders = L - z_chest
    z_neck_site = z_shoulders + neck_lift

    # Head: MIMo's face on a head of the calibration's radius, or this person's face template (egosim.face).
    nose_x = min(0.932 * r_head, 0.95 * cal.neck_to_nose)
    nose_z = 0.592 * r_head
    head_centre = (0.136 * r_head, 0.0, r_head)
    eye_r = 0.153 * r_head
    eye_y = cal.eye_distance / 2
    eye_z = head_centre[2] - 0.083 * r_head
    eye_x = head_centre[0] + math.sqrt(
        max((0.886 * r_head) ** 2 - eye_y**2 - (0.083 * r_head) ** 2, (0.3 * r_head) ** 2)
    )
    ear = (head_centre[0] - 0.126 * r_head, cal.ear_distance / 2, 0.782 * r_head)
    if cal.face:
        (nose_x, nose_z), (eye_x, eye_z) = face_sites(cal.face, (ear[0], ear[2]), (nose_x, nose_z))
        nose_x = min(nose_x, 0.95 * cal.neck_to_nose)
    # the neck-joint height h (above the Neck site) for |Nose - Neck| = neck_to_nose
    h = math.sqrt(max(cal.neck_to_nose**2 - nose_x**2, 0.0)) - nose_z

    # Foot: the landmarks' layout (foot_layout), the sole under the lowest of them, the ball 70% of the way
    # from the heel to the big toe.
    feet = foot_layout(cal)
    heel, big = feet["Heel"], feet["BigToe"]
    heel_x = -heel[0]
    heel_z = -min(feet[n][2] for n in ("Heel", "BigToe", "SmallToe"))  # ankle height above the sole
    sole_t = min(0.6 * heel_z, 0.35 * cal.foot_width)
    toe_reach = math.dist(heel, big)
    ball_x = -heel_x + 0.7 * toe_reach
    toes_origin = (ball_x, 0.0, -heel_z + sole_t / 2)

    x = _Xml()
    x.open('<mujoco model="egosim_mimo">')
    x.add('<compiler angle="degree" autolimits="true"/>')
    x.add('<option timestep="0.005" integrator="implicitfast" cone="elliptic" impratio="1"/>')
    x.add('<size memory="16M"/>')
    x.open("<visual>")
    x.add(f'<global offwidth="{offscreen[0]}" offheight="{offscreen[1]}"/>')
    x.add('<quality shadowsize="0" offsamples="0"/>')  # software GL: no shadow maps, no multisampling
    x.close("visual")
    x.open("<default>")
    x.add('<joint limited="true" solreflimit="0.02 1" solimplimit="0.98 0.99 0.001 0.5 1"/>')
    x.add(f'<geom condim="3" friction="1 0.005 0.0002" solimp="0.95 0.99 0.001 0.5 1" solref="0.005 1" rgba="{SKIN}"/>')
    x.add(f'<site size="0.004" group="{SITE_GROUP}" rgba="1 0 0 1"/>')
    x.close("default")
    x.open("<asset>")
    x.add(
        '<texture name="grid" type="2d" builtin="checker" rgb1="0.55 0.6 0.7" rgb2="0.85 0.85 0.8" width="256" height="256"/>'
    )
    x.add('<material name="floor" texture="grid" texrepeat="8 8"/>')
    x.add(
        '<texture name="sky" type="skybox" builtin="gradient" rgb1="0.75 0.85 0.95" rgb2="0.95 0.95 0.9" width="64" height="64"/>'
    )
    if world is not None and world[0]:
        x.add(world[0])
    x.close("asset")
    x.open("<worldbody>")
    x.add('<light name="top" pos="0 0 3" dir="0 0 -1" directional="true" castshadow="false" diffuse="0.7 0.7 0.7"/>')
    if floor_height is not None:
        x.add(
            f'<geom name="floor" type="plane" size="5 5 0.1" pos="0 0 {floor_height:.10g}" material="floor" rgba="1 1 1 1"'
            + (' group="3"/>' if world is not None and world[1] else "/>")
        )
    if world is not None and world[1]:
        x.add(world[1])

    x.open('<body name="hip" pos="0 0 0.5">')
    x.add('<freejoint name="root"/>')
    x.add('<site name="kp:MidHip"/>')
    r, hl = trunk_capsule(0.048, 0.043, s_hip)
    capsule_y(x, "lb", r, hl, (-0.002 * s_r, 0, 0.012 * s_h), DENSITY["core"])

    x.open(f'<body name="lower_body" pos="0 0 {z_lower:.10g}">')
    hinges(x, by_body["lower_body"], "")
    r, hl = trunk_capsule(0.053, 0.035, s_hip)
    capsule_y(x, "cb", r, hl, (0.005 * s_r, 0, 0.075 * s_h - z_lower), DENSITY["core"])

    x.open(f'<body name="upper_body" pos="0 0 {z_upper - z_lower:.10g}">')
    hinges(x, by_body["upper_body"], "")
    r, hl = trunk_capsule(0.052, 0.035, s_w)
    capsule_y(x, "ub1", r, hl, (0.007 * s_r, 0, 0.142 * s_h - z_upper), DENSITY["upper"])
    r, hl = trunk_capsule(0.048, 0.039, s_w)
    capsule_y(x, "ub2", r, hl, (0.004 * s_r, 0, 0.204 * s_h - z_upper), DENSITY["upper"])

    # Head (child of upper_body, as in MIMo).
    x.open(f'<body name="head" pos="0 0 {cal.trunk_length + h - z_upper:.10g}">')
    hinges(x, by_body["head"], "")
    x.add(f'<geom name="head" type="sphere" size="{r_head:.10g}" pos="{f(*head_centre)}" density="{DENSITY["core"]}"/>')
    x.add(f'<site name="vestibular" pos="{f(*head_centre)}" size="0.005"/>')
    x.add(f'<site name="kp:Nose" pos="{f(nose_x, 0, nose_z)}"/>')
    for side, sy in (("R", -1), ("L", 1)):
        x.add(f'<site name="kp:{side}Eye" pos="{f(eye_x, sy * eye_y, eye_z)}"/>')
        x.add(f'<site name="kp:{side}Ear" pos="{f(ear[0], sy * ear[1], ear[2])}"/>')
    for side, sy in (("R", -1), ("L", 1)):
        name = "right_eye" if side == "R" else "left_eye"
        x.open(f'<body name="{name}" pos="{f(eye_x, sy * eye_y, eye_z)}">')
        hinges(x, by_body["eye"], side)
        x.add(
            f'<geom name="{name}" type="sphere" size="{eye_r:.10g}" density="{DENSITY["eye"]}" rgba="0.95 0.95 0.95 1"/>'
        )
        x.add(
            f'<camera name="eye_{"right" if side == "R" else "left"}" pos="{eye_r:.10g} 0 0" '
            f'xyaxes="0 -1 0 0 0 1" fovy="{fovy_deg:.10g}"/>'
        )
        x.close("body")
    x.close("body")  # head

    x.open(f'<body name="chest" pos="0 0 {z_chest - z_upper:.10g}">')
    hinges(x, by_body["chest"], "")
    r, hl = trunk_capsule(0.041, 0.047, s_w)
    capsule_y(x, "ub3", r, hl, (0, 0, 0.264 * s_h - z_chest), DENSITY["upper"])
    x.add(f'<site name="kp:Neck" pos="0 0 {z_neck_site:.10g}"/>')
    for side, sy in (("R", -1), ("L", 1)):
        arm(x, cal, side, (0.0, sy * sw2, z_shoulders), by_body)
    x.close("body")  # chest
    x.close("body")  # upper_body
    x.close("body")  # lower_body

    for side, sy in (("R", -1), ("L", 1)):
        leg(x, cal, side, (0.0, sy * hw2, 0.0), by_body, feet, heel_x, heel_z, sole_t, toes_origin, toe_reach)
    x.close("body")  # hip
    x.close("worldbody")

    x.open("<contact>")
    for a, b in CONTACT_EXCLUDES:
        x.add(f'<exclude body1="{a}" body2="{b}"/>')
    x.close("contact")

    slaved = {J.side_name(s, ""): (f"robot:{s.master}", s.coef) for s in specs if s.master}
    x.open("<equality>")
    for slave, (master, coef) in slaved.items():
        x.add(f'<joint joint1="{slave}" joint2="{master}" polycoef="0 {coef:g} 0 0 0" solref="0.01 1"/>')
    x.close("equality")

    x.open("<actuator>")
    for spec, side in J.expanded(specs):
        if spec.gear and not spec.master:
            name = J.side_name(spec, side)
            x.add(
                f'<motor name="act:{name[6:]}" joint="{name}" gear="{spec.gear * strength:.10g}" '
                f'ctrlrange="{f(*spec.ctrlrange)}"/>'
            )
    x.close("actuator")
    x.open("<sensor>")
    x.add('<accelerometer name="vestibular:acc" site="vestibular"/>')
    x.add('<gyro name="vestibular:gyro" site="vestibular"/>')
    x.close("sensor")
    x.close("mujoco")

    names = [J.side_name(s, side) for s, side in J.expanded(specs)]
    xml = with_segment_masses(x.text(), cal, body_mass_kg)
    eye_joints = {
        side: tuple(
            f"robot:{'right' if side == 'R' else 'left'}_{n}"
            for n in ("eye_horizontal", "eye_vertical", "eye_torsional")
        )
        for side in ("R", "L")
    }
    spacing = {}
    for body in BODY_NAMES:
        kind = body.removeprefix("right_").removeprefix("left_")
        spacing[body] = TOUCH_SPACING[kind]
    mimo = {J.side_name(sp, sd) for sp, sd in J.expanded(J.ALL_SPECS) if not sp.master}
    secondary = tuple(n for n in names if n not in mimo and n not in slaved)
    return BodyModel(
        xml=xml, joint_names=names, slaved=slaved, touch_spacing=spacing, eye_joints=eye_joints,
        secondary=secondary,
    )  # fmt: skip


def hinges(
    x: _Xml, specs: tuple[J.JointSpec, ...], side: str, pivots: dict[str, tuple[float, float, float]] | None = None
) -> None:
    """Hinges at the body origin, or at `pivots[name]` (body frame) for those named there."""
    for spec in specs:
        axis = J.mirrored_axis(spec.axis) if side == "L" else spec.axis
        at = (pivots or {}).get(spec.name)
        pos = f' pos="{f(*at)}"' if at is not None else ""
        n = math.sqrt(sum(a * a for a in axis))
        lo, hi = spec.range_deg
        ref = min(max(spec.springref_deg, lo), hi)
        x.add(
            f'<joint name="{J.side_name(spec, side)}" type="hinge"{pos} axis="{f(*(a / n for a in axis))}" '
            f'range="{f(lo, hi)}" stiffness="{spec.stiffness:g}" damping="{spec.damping:g}" '
            f'springref="{ref:g}" armature="{spec.armature:g}"/>'
        )


def capsule_y(x: _Xml, name: str, radius: float, half: float, pos: tuple[float, float, float], density: float) -> None:
    """A capsule whose axis runs left-right (MIMo's torso capsules)."""
    x.add(
        f'<geom name="{name}" type="capsule" size="{radius:.10g} {half:.10g}" pos="{f(*pos)}" '
        f'euler="90 0 0" density="{density:g}"/>'
    )


def _by_body(specs) -> dict[str, tuple]:
    """Joint specs grouped by the body that carries them, in table order."""
    grouped: dict[str, list] = {}
    for spec in specs:
        grouped.setdefault(spec.body, []).append(spec)
    return {body: tuple(items) for body, items in grouped.items()}


def clavicle_pivot(cal: BodyCalibration, side: str) -> tuple[float, float, float]:
    """Where the shoulder girdle pivots (the sternoclavicular joint), in the upper arm's frame: CLAVICLE_SPAN of
    the half shoulder width towards the midline from the shoulder (the arm frame's y is mirrored)."""
    span = CLAVICLE_SPAN * cal.shoulder_width / 2
    return (0.0, -span if side == "R" else span, 0.0)


def arm(x: _Xml, cal: BodyCalibration, side: str, pos: tuple[float, float, float], spec: dict[str, tuple]) -> None:
    """Upper arm (frame turned 180° about x, so +z runs down the arm), forearm, hand and mitten fingers; the
    girdle's hinges (if `spec` has them) pivot at the clavicle's medial end."""
    p = "right_" if side == "R" else "left_"
    ua, fa, lh, wh = cal.upper_arm, cal.forearm, cal.hand_length, cal.hand_width
    ru, rf = cal.upper_arm_radius, cal.forearm_radius
    pivot = clavicle_pivot(cal, side)
    x.open(f'<body name="{p}upper_arm" pos="{f(*pos)}" quat="0 1 0 0">')
    x.add(f'<site name="kp:{side}Shoulder"/>')
    hinges(x, spec["upper_arm"], side, {g.name: pivot for g in J.GIRDLE})
    x.add(
        f'<geom name="{p}uarm" type="capsule" size="{ru:.10g}" fromto="0 0 {0.3 * ru:.10g} 0 0 {ua - 0.3 * ru:.10g}" density="{DENSITY["core"]}"/>'
    )
    x.open(f'<body name="{p}lower_arm" pos="0 0 {ua:.10g}">')
    x.add(f'<site name="kp:{side}Elbow"/>')
    hinges(x, spec["lower_arm"], side)
    x.add(
        f'<geom name="{p}larm" type="capsule" size="{rf:.10g}" fromto="0 0 {0.3 * rf:.10g} 0 0 {fa - 0.5 * rf:.10g}" density="{DENSITY["core"]}"/>'
    )
    x.open(f'<body name="{p}hand" pos="0 0 {fa:.10g}">')
    x.add(f'<site name="kp:{side}Wrist"/>')
    hinges(x, spec["hand"], side)
    thick = 0.217 * wh
    x.add(
        f'<geom name="{p}palm" type="box" size="{f(0.5 * wh, thick, 0.225 * lh)}" pos="0 0 {0.225 * lh:.10g}" density="{DENSITY["hand"]}"/>'
    )
    x.open(f'<body name="{p}fingers" pos="0 0 {0.45 * lh:.10g}">')
    hinges(x, spec["fingers"], side)
    x.add(
        f'<geom name="{p}mitten" type="box" size="{f(0.45 * wh, thick, 0.2 * lh)}" pos="0 0 {0.2 * lh:.10g}" density="{DENSITY["hand"]}"/>'
    )
    x.add(
        f'<geom name="{p}tip" type="cylinder" size="{thick:.10g} {0.45 * wh:.10g}" pos="0 0 {0.4 * lh:.10g}" '
        f'euler="0 90 0" density="{DENSITY["hand"]}"/>'
    )
    x.close("body")
    x.close("body")
    x.close("body")
    x.close("body")


def leg(
    x: _Xml,
    cal: BodyCalibration,
    side: str,
    pos: tuple[float, float, float],
    spec: dict[str, tuple],
    feet: dict[str, tuple[float, float, float]],
    heel_x: float,
    heel_z: float,
    sole_t: float,
    toes_origin: tuple[float, float, float],
    toe_reach: float,
) -> None:
    """Thigh, shank, mitten foot (sole box) and toes, with heel and toe keypoint sites (`feet`: the right
    foot's landmarks, mirrored for the left)."""
    p = "right_" if side == "R" else "left_"
    medial = 1.0 if side == "R" else -1.0  # +y is medial for the right foot

    def mirrored(name: str) -> tuple[float, float, float]:
        px, py, pz = feet[name]
        return (px, medial * py + 0.0, pz)  # + 0.0: no "-0" in the MJCF

    th, sh, fw = cal.thigh, cal.shank, cal.foot_width
    rt, rs = cal.thigh_radius, cal.shank_radius
    x.open(f'<body name="{p}upper_leg" pos="{f(*pos)}">')
    x.add(f'<site name="kp:{side}Hip"/>')
    hinges(x, spec["upper_leg"], side)
    x.add(
        f'<geom name="{p}thigh" type="capsule" size="{rt:.10g}" fromto="0 0 {-0.3 * rt:.10g} 0 0 {-(th - 0.5 * rt):.10g}" density="{DENSITY["core"]}"/>'
    )
    x.open(f'<body name="{p}lower_leg" pos="0 0 {-th:.10g}">')
    x.add(f'<site name="kp:{side}Knee"/>')
    hinges(x, spec["lower_leg"], side)
    x.add(
        f'<geom name="{p}shank" type="capsule" size="{rs:.10g}" fromto="0 0 {-0.2 * rs:.10g} 0 0 {-0.6 * sh:.10g}" density="{DENSITY["core"]}"/>'
    )
    ra = 0.7 * rs
    x.add(
        f'<geom name="{p}ankle" type="capsule" size="{ra:.10g}" fromto="0 0 {-0.55 * sh:.10g} 0 0 {-sh + max(ra - 0.5 * heel_z, 0.0):.10g}" '
        f'density="{DENSITY["core"]}"/>'
    )
    x.open(f'<body name="{p}foot" pos="0 0 {-sh:.10g}">')
    x.add(f'<site name="kp:{side}Ankle"/>')
    hinges(x, spec["foot"], side)
    ball_x = toes_origin[0]
    x.add(
        f'<geom name="{p}sole" type="box" size="{f((ball_x + heel_x) / 2, fw / 2, sole_t / 2)}" '
        f'pos="{f((ball_x - heel_x) / 2, 0, -heel_z + sole_t / 2)}" density="{DENSITY["foot"]}" friction="2 0.005 0.0002"/>'
    )
    x.add(f'<site name="kp:{side}Heel" pos="{f(*mirrored("Heel"))}"/>')
    x.open(f'<body name="{p}toes" pos="{f(*toes_origin)}">')
    hinges(x, spec["toes"], side)
    toe_len = -heel_x + 1.1 * toe_reach - ball_x
    x.add(
        f'<geom name="{p}toes" type="box" size="{f(toe_len / 2, fw / 2, 0.4 * sole_t)}" pos="{f(toe_len / 2, 0, -0.1 * sole_t)}" '
        f'density="{DENSITY["toes"]}" friction="2 0.005 0.0002"/>'
    )
    for name in ("BigToe", "SmallToe"):
        pt = mirrored(name)
        x.add(f'<site name="kp:{side}{name}" pos="{f(*(pt[i] - toes_origin[i] for i in range(3)))}"/>')
    x.close("body")
    x.close("body")
    x.close("body")
    x.close("body")


BODY_NAMES: tuple[str, ...] = (
    "hip", "lower_body", "upper_body", "head", "right_eye", "left_eye", "chest",
    *(f"{p}{b}" for p in ("right_", "left_") for b in ("upper_arm", "lower_arm", "hand", "fingers")),
    *(f"{p}{b}" for p in ("right_", "left_") for b in ("upper_leg", "lower_leg", "foot", "toes")),
)  # fmt: skip

#: Neighbouring trunk parts overlap by design (as in MIMo); their contacts are not touch.
CONTACT_EXCLUDES: tuple[tuple[str, str], ...] = (
    ("hip", "upper_body"), ("hip", "chest"), ("lower_body", "chest"), ("head", "chest"),
    ("right_eye", "upper_body"), ("left_eye", "upper_body"), ("right_eye", "chest"), ("left_eye", "chest"),
    ("right_upper_leg", "lower_body"), ("left_upper_leg", "lower_body"),
    ("right_upper_arm", "upper_body"), ("left_upper_arm", "upper_body"),
)  # fmt: skip


#: Which infant segment (egosim.anthropometry.SEGMENT_FRACTIONS, "trunk" the rest) each body belongs to.
SEGMENT_OF_BODY: dict[str, str] = {
    "hip": "trunk", "lower_body": "trunk", "upper_body": "trunk", "chest": "trunk",
    "head": "head", "right_eye": "head", "left_eye": "head",
    **{f"{p}{b}": seg for p in ("right_", "left_") for b, seg in (
        ("upper_arm", "upper_arm"), ("lower_arm", "forearm"), ("hand", "hand"), ("fingers", "hand"),
        ("upper_leg", "thigh"), ("lower_leg", "shank"), ("foot", "foot"), ("toes", "foot"))},
}  # fmt: skip


def target_mass_kg(cal: BodyCalibration, body_mass_kg: float | None = None) -> float:
    """The body's mass: `body_mass_kg` when given (a measured weight), else the WHO median weight for the
    calibration's age (egosim.anthropometry) × its size factor cubed (a body measured larger than typical for its
    age is heavier by its volume)."""
    from egosim import anthropometry as anthro

    if body_mass_kg is not None:
        return float(body_mass_kg)
    age = min(max(float(cal.age_months), anthro.MIN_AGE), anthro.MAX_AGE)
    return anthro.who_weight_kg(age) * float(cal.size_factor) ** 3


def with_segment_masses(xml: str, cal: BodyCalibration, body_mass_kg: float | None = None) -> str:
    """The MJCF with each segment's geom densities scaled (one factor per segment, so MIMo's density ratios within
    a segment stay) until the segment weighs its infant fraction (`segment_fractions` for age) of
    `target_mass_kg`; inertias follow from the geoms, as in MIMo."""
    import mujoco
    from egosim import anthropometry as anthro

    m = mujoco.MjModel.from_xml_string(xml)
    age = min(max(float(cal.age_months), anthro.MIN_AGE), anthro.MAX_AGE)
    fractions = anthro.segment_fractions(age)
    total = target_mass_kg(cal, body_mass_kg)
    sides = {seg: 1 if seg in ("head", "trunk") else 2 for seg in fractions}
    current: dict[str, float] = {}
    for b in range(1, m.nbody):
        seg = SEGMENT_OF_BODY[m.body(b).name]
        current[seg] = current.get(seg, 0.0) + float(m.body_mass[b])
    factor = {seg: fractions[seg] * sides[seg] * total / current[seg] for seg in current}
    body_of_geom = {m.geom(g).name: m.body(int(m.geom_bodyid[g])).name for g in range(m.ngeom) if m.geom(g).name}

    def scaled(match: re.Match[str]) -> str:
        line = match.group(0)
        name = re.search(r'name="([^"]+)"', line)
        body = body_of_geom.get(name.group(1)) if name else None
        if body is None:
            return line
        k = factor[SEGMENT_OF_BODY[body]]
        return re.sub(r'density="([^"]+)"', lambda d: f'density="{float(d.group(1)) * k:.10g}"', line)

    return re.sub(r"<geom [^>]*density=\"[^\"]+\"[^>]*/>", scaled, xml)
