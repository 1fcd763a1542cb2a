"""Anatomical tables of the EMFANT-style infant: segments, the 41 DoF with infant ROM, couplings, body density.

Sources (facts only; docs/embodiments/emfant.md discusses each choice):
- Segment/DoF layout: EMFANT's counts (17 segments, 37 DoF; Kanazawa et al. 2023, via shared/reference/emfant.md
  §1.2) with the per-level split of the EMFANT-sized benchmark model there (§3.2), plus a tibial rotation at each
  knee and an inversion at each ankle (#11: real captures turn and roll the foot out of the knee's plane);
  segment and DoF names are ours.
- ROM: MIMo's joint table (trieschlab/MIMo, mimo.md §1.3) for the magnitudes it has; newborn flexion contractures
  of hip and knee and the large newborn ankle dorsiflexion from Waugh et al. 1983 (Phys Ther 63:1616), Forero et al.
  1989 (J Pediatr Orthop 9:391) and Broughton et al. 1993 (J Pediatr Orthop 13:263) as recalled magnitudes
  (not re-read for this release; see the docs). Adult-normative ends where no infant value was found.
- Couplings: lumbar rhythm of MyoTorso (myo-sim 0.2.3; Walia 2025), scapulohumeral rhythm 0.43°/° of Braman et al.
  2009 (J Shoulder Elbow Surg 18:960), same-side cervical coupling direction of Cook et al. 2006 (JMPT 29:570).
- Densities: MIMo's three density groups (mimo.md §1.2); total mass: WHO Child Growth Standards (2006) median
  weight-for-age, boys and girls averaged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SIDES = ("r", "l")

#: The 17 rigid segments: (name, parent). Side-specific ones get an "r_"/"l_" prefix.
AXIAL_SEGMENTS: tuple[tuple[str, str], ...] = (
    ("pelvis", "world"),
    ("abdomen", "pelvis"),
    ("thorax", "abdomen"),
    ("neck", "thorax"),
    ("head", "neck"),
)
LIMB_SEGMENTS: tuple[tuple[str, str], ...] = (
    ("upper_arm", "thorax"),
    ("forearm", "upper_arm"),
    ("hand", "forearm"),
    ("thigh", "pelvis"),
    ("shank", "thigh"),
    ("foot", "shank"),
)


def segment_names() -> list[str]:
    names = [n for n, _ in AXIAL_SEGMENTS]
    for side in SIDES:
        names += [f"{side}_{n}" for n, _ in LIMB_SEGMENTS]
    return names


@dataclass(frozen=True)
class JointSpec:
    """One hinge. `axis` is in the body frame for the right side (left side mirrored); positive = the named motion."""

    name: str
    body: str
    axis: tuple[float, float, float]
    range_deg: tuple[float, float]
    source: str
    #: joint position in the body frame is given by the geometry (e.g. the girdle pivot); None = body origin
    pivot: str | None = None


def _age_ramp(age_months: float, newborn: float, later: float, months: float) -> float:
    """Linear change from the newborn value to the later one over `months` (newborn contractures resolve)."""
    f = min(1.0, max(0.0, age_months / months))
    return newborn + (later - newborn) * f


def axial_joints(age_months: float) -> list[JointSpec]:
    del age_months  # no infant-specific trunk/neck data found; MIMo's (toddler) ranges are used at every age
    return [
        JointSpec(
            "lumbar_flexion", "abdomen", (0, 1, 0), (-25, 30.5), "MIMo hip_bend1 (extension widened, infant spine)"
        ),
        JointSpec("lumbar_lateral_bending", "abdomen", (-1, 0, 0), (-14, 14), "MIMo hip_lean1 ±14"),
        JointSpec("lumbar_rotation", "abdomen", (0, 0, 1), (-36, 36), "MIMo hip_rot1 + hip_rot2 (±18 each)"),
        JointSpec("thoracic_flexion", "thorax", (0, 1, 0), (-32, 39), "coupled: 1.25 × lumbar_flexion"),
        JointSpec("thoracic_lateral_bending", "thorax", (-1, 0, 0), (-15, 15), "coupled: 1.03 × lumbar bending"),
        JointSpec("lower_neck_flexion", "neck", (0, 1, 0), (-35, 40), "MIMo head_tilt −70..81, split over 2 levels"),
        JointSpec("lower_neck_lateral_bending", "neck", (-1, 0, 0), (-35, 35), "MIMo head_tilt_side ±70, split"),
        JointSpec("lower_neck_rotation", "neck", (0, 0, 1), (-18, 18), "coupled: 0.5 × lower neck bending"),
        JointSpec("head_flexion", "head", (0, 1, 0), (-35, 41), "MIMo head_tilt −70..81, split over 2 levels"),
        JointSpec("head_lateral_bending", "head", (-1, 0, 0), (-35, 35), "MIMo head_tilt_side ±70, split"),
        JointSpec("head_rotation", "head", (0, 0, 1), (-95, 95), "MIMo head_swivel ±111 minus the lower neck's"),
    ]


def limb_joints(side: str, age_months: float) -> list[JointSpec]:
    """Per-side hinges; axes for the right side (mirrored for the left in `mirror_axis`)."""
    hip_ext = _age_ramp(age_months, 10.0, -20.0, 4.0)  # newborn hip flexion contracture (~30°, relaxed to 10°)
    knee_ext = _age_ramp(age_months, 15.0, -5.0, 4.0)  # newborn knee flexion contracture (~15–20°)
    dorsi = _age_ramp(age_months, 60.0, 35.0, 24.0)  # newborn dorsiflexion ~60°, toddler ~32° (MIMo foot1)
    s = f"{side}_"
    return [
        JointSpec(s + "girdle_elevation", s + "upper_arm", (-1, 0, 0), (-18, 54),
                  "coupled: 0.43 × shoulder_abduction (Braman 2009)", pivot="sternoclavicular"),
        JointSpec(s + "shoulder_flexion", s + "upper_arm", (0, -1, 0), (-50, 170), "adult-normative ends, narrowed"),
        JointSpec(s + "shoulder_abduction", s + "upper_arm", (-1, 0, 0), (-40, 125),
                  "glenohumeral share of ~180° elevation (2.3:1 rhythm)"),
        JointSpec(s + "shoulder_rotation", s + "upper_arm", (0, 0, 1), (-95, 70), "MIMo shoulder_rotation −99..67"),
        JointSpec(s + "elbow_flexion", s + "forearm", (0, -1, 0), (-5, 146), "MIMo elbow −146..5"),
        JointSpec(s + "forearm_pronation", s + "forearm", (0, 0, 1), (-90, 90), "MIMo hand1 ±90"),
        JointSpec(s + "wrist_flexion", s + "hand", (1, 0, 0), (-85, 85), "MIMo hand2 −92..86"),
        JointSpec(s + "wrist_ulnar_deviation", s + "hand", (0, 1, 0), (-50, 48), "MIMo hand3 −53..48"),
        JointSpec(s + "hip_flexion", s + "thigh", (0, -1, 0), (hip_ext, 135),
                  "MIMo hip1 −133..20; newborn extension limit (Waugh 1983, Forero 1989)"),
        JointSpec(s + "hip_abduction", s + "thigh", (-1, 0, 0), (-20, 70), "MIMo hip2; newborn abduction is large"),
        JointSpec(s + "hip_rotation", s + "thigh", (0, 0, 1), (-60, 45), "MIMo hip3 −32..41; infants rotate out more"),
        JointSpec(s + "knee_flexion", s + "shank", (0, 1, 0), (knee_ext, 150),
                  "MIMo knee −145..4; newborn extension deficit (Waugh 1983, Broughton 1993)"),
        JointSpec(s + "knee_rotation", s + "shank", (0, 0, 1), (-30, 30),
                  "tibial rotation, internal +; ~30° each way at 90° flexion (adult, recalled), any flexion here"),
        JointSpec(s + "ankle_dorsiflexion", s + "foot", (0, -1, 0), (-50, dorsi),
                  "MIMo foot1 −63..32; newborn dorsiflexion ~60° (Waugh 1983)"),
        JointSpec(s + "ankle_inversion", s + "foot", (1, 0, 0), (-33, 31),
                  "MIMo foot2 −33..31 (subtalar: the sole turned in +; #11, feet rolled in real captures)"),
    ]  # fmt: skip


def all_joints(age_months: float) -> list[JointSpec]:
    joints = axial_joints(age_months)
    for side in SIDES:
        joints += limb_joints(side, age_months)
    return joints


def mirror_axis(axis: tuple[float, float, float], side: str) -> tuple[float, float, float]:
    """The left side is the right mirrored in y; a rotation axis (pseudovector) then maps (x, y, z) -> (-x, y, -z)."""
    if side == "l":
        return (-axis[0], axis[1], -axis[2])
    return axis


@dataclass(frozen=True)
class Coupling:
    """dependent = coef × master (relative to the reference pose), a MuJoCo `<equality><joint>` constraint."""

    dependent: str
    master: str
    coef: float
    source: str


def couplings(rhythms: bool = True) -> list[Coupling]:
    """The joint couplings: the neck's always; with `rhythms`, also the thorax following the lumbar spine
    (MyoTorso's lumbar rhythm) and each girdle following its shoulder's abduction (scapulohumeral rhythm).
    The rhythms are how people move on average; a particular person's keypoints show their own (shrugging,
    bending the thorax alone), so the retargeting frees them by default (#11)."""
    lumbar_fe = (0.255 + 0.231) / (0.204 + 0.185)  # upper (L1/2+L2/3) vs lower (L3/4+L4/5) level fractions
    lumbar_lb = (0.2501 + 0.188) / (0.1811 + 0.2453)
    out = [
        Coupling("lower_neck_rotation", "lower_neck_lateral_bending", 0.5,
                 "same-side direction: Cook et al. 2006; magnitude 0.5 is our assumption"),
    ]  # fmt: skip
    if not rhythms:
        return out
    out += [
        Coupling("thoracic_flexion", "lumbar_flexion", round(lumbar_fe, 3), "MyoTorso lumbar rhythm, flexion"),
        Coupling("thoracic_lateral_bending", "lumbar_lateral_bending", round(lumbar_lb, 3),
                 "MyoTorso lumbar rhythm, lateral bending"),
    ]  # fmt: skip
    for side in SIDES:
        out.append(
            Coupling(f"{side}_girdle_elevation", f"{side}_shoulder_abduction", 0.43,
                     "scapulohumeral rhythm 0.43°/° raising (Braman et al. 2009)")
        )  # fmt: skip
    return out


#: Geom density groups (kg/m³) as in MIMo: head, pelvis, limbs ~1065; upper trunk and hands ~920; feet ~830.
DENSITY = {
    "pelvis": 1067.0, "abdomen": 1067.0, "thorax": 920.0, "neck": 1067.0, "head": 1067.0,
    "upper_arm": 1066.0, "forearm": 1065.0, "hand": 923.0, "thigh": 1067.0, "shank": 998.0, "foot": 836.0,
}  # fmt: skip

#: WHO Child Growth Standards median weight-for-age (kg), boys and girls averaged.
WHO_AGE_MONTHS = np.array([0.0, 1.0, 3.0, 6.0, 12.0, 18.0, 24.0])
WHO_WEIGHT_KG = np.array([3.25, 4.35, 6.1, 7.6, 9.25, 10.55, 11.85])


def median_weight_kg(age_months: float) -> float:
    return float(np.interp(age_months, WHO_AGE_MONTHS, WHO_WEIGHT_KG))


#: Armature (kg·m²) per joint group, as in MIMo (reflected rotor inertia; stabilises light distal segments).
ARMATURE = {"lumbar": 0.01, "thoracic": 0.01, "neck": 0.005, "head": 0.005, "girdle": 0.004, "shoulder": 0.004,
            "elbow": 0.002, "forearm": 0.001, "wrist": 0.001, "hip": 0.005, "knee": 0.003, "ankle": 0.003}  # fmt: skip


def armature_for(joint: str) -> float:
    base = joint[2:] if joint[:2] in ("r_", "l_") else joint
    for key, value in ARMATURE.items():
        if base.startswith(key) or base.startswith("lower_" + key):
            return value
    return 0.002
